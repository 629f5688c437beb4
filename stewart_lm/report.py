"""Offline analysis of a recording (no ROS needed: rosbags + numpy + matplotlib): metrics.json and a report.

Per DOF: the true pose against the setpoint and the smoothed reference, and the estimate against the true
pose: RMS and max error, and at the manoeuvre frequency the amplitude ratio and phase lag (sine fit). Per
actuator: position, velocity, force, i_q, i_d, u_q, u_d against their limits, peak and RMS force and current,
continuous-current (thermal) use, electrical power and energy (eq. 25), stroke used. For a sweep: gain and
phase per DOF against frequency. Completeness: the lockstep cycles present and missing, from the
/sim/carriages stamps (one per cycle), or from /clock where a recording has no /sim/carriages (the recorder's
``analysis`` profile: one per ``clock_decimation`` cycles). Actuator states from the per-drive topics, or from
/actuators/state (all six together) where those are not recorded.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import yaml

from .analysis import dominant_frequency, fit_sine, full_amplitude_cycles, gain_and_lag, motion_onset, whole_cycles
from .bag import BagError, custom_data, read_messages
from .geometry import quaternion_to_angles, rotation
from .manoeuvre import manoeuvre_from_dict
from .motor import electrical_power
from .params import params_from_dict
from .reference import DOF_NAMES

POSE_TOPICS = {"/platform/pose_setpoint": "setpoint", "/platform/pose": "true",
               "/platform/pose_reference": "reference", "/platform/pose_estimate": "estimate"}
# what a topic is, by its name without namespace (a rig's bag may be under /rig_a/...)
_ACTUATOR = re.compile(r"(?:^|/)actuator_([1-6])/(state|motor)$")


def topic_role(topic: str) -> tuple[str, object] | None:
    """("pose", role) | ("actuator", (j, leaf)) | ("states", None) | ("clock", None) | ("carriages", None),
    or None for a topic the analysis does not use; matched on the name's tail, so any namespace works."""
    for name, role in POSE_TOPICS.items():
        if topic.endswith(name):
            return "pose", role
    if m := _ACTUATOR.search(topic):
        return "actuator", (int(m.group(1)), m.group(2))
    for tail, kind in (("/actuators/state", "states"), ("/sim/carriages", "carriages")):
        if topic.endswith(tail):
            return kind, None
    return ("clock", None) if topic == "/clock" or topic.endswith("/clock") else None


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def load_recording(folder: str | Path) -> dict:
    """Time series of a recording: poses by role, actuator states and motor values, its metadata, what its
    storage files held (``files``: a StorageFile each) and the topics found."""
    poses: dict[str, list] = {role: [] for role in POSE_TOPICS.values()}
    states = {j: [] for j in range(1, 7)}
    joint_states: dict[int, list] = {j: [] for j in range(1, 7)}  # from /actuators/state (all six together)
    motor = {j: [] for j in range(1, 7)}
    clock: list[int] = []
    carriages: list[int] = []
    files: list = []
    for topic, _, msg in read_messages(folder, lambda name: topic_role(name) is not None, files):
        kind, arg = topic_role(topic)
        if kind == "clock":
            clock.append(int(msg.clock.sec) * 1_000_000_000 + int(msg.clock.nanosec))
        elif kind == "carriages":
            carriages.append(int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec))
        elif kind == "pose":
            o, p = msg.pose.orientation, msg.pose.position
            poses[arg].append([_stamp(msg), p.x, p.y, p.z, *quaternion_to_angles(o.x, o.y, o.z, o.w)])
        elif kind == "states" and len(msg.position) >= 6 and len(msg.velocity) >= 6 and len(msg.effort) >= 6:
            for j in range(1, 7):
                joint_states[j].append([_stamp(msg), msg.position[j - 1], msg.velocity[j - 1], msg.effort[j - 1]])
        elif kind == "actuator" and arg[1] == "state" and len(msg.position) and len(msg.velocity) \
                and len(msg.effort):
            states[arg[0]].append([_stamp(msg), msg.position[0], msg.velocity[0], msg.effort[0]])
        elif kind == "actuator" and arg[1] == "motor" and len(msg.effort) >= 4:
            motor[arg[0]].append([_stamp(msg), *msg.effort])
    meta = custom_data(folder)
    out = {"poses": {k: _sorted(v) for k, v in poses.items()},
           "states": {j: _sorted(v or joint_states[j]) for j, v in states.items()},
           "motor": {j: _sorted(v) for j, v in motor.items()},
           "clock_ns": np.unique(np.array(carriages or clock, dtype=np.int64)), "params": None, "manoeuvre": None,
           "files": files, "topics": sorted(set().union(*(f.topics for f in files)))}
    if "parameters" in meta:
        out["params"] = params_from_dict(yaml.safe_load(meta["parameters"])["/**"]["ros__parameters"])
    if "manoeuvre" in meta:
        m = yaml.safe_load(meta["manoeuvre"])
        out["manoeuvre"] = manoeuvre_from_dict({k: v for k, v in m.items() if v not in ((), [])}, "recording")
    return out


def _sorted(rows: list) -> np.ndarray:
    if not rows:
        return np.zeros((0, 1))
    arr = np.array(rows, float)
    arr = arr[np.argsort(arr[:, 0], kind="stable")]
    _, keep = np.unique(arr[:, 0], return_index=True)
    return arr[keep]


def _on(t_target: np.ndarray, series: np.ndarray) -> np.ndarray:
    """Columns of ``series`` (time in column 0) interpolated at ``t_target``."""
    return np.column_stack([np.interp(t_target, series[:, 0], series[:, c]) for c in range(1, series.shape[1])])


def completeness(clock_ns: np.ndarray) -> dict | None:
    """Lockstep cycles in a recording: the cycle stamps present (/sim/carriages, else /clock), and missing from
    the grid their most common spacing (the cycle) spans; None without two of them (a wall-clock recording)."""
    if clock_ns.size < 2:
        return None
    steps = np.diff(clock_ns)
    values, counts = np.unique(steps, return_counts=True)
    period = int(values[np.argmax(counts)])
    expected = int((clock_ns[-1] - clock_ns[0]) // period) + 1
    on_grid = int(np.count_nonzero((clock_ns - clock_ns[0]) % period == 0))
    return {"cycle_s": period * 1e-9, "cycles_recorded": int(clock_ns.size), "cycles_missing": expected - on_grid,
            "first_s": clock_ns[0] * 1e-9, "last_s": clock_ns[-1] * 1e-9}


def tracking_metrics(t: np.ndarray, actual: np.ndarray, wanted: np.ndarray, frequency: float | None) -> dict:
    """Per DOF: RMS and max of actual - wanted, and (if a frequency) amplitude ratio and phase lag [deg] from
    the whole periods of the span."""
    result = {}
    cycles = whole_cycles(t, frequency) if frequency else None
    for k, name in enumerate(DOF_NAMES):
        err = actual[:, k] - wanted[:, k]
        entry = {"rms_error": float(np.sqrt(np.mean(err ** 2))), "max_error": float(np.max(np.abs(err)))}
        if frequency and cycles.sum() >= 8 and np.ptp(wanted[cycles, k]) > 1e-9:
            gain, lag = gain_and_lag(t[cycles], wanted[cycles, k], actual[cycles, k], frequency)
            entry.update(amplitude_ratio=gain, phase_lag_deg=math.degrees(lag))
        result[name] = entry
    return result


def actuator_metrics(rec: dict) -> dict:
    """Per actuator, what its recorded states and motor values give (either may be missing on a rig)."""
    p = rec["params"]
    result = {}
    for j in range(1, 7):
        st, mo = rec["states"][j], rec["motor"][j]
        entry: dict = {}
        if st.shape[0] >= 2:
            entry.update({
                "stroke_used_m": float(np.ptp(st[:, 1])),
                "position_range_m": [float(st[:, 1].min()), float(st[:, 1].max())],
                "peak_velocity_m_s": float(np.abs(st[:, 2]).max()),
                "peak_force_N": float(np.abs(st[:, 3]).max()), "rms_force_N": float(np.sqrt(np.mean(st[:, 3] ** 2)))})
        if mo.shape[0] >= 2:
            i_d, i_q, u_d, u_q = mo[:, 1], mo[:, 2], mo[:, 3], mo[:, 4]
            power = electrical_power(u_d, u_q, i_d, i_q)
            entry.update({
                "peak_i_q_A": float(np.abs(i_q).max()), "rms_i_q_A": float(np.sqrt(np.mean(i_q ** 2))),
                "peak_i_d_A": float(np.abs(i_d).max()), "peak_u_q_V": float(np.abs(u_q).max()),
                "peak_u_d_V": float(np.abs(u_d).max()), "peak_u_dq_V": float(np.hypot(u_d, u_q).max()),
                "mean_power_W": float(np.mean(power)), "peak_power_W": float(np.max(power)),
                "energy_J": float(np.trapezoid(power, mo[:, 0]))})
            if mo.shape[1] > 6:
                entry["peak_i_q_within_cycles_A"] = float(mo[:, 5].max())
                entry["peak_u_dq_within_cycles_V"] = float(mo[:, 6].max())
            if p is not None:
                m = p.motor
                entry["limits"] = {"i_peak_A": m.i_peak, "i_continuous_A": m.i_continuous, "u_max_V": m.u_max,
                                   "v_max_m_s": m.v_max, "F_peak_N": m.K_F * m.i_peak}
                entry["thermal_use"] = entry["rms_i_q_A"] / m.i_continuous
                entry["peak_current_use"] = entry["peak_i_q_A"] / m.i_peak
        if entry:
            result[f"actuator_{j}"] = entry
    return result


def _about(poses: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Poses with the position of the point ``centre`` (platform frame) instead of the origin's, less ``centre``."""
    out = poses.copy()
    for row in out:
        row[:3] += rotation(row[3], row[4], row[5]) @ centre - centre
    return out


def motion_quality(t: np.ndarray, pose: np.ndarray, frequency: float, setpoint: np.ndarray | None = None,
                   centre: np.ndarray | None = None, harmonics: int = 5) -> dict:
    """Per oscillated DOF (a fundamental of at least 0.1 mm or 0.1 mrad in the setpoint, else in the motion),
    over the whole periods at full amplitude: amplitude and phase at the fundamental (and against the setpoint
    when there is one), total harmonic distortion (harmonics 2 to ``harmonics``), cross-axis motion (the other
    DOFs' fundamental amplitudes over this one's, each in its own unit), and cycle-to-cycle repeatability
    (standard deviation of the per-cycle amplitude [relative] and phase [deg]): the describing-function and
    linearity checks of motion-system acceptance tests. With a ``centre`` (the manoeuvre's) the translations
    are those of that point, so that a rotation about it shows no cross-axis motion."""
    if setpoint is not None and setpoint.shape[0] < 16:
        setpoint = None
    if centre is not None and np.any(centre):
        pose = _about(pose, centre)
        setpoint = None if setpoint is None else np.column_stack([setpoint[:, 0], _about(setpoint[:, 1:], centre)])
    driving = setpoint if setpoint is not None else np.column_stack([t, pose])
    amps = [fit_sine(driving[:, 0], driving[:, 1 + k], frequency).amplitude for k in range(6)]
    primary = int(np.argmax([a / (1.0 if k < 3 else 0.3) for k, a in enumerate(amps)]))  # 0.3 m per rad
    cycles = full_amplitude_cycles(t, pose[:, primary], frequency, motion_onset(t, pose[:, primary]))
    if len(cycles) < 1:
        return {}
    inside = (t >= cycles[0][0]) & (t < cycles[-1][1])
    tt, pp = t[inside], pose[inside]
    fits = [fit_sine(tt, pp[:, k], frequency) for k in range(6)]
    out = {}
    for k, name in enumerate(DOF_NAMES):
        a1 = fits[k].amplitude
        if amps[k] < 1e-4:
            continue
        harm = [fit_sine(tt, pp[:, k], n * frequency).amplitude for n in range(2, harmonics + 1)]
        per = [fit_sine(t[(t >= a) & (t < b)], pose[(t >= a) & (t < b), k], frequency) for a, b in cycles]
        entry = {"amplitude": a1, "phase_deg": math.degrees(fits[k].phase),
                 "thd": float(math.sqrt(sum(h * h for h in harm)) / a1),
                 "cross_axis": {DOF_NAMES[i]: fits[i].amplitude / a1 for i in range(6) if i != k},
                 "cycles": len(per)}
        if len(per) >= 2:
            per_amp = np.array([f.amplitude for f in per])
            entry["repeatability"] = {"amplitude": float(per_amp.std(ddof=1) / per_amp.mean()),
                                      "phase_deg": float(np.degrees(np.unwrap([f.phase for f in per]).std(ddof=1)))}
        if setpoint is not None:
            gain, lag = gain_and_lag(tt, np.interp(tt, setpoint[:, 0], setpoint[:, 1 + k]), pp[:, k], frequency)
            entry["vs_setpoint"] = {"amplitude_ratio": gain, "phase_lag_deg": math.degrees(lag)}
        out[name] = entry
    return out


def excitation(rec: dict, frequency: float | None) -> dict | None:
    """The frequency the tracking is analysed at: ``frequency`` if given, else the manoeuvre's (a sine in the
    metadata), else the dominant line of the setpoint (else of the measured pose) in the DOF where it is
    purest; None if nothing oscillates."""
    man = rec["manoeuvre"]
    if frequency:
        return {"frequency_Hz": float(frequency), "source": "given (--frequency)"}
    if man is not None:
        return {"frequency_Hz": man.frequency, "source": "manoeuvre metadata"} if man.kind == "sine" else None
    for role in ("setpoint", "true"):
        series = rec["poses"][role]
        if series.shape[0] < 16:
            continue
        best = None
        for k, name in enumerate(DOF_NAMES):
            y = series[:, 1 + k]
            if np.ptp(y) <= 1e-9:
                continue
            try:
                f = dominant_frequency(series[:, 0], y)
            except ValueError:
                continue
            fit = fit_sine(series[:, 0], y, f)
            purity = fit.amplitude / (fit.residual_rms + 1e-12 * fit.amplitude)
            if best is None or purity > best[0]:
                best = (purity, f, name)
        if best is not None:
            return {"frequency_Hz": best[1], "source": f"dominant line of the {role} in {best[2]}"}
    return None


def sweep_metrics(t: np.ndarray, actual: np.ndarray, wanted: np.ndarray, manoeuvre, windows: int = 24) -> dict:
    """Gain and phase per DOF along a chirp: sine fits in windows at the local frequency."""
    edges = np.linspace(manoeuvre.fade, manoeuvre.duration - manoeuvre.fade, windows + 1)
    out = {name: {"frequency_Hz": [], "gain": [], "phase_deg": []} for k, name in enumerate(DOF_NAMES)
           if np.ptp(wanted[:, k]) > 1e-9}
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        sel = (t >= a) & (t < b)
        f = float(manoeuvre.instantaneous_frequency(np.array([(a + b) / 2]))[0])
        if sel.sum() < 20 or f * (b - a) < 1.0:
            continue
        for k, name in enumerate(DOF_NAMES):
            if name in out:
                gain, lag = gain_and_lag(t[sel], wanted[sel, k], actual[sel, k], f)
                out[name]["frequency_Hz"].append(f)
                out[name]["gain"].append(gain)
                out[name]["phase_deg"].append(-math.degrees(lag))
    return out


def analyse(folder: str | Path, frequency: float | None = None) -> tuple[dict, dict]:
    """(metrics, the loaded recording). Raises BagError when nothing in it can be analysed."""
    rec = load_recording(folder)
    notes = [f"{f.path.name}: {f.cut}; analysed up to there ({f.messages} messages read)"
             for f in rec["files"] if f.cut]
    series = [s for s in rec["poses"].values() if s.shape[0] >= 2]
    series += [s for s in (*rec["states"].values(), *rec["motor"].values()) if s.shape[0] >= 2]
    if not series:
        found = ", ".join(rec["topics"]) or "none"
        raise BagError(f"{folder}: nothing to analyse: no platform pose or actuator topic with two messages "
                       f"(topics found: {found})" + (f"; {'; '.join(notes)}" if notes else ""))
    t0 = min(s[0, 0] for s in series)
    for s in series:
        s[:, 0] -= t0  # times from the first sample (wall-clock stamps are 1.7e9 s)
    man = rec["manoeuvre"]
    exc = excitation(rec, frequency)
    freq = exc["frequency_Hz"] if exc else None
    true = rec["poses"]["true"]
    metrics: dict = {"recording": str(folder), "start_stamp_s": float(t0), "samples": int(true.shape[0]),
                     "duration_s": float(np.ptp(true[:, 0])) if true.shape[0] else 0.0,
                     "manoeuvre": None if man is None else man.name, "excitation": exc,
                     "completeness": completeness(rec["clock_ns"]), "notes": notes}
    if exc is not None:
        exc["whole_periods"] = int(math.floor(metrics["duration_s"] * freq + 1e-9))
    t = true[:, 0]
    pairs = (("setpoint", "true", "true_vs_setpoint"), ("reference", "true", "true_vs_reference"),
             ("true", "estimate", "estimate_vs_true"))
    for wanted_role, actual_role, key in pairs:
        wanted, actual = rec["poses"][wanted_role], rec["poses"][actual_role]
        if wanted.shape[0] < 2 or actual.shape[0] < 2:
            continue
        ta = actual[:, 0]
        inside = (ta >= wanted[0, 0]) & (ta <= wanted[-1, 0])
        if inside.sum() >= 2:
            metrics[key] = tracking_metrics(ta[inside], actual[inside, 1:], _on(ta[inside], wanted),
                                            freq if key != "estimate_vs_true" else None)
    if true.shape[0] < 2:
        notes.append("no /platform/pose: the tracking of the true pose is not computed")
    elif rec["poses"]["setpoint"].shape[0] < 2:
        notes.append("no /platform/pose_setpoint: tracking against the setpoint is not computed")
    if freq is None and "true_vs_setpoint" in metrics:
        notes.append("no oscillation found (and no --frequency): amplitude ratio and phase lag not computed")
    if freq is not None and true.shape[0] >= 16:
        sp = rec["poses"]["setpoint"]
        metrics["motion_quality"] = motion_quality(t, true[:, 1:], freq, sp, None if man is None else man.centre)
    metrics["actuators"] = actuator_metrics(rec)
    if not metrics["actuators"]:
        notes.append("no actuator states or motor values: the actuator table is not computed")
    if man is not None and man.kind == "chirp" and rec["poses"]["setpoint"].shape[0] >= 2 and t.size >= 2:
        metrics["sweep"] = sweep_metrics(t, true[:, 1:], _on(t, rec["poses"]["setpoint"]), man)
    return metrics, rec


def write_report(folder: str | Path, out: str | Path, frequency: float | None = None
                 ) -> tuple[Path, Path, list[Path]]:
    """metrics.json, report.md and PNG plots (of what the recording has) in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics, rec = analyse(folder, frequency)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    plots = []
    if any(s.shape[0] for s in rec["poses"].values()):
        fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
        for k, ax in enumerate(axes.T.flat):
            scale, unit = (1e3, "mm") if k < 3 else (math.degrees(1.0), "deg")
            for role, style in (("setpoint", "k:"), ("reference", "g--"), ("true", "b-"), ("estimate", "r-")):
                s = rec["poses"][role]
                if s.shape[0]:
                    base = s[0, 1 + k] if k == 2 else 0.0
                    ax.plot(s[:, 0], (s[:, 1 + k] - base) * scale, style, lw=0.8, label=role)
            ax.set_ylabel(f"{DOF_NAMES[k]} [{unit}]" + (" from start" if k == 2 else ""))
            ax.grid(True, alpha=0.3)
        axes[0, 0].legend(fontsize=7)
        fig.suptitle("pose: setpoint, smoothed reference, true, estimated")
        fig.tight_layout()
        plots.append(out / "tracking.png")
        fig.savefig(plots[-1], dpi=100)
        plt.close(fig)
    if metrics["actuators"]:
        fig, axes = plt.subplots(4, 1, figsize=(11, 9), sharex=True)
        for j in range(1, 7):
            st, mo = rec["states"][j], rec["motor"][j]
            if st.shape[0]:
                axes[0].plot(st[:, 0], st[:, 1] * 1e3, lw=0.8, label=f"actuator {j}")
                axes[1].plot(st[:, 0], st[:, 3], lw=0.8)
            if mo.shape[0]:
                axes[2].plot(mo[:, 0], mo[:, 2], lw=0.8, label=None if st.shape[0] else f"actuator {j}")
                axes[3].plot(mo[:, 0], np.hypot(mo[:, 3], mo[:, 4]), lw=0.8)
        if rec["params"] is not None:
            m = rec["params"].motor
            for ax, lim in ((axes[1], m.K_F * m.i_peak), (axes[2], m.i_peak), (axes[3], m.u_max)):
                ax.axhline(lim, color="r", lw=0.6)
                if ax is not axes[3]:
                    ax.axhline(-lim, color="r", lw=0.6)
        for ax, label in zip(axes, ("dV [mm]", "force [N]", "i_q [A]", "|u_dq| [V]"), strict=True):
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        for ax in axes[:3:2]:
            if ax.get_legend_handles_labels()[0]:
                ax.legend(ncol=6, fontsize=7)
        axes[-1].set_xlabel("t [s]")
        fig.tight_layout()
        plots.append(out / "actuators.png")
        fig.savefig(plots[-1], dpi=100)
        plt.close(fig)
    (out / "report.md").write_text("\n".join(report_lines(folder, metrics, plots)))
    return out / "report.md", out / "metrics.json", plots


def report_lines(folder, metrics: dict, plots: list[Path]) -> list[str]:
    """report.md: only the sections the recording has data for, and one line for each that it has not."""
    nan = float("nan")
    lines = [f"# Recording {folder}", "", f"Manoeuvre: {metrics['manoeuvre'] or 'not in the metadata'}, "
             f"{metrics['duration_s']:.2f} s, {metrics['samples']} pose samples.", ""]
    exc = metrics["excitation"]
    if exc is not None:
        lines += [f"Excitation: {exc['frequency_Hz']:.6g} Hz ({exc['source']}); gains and lags from "
                  f"{exc['whole_periods']} whole periods.", ""]
    c = metrics["completeness"]
    if c is not None:
        lines += [f"Lockstep cycles ({c['cycle_s'] * 1e6:g} us): {c['cycles_recorded']} recorded from "
                  f"{c['first_s']:.4f} s to {c['last_s']:.4f} s, "
                  + ("none missing." if c["cycles_missing"] == 0 else f"**{c['cycles_missing']} missing**."), ""]
    lines += [f"Note: {n}." for n in metrics["notes"]] + ([""] if metrics["notes"] else [])
    for key in ("true_vs_setpoint", "true_vs_reference", "estimate_vs_true"):
        if key in metrics:
            gains = any("amplitude_ratio" in e for e in metrics[key].values())
            header = "| DOF | RMS error | max error |" + (" amplitude ratio | lag [deg] |" if gains else "")
            lines += [f"## {key.replace('_', ' ')}", "", header, "| --- " * (5 if gains else 3) + "|"]
            for name, e in metrics[key].items():
                row = f"| {name} | {e['rms_error']:.3e} | {e['max_error']:.3e} |"
                if gains:
                    row += f" {e.get('amplitude_ratio', nan):.5f} | {e.get('phase_lag_deg', nan):.3f} |"
                lines.append(row)
            lines.append("")
    if metrics.get("motion_quality"):
        lines += ["## Motion quality (true pose, whole periods)", "",
                  "| DOF | amplitude | phase [deg] | vs setpoint: ratio, lag [deg] | THD | largest cross-axis | "
                  "repeatability: amplitude, phase [deg] |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for name, e in metrics["motion_quality"].items():
            vs = e.get("vs_setpoint")
            rep = e.get("repeatability")
            other, frac = max(e["cross_axis"].items(), key=lambda kv: kv[1])
            lines.append(f"| {name} | {e['amplitude']:.5g} | {e['phase_deg']:.3f} | "
                         + (f"{vs['amplitude_ratio']:.5f}, {vs['phase_lag_deg']:.3f}" if vs else "–")
                         + f" | {e['thd']:.2e} | {other} {frac:.2e} | "
                         + (f"{rep['amplitude']:.1e}, {rep['phase_deg']:.3f}" if rep else "–") + " |")
        lines.append("")
    if metrics["actuators"]:
        lines += ["## Actuators", "", "| actuator | stroke used [m] | peak F [N] | peak i_q [A] | thermal use | "
                  "peak u_dq [V] | energy [J] |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for name, e in metrics["actuators"].items():
            cells = [f"{e[k]:{f}}" if k in e else "–" for k, f in (
                ("stroke_used_m", ".4f"), ("peak_force_N", ".1f"), ("peak_i_q_A", ".2f"), ("thermal_use", ".2f"),
                ("peak_u_dq_V", ".1f"), ("energy_J", ".1f"))]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += [f"![{p.stem}]({p.name})" for p in plots] + [""]
    return lines
