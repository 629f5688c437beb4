"""Dynamic derivatives from a forced-oscillation test: a wind-on and a wind-off (tare) recording of the same
manoeuvre, reduced as in a wind tunnel (docs/model.md, "The model in the wind tunnel").

1. From each bag: the measured attitude (``/platform/pose``, else ``/platform/pose_estimate``; any namespace)
   and the balance loads (``/balance/wrench``, body axes at the moment reference); nothing simulator-only.
2. The oscillated axis is the body angle that moves most (pitch theta_b = -theta, roll phi_b = phi, yaw
   psi_b = -psi: body axes x forward, y right, z down); its frequency the manoeuvre's or the dominant line.
3. The wind-off run is aligned to the wind-on run by the motion (onset, then the phase of the fundamental).
4. Whole cycles at full amplitude only (``analysis.full_amplitude_cycles``: within 0.1 % of the largest).
5. Tare: wind-on loads minus the wind-off loads at the same point of the motion = the air loads.
6. With the measured angle ``a(t) = a0 + A sin(w t + phi)``, the air moment coefficient (``M / (q S l)``, l = c
   for pitch, b for roll and yaw) is fitted as ``C0 + C_s sin(w t + phi) + C_c cos(w t + phi)``:
   in-phase = C_s / A, out-of-phase = C_c / (k A) with the reduced frequency k = w l / (2 V). For the model of
   ``aero.py`` these are: pitch ``Cm_alpha - k^2 Cm_q_dot`` and ``Cm_q + Cm_alpha_dot``; roll
   ``Cl_beta sin(alpha) - k^2 Cl_p_dot`` and ``Cl_p + Cl_beta_dot sin(alpha)``; yaw ``-Cn_beta cos(alpha) - k^2
   Cn_r_dot`` and ``Cn_r - Cn_beta_dot cos(alpha)`` (beta = -psi_b).
7. The uncertainty: the spread (standard deviation) of the same reduction cycle by cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from . import plots
from .analysis import dominant_frequency, fit_sine, full_amplitude_cycles, motion_onset
from .bag import BagError
from .manoeuvre import Manoeuvre
from .params import AeroParams, PlatformParams
from .recording import read_recording
from .report import analyse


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
}


@dataclass
class Run:
    """One recording: measured body angles (n, 3) at ``t_pose`` and balance loads (m, 6) at ``t_balance`` [s] from
    its first stamp ``start_ns``, and what its metadata says of the run (a rig's bag has neither)."""
    path: str
    t_pose: np.ndarray
    angles: np.ndarray
    t_balance: np.ndarray
    loads: np.ndarray
    params: PlatformParams | None = None
    manoeuvre: Manoeuvre | None = None
    start_ns: int = 0


def load_run(path: str | Path) -> Run:
    """The attitude (the true pose, else the estimate) and balance series of a recording (ours or a rig's
    ``ros2 bag record``)."""
    rec = read_recording(path, ("poses", "wrench"))
    pose = rec.true if len(rec.true) else rec.poses["estimate"]
    if len(pose) < 16 or len(rec.wrench) < 16:
        raise BagError(f"{path}: a forced-oscillation reduction needs /platform/pose (or /platform/pose_estimate) "
                       f"and /balance/wrench; found {len(pose)} poses and {len(rec.wrench)} balance samples")
    body = pose.values[:, 3:] * np.array([AXES[name].sign for name in ("roll", "pitch", "yaw")])
    return Run(str(path), pose.t, body, rec.wrench.t, rec.wrench.values, rec.params, rec.manoeuvre, rec.start_ns)


def aero_of(run: Run, aero: AeroParams | None) -> AeroParams:
    """The reference values (q, S, c, b, V): given, or the recording's own parameters."""
    if aero is not None:
        return aero
    if run.params is not None and run.params.aero.airspeed > 0.0:
        return run.params.aero
    raise BagError(f"{run.path}: no airspeed and reference values in the recording's metadata; give --aero FILE")


def _frequency(run: Run, k: int) -> float:
    """The manoeuvre's frequency, else the dominant line of the motion, refined on its full-amplitude cycles
    (the fades of a whole record pull a sine fit off; a rig's bag holds no manoeuvre)."""
    if run.manoeuvre is not None and run.manoeuvre.kind == "sine":
        return run.manoeuvre.frequency
    t, y = run.t_pose, run.angles[:, k]
    f = dominant_frequency(t, y)
    cycles = full_amplitude_cycles(t, y, f, motion_onset(t, y))
    if len(cycles) >= 2:
        inside = (t >= cycles[0][0]) & (t < cycles[-1][1])
        f = dominant_frequency(t[inside], y[inside])
    return f


def _project(t: np.ndarray, angle: np.ndarray, coef: np.ndarray, f: float) -> tuple[float, float, float]:
    """(amplitude A of the angle, in-phase C_s / A, quadrature C_c / A) of the coefficient against the angle."""
    a = fit_sine(t, angle, f)
    phi = 2.0 * math.pi * f * t + a.phase
    basis = np.column_stack([np.ones_like(t), np.sin(phi), np.cos(phi)])
    c, *_ = np.linalg.lstsq(basis, coef, rcond=None)
    return a.amplitude, c[1] / a.amplitude, c[2] / a.amplitude


def reduce(wind_on: Run, wind_off: Run | None, aero: AeroParams | None = None, frequency: float | None = None) -> dict:
    """The dynamic derivatives of the oscillated axis (module docstring); ``wind_off`` None: no tare (shows
    what the inertial loads do to an untared result). ``tare_shift_s``: the tare's stamps less the wind-on
    run's at the same point of the motion. ``frequency`` [Hz]: the oscillation's, where the recording does not
    say (else the manoeuvre's in the metadata, else found in the motion)."""
    air = aero_of(wind_on, aero)
    k = int(np.argmax(np.ptp(wind_on.angles, axis=0)))
    axis = next(name for name, spec in AXES.items() if spec.angle == k)
    spec = AXES[axis]
    m_index, length, in_name, out_name = spec.moment, spec.length, spec.in_phase_is, spec.out_of_phase_is
    ref_len = air.reference_chord if length == "c" else air.reference_span
    f = frequency or _frequency(wind_on, k)
    w = 2.0 * math.pi * f
    t = wind_on.t_balance
    angle = np.interp(t, wind_on.t_pose, wind_on.angles[:, k])
    moment = wind_on.loads[:, m_index]
    shift = 0.0
    if wind_off is not None:  # align the tare run by the motion: onset, then the phase of the fundamental
        on_start = motion_onset(wind_on.t_pose, wind_on.angles[:, k])
        off_start = motion_onset(wind_off.t_pose, wind_off.angles[:, k])
        coarse = off_start - on_start
        sel_on = (wind_on.t_pose > on_start + 1.0 / f) & (wind_on.t_pose < on_start + 3.0 / f)
        sel_off = (wind_off.t_pose > off_start + 1.0 / f) & (wind_off.t_pose < off_start + 3.0 / f)
        p_on = fit_sine(wind_on.t_pose[sel_on], wind_on.angles[sel_on, k], f).phase
        p_off = fit_sine(wind_off.t_pose[sel_off], wind_off.angles[sel_off, k], f).phase
        fine = (p_on - p_off) / w
        shift = fine + round((coarse - fine) * f) / f
        moment = moment - np.interp(t + shift, wind_off.t_balance, wind_off.loads[:, m_index])
    cycles = full_amplitude_cycles(t, angle, f, motion_onset(t, angle))
    if not cycles:
        raise BagError(f"{wind_on.path}: no whole cycle of the {axis} oscillation at {f:.4g} Hz")
    coef = moment / (air.dynamic_pressure * air.reference_area * ref_len)
    k_red = w * ref_len / (2.0 * air.airspeed)
    inside = (t >= cycles[0][0]) & (t < cycles[-1][1])
    amplitude, c_s, c_c = _project(t[inside], angle[inside], coef[inside], f)
    per_cycle = np.array([_project(t[(t >= a) & (t < b)], angle[(t >= a) & (t < b)], coef[(t >= a) & (t < b)], f)[1:]
                          for a, b in cycles])
    spread = per_cycle.std(axis=0, ddof=1) if len(cycles) > 1 else np.full(2, np.nan)
    return {axis: {"in_phase": c_s, "out_of_phase": c_c / k_red, "in_phase_is": in_name, "out_of_phase_is": out_name,
                   "reduced_frequency": k_red, "frequency_Hz": f, "amplitude_deg": math.degrees(amplitude),
                   "cycles": len(cycles), "spread": {"in_phase": float(spread[0]),
                                                     "out_of_phase": float(spread[1] / k_red)},
                   "tare": wind_off.path if wind_off is not None else None,
                   "tare_shift_s": shift + (0.0 if wind_off is None else (wind_off.start_ns - wind_on.start_ns) * 1e-9),
                   "airspeed_m_s": air.airspeed, "dynamic_pressure_Pa": air.dynamic_pressure}}


def tared_moment(run_on: Run, run_off: Run | None, result: dict) -> tuple[np.ndarray, np.ndarray]:
    """(angle [rad], air moment [N m]) of the reduced axis at the wind-on balance samples, the tare's loads at
    the same point of the motion taken off (``result``: what ``reduce`` gave): the hysteresis loop's data."""
    (axis, r), = result.items()
    k, m_index = AXES[axis].angle, AXES[axis].moment
    t = run_on.t_balance
    angle = np.interp(t, run_on.t_pose, run_on.angles[:, k])
    moment = run_on.loads[:, m_index]
    if run_off is not None:  # the shift on the tare's own times
        shift = r["tare_shift_s"] - (run_off.start_ns - run_on.start_ns) * 1e-9
        moment = moment - np.interp(t + shift, run_off.t_balance, run_off.loads[:, m_index])
    return angle, moment


def hysteresis(run_on: Run, run_off: Run | None, result: dict, out: Path) -> Path:
    """The classic loop (``plots.hysteresis``) of the tared moment against the angle, in ``out``."""
    (axis, r), = result.items()
    angle, moment = tared_moment(run_on, run_off, result)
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
