"""The reduction of a free flight's recording (``stewart-lm analyze``): the free response identified
(``free_flight.free_response``; an oscillation in the freed angle, a subsidence in its rate) in the emulated state
(/free_flight/state) and in the measured motion (the true pose, else the estimate), compared with the linear model
of the aero file's derivatives (``free_flight.linear_modes``), and the loop's delay left: how far the measured
motion lags the emulated one.
"""

from __future__ import annotations

import math

import numpy as np

from .free_flight import BODY6, FREED, free_response, freed_inertia, linear_modes
from .recording import Recording


def display_unit(freed: str) -> tuple[float, str]:
    """(scale, unit) a freed coordinate is shown in: mm for the plunge, degrees for a rotation."""
    return (1e3, "mm") if freed == "plunge" else (math.degrees(1.0), "deg")


def linear_response(modes: dict[str, float], release: tuple[float, float], t: np.ndarray) -> np.ndarray:
    """The linear model's free response from the release (x0 [rad], x0' [rad/s]) at times t [s] after it: x0 + x0'
    tau (1 - e^(-t / tau)) (a subsidence), e^(-zeta w t) (x0 cos w_d t + (x0' + zeta w x0) / w_d sin w_d t) (an
    oscillation about the trim)."""
    x0, xd0 = release
    t = np.asarray(t, float)
    if "time_constant_s" in modes:
        tau = modes["time_constant_s"]
        return x0 + xd0 * tau * (1.0 - np.exp(-t / tau))
    w, zeta = 2 * math.pi * modes["frequency_hz"], modes["damping_ratio"]
    wd = w * math.sqrt(1.0 - zeta ** 2)
    return np.exp(-zeta * w * t) * (x0 * np.cos(wd * t) + (xd0 + zeta * w * x0) / wd * np.sin(wd * t))


def measured_coordinate(rec: Recording, freed: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, the freed body coordinate [rad, m]) of the measured motion: the true pose, else the estimate; a
    translation from where the emulated one starts (its first state, matched at that time)."""
    pose = rec.true if len(rec.true) >= 2 else rec.poses["estimate"]
    k = FREED[freed][0]
    y = BODY6[k] * pose.values[:, k]
    if k < 3 and rec.free_flight is not None and len(rec.free_flight):
        y = y - np.interp(rec.free_flight.t[0], pose.t, y) + rec.free_flight["x"][0]
    return pose.t, y


def lag(t: np.ndarray, y: np.ndarray, t_ref: np.ndarray, y_ref: np.ndarray, longest: float = 0.05) -> float:
    """[s] by which y(t) lags y_ref(t_ref): the shift that best matches them (least squares over a 0.1 ms grid up to
    ``longest``, then a parabola through the best three)."""
    shifts = np.arange(-longest, longest, 1e-4)
    cost = np.array([np.mean((np.interp(t - s, t_ref, y_ref) - y) ** 2) for s in shifts])
    i = int(np.clip(np.argmin(cost), 1, len(shifts) - 2))
    c0, c1, c2 = cost[i - 1:i + 2]
    curvature = c0 - 2 * c1 + c2
    return float(shifts[i] + (0.5 * (c0 - c2) / curvature * 1e-4 if curvature > 0 else 0.0))


def reduce_free_flight(rec: Recording) -> dict | None:
    """The free flight of ``rec`` reduced (None: not a free flight of ours, with its plan and parameters in the
    metadata): per source (emulated, measured) the identified figures and their error against the linear model
    [%], and the measured motion's lag behind the emulated one [ms]."""
    plan, ff = rec.plan, rec.free_flight
    if plan is None or rec.params is None or ff is None or len(ff) < 16:
        return None
    aero = rec.params.aero
    modes = linear_modes(aero, plan.freed, freed_inertia(aero, plan.freed, plan.inertia_scale))
    kind = "subsidence" if "time_constant_s" in modes else "oscillation"
    t_meas, y_meas = measured_coordinate(rec, plan.freed)
    inside = (t_meas >= ff.t[0]) & (t_meas <= ff.t[-1])
    out = {"freed": plan.freed, "kind": kind, "release": list(plan.release), "compensation": plan.compensation,
           "free_s": float(ff.t[-1] - ff.t[0]), "predicted": modes}
    sources = {"emulated": (ff.t, ff["rate"] if kind == "subsidence" else ff["x"]),
               "measured": (t_meas[inside], np.gradient(y_meas[inside], t_meas[inside]) if kind == "subsidence"
                            else y_meas[inside])}
    for source, (t, y) in sources.items():  # a subsidence in its rate: a constant load (the trim's noise) only
        got = free_response(t, y, kind)     # offsets the rate, where it would add a ramp to the angle
        out[source] = got
        out[f"{source}_error_pct"] = {key: 100.0 * (got[key] / modes[key] - 1.0) for key in modes}
    out["measured_lag_ms"] = 1e3 * lag(t_meas[inside], y_meas[inside], ff.t, ff["x"])
    return out
