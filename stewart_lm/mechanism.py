"""Closed-chain dynamics of the parallel mechanism, and the reduced-mass models of eq. 34-37.

The full model: the moving platform is one rigid body (Newton-Euler about its frame origin, fixed-frame
axes), each carriage a point mass on its rail, each arm a massless two-force member (an arm of mass m_a is
lumped half into its carriage and half into its platform joint). With the arm thrust projected on rail j,
lambda_j, the carriages obey m_c dV'' = F - lambda - B dV' and the platform M_t t' + h = J_t^T lambda + W_g,
where t = [v_o; omega] and dV' = J_t t. Eliminating lambda with dV'' = J_t t' + kappa gives

    (M_t + m_c J_t^T J_t) t' = J_t^T (F - B dV' - m_c kappa) + W_g - h.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .geometry import Geometry, rotation, twist_from_rates
from .jit import njit
from .kinematics import OK, leg_geometry, leg_points, raise_unreachable, twist_jacobian_kernel
from .params import AeroParams, MassParams, MotorParams


@dataclass(frozen=True)
class MassModel:
    """Lumped inertial model: platform body (with half arm masses) and effective carriage mass."""

    m: float  # platform body mass [kg]
    com: np.ndarray  # (3,) COM in the platform frame [m]
    inertia: np.ndarray  # (3,3) inertia at the COM, platform frame [kg m^2]
    m_c: float  # carriage + half arm [kg]
    B: float  # viscous friction per carriage [N s/m]
    g: np.ndarray  # (3,) gravity vector [m/s^2]

    @classmethod
    def from_params(cls, p: MassParams, geom: Geometry, aero: AeroParams | None = None) -> MassModel:
        """The platform body with half arm masses and, with ``aero``, the wind-tunnel model (its mass at the
        moment reference, its diagonal inertia there: body and platform axes differ by a turn about x)."""
        masses = [p.platform_mass] + [p.arm_mass / 2.0] * 6
        points = [np.asarray(p.com_offset, float)] + list(geom.P1)
        inertia = np.diag(np.asarray(p.platform_inertia, float))
        if aero is not None and aero.model_mass > 0.0:
            masses.append(aero.model_mass)
            points.append(np.asarray(aero.moment_reference, float))
            inertia = inertia + np.diag(np.asarray(aero.model_inertia, float))
        m = float(sum(masses))
        com = sum(mi * pi for mi, pi in zip(masses, points, strict=True)) / m
        for mi, pi in zip(masses, points, strict=True):
            s = pi - com
            inertia = inertia + mi * (s @ s * np.eye(3) - np.outer(s, s))
        return cls(m, com, inertia, p.carriage_mass + p.arm_mass / 2.0, p.viscous_friction,
                   np.array([0.0, 0.0, -p.gravity]))


@njit
def rigid_body_terms(pose, twist, m, com, inertia, g):
    """Platform M_t (6,6) and bias h - W_g (6,) in [v_o; omega] coordinates about the frame origin.

    With c = R com and C = [c]x: M_t = [[m I, -m C], [m C, I_w - m C C]]; h = [m w x (w x c);
    m c x (w x (w x c)) + w x I_w w]; W_g = [m g; m c x g].
    """
    R = rotation(pose[3], pose[4], pose[5])
    c = np.zeros(3)
    RI = np.zeros((3, 3))
    Iw = np.zeros((3, 3))
    for i in range(3):
        for k in range(3):
            c[i] += R[i, k] * com[k]
            for n in range(3):
                RI[i, k] += R[i, n] * inertia[n, k]
    for i in range(3):
        for k in range(3):
            for n in range(3):
                Iw[i, k] += RI[i, n] * R[k, n]
    cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
    M = np.zeros((6, 6))
    for i in range(3):
        M[i, i] = m
        for k in range(3):
            M[3 + i, 3 + k] = Iw[i, k] + m * ((cc if i == k else 0.0) - c[i] * c[k])
    M[0, 4], M[0, 5], M[1, 3], M[1, 5], M[2, 3], M[2, 4] = m * c[2], -m * c[1], -m * c[2], m * c[0], m * c[1], -m * c[0]
    for i in range(3):
        for k in range(3):
            M[3 + k, i] = M[i, 3 + k]
    wx, wy, wz = twist[3], twist[4], twist[5]
    ax, ay, az = wy * c[2] - wz * c[1], wz * c[0] - wx * c[2], wx * c[1] - wy * c[0]  # w x c
    bx, by, bz = wy * az - wz * ay, wz * ax - wx * az, wx * ay - wy * ax  # w x (w x c)
    hx = Iw[0, 0] * wx + Iw[0, 1] * wy + Iw[0, 2] * wz  # I_w w
    hy = Iw[1, 0] * wx + Iw[1, 1] * wy + Iw[1, 2] * wz
    hz = Iw[2, 0] * wx + Iw[2, 1] * wy + Iw[2, 2] * wz
    fx, fy, fz = bx - g[0], by - g[1], bz - g[2]  # c x (w x (w x c)) - c x g = c x (wwc - g)
    bias = np.empty(6)
    bias[0], bias[1], bias[2] = m * fx, m * fy, m * fz
    bias[3] = m * (c[1] * fz - c[2] * fy) + wy * hz - wz * hy
    bias[4] = m * (c[2] * fx - c[0] * fz) + wz * hx - wx * hz
    bias[5] = m * (c[0] * fy - c[1] * fx) + wx * hy - wy * hx
    return M, bias


@njit
def chain_terms(pose, twist, P1, P0, U, L, m, com, inertia, g):
    """Everything the closed chain needs at one state: M_t, bias, J_t, kappa, dV, dV', status."""
    dV, r, d, du, status = leg_geometry(pose, P1, P0, U, L)
    Jt = twist_jacobian_kernel(r, d, du)
    dVdot = np.zeros(6)
    for j in range(6):
        for k in range(6):
            dVdot[j] += Jt[j, k] * twist[k]
    vx, vy, vz, wx, wy, wz = twist[0], twist[1], twist[2], twist[3], twist[4], twist[5]
    kappa = np.empty(6)
    for j in range(6):
        rx, ry, rz = r[j, 0], r[j, 1], r[j, 2]
        ax, ay, az = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx  # w x r
        bx, by, bz = wy * az - wz * ay, wz * ax - wx * az, wx * ay - wy * ax  # w x (w x r)
        ex, ey, ez = vx + ax - dVdot[j] * U[j, 0], vy + ay - dVdot[j] * U[j, 1], vz + az - dVdot[j] * U[j, 2]
        kappa[j] = (ex * ex + ey * ey + ez * ez + d[j, 0] * bx + d[j, 1] * by + d[j, 2] * bz) / du[j]
    M, bias = rigid_body_terms(pose, twist, m, com, inertia, g)
    return M, bias, Jt, kappa, dV, dVdot, status


@njit
def _solve_spd(A, b):
    """x = A^-1 b for a small symmetric positive-definite A (Cholesky, A overwritten)."""
    n = b.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        A[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / A[j, j]
    x = b.copy()
    for i in range(n):
        for k in range(i):
            x[i] -= A[i, k] * x[k]
        x[i] /= A[i, i]
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            x[i] -= A[k, i] * x[k]
        x[i] /= A[i, i]
    return x


@njit
def state_derivative(pose, twist, F, wext, P1, P0, U, L, m, com, inertia, g, m_c, B):
    """(pose', twist') of the closed chain under motor forces F (6,) [N] and an external wrench ``wext`` (6,)
    [f; m] on the platform about its origin, fixed axes (the air loads of a wind-tunnel model)."""
    M, bias, Jt, kappa, _, dVdot, _ = chain_terms(pose, twist, P1, P0, U, L, m, com, inertia, g)
    lam = F - B * dVdot - m_c * kappa
    A = M
    rhs = wext - bias
    for i in range(6):
        for k in range(6):
            rhs[i] += Jt[k, i] * lam[k]
            for n in range(6):
                A[i, k] += m_c * Jt[n, i] * Jt[n, k]
    twist_dot = _solve_spd(A, rhs)
    # ZYX angle rates from omega = E [phi', theta', psi'] (geometry.angular_velocity_map), solved in closed form
    ct, st = math.cos(pose[4]), math.sin(pose[4])
    cp, sp = math.cos(pose[5]), math.sin(pose[5])
    pose_dot = np.empty(6)
    pose_dot[:3] = twist[:3]
    pose_dot[3] = (cp * twist[3] + sp * twist[4]) / ct
    pose_dot[4] = -sp * twist[3] + cp * twist[4]
    pose_dot[5] = twist[5] + st * pose_dot[3]
    return pose_dot, twist_dot


@njit
def mechanism_step(pose, twist, F, wext, h, n_sub, P1, P0, U, L, m, com, inertia, g, m_c, B):
    """Classical RK4 over h in n_sub equal steps with F and wext held constant; returns the new (pose, twist)."""
    dt = h / n_sub
    q = pose.copy()
    t = twist.copy()
    qs = np.empty(6)
    ts = np.empty(6)
    for _ in range(n_sub):
        k1q, k1t = state_derivative(q, t, F, wext, P1, P0, U, L, m, com, inertia, g, m_c, B)
        for i in range(6):
            qs[i] = q[i] + 0.5 * dt * k1q[i]
            ts[i] = t[i] + 0.5 * dt * k1t[i]
        k2q, k2t = state_derivative(qs, ts, F, wext, P1, P0, U, L, m, com, inertia, g, m_c, B)
        for i in range(6):
            qs[i] = q[i] + 0.5 * dt * k2q[i]
            ts[i] = t[i] + 0.5 * dt * k2t[i]
        k3q, k3t = state_derivative(qs, ts, F, wext, P1, P0, U, L, m, com, inertia, g, m_c, B)
        for i in range(6):
            qs[i] = q[i] + dt * k3q[i]
            ts[i] = t[i] + dt * k3t[i]
        k4q, k4t = state_derivative(qs, ts, F, wext, P1, P0, U, L, m, com, inertia, g, m_c, B)
        for i in range(6):
            q[i] += dt / 6.0 * (k1q[i] + 2.0 * k2q[i] + 2.0 * k3q[i] + k4q[i])
            t[i] += dt / 6.0 * (k1t[i] + 2.0 * k2t[i] + 2.0 * k3t[i] + k4t[i])
    return q, t


@njit
def _motor_forces(M, bias, Jt, kappa, dVdot, twist_dot, wext, m_c, B):
    """F = J_t^-T (M_t twist' + bias - wext) + B dV' + m_c (J_t twist' + kappa): chain terms -> motor forces."""
    lam = np.linalg.solve(Jt.T, M @ twist_dot + bias - wext)
    return lam + B * dVdot + m_c * (Jt @ twist_dot + kappa)


@njit
def actuator_inertia_kernel(pose, P1, P0, U, L, m, com, inertia, g, m_c, B):
    """At rest at a pose: (M_a, the static forces [N], status): M_a = J_t^-T M_t J_t^-1 + m_c I [kg], the
    actuator-space inertia (its diagonal the reduced masses m_red_j of eq. 35), and the motor forces that hold
    the platform there (virtual work: J_t^T F = -W_g)."""
    zeros = np.zeros(6)
    M, bias, Jt, kappa, _, dVdot, status = chain_terms(pose, zeros, P1, P0, U, L, m, com, inertia, g)
    Jinv = np.linalg.inv(Jt)
    Ma = Jinv.T @ M @ Jinv
    for j in range(6):
        Ma[j, j] += m_c
    return Ma, _motor_forces(M, bias, Jt, kappa, dVdot, zeros, zeros, m_c, B), status


@njit
def inverse_dynamics_kernel(pose, twist, twist_dot, wext, P1, P0, U, L, m, com, inertia, g, m_c, B):
    """Motor forces F (6,) that produce twist_dot at (pose, twist) under the external wrench ``wext``."""
    M, bias, Jt, kappa, _, dVdot, _ = chain_terms(pose, twist, P1, P0, U, L, m, com, inertia, g)
    return _motor_forces(M, bias, Jt, kappa, dVdot, twist_dot, wext, m_c, B)


@njit
def reference_kernel(pose, rates, rate_dots, full, lo, hi, P1, P0, U, L, m, com, inertia, g, m_c, B):
    """One reference sample in one call: (dV, inverse-dynamics force, status, inside) with one chain_terms
    evaluation (``full``: the motion's force from the coordinate rates; else the static force); ``inside``:
    every leg reachable and within the stroke [lo, hi] (1e-12 m tolerance). The force is zero when not."""
    if full:
        twist, twist_dot = twist_from_rates(pose, rates, rate_dots)
    else:
        twist, twist_dot = np.zeros(6), np.zeros(6)
    M, bias, Jt, kappa, dV, dVdot, status = chain_terms(pose, twist, P1, P0, U, L, m, com, inertia, g)
    for j in range(6):
        if status[j] != OK or not (lo - 1e-12 <= dV[j] <= hi + 1e-12):
            return dV, np.zeros(6), status, False
    return dV, _motor_forces(M, bias, Jt, kappa, dVdot, twist_dot, np.zeros(6), m_c, B), status, True


@njit
def inverse_dynamics_batch(poses, twists, twist_dots, wexts, P1, P0, U, L, m, com, inertia, g, m_c, B):
    """``inverse_dynamics_kernel`` along (N, 6) sampled states: the motor forces (N, 6) [N]."""
    F = np.empty((poses.shape[0], 6))
    for i in range(poses.shape[0]):
        F[i] = inverse_dynamics_kernel(poses[i], twists[i], twist_dots[i], wexts[i], P1, P0, U, L, m, com, inertia,
                                       g, m_c, B)
    return F


class ChainModel(NamedTuple):
    """The arguments every mechanism kernel takes after the state, in their order (``*chain`` into a kernel)."""

    P1: np.ndarray
    P0: np.ndarray
    U: np.ndarray
    L: float
    m: float
    com: np.ndarray
    inertia: np.ndarray
    g: np.ndarray
    m_c: float
    B: float


class Mechanism:
    """Numerical closed-chain model of one platform (geometry + mass model)."""

    def __init__(self, geom: Geometry, mass: MassModel):
        self.geom = geom
        self.mass = mass
        self.args = ChainModel(geom.P1, geom.P0, geom.U, geom.L, mass.m, mass.com, mass.inertia, mass.g, mass.m_c,
                               mass.B)

    def _terms(self, pose, twist):
        q = np.asarray(pose, float)
        t = np.zeros(6) if twist is None else np.asarray(twist, float)
        a = self.args
        M, bias, Jt, kappa, dV, dVdot, status = chain_terms(q, t, a.P1, a.P0, a.U, a.L, a.m, a.com, a.inertia, a.g)
        if np.any(status != OK):
            raise_unreachable(self.geom, dV, status, check_stroke=False)
        return M, bias, Jt, kappa, dVdot

    def inverse_dynamics(self, pose, twist=None, twist_dot=None, wext=None) -> np.ndarray:
        """Motor forces [N] for a motion (under an external wrench ``wext``); with twist = twist_dot = 0 the
        static forces."""
        q = np.asarray(pose, float)
        t = np.zeros(6) if twist is None else np.asarray(twist, float)
        a = np.zeros(6) if twist_dot is None else np.asarray(twist_dot, float)
        w = np.zeros(6) if wext is None else np.asarray(wext, float)
        self._terms(q, t)  # raises on an unreachable pose
        return inverse_dynamics_kernel(q, t, a, w, *self.args)

    def static_forces(self, pose) -> np.ndarray:
        """Motor forces [N] that hold the platform at rest under gravity (virtual work: J_t^T F = -W_g)."""
        return self.inverse_dynamics(pose)

    def reduced_mass(self, pose) -> np.ndarray:
        """Actuator-space inertia M_a = J_t^-T M_t J_t^-1 + m_c I [kg]; diag(M_a) = m_red_j (eq. 35)."""
        self._terms(pose, None)  # raises on an unreachable pose
        return actuator_inertia_kernel(np.asarray(pose, float), *self.args)[0]

    def energy(self, pose, twist) -> float:
        """Kinetic plus potential energy [J] of platform and carriages (gravity potential -m g.r_com)."""
        q = np.asarray(pose, float)
        t = np.asarray(twist, float)
        M, _, Jt, _, dVdot = self._terms(q, t)
        com = q[:3] + rotation(q[3], q[4], q[5]) @ self.mass.com
        carriages = leg_points(self.geom, q)[1]
        potential = -self.mass.m * self.mass.g @ com - self.mass.m_c * float(np.sum(carriages @ self.mass.g))
        return 0.5 * t @ M @ t + 0.5 * self.mass.m_c * dVdot @ dVdot + potential

    def derivative(self, pose, twist, F, wext=None):
        w = np.zeros(6) if wext is None else np.asarray(wext, float)
        return state_derivative(np.asarray(pose, float), np.asarray(twist, float), np.asarray(F, float), w,
                                *self.args)

    def step(self, pose, twist, F, h: float, n_sub: int = 1, wext=None):
        w = np.zeros(6) if wext is None else np.asarray(wext, float)
        return mechanism_step(np.asarray(pose, float), np.asarray(twist, float), np.asarray(F, float), w, h, n_sub,
                              *self.args)


def reduced_mass_acceleration(m_red: float, dm_red: float, dV_dot: float, F: float, F_load: float, B: float) -> float:
    """Eq. 34 solved for dV'': m_red dV'' + 1/2 (dm_red/d dV) dV'^2 = F - F_load - B dV'.

    The paper writes the load as m_red g (a vertical actuator lifting its own reduced mass); for rails the
    gravity load of an actuator is its static force (virtual work), which ``F_load`` carries.
    """
    return (F - F_load - B * dV_dot - 0.5 * dm_red * dV_dot * dV_dot) / m_red


def linearised_reduced_mass(m_load: float) -> float:
    """Eq. 36: m_red = m_load / 6, the load shared evenly by the six actuators."""
    return m_load / 6.0


def actuator_state_space(motor: MotorParams, m_red: float, B: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 37: d/dt [i_q, v, dV] = A [i_q, v, dV] + B_in [u_q, g]  (i_d = 0, eq. 32-33).

    ``g`` is the load per unit reduced mass (F_load / m_red; g itself for a vertical actuator).
    """
    A = np.array([
        [-motor.R_s / motor.L_s, -2.0 / 3.0 * motor.K_F / motor.L_s, 0.0],
        [motor.K_F / m_red, -B / m_red, 0.0],
        [0.0, 1.0, 0.0],
    ])
    B_in = np.array([[1.0 / motor.L_s, 0.0], [0.0, -1.0], [0.0, 0.0]])
    return A, B_in
