"""Inverse kinematics (eq. 3, 5-13), Jacobians, forward kinematics, workspace and conditioning."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import Geometry, angular_velocity_map, rotation
from .jit import njit

OK, ARM_TOO_SHORT, NOT_FINITE = 0, 1, 2
_REASONS = {ARM_TOO_SHORT: "arm too short: the joint is farther than L from the rail", NOT_FINITE: "pose is not finite"}


class UnreachablePoseError(ValueError):
    """A pose the platform cannot take; ``actuator`` is 1-based, ``index`` the pose's row in a batch."""

    def __init__(self, message: str, actuator: int | None = None, index: int | None = None):
        super().__init__(message)
        self.actuator = actuator
        self.index = index


class ForwardKinematicsError(ValueError):
    """Newton's method found no pose for the given actuator positions (never a silent wrong pose)."""


@njit
def leg_geometry(pose, P1, P0, U, L):
    """Eq. 3 and 5-13 for the six actuators at one pose.

    Returns dV (6,), r (6,3) = R P1_j (lever of joint j about the moving origin, fixed-frame axes),
    d (6,3) = arm vector from carriage to joint, du (6,) = d.u = sqrt(L^2 - y^2), status (6,) int.
    """
    dV = np.empty(6)
    r = np.empty((6, 3))
    d = np.empty((6, 3))
    du = np.empty(6)
    status = np.zeros(6, dtype=np.int64)
    for k in range(6):
        if not math.isfinite(pose[k]):
            dV[:] = np.nan
            r[:] = np.nan
            d[:] = np.nan
            du[:] = np.nan
            status[:] = NOT_FINITE
            return dV, r, d, du, status
    R = rotation(pose[3], pose[4], pose[5])
    for j in range(6):
        ux, uy, uz = U[j, 0], U[j, 1], U[j, 2]
        for i in range(3):  # eq. 3: P1j^0 = T P1j^1, kept as the lever r_j = R P1j^1
            r[j, i] = R[i, 0] * P1[j, 0] + R[i, 1] * P1[j, 1] + R[i, 2] * P1[j, 2]
        # eq. 5: v** = T P1j - P0j
        sx = pose[0] + r[j, 0] - P0[j, 0]
        sy = pose[1] + r[j, 1] - P0[j, 1]
        sz = pose[2] + r[j, 2] - P0[j, 2]
        k = -(ux * sx + uy * sy + uz * sz)  # eq. 7
        vx, vy, vz = sx + k * ux, sy + k * uy, sz + k * uz  # eq. 6: v* = v** + k u
        n = math.sqrt(vx * vx + vy * vy + vz * vz)
        if n > 1e-300:  # eq. 8: v = v* / |v*|
            vx, vy, vz = vx / n, vy / n, vz / n
        else:  # joint on the rail line: any v normal to u
            vx, vy, vz = (uy, -ux, 0.0) if abs(uz) < 0.9 else (0.0, uz, -uy)
            nn = math.sqrt(vx * vx + vy * vy + vz * vz)
            vx, vy, vz = vx / nn, vy / nn, vz / nn
        # eq. 9-12: w = u x v and P^alpha = R_alpha^T (T P1j - P0j) with R_alpha = [u v w]; its z = w.v** = 0
        x_a = ux * sx + uy * sy + uz * sz
        y_a = vx * sx + vy * sy + vz * sz
        rad = L * L - y_a * y_a
        if rad < 0.0:
            status[j] = ARM_TOO_SHORT
            dV[j] = np.nan
            du[j] = np.nan
            d[j, :] = np.nan
            continue
        q = math.sqrt(rad)
        dV[j] = x_a - q  # eq. 13 (with the printed typo y -> y^2 corrected)
        du[j] = q
        d[j, 0] = q * ux + y_a * vx
        d[j, 1] = q * uy + y_a * vy
        d[j, 2] = q * uz + y_a * vz
    return dV, r, d, du, status


@njit
def twist_jacobian_kernel(r, d, du):
    """J_t with dV' = J_t [v_o; omega]: row j = [d_j, r_j x d_j] / (d_j . u_j) (from |d_j| = L)."""
    J = np.empty((6, 6))
    for j in range(6):
        s = 1.0 / du[j] if du[j] != 0.0 else np.inf  # arm normal to its rail: singular
        J[j, 0] = d[j, 0] * s
        J[j, 1] = d[j, 1] * s
        J[j, 2] = d[j, 2] * s
        J[j, 3] = (r[j, 1] * d[j, 2] - r[j, 2] * d[j, 1]) * s
        J[j, 4] = (r[j, 2] * d[j, 0] - r[j, 0] * d[j, 2]) * s
        J[j, 5] = (r[j, 0] * d[j, 1] - r[j, 1] * d[j, 0]) * s
    return J


@njit
def pose_jacobian_kernel(pose, r, d, du):
    """d(dV)/d(pose) = J_t blockdiag(I, E(phi, theta, psi))."""
    Jt = twist_jacobian_kernel(r, d, du)
    J = Jt.copy()
    J[:, 3:] = np.ascontiguousarray(Jt[:, 3:]) @ angular_velocity_map(pose[3], pose[4], pose[5])
    return J


@njit
def inverse_kinematics_batch(poses, P1, P0, U, L):
    """``leg_geometry`` of (N, 6) poses: (dV (N, 6), status (N, 6)), without raising (``raise_unreachable``)."""
    n = poses.shape[0]
    dV = np.empty((n, 6))
    status = np.empty((n, 6), dtype=np.int64)
    for i in range(n):
        dVi, _, _, _, st = leg_geometry(poses[i], P1, P0, U, L)
        dV[i] = dVi
        status[i] = st
    return dV, status


def raise_unreachable(geom: Geometry, dV: np.ndarray, status: np.ndarray, check_stroke: bool) -> None:
    """UnreachablePoseError for the first actuator whose status is not OK (or, with ``check_stroke``, whose dV is
    outside the stroke) of a pose or a batch, naming it, the reason and how many there are; nothing if none."""
    lo, hi = geom.stroke
    batch = dV.ndim == 2
    dV2, st2 = np.atleast_2d(dV), np.atleast_2d(status)
    bad = st2 != OK
    if check_stroke:
        with np.errstate(invalid="ignore"):
            out = (st2 == OK) & ((dV2 < lo - 1e-12) | (dV2 > hi + 1e-12))
    else:
        out = np.zeros_like(bad)
    if not (bad.any() or out.any()):
        return
    i, j = np.argwhere(bad | out)[0]
    where = f"pose {i}: " if batch else ""
    if bad[i, j]:
        reason = _REASONS[int(st2[i, j])]
    else:
        reason = f"stroke limit: dV = {dV2[i, j]:.4f} m outside [{lo:.4f}, {hi:.4f}] m"
    count = int((bad | out).sum())
    more = f" ({count} violations in all)" if count > 1 else ""
    raise UnreachablePoseError(f"{where}actuator {j + 1}: {reason}{more}", actuator=int(j) + 1,
                               index=int(i) if batch else None)


def inverse_kinematics(geom: Geometry, pose: np.ndarray, check_stroke: bool = True) -> np.ndarray:
    """Actuator positions dV [m] of a pose (6,) or poses (N,6); raises UnreachablePoseError."""
    q = np.asarray(pose, dtype=float)
    if q.shape[-1:] != (6,) or q.ndim > 2:
        raise ValueError(f"pose must have shape (6,) or (N, 6), got {q.shape}")
    dV, status = inverse_kinematics_batch(np.ascontiguousarray(np.atleast_2d(q)), geom.P1, geom.P0, geom.U, geom.L)
    if q.ndim == 1:
        dV, status = dV[0], status[0]
    raise_unreachable(geom, dV, status, check_stroke)
    return dV


def _legs(geom: Geometry, pose: np.ndarray):
    q = np.asarray(pose, dtype=float)
    if q.shape != (6,):
        raise ValueError(f"pose must have shape (6,), got {q.shape}")
    dV, r, d, du, status = leg_geometry(q, geom.P1, geom.P0, geom.U, geom.L)
    raise_unreachable(geom, dV, status, check_stroke=False)
    return q, dV, r, d, du


def leg_points(geom: Geometry, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the legs are at a pose, fixed frame [m]: dV (6,), carriages (6,3) = P0j + dV_j u_j, platform
    joints (6,3) = x + T P1j (eq. 3), all from ``leg_geometry``; NaN for a leg that cannot reach (no stroke
    check: for drawing and energies)."""
    q = np.asarray(pose, dtype=float)
    dV, r, d, _, _ = leg_geometry(q, geom.P1, geom.P0, geom.U, geom.L)
    joints = q[:3] + r
    return dV, joints - d, joints


def jacobian(geom: Geometry, pose: np.ndarray) -> np.ndarray:
    """(6,6) d(dV)/d(pose) [m/m, m/rad] at a pose."""
    q, _, r, d, du = _legs(geom, pose)
    return pose_jacobian_kernel(q, r, d, du)


def twist_jacobian(geom: Geometry, pose: np.ndarray) -> np.ndarray:
    """(6,6) J_t with dV' = J_t [v_origin; omega], fixed-frame axes."""
    _, _, r, d, du = _legs(geom, pose)
    return twist_jacobian_kernel(r, d, du)


def conditioning(geom: Geometry, pose: np.ndarray) -> float:
    """Inverse condition number (0 = singular, 1 = isotropic) of J_t, rotations scaled by the joint radius."""
    Jt = twist_jacobian(geom, pose).copy()
    if not np.all(np.isfinite(Jt)):
        return 0.0
    scale = float(np.max(np.linalg.norm(geom.P1[:, :2], axis=1)))
    Jt[:, 3:] /= scale
    s = np.linalg.svd(Jt, compute_uv=False)
    return float(s[-1] / s[0])


def workspace_violations(geom: Geometry, pose: np.ndarray, min_conditioning: float = 0.02) -> list[str]:
    """Every reason a pose is outside the usable workspace; empty when it is inside."""
    problems: list[str] = []
    q = np.asarray(pose, dtype=float)
    if q.shape != (6,):
        return [f"pose must have shape (6,), got {q.shape}"]
    dV, _, _, _, status = leg_geometry(q, geom.P1, geom.P0, geom.U, geom.L)
    lo, hi = geom.stroke
    for j in range(6):
        if status[j] != OK:
            problems.append(f"actuator {j + 1}: {_REASONS[int(status[j])]}")
        elif not lo - 1e-12 <= dV[j] <= hi + 1e-12:
            problems.append(f"actuator {j + 1}: stroke limit: dV = {dV[j]:.4f} m outside [{lo:.4f}, {hi:.4f}] m")
    if not problems:
        c = conditioning(geom, q)
        if c < min_conditioning:
            problems.append(f"near a singularity: conditioning {c:.4f} < {min_conditioning}")
    return problems


@njit
def forward_kinematics_kernel(target, guess, P1, P0, U, L, tol, max_iter):
    """Newton's method on IK(pose) = target from a reachable ``guess``, with the analytic Jacobian and
    backtracking (genhexkins style): (pose, iterations, max |IK(pose) - target| [m]); it stops at ``tol`` [m],
    after ``max_iter`` iterations, or when no step along Newton's direction lowers the residual."""
    q = guess.copy()
    d_v, r, d, du, status = leg_geometry(q, P1, P0, U, L)
    res = d_v - target
    err = np.max(np.abs(res))
    it = 0
    while err > tol and it < max_iter:
        it += 1
        J = pose_jacobian_kernel(q, r, d, du)
        try:
            step = np.linalg.solve(J, res)
        except Exception:  # noqa: BLE001 - a leg singularity: numba raises LinAlgError on a singular or non-finite J
            break
        if not np.all(np.isfinite(step)):
            break
        alpha, moved = 1.0, False
        while alpha > 1e-6 and not moved:
            trial = q - alpha * step
            d_t, r_t, d_a, du_t, st = leg_geometry(trial, P1, P0, U, L)
            if np.all(st == OK):
                res_t = d_t - target
                err_t = np.max(np.abs(res_t))
                if err_t < err or err_t <= tol:
                    q, r, d, du, res, err, moved = trial, r_t, d_a, du_t, res_t, err_t, True
            alpha *= 0.5
        if not moved:
            break
    return q, it, err


@dataclass(frozen=True)
class ForwardKinematicsResult:
    pose: np.ndarray
    iterations: int
    residual: float  # max |IK(pose) - dV| [m]
    converged: bool


def forward_kinematics_solve(
    geom: Geometry, dV: np.ndarray, guess: np.ndarray | None = None, tol: float = 1e-12, max_iter: int = 30
) -> ForwardKinematicsResult:
    """Newton's method on IK(pose) = dV with the analytic Jacobian and backtracking (genhexkins style).

    Never raises on non-convergence: ``converged`` is False and ``residual`` says how far it got.
    """
    target = np.asarray(dV, dtype=float)
    if target.shape != (6,) or not np.all(np.isfinite(target)):
        raise ValueError(f"dV must be 6 finite actuator positions, got {target!r}")
    q = np.array(geom.home if guess is None else guess, dtype=float)
    if np.any(leg_geometry(q, geom.P1, geom.P0, geom.U, geom.L)[4] != OK):
        raise ValueError(f"forward-kinematics guess {q} is not a reachable pose")
    q, it, err = forward_kinematics_kernel(target, q, geom.P1, geom.P0, geom.U, geom.L, tol, max_iter)
    return ForwardKinematicsResult(pose=q, iterations=int(it), residual=float(err), converged=err <= max(tol, 1e-15))


def forward_kinematics(
    geom: Geometry, dV: np.ndarray, guess: np.ndarray | None = None, tol: float = 1e-12, max_iter: int = 30
) -> np.ndarray:
    """The pose with IK(pose) = dV nearest the guess (default home); raises ForwardKinematicsError."""
    result = forward_kinematics_solve(geom, dV, guess, tol, max_iter)
    if not result.converged:
        raise ForwardKinematicsError(
            f"forward kinematics did not converge: residual {result.residual:.3e} m after "
            f"{result.iterations} iterations (tolerance {tol:.1e} m); dV = {np.asarray(dV).tolist()}"
        )
    return result.pose
