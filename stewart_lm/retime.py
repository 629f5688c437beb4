"""A reference re-timed on the wall clock: moved from the instant it was made for to the instant it is used.

On the wall clock the reference's ticks, the drives' samples and the bus cycles keep phases of their own, and a
command may come a cycle or more late; each hop moves the reference along its path to its own instant. The path
is the reference's quadratic: its position x, its rate v and the rate's change a (from the rates of two
references and their stamps, ``rate_change``). A rate is the backward difference over the ``h`` [s] before its
position (``control.servo_feedforward``, the drives' velocity offsets: the rate at the middle of that interval),
so the path's rate at x is v + a h / 2. A line along v alone is first order in the shift tau: an oscillation's
amplitude comes out sqrt(1 + (omega tau)^2), 1.8 % at 1 Hz for tau = 30 ms, and a rate taken half an interval
late adds omega^2 tau h / 2 (1.6 % for tau = 40 ms, h = 20 ms); the quadratic leaves (omega tau)^3 / 6.
"""

from __future__ import annotations

import numpy as np


def rate_change(v: np.ndarray, v_before: np.ndarray, h: float, gap: float) -> np.ndarray:
    """The change of a reference's rate [1/s]: (v - v_before) / h for two references h [s] apart, zero unless
    0 < h <= ``gap`` [s] (a first reference, a stream that paused)."""
    if not 0.0 < h <= gap:
        return np.zeros_like(np.asarray(v, float))
    return (np.asarray(v, float) - v_before) / h


def along(x, v, a, tau: float, bend: float = np.inf, h: float = 0.0):
    """(position, rate) tau [s] on along the quadratic through x, its rate v a backward difference over the h [s]
    before x (0: the rate at x) and so is the rate returned, the rate changing by a for the first ``bend`` [s]
    and then held (a path that goes on bending is not extrapolated far)."""
    q = min(tau, bend)
    return x + tau * (v + 0.5 * a * h) + a * (q * tau - 0.5 * q * q), v + a * q


def bus_setpoint(x: float, v: float, a: float, age: float, T_b: float, delay: int, limit: float,
                 linear: bool, bend: float = np.inf, h: float = 0.0) -> tuple[float, float]:
    """csp's (target position, velocity offset) sent before the SYNC ``age`` [s] after the command (x, v, a) was
    sampled, so that the drive, which takes it as sampled ``delay`` bus cycles T_b before that SYNC, follows the
    path over the bus cycle to the next SYNC: interpolating linearly (0x60C0 = 0), the chord from the path at this
    SYNC to the path at the next (on the path at both, 0.2 um off it in between at 1 Hz and 20 ms, where the
    line along the rate at the sample was 2.8 % of the amplitude off); quadratically (through its three newest),
    the path's point and rate at its sample instant. The path (``along``, v a backward difference over h) bends
    for ``bend`` [s] from the sample, runs on ``limit`` [s] at most, and stands there once ``age`` is past it
    (velocity offset 0)."""
    if age > limit:
        return float(along(x, v, a, limit, bend, h)[0]), 0.0
    if not linear:
        tau = min(age - delay * T_b, limit)
        return tuple(float(q) for q in along(x, v, a, tau, bend, h))
    here = along(x, v, a, age, bend, h)[0]
    chord = (along(x, v, a, min(age + T_b, limit), bend, h)[0] - here) / T_b
    return float(here - chord * delay * T_b), float(chord)
