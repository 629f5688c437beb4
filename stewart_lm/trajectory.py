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

from ._jit import njit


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

    def hold(self, pose: np.ndarray) -> None:
        """Stop at ``pose`` at once (rest, target = pose): the way out when the path ahead is unreachable."""
        self.set_target(pose)
        self._x[:] = pose
        self._v[:] = 0.0
        self._hist[:] = np.concatenate([self._x, self._v, np.zeros(6)])

    def set_target(self, pose: np.ndarray, velocity: np.ndarray | None = None) -> None:
        """New target; ``velocity`` (of a streamed target) is extrapolated until the next one."""
        self.target = np.array(pose, float)
        self.target_velocity = np.zeros(6) if velocity is None else np.array(velocity, float)

    def step(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = np.empty((3, 6))
        _smooth(self._x, self._v, self.target, self.target_velocity, self.dt, self.limits.velocity,
                self.limits.acceleration, self._hist, self._k, self._n, out)
        self._k += 1
        return out[0], out[1], out[2]
