"""Dynamic derivatives from a forced-oscillation test: a wind-on and a wind-off (tare) recording of the same
manoeuvre, reduced as in a wind tunnel (AGARDograph 121; docs/model.md, "The model in the wind tunnel").

1. From each bag: the measured pose (``/platform/pose``, else ``/platform/pose_estimate``; any namespace) and the
   balance loads (``/balance/wrench``, body axes at the moment reference); nothing simulator-only.
2. The oscillated axis: the manoeuvre's (its largest amplitude; heave alone is plunge), else the body angle that
   moves most (pitch theta_b = -theta, roll phi_b = phi, yaw psi_b = -psi: body axes x forward, y right, z
   down). Its angle: that body angle, or for plunge the angle of attack the motion gives (``aero.air_data`` of
   the measured pose and its rate). Its frequencies: the manoeuvre's (a multi-sine's all), else the dominant line.
3. The wind-off run is aligned to the wind-on run by the motion (onset, then the phase of the lowest frequency),
   and checked against it: the same axis, frequencies, amplitudes and incidence, else the result is flagged.
4. Whole periods at full amplitude only (``analysis.full_amplitude_cycles``: within 0.1 % of the largest).
5. Tare: wind-on loads minus the wind-off loads at the same point of the motion = the air loads.
6. With the measured angle ``a(t) = a0 + sum_i A_i sin(w_i t + phi_i)``, the air moment coefficient (``M / (q S
   l)``, l = c for pitch and plunge, b for roll and yaw) is fitted as ``C0 + sum_i C_si sin(w_i t + phi_i) + C_ci
   cos(w_i t + phi_i)``: at each frequency in-phase = C_s / A, out-of-phase = C_c / (k A), k = w l / (2 V). For
   the model of ``aero.py`` at the incidence a0: pitch ``Cm_alpha - k^2 Cm_q_dot`` and ``Cm_q + Cm_alpha_dot``;
   plunge ``Cm_alpha`` and ``Cm_alpha_dot`` (q = 0), so pitch less plunge is Cm_q; roll ``Cl_beta sin(alpha) -
   k^2 Cl_p_dot`` and ``Cl_p + Cl_beta_dot sin(alpha)``; yaw ``-Cn_beta cos(alpha) - k^2 Cn_r_dot`` and ``Cn_r -
   Cn_beta_dot cos(alpha)`` (beta = -psi_b).
7. The uncertainty: a standard error per estimate, the larger of the regression's (the residual's variance through
   the fit's covariance) and the cycle spread's (the standard deviation of the same reduction period by period,
   over the root of their number).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from . import plots
from .aero import air_data
from .analysis import dominant_frequency, fit_sines, full_amplitude_cycles, motion_onset
from .bag import BagError
from .geometry import angular_velocity_map
from .manoeuvre import Manoeuvre
from .params import AeroParams, PlatformParams
from .recording import read_recording
from .report import analyse

# A tare is another run's: its motion must be this one's to within (relative amplitude and frequency, incidence)
TARE_AMPLITUDE, TARE_FREQUENCY, TARE_INCIDENCE = 0.01, 1e-3, math.radians(0.1)
STILL = 1e-4  # [rad] a rig's bag whose angles move less than this is a plunge oscillation's


class Axis(NamedTuple):
    """An oscillated axis: its body angle among [roll, pitch, yaw], the body angle's sign against the platform's,
    its moment among the balance's [Fx, Fy, Fz, Mx, My, Mz], its reference length (c or b), and what the in-phase
    and out-of-phase results are."""
    angle: int
    sign: float
    moment: int
    length: str
    in_phase_is: str
    out_of_phase_is: str


AXES = {
    "roll": Axis(0, 1.0, 3, "b", "Cl_beta sin(alpha) - k^2 Cl_p_dot", "Cl_p + Cl_beta_dot sin(alpha)"),
    "pitch": Axis(1, -1.0, 4, "c", "Cm_alpha - k^2 Cm_q_dot", "Cm_q + Cm_alpha_dot"),
    "yaw": Axis(2, -1.0, 5, "b", "-Cn_beta cos(alpha) - k^2 Cn_r_dot", "Cn_r - Cn_beta_dot cos(alpha)"),
    "plunge": Axis(1, -1.0, 4, "c", "Cm_alpha", "Cm_alpha_dot"),  # the angle: of attack, from the heave
}
SIGNS = np.array([AXES[name].sign for name in ("roll", "pitch", "yaw")])


@dataclass
class Run:
    """One recording: measured body angles (n, 3) and the platform's position (n, 3; None: not recorded) at
    ``t_pose`` and balance loads (m, 6) at ``t_balance`` [s] from its first stamp ``start_ns``, and what its
    metadata says of the run (a rig's bag has neither)."""
    path: str
    t_pose: np.ndarray
    angles: np.ndarray
    t_balance: np.ndarray
    loads: np.ndarray
    params: PlatformParams | None = None
    manoeuvre: Manoeuvre | None = None
    start_ns: int = 0
    positions: np.ndarray | None = None


def load_run(path: str | Path) -> Run:
    """The pose (the true pose, else the estimate) and balance series of a recording (ours or a rig's
    ``ros2 bag record``)."""
    rec = read_recording(path, ("poses", "wrench"))
    pose = rec.true if len(rec.true) else rec.poses["estimate"]
    if len(pose) < 16 or len(rec.wrench) < 16:
        raise BagError(f"{path}: a forced-oscillation reduction needs /platform/pose (or /platform/pose_estimate) "
                       f"and /balance/wrench; found {len(pose)} poses and {len(rec.wrench)} balance samples")
    return Run(str(path), pose.t, pose.values[:, 3:] * SIGNS, rec.wrench.t, rec.wrench.values, rec.params,
               rec.manoeuvre, rec.start_ns, pose.values[:, :3])


def aero_of(run: Run, aero: AeroParams | None) -> AeroParams:
    """The reference values (q, S, c, b, V): given, or the recording's own parameters."""
    if aero is not None:
        return aero
    if run.params is not None and run.params.aero.airspeed > 0.0:
        return run.params.aero
    raise BagError(f"{run.path}: no airspeed and reference values in the recording's metadata; give --aero FILE")


def oscillated_axis(run: Run) -> str:
    """The manoeuvre's axis (its largest rotation; heave alone: plunge), else the body angle that moves most in
    the record's middle half (none moving by ``STILL``: plunge)."""
    m = run.manoeuvre
    if m is not None and np.any(m.amplitude[3:]):
        return next(name for name, spec in AXES.items() if spec.angle == int(np.argmax(np.abs(m.amplitude[3:]))))
    if m is not None and m.amplitude[2] != 0.0:
        return "plunge"
    n = len(run.angles)
    turns = np.ptp(run.angles[n // 4: 3 * n // 4], axis=0)  # the middle half: a trim's fades at the ends left out
    if turns.max() < STILL and run.positions is not None and np.ptp(run.positions[:, 2]) > 0.0:
        return "plunge"
    return next(name for name, spec in AXES.items() if spec.angle == int(np.argmax(turns)))


def angle_of_attack(run: Run, airspeed: float, ref: np.ndarray) -> np.ndarray:
    """alpha [rad] at the pose stamps from the measured motion (``aero.air_data``, the rates by differences);
    the pitch body angle where the run has no positions."""
    if run.positions is None:
        return run.angles[:, 1].copy()
    poses = np.column_stack([run.positions, run.angles * SIGNS])
    rates = np.gradient(poses, run.t_pose, axis=0)
    return np.array([air_data(pose, np.concatenate([rate[:3], angular_velocity_map(*pose[3:]) @ rate[3:]]), ref,
                              airspeed)[3] for pose, rate in zip(poses, rates, strict=True)])


def frequencies_of(run: Run, angle: np.ndarray) -> tuple[float, ...]:
    """The manoeuvre's frequencies (a sine's one, a multi-sine's all), else the dominant line of the motion,
    refined on its full-amplitude cycles (the fades of a whole record pull a sine fit off; a rig's bag holds no
    manoeuvre)."""
    m = run.manoeuvre
    if m is not None and m.kind in ("sine", "multisine"):
        return m.frequencies if m.kind == "multisine" else (m.frequency,)
    t = run.t_pose
    f = dominant_frequency(t, angle)
    cycles = full_amplitude_cycles(t, angle, f, motion_onset(t, angle), held=True)
    if len(cycles) >= 2:
        inside = (t >= cycles[0][0]) & (t < cycles[-1][1])
        f = dominant_frequency(t[inside], angle[inside])
    return (f,)


def project(t: np.ndarray, angle: np.ndarray, coef: np.ndarray, freqs: tuple[float, ...]) -> np.ndarray:
    """(n, 5) per frequency: the angle's amplitude A, the coefficient's in-phase C_s / A and quadrature C_c / A
    against the angle, and their regression standard errors (one least squares over every frequency)."""
    fits = fit_sines(t, angle, freqs)
    phases = [2.0 * math.pi * f * t + fit.phase for f, fit in zip(freqs, fits, strict=True)]
    basis = np.column_stack([np.ones_like(t), *(g(phi) for phi in phases for g in (np.sin, np.cos))])
    c, *_ = np.linalg.lstsq(basis, coef, rcond=None)
    dof = max(len(t) - basis.shape[1], 1)
    variance = float(np.sum((coef - basis @ c) ** 2)) / dof
    se = np.sqrt(variance * np.diag(np.linalg.inv(basis.T @ basis)))
    return np.array([[fit.amplitude, c[1 + 2 * i] / fit.amplitude, c[2 + 2 * i] / fit.amplitude,
                      se[1 + 2 * i] / fit.amplitude, se[2 + 2 * i] / fit.amplitude] for i, fit in enumerate(fits)])


@dataclass
class Oscillation:
    """A run's oscillated axis as the reduction reads it: the angle at the pose stamps and its frequencies."""
    axis: str
    angle: np.ndarray
    alpha: np.ndarray
    freqs: tuple[float, ...]


def oscillation(run: Run, air: AeroParams, frequency: float | tuple[float, ...] | None = None) -> Oscillation:
    axis = oscillated_axis(run)
    ref = np.asarray(air.moment_reference, float)
    alpha = angle_of_attack(run, air.airspeed, ref)
    angle = alpha if axis == "plunge" else run.angles[:, AXES[axis].angle]
    freqs = (frequency if isinstance(frequency, tuple) else (frequency,)) if frequency else frequencies_of(run, angle)
    return Oscillation(axis, angle, alpha, tuple(float(f) for f in freqs))


def mean_angle(t: np.ndarray, angle: np.ndarray, freqs: tuple[float, ...]) -> float:
    """The mean about which ``angle`` oscillates at ``freqs`` (the fit's offset): the incidence of a run."""
    return fit_sines(t, angle, freqs)[0].offset


def tare_shift(on: Run, off: Run, a_on: np.ndarray, a_off: np.ndarray, f: float) -> float:
    """The tare's stamps less the wind-on run's at the same point of the motion: onset, then the phase at f."""
    on_start, off_start = motion_onset(on.t_pose, a_on), motion_onset(off.t_pose, a_off)
    coarse = off_start - on_start
    sel_on = (on.t_pose > on_start + 1.0 / f) & (on.t_pose < on_start + 3.0 / f)
    sel_off = (off.t_pose > off_start + 1.0 / f) & (off.t_pose < off_start + 3.0 / f)
    p_on = fit_sines(on.t_pose[sel_on], a_on[sel_on], (f,))[0].phase
    p_off = fit_sines(off.t_pose[sel_off], a_off[sel_off], (f,))[0].phase
    fine = (p_on - p_off) / (2.0 * math.pi * f)
    return fine + round((coarse - fine) * f) / f


def tare_flags(mine: Oscillation, theirs: Oscillation, amplitudes: tuple[np.ndarray, np.ndarray],
               incidence: tuple[float, float]) -> list[str]:
    """What makes the tare's motion another than the wind-on run's (module docstring, 3.): (run, tare) of the
    amplitudes per frequency and of the incidence [rad]."""
    on, off = amplitudes
    if theirs.axis != mine.axis:
        return [f"tare mismatch: the tare oscillates in {theirs.axis}, the run in {mine.axis}"]
    flags = []
    if len(theirs.freqs) != len(mine.freqs) or any(abs(a / b - 1.0) > TARE_FREQUENCY
                                                   for a, b in zip(theirs.freqs, mine.freqs, strict=True)):
        flags.append(f"tare mismatch: frequencies {list(theirs.freqs)} Hz against the run's {list(mine.freqs)} Hz")
    elif np.any(np.abs(off / on - 1.0) > TARE_AMPLITUDE):
        flags.append(f"tare mismatch: amplitude {np.degrees(off).round(3).tolist()} deg against the run's "
                     f"{np.degrees(on).round(3).tolist()} deg")
    if abs(incidence[1] - incidence[0]) > TARE_INCIDENCE:
        flags.append(f"tare mismatch: incidence {math.degrees(incidence[1]):.3f} deg against the run's "
                     f"{math.degrees(incidence[0]):.3f} deg")
    return flags


def reduce(wind_on: Run, wind_off: Run | None, aero: AeroParams | None = None,
           frequency: float | tuple[float, ...] | None = None) -> dict:
    """The dynamic derivatives of the oscillated axis (module docstring); ``wind_off`` None: no tare (shows
    what the inertial loads do to an untared result). ``tare_shift_s``: the tare's stamps less the wind-on
    run's at the same point of the motion. ``frequency`` [Hz] (a tuple: a multi-sine's): the oscillation's,
    where the recording does not say (else the manoeuvre's in the metadata, else found in the motion). One
    entry per frequency in ``components``; the first one's figures at the top level too."""
    air = aero_of(wind_on, aero)
    osc = oscillation(wind_on, air, frequency)
    spec = AXES[osc.axis]
    ref_len = air.reference_chord if spec.length == "c" else air.reference_span
    t = wind_on.t_balance
    angle = np.interp(t, wind_on.t_pose, osc.angle)
    moment = wind_on.loads[:, spec.moment]
    cycles = full_amplitude_cycles(t, angle, osc.freqs if len(osc.freqs) > 1 else osc.freqs[0],
                                   motion_onset(t, angle), held=True)
    if not cycles:
        raise BagError(f"{wind_on.path}: no whole cycle of the {osc.axis} oscillation at {list(osc.freqs)} Hz")
    inside = (t >= cycles[0][0]) & (t < cycles[-1][1])
    shift, flags = 0.0, []
    if wind_off is not None:
        theirs = oscillation(wind_off, air, frequency)
        shift = tare_shift(wind_on, wind_off, osc.angle, theirs.angle, osc.freqs[0])
        moment = moment - np.interp(t + shift, wind_off.t_balance, wind_off.loads[:, spec.moment])
        t_off = t[inside] + shift
        amplitudes = (np.array([c.amplitude for c in fit_sines(t[inside], angle[inside], osc.freqs)]),
                      np.array([c.amplitude for c in fit_sines(t_off, np.interp(t_off, wind_off.t_pose, theirs.angle),
                                                               osc.freqs)]))
        on_alpha = mean_angle(t[inside], np.interp(t[inside], wind_on.t_pose, osc.alpha), osc.freqs)
        off_alpha = mean_angle(t_off, np.interp(t_off, wind_off.t_pose, theirs.alpha), osc.freqs)
        flags = tare_flags(osc, theirs, amplitudes, (on_alpha, off_alpha))
    coef = moment / (air.dynamic_pressure * air.reference_area * ref_len)
    k_red = 2.0 * math.pi * np.asarray(osc.freqs) * ref_len / (2.0 * air.airspeed)
    whole = project(t[inside], angle[inside], coef[inside], osc.freqs)
    blocks = np.array([project(t[(t >= a) & (t < b)], angle[(t >= a) & (t < b)], coef[(t >= a) & (t < b)],
                               osc.freqs)[:, 1:3] for a, b in cycles])
    spread = blocks.std(axis=0, ddof=1) if len(cycles) > 1 else np.full((len(osc.freqs), 2), np.nan)
    incidence = math.degrees(mean_angle(t[inside], np.interp(t[inside], wind_on.t_pose, osc.alpha), osc.freqs))
    components = []
    for i, f in enumerate(osc.freqs):
        regression = whole[i, 3:5] / np.array([1.0, k_red[i]])
        by_cycles = spread[i] / np.array([1.0, k_red[i]]) / math.sqrt(len(cycles))
        components.append({
            "in_phase": whole[i, 1], "out_of_phase": whole[i, 2] / k_red[i], "reduced_frequency": float(k_red[i]),
            "frequency_Hz": f, "amplitude_deg": math.degrees(whole[i, 0]),
            "spread": {"in_phase": float(spread[i, 0]), "out_of_phase": float(spread[i, 1] / k_red[i])},
            "standard_error": {name: float(np.nanmax([regression[j], by_cycles[j]]))
                               for j, name in enumerate(("in_phase", "out_of_phase"))},
            "regression_se": {"in_phase": float(regression[0]), "out_of_phase": float(regression[1])}})
    return {osc.axis: {**components[0], "in_phase_is": spec.in_phase_is, "out_of_phase_is": spec.out_of_phase_is,
                       "incidence_deg": incidence, "cycles": len(cycles), "components": components,
                       "flags": flags, "tare": wind_off.path if wind_off is not None else None,
                       "tare_shift_s": shift + (0.0 if wind_off is None else
                                                (wind_off.start_ns - wind_on.start_ns) * 1e-9),
                       "airspeed_m_s": air.airspeed, "dynamic_pressure_Pa": air.dynamic_pressure}}


def tared_moment(run_on: Run, run_off: Run | None, result: dict,
                 aero: AeroParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(angle [rad], air moment [N m]) of the reduced axis at the wind-on balance samples, the tare's loads at
    the same point of the motion taken off (``result``: what ``reduce`` gave): the hysteresis loop's data."""
    (axis, r), = result.items()
    m_index = AXES[axis].moment
    t = run_on.t_balance
    freqs = tuple(c["frequency_Hz"] for c in r["components"])
    angle = np.interp(t, run_on.t_pose, oscillation(run_on, aero_of(run_on, aero), freqs).angle)
    moment = run_on.loads[:, m_index]
    if run_off is not None:  # the shift on the tare's own times
        shift = r["tare_shift_s"] - (run_off.start_ns - run_on.start_ns) * 1e-9
        moment = moment - np.interp(t + shift, run_off.t_balance, run_off.loads[:, m_index])
    return angle, moment


def hysteresis(run_on: Run, run_off: Run | None, result: dict, out: Path, aero: AeroParams | None = None) -> Path:
    """The classic loop (``plots.hysteresis``) of the tared moment against the angle, in ``out``."""
    (axis, r), = result.items()
    angle, moment = tared_moment(run_on, run_off, result, aero)
    return plots.hysteresis(angle, moment, axis, "xyz"[AXES[axis].moment - 3], run_off is not None, r,
                            out / f"hysteresis_{axis}.png")


def tracking_beside(wind_on: str | Path, wind_off: str | Path | None) -> dict:
    """RMS tracking error (true pose against the smoothed reference, else the setpoint) per DOF of both runs:
    the air is a disturbance the cascade rejects, and this shows what it costs."""
    out = {}
    for name, path in (("wind_on", wind_on), ("wind_off", wind_off)):
        if path is None:
            continue
        m, _ = analyse(path)
        key = "true_vs_reference" if "true_vs_reference" in m else "true_vs_setpoint"
        if key in m:
            out[name] = {dof: e["rms_error"] for dof, e in m[key].items()}
    return out
