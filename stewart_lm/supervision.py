"""Supervision of the servo: the following-error trip, the controlled stop and the bumpless start.

One place for both loops that run the cascade: the core's closed loop (``simulation``) and the controller node
call ``supervise`` every servo cycle for the reference the servo follows, and ``bumpless_speed_integral`` at the
start. While the reference is followed, every actuator's encoder position is compared with its reference; one
more than ``following_error_limit`` off for ``following_error_time`` trips: all six stop from where they are
(the measured positions and speeds, not where the reference had gone) and hold there. A stop asked for by other
means (the controller inactive, deactivated) is the same stop without the trip.
"""

from __future__ import annotations

import numpy as np

from .jit import KernelRecord, njit
from .params import ControlParams

FOLLOWING = -1  # ``since`` while the reference is followed

TRIP_GUARD = KernelRecord("TripGuard", "limit", ("cycles", np.int64, 0), "deceleration")
# The controlled stop under way: cycles over the limit per actuator, where the stop began (measured position
# and speed) with the force feed-forward it holds, and the time since it began [s] (the measured periods added).
STOP = KernelRecord("Stop", ("over", np.int64, 6), ("x0", np.float64, 6), ("v0", np.float64, 6),
                    ("F_hold", np.float64, 6), ("elapsed", np.float64, 1))


def trip_guard(ctrl: ControlParams):
    """The TRIP_GUARD record: the limit [m], the cycles it must last (of the controller's: the exchange rate), the
    stop's deceleration [m/s^2]."""
    cycles = max(1, int(round(ctrl.following_error_time * ctrl.exchange_rate)))
    return TRIP_GUARD(limit=ctrl.following_error_limit, cycles=cycles, deceleration=ctrl.stop_deceleration)


def new_stop():
    """A STOP record with nothing under way."""
    return STOP(over=0, x0=0.0, v0=0.0, F_hold=0.0, elapsed=0.0)


@njit
def following_error_guard(err, over, limit, cycles):
    """The following-error trip: ``over`` (in place) counts the servo cycles each actuator's |err| has been
    above ``limit`` in a row; returns the actuator (0-based) with the largest error among those over it for
    ``cycles`` cycles or more, else -1."""
    worst, j_worst = 0.0, -1
    for j in range(err.shape[0]):
        over[j] = over[j] + 1 if abs(err[j]) > limit else 0
        if over[j] >= cycles and abs(err[j]) > worst:
            worst, j_worst = abs(err[j]), j
    return j_worst


@njit
def stop_reference(x0, v0, decel, tau, lo, hi):
    """The controlled stop: the actuator reference tau [s] after it began, from the measured position x0 and
    speed v0 there. Every actuator's velocity falls linearly from v0 to zero over the same time
    T = max|v0| / decel (so the path is kept), its position integrates that and is held within [lo, hi]; at rest
    from T on, where it then holds. Returns (x, v)."""
    vmax = 0.0
    for j in range(v0.shape[0]):
        vmax = max(vmax, abs(v0[j]))
    T = vmax / decel
    s = min(tau, T)
    x, v = np.empty(v0.shape[0]), np.empty(v0.shape[0])
    for j in range(v0.shape[0]):
        ramp = 1.0 - s / T if T > 0.0 else 0.0
        v[j] = v0[j] * ramp
        x[j] = min(max(x0[j] + v0[j] * (s - 0.5 * s * s / T) if T > 0.0 else x0[j], lo), hi)
    return x, v


@njit
def supervise(n, since, x, x_prev, dt, x_ref, v_ref, F_ref, hold, stop, guard, servo):
    """The reference the servo follows at its cycle n, dt [s] after the one before: (x_ref, v_ref, F_ref) while it
    is followed; from the cycle a trip or ``hold`` begins a stop (``since``: that cycle, FOLLOWING before), the
    controlled stop from the measured x and its speed (x - x_prev) / dt there, with the force feed-forward of that
    cycle held, then rest; the stop's time is the measured periods added. ``stop``: the STOP record (updated in
    place); ``guard``: TRIP_GUARD; ``servo``: SERVO (the soft limits). Returns (since, x, v, F, the actuator that
    tripped now (0-based) or -1)."""
    st, g, s = stop[0], guard[0], servo[0]
    tripped = -1
    if since == FOLLOWING:
        if not hold:
            tripped = following_error_guard(x - x_ref, st.over, g.limit, g.cycles)
        if hold or tripped >= 0:
            since = n
            st.x0[:] = x
            st.v0[:] = (x - x_prev) / dt
            st.F_hold[:] = F_ref
            st.elapsed[0] = 0.0
    else:
        st.elapsed[0] += dt
    if since == FOLLOWING:
        return since, x_ref, v_ref, F_ref, tripped
    xr, vr = stop_reference(st.x0, st.v0, g.deceleration, st.elapsed[0], s.soft_lo, s.soft_hi)
    return since, xr, vr, st.F_hold.copy(), tripped


def bumpless_speed_integral(F_hold: np.ndarray, F_ff: np.ndarray) -> np.ndarray:
    """The speed integrals at the start: feed-forward plus integral equals the force that holds the platform
    where it is, so the first command is that force (no jump)."""
    return np.asarray(F_hold, float) - np.asarray(F_ff, float)
