"""Every figure the product draws (matplotlib, off screen): the in-process demo, the Bode plot, a recording's
poses and actuators, the hysteresis loop of a forced oscillation, the 3D animation of a recorded manoeuvre, and the
loop's phase margin over a slice of the workspace.
Each takes the numbers it draws and a path, writes the file and returns the path."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402

from .kinematics import leg_points  # noqa: E402
from .recording import Recording  # noqa: E402
from .reference import DOF_NAMES  # noqa: E402

POSE_STYLES = {"setpoint": "k:", "reference": "g--", "true": "b-", "estimate": "r-"}


def _save(fig, path: Path, dpi: int = 100) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return Path(path)


def _scale(k: int) -> tuple[float, str]:
    """The plotting unit of DOF k: mm for the translations, degrees for the rotations."""
    return (1e3, "mm") if k < 3 else (np.degrees(1.0), "deg")


def demo_tracking(result, path: Path) -> Path:
    """The in-process demo's pose tracking: reference, platform and error per DOF (a ``SimulationResult``)."""
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for k, ax in enumerate(axes.T.flat):
        scale, unit = _scale(k)
        ax.plot(result.t, result.pose_ref[:, k] * scale, "k--", lw=1, label="reference")
        ax.plot(result.t, result.pose[:, k] * scale, lw=1, label="platform")
        ax2 = ax.twinx()
        ax2.plot(result.t, (result.pose[:, k] - result.pose_ref[:, k]) * scale * 1e3, "r", lw=0.6, alpha=0.6)
        ax2.set_ylabel(f"error [{'um' if k < 3 else 'mdeg'}]", color="r")
        ax.set_ylabel(f"{DOF_NAMES[k]} [{unit}]")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle("Fig. 6 sinusoidal manoeuvre: pose tracking (in-process closed loop)")
    return _save(fig, path, dpi=110)


def demo_actuators(result, path: Path) -> Path:
    """The in-process demo's actuators: carriage positions, forces and q-axis voltages."""
    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    tc = result.t[:-1]
    for j in range(6):
        axes[0].plot(result.t, result.dV[:, j] * 1e3, lw=1, label=f"actuator {j + 1}")
        axes[1].plot(tc, result.F[:, j], lw=1)
        axes[2].plot(tc, result.u_q[:, j], lw=1)
    for ax, label in zip(axes, ("dV [mm]", "force F [N]", "u_q [V]"), strict=True):
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[2].set_xlabel("t [s]")
    axes[0].legend(ncol=6, fontsize=8)
    return _save(fig, path, dpi=110)


def bode(freqs: np.ndarray, curves: dict[str, np.ndarray], f_sweep: np.ndarray, sweep_small: np.ndarray,
         sweep_large: np.ndarray, references, path: Path) -> Path:
    """Closed-loop response per DOF: the linear model (``curves``: 'none' = feedback only, 'full' = full
    feed-forward), the sine sweeps of the full model at small amplitude and where the limits bind (the first
    ``len(sweep_large)`` sweep frequencies), and the reference actuators."""
    fig, (ax_g, ax_p) = plt.subplots(2, 1, figsize=(10, 8), sharex=True)
    for k, name in enumerate(DOF_NAMES):
        for ff, style in (("none", "-"), ("full", ":")):
            H = curves[ff][:, k]
            label = f"{name} linear ({'feedback' if ff == 'none' else 'full FF'})" if k in (2, 4) else None
            ax_g.semilogx(freqs, 20 * np.log10(np.abs(H)), style, color=f"C{k}", lw=1, label=label)
            ax_p.semilogx(freqs, np.degrees(np.unwrap(np.angle(H))), style, color=f"C{k}", lw=1)
        ax_g.semilogx(f_sweep, 20 * np.log10(np.abs(sweep_small[:, k])), "o", color=f"C{k}", ms=4,
                      label=f"{name} sweep, small" if k in (2, 4) else None)
        f_large = f_sweep[:len(sweep_large)]
        ax_g.semilogx(f_large, 20 * np.log10(np.abs(sweep_large[:, k])), "x", color=f"C{k}", ms=6,
                      label=f"{name} sweep, limits binding" if k in (2, 4) else None)
        ax_p.semilogx(f_sweep, np.degrees(np.angle(sweep_small[:, k])), "o", color=f"C{k}", ms=4)
    for r, c in zip(references, ("k", "0.5"), strict=True):
        ax_g.semilogx(freqs, 20 * np.log10(np.abs(r.response(freqs))), "--", color=c, lw=1.5, label=r.name)
        ax_p.semilogx(freqs, np.degrees(np.angle(r.response(freqs))), "--", color=c, lw=1.5)
    ax_g.axhline(-3, color="r", lw=0.5)
    ax_g.set_ylim(-30, 10)
    ax_g.set_ylabel("gain [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_ylim(-270, 30)
    ax_p.set_xlabel("frequency [Hz]")
    ax_g.legend(fontsize=7, ncol=2)
    for ax in (ax_g, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("Closed-loop frequency characteristics per DOF (cf. the paper's Fig. 5)")
    return _save(fig, path, dpi=110)


def recorded_poses(rec: Recording, path: Path) -> Path:
    """A recording's setpoint, smoothed reference, true and estimated pose per DOF (heave from its start)."""
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for k, ax in enumerate(axes.T.flat):
        scale, unit = _scale(k)
        for role, style in POSE_STYLES.items():
            s = rec.poses[role]
            if len(s):
                base = s.values[0, k] if k == 2 else 0.0
                ax.plot(s.t, (s.values[:, k] - base) * scale, style, lw=0.8, label=role)
        ax.set_ylabel(f"{DOF_NAMES[k]} [{unit}]" + (" from start" if k == 2 else ""))
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("pose: setpoint, smoothed reference, true, estimated")
    return _save(fig, path)


def recorded_actuators(rec: Recording, path: Path) -> Path:
    """A recording's carriage positions, forces, q currents and voltage magnitudes, with the motor's limits."""
    fig, axes = plt.subplots(4, 1, figsize=(11, 9), sharex=True)
    for j in range(1, 7):
        st, mo = rec.states[j], rec.motor[j]
        if len(st):
            axes[0].plot(st.t, st["position"] * 1e3, lw=0.8, label=f"actuator {j}")
            axes[1].plot(st.t, st["effort"], lw=0.8)
        if len(mo):
            axes[2].plot(mo.t, mo["i_q"], lw=0.8, label=None if len(st) else f"actuator {j}")
            axes[3].plot(mo.t, np.hypot(mo["u_d"], mo["u_q"]), lw=0.8)
    if rec.params is not None:
        m = rec.params.motor
        for ax, limit in ((axes[1], m.K_F * m.i_peak), (axes[2], m.i_peak), (axes[3], m.u_max)):
            ax.axhline(limit, color="r", lw=0.6)
            if ax is not axes[3]:
                ax.axhline(-limit, color="r", lw=0.6)
    for ax, label in zip(axes, ("dV [mm]", "force [N]", "i_q [A]", "|u_dq| [V]"), strict=True):
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    for ax in axes[:3:2]:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(ncol=6, fontsize=7)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def hysteresis(angle: np.ndarray, moment: np.ndarray, axis: str, moment_axis: str, tared: bool, result: dict,
               path: Path) -> Path:
    """The classic loop of a forced oscillation: the (tared) air moment against the angle, with the derivatives
    ``result`` found (derivatives.reduce's entry of the axis)."""
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(np.degrees(angle), moment, lw=0.6)
    ax.set_xlabel(f"{axis} angle (body axes) [deg]")
    ax.set_ylabel(f"air moment about {moment_axis}_body [N m]" + (" (wind on - wind off)" if tared else ""))
    ax.set_title(f"{axis}: in-phase {result['in_phase']:.4f}, out-of-phase {result['out_of_phase']:.4f} (k = "
                 f"{result['reduced_frequency']:.4f})", fontsize=9)
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


def animation(plat, rec: Recording, path: Path, fps: float = 20.0, exaggerate: float = 5.0) -> Path:
    """A GIF of the platform through a recording's true pose, resampled at ``fps``: rails, carriages, arms and
    the moving platform; the motion about home is scaled by ``exaggerate`` so that millimetres are visible."""
    true = rec.true
    times = np.arange(true.t[0], true.t[-1], 1.0 / fps)
    poses = true.at(times)
    g = plat.geometry
    home = plat.home
    shown = home + exaggerate * (poses - home)
    fig = plt.figure(figsize=(6, 5.5))
    ax = fig.add_subplot(projection="3d")
    for ends in g.rail_ends():  # rails over the stroke
        ax.plot(*ends.T, color="0.6", lw=2)
    arms = [ax.plot([], [], [], color="C0", lw=1.5)[0] for _ in range(6)]
    carriages = ax.plot([], [], [], "s", color="C3", ms=6)[0]
    top = ax.plot([], [], [], color="C2", lw=2.5)[0]
    title = ax.set_title("")
    ax.set_xlim(-0.8, 0.8)
    ax.set_ylim(-0.8, 0.8)
    ax.set_zlim(0.0, 0.7)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")

    def draw(i):
        _, cars, joints = leg_points(g, shown[i])
        for j in range(6):
            arms[j].set_data_3d(*np.array([cars[j], joints[j]]).T)
        carriages.set_data_3d(*cars.T)
        ring = np.vstack([joints, joints[:1]])
        top.set_data_3d(*ring.T)
        title.set_text(f"t = {times[i] - times[0]:5.2f} s   (motion x{exaggerate:g})")
        return [*arms, carriages, top, title]

    anim = FuncAnimation(fig, draw, frames=len(times), blit=False)
    path = Path(path)
    anim.save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path


def workspace_margins(z: np.ndarray, theta: np.ndarray, maps: dict[str, np.ndarray], marginal: float,
                      path: Path) -> Path:
    """The worst mode's phase margin [deg] over heave z [m] x pitch theta [rad] (``maps``: label -> (len(theta),
    len(z)), NaN where the pose is unreachable), one panel each, the ``marginal`` contour drawn."""
    fig, axes = plt.subplots(1, len(maps), figsize=(4.2 * len(maps), 3.8), sharey=True, squeeze=False)
    for ax, (label, pm) in zip(axes[0], maps.items(), strict=True):
        image = ax.pcolormesh(z, np.degrees(theta), pm, cmap="RdYlGn", vmin=-30.0, vmax=30.0, shading="nearest")
        if np.nanmin(pm) < marginal < np.nanmax(pm):
            ax.contour(z, np.degrees(theta), pm, levels=[marginal], colors="k", linewidths=1.0)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("z [m]")
    axes[0, 0].set_ylabel("pitch theta [deg]")
    fig.colorbar(image, ax=axes[0, -1], label="worst mode's phase margin [deg]")
    return _save(fig, path)


def free_response(rec: Recording, reduced: dict, path: Path) -> Path:
    """A free flight's response: the measured motion and the emulated state over the linear model's response from
    the release (``flight_reduction.reduce_free_flight``'s result ``reduced``)."""
    from .flight_reduction import display_unit, linear_response, measured_coordinate

    ff = rec.free_flight
    scale, unit = display_unit(reduced["freed"])
    t0 = ff.t[0]
    t, y = measured_coordinate(rec, reduced["freed"])
    inside = (t >= t0 - 0.5) & (t <= ff.t[-1] + 0.5)
    fig, ax = plt.subplots(figsize=(10, 4.5))
    ax.plot(t[inside] - t0, scale * y[inside], lw=2.0, color="0.75", label="measured (platform pose)")
    ax.plot(ff.t - t0, scale * ff["x"], lw=0.9, label="emulated aircraft")
    tt = ff.t - t0
    ax.plot(tt, scale * linear_response(reduced["predicted"], reduced["release"], tt), "k--", lw=0.9,
            label="linear model (aero file's derivatives)")
    ax.set_xlabel("t after the release [s]")
    ax.set_ylabel(f"{reduced['freed']} [{unit}]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title(f"free flight, {reduced['freed']} freed: latency compensation "
                 + ("on" if reduced["compensation"] else "off"))
    return _save(fig, path)


def campaign(rows: list[dict], separated: list[dict], curves: dict[str, np.ndarray], out: Path) -> list[Path]:
    """A campaign's derivatives against reduced frequency and against incidence (``campaign_reduce``): each result
    with two standard errors, the aero file's values (``curves``: axis -> incidence [deg], in-phase, out-of-phase)
    beside them; the separated Cm_q and Cm_alpha_dot in the incidence plot's last row."""
    good = [r for r in rows if "in_phase" in r and not r["flags"]]
    axes = sorted({r["axis"] for r in good})
    paths = []
    for name, x_key, group_key, x_label in (("derivatives_vs_k", "reduced_frequency", "incidence_deg", "k = w l / 2V"),
                                            ("derivatives_vs_incidence", "incidence_deg", "reduced_frequency",
                                             "incidence [deg]")):
        extra = bool(separated) and x_key == "incidence_deg"
        fig, grid = plt.subplots(len(axes) + extra, 2, figsize=(10, 3.2 * (len(axes) + extra)), squeeze=False)
        panels = [(axis, part, f"{part}_is") for axis in axes for part in ("in_phase", "out_of_phase")]
        for ax, (axis, part, label) in zip(grid.flat, panels, strict=False):
            mine = [r for r in good if r["axis"] == axis]
            for group, kind in sorted({(round(r[group_key], 4), r["kind"]) for r in mine}):
                sel = sorted((r for r in mine if (round(r[group_key], 4), r["kind"]) == (group, kind)),
                             key=lambda r: r[x_key])
                ax.errorbar([r[x_key] for r in sel], [r[part] for r in sel], [2 * r[f"{part}_se"] for r in sel],
                            marker="o" if kind == "sine" else "s", ms=4, capsize=3, lw=0.8,
                            label=(f"k {group:g}" if group_key == "reduced_frequency" else f"incidence {group:g}°")
                            + (", multisine" if kind == "multisine" else ""))
            if x_key == "incidence_deg" and axis in curves:
                curve = curves[axis]
                ax.plot(curve[:, 0], curve[:, 1 if part == "in_phase" else 2], "k--", lw=0.8, label="aero file")
            ax.set_title(f"{axis}: {mine[0][label]}", fontsize=9)
            ax.set_xlabel(x_label)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        if extra:
            for ax, key, column in zip(grid[-1], ("Cm_q", "Cm_alpha_dot"), (1, 2), strict=True):
                ax.errorbar([r["incidence_deg"] for r in separated], [r[key] for r in separated],
                            [2 * r[f"{key}_se"] for r in separated], fmt="o", ms=4, capsize=3, label="pitch - plunge"
                            if key == "Cm_q" else "plunge")
                ax.plot(curves["separated"][:, 0], curves["separated"][:, column], "k--", lw=0.8, label="aero file")
                ax.set_title(f"{key} apart (pitch and plunge points)", fontsize=9)
                ax.set_xlabel(x_label)
                ax.grid(True, alpha=0.3)
                ax.legend(fontsize=7)
        fig.tight_layout()
        paths.append(_save(fig, out / f"{name}.png"))
    return paths
