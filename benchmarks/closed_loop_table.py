"""The README's closed-loop table ("Closed-loop figures"), computed and printed as the README shows it.

    python benchmarks/closed_loop_table.py        # ~2 min

The second table is the price of a slower bus: the same manoeuvres with the loops where each drive mode puts them
(``control.drive_mode`` at ``control.exchange_rate``), beside the shipped cst at 4 kHz.

Reference platform (config/platform.yaml, the following-error trip off: these figures measure the loop at and
beyond its limits), sinusoids about home, figures after the first period. `test/test_readme_figures.py` holds
the README's table to this script's output cell by cell: every number at its printed precision, signs included.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys

import numpy as np

from stewart_lm import simulation
from stewart_lm.analysis import gain_and_lag
from stewart_lm.control import servo_feedforward
from stewart_lm.frequency import BUSES, bus_bandwidths
from stewart_lm.platform import Platform
from stewart_lm.reference import DOF_NAMES, FIG6_AMPLITUDES, sine_reference, single_dof
from stewart_lm.simulation import reference_motion

PITCH = DOF_NAMES.index("theta")
HEAVE = DOF_NAMES.index("z")

# Tracking cases: (amplitude vector, frequency [Hz], duration [s]). At 1 and 5 Hz the Fig. 6 amplitudes; at 20 Hz a
# tenth of them (20 mm at 20 Hz would need 316 m/s^2, far beyond i_peak; see the limit thresholds).
CASES = {
    "heave 1 Hz": (single_dof("z", 0.02), 1.0, 2.0),
    "heave 5 Hz": (single_dof("z", 0.02), 5.0, 0.6),
    "heave 20 Hz": (single_dof("z", 0.002), 20.0, 0.25),
    "pitch 1 Hz": (single_dof("theta", math.radians(3.0)), 1.0, 2.0),
    "pitch 5 Hz": (single_dof("theta", math.radians(3.0)), 5.0, 0.6),
    "pitch 20 Hz": (single_dof("theta", math.radians(0.3)), 20.0, 0.25),
    "all 1 Hz": (FIG6_AMPLITUDES.copy(), 1.0, 2.0),
}
LABELS = {"heave 1 Hz": "heave 1 Hz (20 mm)", "heave 5 Hz": "heave 5 Hz (20 mm)", "heave 20 Hz": "heave 20 Hz (2 mm)",
          "pitch 1 Hz": "pitch 1 Hz (3°)", "pitch 5 Hz": "pitch 5 Hz (3°)", "pitch 20 Hz": "pitch 20 Hz (0.3°)",
          "all 1 Hz": "Fig. 6: all six DOF 1 Hz (20 mm, 3°)"}
HEADER = ("| manoeuvre (amplitude) | max error, full FF | max error, velocity FF | gain (full) | lag (full) | "
          "current limit binds at |")


@functools.lru_cache(maxsize=1)
def default_platform() -> Platform:
    """The shipped platform with the following-error trip off (limit 1 m): these figures measure the loop itself,
    at and beyond its limits, where the trip would stop it (the trip: test_trip.py)."""
    return variant(Platform.default(), control={"following_error_limit": 1.0})


def variant(plat: Platform, **sections) -> Platform:
    """A platform with some fields of some parameter sections replaced: variant(p, control={'tuning_mass': 40})."""
    params = plat.params
    for name, changes in sections.items():
        params = dataclasses.replace(params, **{name: dataclasses.replace(getattr(params, name), **changes)})
    return Platform(params)


def tracking_summary(result, frequency: float, excited: np.ndarray) -> dict:
    """Per DOF after the first period: RMS and max |error|, and for excited DOFs gain and lag [deg]."""
    keep = result.t >= 1.0 / frequency - 1e-12
    t, err = result.t[keep], result.pose_error[keep]
    out = {}
    for k, name in enumerate(DOF_NAMES):
        entry = {"rms": float(np.sqrt(np.mean(err[:, k] ** 2))), "max": float(np.max(np.abs(err[:, k])))}
        if excited[k] != 0.0:
            gain, lag = gain_and_lag(t, result.pose_ref[keep, k], result.pose[keep, k], frequency)
            entry.update(gain=gain, lag_deg=math.degrees(lag))
        out[name] = entry
    return out


@functools.cache
def tracking(case: str, feedforward: str, encoder_resolution: float | None = None,
             bus: tuple[str, float] | None = None):
    """(result, summary) of a tracking case; ``bus``: (drive_mode, exchange_rate) other than the shipped."""
    amp, f, t_end = CASES[case]
    plat = default_platform()
    if encoder_resolution is not None:
        plat = variant(plat, control={"encoder_resolution": encoder_resolution})
    if bus is not None:
        plat = variant(plat, control={"drive_mode": bus[0], "exchange_rate": bus[1]})
    result = plat.simulate(sine_reference(plat.home, amp, f), t_end, feedforward=feedforward)
    return result, tracking_summary(result, f, amp)


def sine_run(dof: str, amplitude: float, frequency: float, periods: float = 4.0):
    plat = default_platform()
    return plat.simulate(sine_reference(plat.home, single_dof(dof, amplitude), frequency), periods / frequency)


def limit_peaks(result) -> dict:
    """Peaks of a four-period single-DOF run; i_q and |u_dq| from the result's per-cycle maxima, i.e. over every
    62.5 us current period."""
    k = HEAVE if np.ptp(result.pose_ref[:, HEAVE]) > 0 else PITCH
    f_err = result.pose_error[result.t >= (result.t[-1] / 4.0) - 1e-12, k]  # after the first of four periods
    return {
        "iq_ref": float(np.max(np.abs(result.i_q_ref))),
        "iq": float(np.max(result.i_q_peak)),
        "u": float(np.max(result.u_peak)),
        "v_cmd": float(np.max(np.abs(result.v_cmd))),
        "F": float(np.max(np.abs(result.F))),
        "err": float(np.max(np.abs(f_err))),
    }


def binds(dof: str, frequency: float, amplitude: float) -> dict[str, bool]:
    """Which limits a four-period sine of ``amplitude`` reaches: the current clamp (i_peak), the inverter's
    voltage circle (u_max), the speed-command clamp (v_max)."""
    m = default_platform().params.motor
    pk = limit_peaks(sine_run(dof, amplitude, frequency))
    return {"i_peak": pk["iq_ref"] >= m.i_peak * (1 - 1e-12), "u_max": pk["u"] >= m.u_max * (1 - 1e-12),
            "v_max": pk["v_cmd"] >= m.v_max * (1 - 1e-12)}


@functools.cache
def threshold(dof: str, frequency: float, limit: str, guess: float) -> float:
    """The smallest amplitude at which ``limit`` binds, by bisection to 0.02 % between 0.5 and 2 x ``guess``."""
    lo, hi = 0.5 * guess, 2.0 * guess
    assert not binds(dof, frequency, lo)[limit] and binds(dof, frequency, hi)[limit], (dof, frequency, limit)
    while hi - lo > 2e-4 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if binds(dof, frequency, mid)[limit] else (mid, hi)
    return hi


def step_probe(plat: Platform, t_end: float = 0.6) -> list[float]:
    """Stability probe of the bare feedback: ideal encoder, no feed-forward, a small step (~1 um / 1 urad, all six
    DOFs) at 5 ms. Returns max |error| / step in the windows [0, 0.1), [0.1, 0.2), ... s: they decay if stable."""
    step = np.array([1.0, -0.7, 0.5, 0.8, -0.6, 0.9]) * 1e-6
    home = plat.home

    def ref(t):
        return home + (np.asarray(t, float)[..., None] >= 0.005) * step

    result = variant(plat, control={"encoder_resolution": 0.0}).simulate(ref, t_end, feedforward="none")
    e = np.max(np.abs(result.pose_error / step), axis=1)
    starts = np.arange(0.0, t_end - 1e-9, 0.1)
    return [float(np.max(e[(result.t >= a - 1e-12) & (result.t < a + 0.1 - 1e-12)])) for a in starts]


def feedforward_mismatch_run(plant: Platform, model: Platform, case: str):
    """The cascade on ``plant`` with the force feed-forward computed from ``model`` (the controller's belief), built
    the way simulate() builds it: references on the servo instants, the sample before t_0 extrapolated linearly,
    control.servo_feedforward with the platform's feed-forward lead, speed integrals at the model error."""
    amp, f, t_end = CASES[case]
    T_s = 1.0 / plant.params.control.servo_rate
    t = np.arange(int(round(t_end / T_s)) + 1) * T_s
    pose = sine_reference(plant.home, amp, f)(t)
    dV = plant.inverse_kinematics(pose)
    twist, twist_dot = reference_motion(pose, T_s)
    F_model = np.array([model.mechanism.inverse_dynamics(pose[k], twist[k], twist_dot[k]) for k in range(t.size)])
    dV_prev = np.vstack([2 * dV[0] - dV[1], dV[:-1]])
    F_prev = np.vstack([2 * F_model[0] - F_model[1], F_model[:-1]])
    v_ref, F_ff = servo_feedforward("full", dV, dV_prev, F_model, F_prev, T_s, plant.feedforward_lead)
    F0 = plant.mechanism.inverse_dynamics(pose[0], twist[0], twist_dot[0])  # running on the reference
    result = simulation.run_cascade(plant, dV, v_ref, F_ff, pose[0], twist[0], F0, I_v0=F0 - F_model[0], model=model)
    result.pose_ref = pose
    return result, tracking_summary(result, f, amp)


CONVERGENCE_CASES = ["heave 5 Hz", "pitch 20 Hz", "all 1 Hz"]


@functools.cache
def substep_runs(case: str, encoder_resolution: float | None):
    amp, f, t_end = CASES[case]
    plat = default_platform()
    if encoder_resolution is not None:
        plat = variant(plat, control={"encoder_resolution": encoder_resolution})
    ref = sine_reference(plat.home, amp, f)
    return {n: plat.simulate(ref, t_end, mechanism_substeps=n) for n in (1, 2, 4, 8)}


THRESHOLD_GUESS = {"heave 5 Hz": ("z", 5.0, 0.05), "heave 20 Hz": ("z", 20.0, 0.004),
                   "pitch 5 Hz": ("theta", 5.0, math.radians(9.0)), "pitch 20 Hz": ("theta", 20.0, math.radians(0.7))}


def sig(x: float, n: int = 2) -> str:
    """``n`` significant figures, trailing zeros kept, never in exponent form (145 stays 145 at n = 2)."""
    return f"{x:.{max(0, n - 1 - math.floor(math.log10(abs(x))))}f}"


def gain_text(g: float) -> str:
    """The gain with as many decimals as show its first deviating digit (at most 7)."""
    dev = abs(1.0 - g)
    return f"{g:.{7 if dev < 5e-8 else min(7, -math.floor(math.log10(dev)))}f}"


def lag_text(lag: float) -> str:
    return "< 0.0001°" if abs(lag) < 5e-5 else f"{sig(lag)}°"


def amplitude_text(dof: str, a: float) -> str:
    return f"{sig(a * 1e3, 3)} mm" if dof == "z" else f"{sig(math.degrees(a), 3)}°"


def limits_text(case: str) -> str:
    if case not in THRESHOLD_GUESS:
        return "—"
    dof, f, guess = THRESHOLD_GUESS[case]
    first, *then = sorted((threshold(dof, f, lim, guess), lim) for lim in ("i_peak", "u_max", "v_max"))
    text = amplitude_text(dof, first[0]) if first[1] == "i_peak" else f"{first[1]} {amplitude_text(dof, first[0])}"
    return text + " (then " + ", ".join(f"{lim} {amplitude_text(dof, a)}" for a, lim in then) + ")"


def all_six_at_5_hz() -> str:
    """Whether every actuator's current reference reaches i_peak on the Fig. 6 motion at 5 Hz."""
    plat = default_platform()
    result = plat.simulate(sine_reference(plat.home, FIG6_AMPLITUDES, 5.0), 0.8)
    at = np.max(np.abs(result.i_q_ref), axis=0) >= plat.params.motor.i_peak * (1 - 1e-12)
    if at.all():
        return "all six at 5 Hz reach i_peak"
    return "at 5 Hz actuators " + ", ".join(str(j + 1) for j in np.flatnonzero(at)) + " reach i_peak"


def row(case: str) -> str:
    amp = CASES[case][0]
    full, vel = tracking(case, "full")[1], tracking(case, "velocity")[1]
    excited = [DOF_NAMES[k] for k in range(6) if amp[k] != 0.0]
    if len(excited) == 1:
        name = excited[0]
        unit = "µm" if name in ("x", "y", "z") else "µrad"
        cells = [f"{sig(full[name]['max'] * 1e6)} {unit}", f"{sig(vel[name]['max'] * 1e6)} {unit}",
                 gain_text(full[name]["gain"]), lag_text(full[name]["lag_deg"]), limits_text(case)]
    else:
        def worst(summary, names):
            return max(summary[n]["max"] for n in names) * 1e6

        lin, rot = ("x", "y", "z"), ("phi", "theta", "psi")
        dev = max(abs(1.0 - full[n]["gain"]) for n in excited)
        lag = max(abs(full[n]["lag_deg"]) for n in excited)
        cells = [f"≤ {sig(worst(full, lin))} µm, ≤ {sig(worst(full, rot))} µrad",
                 f"≤ {sig(worst(vel, lin))} µm, ≤ {sig(worst(vel, rot))} µrad",
                 f"1 ± {dev:.0e}".replace("e-0", "e-"), lag_text(lag), all_six_at_5_hz()]
    return "| " + " | ".join([LABELS[case], *cells]) + " |"


def stability_window() -> tuple[float, float]:
    """The tuning-mass factors (of the nominal) of the one-mass tuning (``speed_schedule: fixed``) where the bare
    feedback stops decaying at home, by bisection of ``step_probe`` (decays: the 0.3-0.4 s window above the 0.5-0.6
    s one)."""
    plat = default_platform()
    m0 = plat.gains.tuning_mass
    edges = []
    for lo, hi in ((0.30, 0.60), (1.80, 1.40)):  # (unstable, stable)
        for _ in range(14):
            mid = 0.5 * (lo + hi)
            w = step_probe(variant(plat, control={"tuning_mass": mid * m0, "speed_schedule": "fixed"}))
            lo, hi = (mid, hi) if w[5] > w[3] else (lo, mid)
        edges.append(hi)
    return edges[0], edges[1]


# [%] the quantized runs' RMS change is stated as a bound in these steps: which count flips depends on the last bit
# of the floating point, which differs between machines (the BLAS kernels for the CPU: 4.8 % on one, 2.9 % on an AMD
# EPYC, same code)
FLIP_STEP = 5


def paragraph() -> str:
    """The README's paragraph under the table, with its figures computed."""
    import textwrap

    first = {case: limits_text(case).split(" (")[0] for case in THRESHOLD_GUESS}
    always = all(not text.startswith(("u_max", "v_max")) for text in first.values())
    z5 = threshold("z", 5.0, "i_peak", THRESHOLD_GUESS["heave 5 Hz"][2])
    collapse = limit_peaks(sine_run("z", 1.1 * z5, 5.0))["err"]
    plat = default_platform()
    mismatch = {case: max(feedforward_mismatch_run(variant(plat, mass={"platform_mass": mass},
                                                           control={"tuning_mass": plat.gains.tuning_mass}),
                                                   plat, case)[1]["z"]["max"] for mass in (120.0, 180.0))
                for case in ("heave 5 Hz", "heave 20 Hz")}
    lo, hi = stability_window()
    ideal = max(np.max(np.abs(runs[n].pose - runs[8].pose)) for case in CONVERGENCE_CASES
                for runs in [substep_runs(case, 0.0)] for n in (1, 2, 4))
    change = 0.0
    for case in CONVERGENCE_CASES:
        amp, f, _ = CASES[case]
        runs = substep_runs(case, None)
        ref = tracking_summary(runs[8], f, amp)
        for n in (1, 2, 4):
            s = tracking_summary(runs[n], f, amp)
            change = max(change, *(abs(s[name]["rms"] / ref[name]["rms"] - 1.0) for k, name in enumerate(DOF_NAMES)
                                   if amp[k] != 0.0))
    m = plat.params.motor
    text = (f"The current limit ({m.i_peak:g} A) {'always binds first' if always else 'does not always bind first'}; "
            f"above it tracking collapses (1.1× the threshold: {sig(collapse * 1e3)} mm error at 5 Hz). With the "
            f"model's payload 20 % off, heave 5 Hz / 20 Hz errors grow to {sig(mismatch['heave 5 Hz'] * 1e6)} µm / "
            f"{sig(mismatch['heave 20 Hz'] * 1e6)} µm. The speed loop (symmetrical optimum, a = 2) is scheduled with "
            f"M_a at the pose; tuned instead for one mass at home ({plat.gains.tuning_mass:.1f} kg, speed_schedule "
            f"fixed) it is stable for tuning masses {lo:.2f}×-{hi:.2f}× nominal there. Halving the "
            f"mechanism step (1, 2, 4 RK4 steps per cycle against 8) changes trajectories by ≤ {ideal:.0e} m with an "
            f"ideal encoder; with the 0.1 µm encoder a rounding difference can flip one count (RMS tracking errors "
            f"change ≤ {FLIP_STEP * math.ceil(100 * change / FLIP_STEP):g} %).")
    return textwrap.fill(text.replace("e-0", "e-"), width=113, break_on_hyphens=False)


def table() -> list[str]:
    return [HEADER, "| --- | --- | --- | --- | --- | --- |", *(row(case) for case in CASES)]


BUS_CASES = ("heave 5 Hz", "heave 20 Hz", "pitch 5 Hz")
BUS_HEADER = ("| loops (drive mode, bus cycle) | heave 5 Hz (20 mm), full FF | heave 20 Hz (2 mm) | pitch 5 Hz (3°) | "
              "-3 dB bandwidth, feedback only: heave / pitch |")


def bus_row(mode: str, rate: float) -> str:
    """Max tracking errors with full feed-forward and the linear model's feedback bandwidths of a drive mode."""
    cells = []
    for case in BUS_CASES:
        name = "theta" if case.startswith("pitch") else "z"
        err = tracking(case, "full", bus=None if (mode, rate) == BUSES[0] else (mode, rate))[1][name]["max"]
        cells.append(f"{sig(err * 1e6)} {'µrad' if name == 'theta' else 'µm'}")
    bw = [bus_bandwidths(default_platform(), [(mode, rate)])[f"{mode} {rate:.0f} Hz"][DOF_NAMES.index(n)]
          for n in ("z", "theta")]
    where = {"cst": "controller: position, speed", "csv": "controller: position; drives: speed",
             "csp": "drives: position, speed"}[mode]
    label = f"{mode} at {rate / 1000:g} kHz ({where})" + (" (shipped)" if (mode, rate) == BUSES[0] else "")
    return "| " + " | ".join([label, *cells, f"{bw[0]:.0f} Hz / {bw[1]:.0f} Hz"]) + " |"


def bus_table() -> list[str]:
    return [BUS_HEADER, "| --- | --- | --- | --- | --- |", *(bus_row(*bus) for bus in BUSES)]


if __name__ == "__main__":
    print("\n".join(table()))
    print()
    print(paragraph())
    print()
    print("\n".join(bus_table()))
    sys.exit(0)
