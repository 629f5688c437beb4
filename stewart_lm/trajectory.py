"""Setpoint smoothing: a sparse or jumping stream of target poses -> a smooth, feasible pose reference.

Each pose coordinate chases its latest target in two stages, at a fixed period dt:
1. time-optimal double integrator: the velocity steps toward the target's own velocity (zero for a single
   setpoint, the stream's velocity for streamed setpoints, extrapolated between them) plus the fastest
   relative speed from which the coordinate can still stop on the target with deceleration a_max (discrete
   braking curve v_stop = a dt (sqrt(1/4 + 2 |e| / (a dt^2)) - 1/2)), capped at v_max, by at most a_max dt
   per period;
2. a moving average over T_j = 2 a_max / j_max: a convex combination of stage-1 states, so velocity and
   acceleration stay within their limits and nothing overshoots what stage 1 reached, while the jerk is
   (a(t) - a(t - T_j)) / T_j <= j_max. It delays the reference by T_j / 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .jit import njit


@dataclass(frozen=True)
class MotionLimits:
    """Per-coordinate limits of the pose reference: [x, y, z] in m/s^n, [phi, theta, psi] in rad/s^n."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    def __post_init__(self):
        for name in ("velocity", "acceleration", "jerk"):
            value = np.broadcast_to(np.asarray(getattr(self, name), float), (6,)).copy()
            if not np.all(np.isfinite(value)) or np.any(value <= 0):
                raise ValueError(f"motion limit '{name}' must be 6 finite positive values, got {value}")
            object.__setattr__(self, name, value)


@njit
def _chase(x, v, target, v_target, dt, vmax, amax):
    """Stage 1 for all coordinates (the target moving at v_target); returns the accelerations applied."""
    acc = np.empty(x.shape[0])
    for k in range(x.shape[0]):
        target[k] += v_target[k] * dt
        e = target[k] - x[k]
        adt = amax[k] * dt
        v_stop = adt * (math.sqrt(0.25 + 2.0 * abs(e) / (adt * dt)) - 0.5)
        v_des = min(max(v_target[k] + math.copysign(v_stop, e), -vmax[k]), vmax[k])
        land = v_target[k] + e / dt
        if abs(land - v[k]) <= adt and abs(e) <= adt * dt and abs(land) <= vmax[k]:  # lands this period
            v_new = land
        else:
            v_new = v[k] + min(max(v_des - v[k], -adt), adt)
        acc[k] = (v_new - v[k]) / dt
        x[k] += v_new * dt
        v[k] = v_new
    return acc


@njit
def _smooth(x, v, target, v_target, dt, vmax, amax, hist, k, n, out):
    """One period of both stages: stage 1 (``_chase``), its state into row k of the ring ``hist``
    (window rows of [x, v, a]), and ``out`` (3, 6) = the mean of each coordinate's last n[c] rows."""
    acc = _chase(x, v, target, v_target, dt, vmax, amax)
    window = hist.shape[0]
    row = k % window
    for c in range(6):
        hist[row, c], hist[row, 6 + c], hist[row, 12 + c] = x[c], v[c], acc[c]
    for c in range(6):
        for q in range(3):
            total = 0.0
            for i in range(n[c]):
                total += hist[(k - i) % window, 6 * q + c]
            out[q, c] = total / n[c]


class SetpointSmoother:
    """Pose reference generator at a fixed period dt; ``step`` returns (pose, rate, rate derivative)."""

    def __init__(self, pose0: np.ndarray, limits: MotionLimits, dt: float):
        self.limits = limits
        self.dt = float(dt)
        self.target = np.array(pose0, float)
        self.target_velocity = np.zeros(6)
        self._x = self.target.copy()
        self._v = np.zeros(6)
        n = np.maximum(1, np.ceil(2.0 * limits.acceleration / limits.jerk / dt - 1e-9)).astype(int)
        self._window = int(n.max())
        self._n = n  # per-coordinate window length [periods]
        self._hist = np.tile(np.concatenate([self._x, self._v, np.zeros(6)]), (self._window, 1))
        self._k = 0

    @property
    def delays(self) -> np.ndarray:
        """How late the reference of a tick follows a target that moves with its stated velocity [s], per
        coordinate: stage 2's moving average puts it (n - 1) / 2 periods late, stage 1 two periods early (the
        target is advanced one period before it is chased, and the landing step moves with it)."""
        return ((self._n - 1) / 2.0 - 2.0) * self.dt

    @property
    def path_lead(self) -> np.ndarray:
        """How far ahead of the tick a known path is read for ``follow`` [s], per coordinate: stage 2's delay."""
        return (self._n - 1) / 2.0 * self.dt

    def hold(self, pose: np.ndarray) -> None:
        """Stop at ``pose`` at once (rest, target = pose): the way out when the path ahead is unreachable."""
        self.set_target(pose)
        self._x[:] = pose
        self._v[:] = 0.0
        self._hist[:] = np.concatenate([self._x, self._v, np.zeros(6)])

    def brake(self) -> np.ndarray:
        """Come to rest as soon as the limits allow, without turning back: the target becomes each coordinate's
        braking point (at rest), where stage 1 stops decelerating by a_max dt a period, v |v| / (2 a_max) in
        continuous time; returns it. The controlled stop on request."""
        step = self.limits.acceleration * self.dt
        speed = np.abs(self._v)
        m = np.ceil(speed / step - 1e-12)  # periods to rest; the last one lands at rest
        travel = self.dt * ((m - 1.0) * speed - step * (m - 1.0) * m / 2.0)  # the positions those periods add
        self.set_target(self._x + np.sign(self._v) * np.maximum(travel, 0.0))
        return self.target.copy()

    def set_target(self, pose: np.ndarray, velocity: np.ndarray | None = None) -> None:
        """New target; ``velocity`` (of a streamed target) is extrapolated until the next one."""
        self.target = np.array(pose, float)
        self.target_velocity = np.zeros(6) if velocity is None else np.array(velocity, float)

    def follow(self, pose: np.ndarray, velocity: np.ndarray) -> None:
        """Target on a known path, read ``path_lead`` ahead: stage 1 lands on ``pose`` this period. Set as a
        stream's target, stage 1 would end two periods of ``velocity`` beyond it (it advances the target a period,
        then lands moving with it): first order in dt, an oscillation's amplitude 1 + 2 (omega dt)^2 (3 % at
        1 Hz and 20 ms); taken back here, the landing is on the path."""
        velocity = np.asarray(velocity, float)
        self.set_target(np.asarray(pose, float) - 2.0 * self.dt * velocity, velocity)

    def step(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = np.empty((3, 6))
        _smooth(self._x, self._v, self.target, self.target_velocity, self.dt, self.limits.velocity,
                self.limits.acceleration, self._hist, self._k, self._n, out)
        self._k += 1
        return out[0], out[1], out[2]


class SetpointPreview:
    """Setpoints stamped ahead of time (a manoeuvre or a replay knows its future) -> the smoother's target.

    The queued setpoints are joined by a cubic Hermite curve (slopes: ``_slope``) and
    each coordinate is read ``lead[c]`` ahead of the tick, the delay of the smoother's moving average
    (``SetpointSmoother.path_lead``), for ``SetpointSmoother.follow``: stage 1 then follows a target whose
    velocity changes smoothly, and the reference comes out on the setpoints' own time, the smoother's limits
    kept."""

    def __init__(self, lead: np.ndarray):
        self.lead = np.asarray(lead, float)
        self.t: list[float] = []
        self.p: list[np.ndarray] = []

    def add(self, t: float, pose: np.ndarray) -> None:
        """A setpoint due at ``t`` [s]; one due at or before a queued one replaces the queue from there."""
        while self.t and self.t[-1] >= t:
            self.t.pop()
            self.p.pop()
        self.t.append(float(t))
        self.p.append(np.asarray(pose, float))

    def clear(self) -> None:
        self.t.clear()
        self.p.clear()

    @property
    def last(self) -> tuple[float, np.ndarray] | None:
        return (self.t[-1], self.p[-1]) if self.t else None

    def target(self, now: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(target pose, its velocity) for the tick at ``now`` [s], or None when the queue does not reach
        ``now + lead`` (nothing queued that far, or not yet)."""
        t = np.asarray(self.t)
        if t.size < 2:
            return None
        while t.size > 4 and t[2] <= now + min(self.lead.min(), 0.0):  # no tick needs these any more
            self.t.pop(0)
            self.p.pop(0)
            t = t[1:]
        pose, vel = np.empty(6), np.empty(6)
        p = np.asarray(self.p)
        for c in range(6):
            tau = now + self.lead[c]
            i = int(np.searchsorted(t, tau, side="right")) - 1
            if i < 0 or i >= t.size - 1:
                return None
            h = t[i + 1] - t[i]
            m0 = _slope(t, p[:, c], i)
            m1 = _slope(t, p[:, c], i + 1)
            s = (tau - t[i]) / h
            h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
            pose[c] = h00 * p[i, c] + h10 * h * m0 + h01 * p[i + 1, c] + h11 * h * m1
            d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
            vel[c] = (d00 * p[i, c] + d01 * p[i + 1, c]) / h + d10 * m0 + d11 * m1
        return pose, vel


def _slope(t: np.ndarray, y: np.ndarray, i: int) -> float:
    """The slope at sample i: the central difference (smooth rates through a sampled oscillation, its extrema
    included), zero next to a flat side (a step or a hold is not overshot), and within the Fritsch-Carlson bound
    3 min(|secant|) where the data are monotone (no overshoot between samples); one-sided at the ends."""
    if i == 0:
        return (y[1] - y[0]) / (t[1] - t[0])
    if i == t.size - 1:
        return (y[i] - y[i - 1]) / (t[i] - t[i - 1])
    d0 = (y[i] - y[i - 1]) / (t[i] - t[i - 1])
    d1 = (y[i + 1] - y[i]) / (t[i + 1] - t[i])
    m = (y[i + 1] - y[i - 1]) / (t[i + 1] - t[i - 1])
    if d0 * d1 < 0.0:  # an extremum of the data
        return m
    bound = 3.0 * min(abs(d0), abs(d1))
    return min(max(m, -bound), bound)
