"""The wind-tunnel model on the platform: its quasi-steady air loads and what its balance measures.

Axes (docs/model.md, "The model in the wind tunnel"): the tunnel flow runs along -x of the fixed frame O2 (the
model's nose points upstream, +x); the model's body axes are the platform frame turned by pi about x: x forward,
y right, z down, ``C_bp = diag(1, -1, -1)``; body vectors from fixed-frame ones by ``C_bp R^T``. The model's
moment reference (its centre of mass too) sits at ``moment_reference`` in the platform frame. From the true
motion of that point: air velocity relative to the model ``V_rel = v_ref - (-V, 0, 0)`` in body axes (u, v, w),
``alpha = atan2(w, u)``, ``beta = asin(v / |V_rel|)``, body rates (p, q, r) = ``C_bp R^T omega``; loads
``q S [CX, CY, CZ]`` and ``q S [b Cl, c Cm, b Cn]`` with ``q = rho |V_rel|^2 / 2`` and

    CX = CX_0                                  CY = CY_beta beta
    CZ = CZ_0 + CZ_alpha alpha                 Cl = Cl_beta beta + b/(2V) (Cl_p p + Cl_r r)
    Cm = Cm_0 + Cm_alpha alpha + c/(2V) (Cm_q q + Cm_alpha_dot alpha')
    Cn = Cn_beta beta + b/(2V) (Cn_p p + Cn_r r)

(V the tunnel airspeed); each coefficient may be a table over alpha (``aero_params``: then every one is taken at
the moment's alpha, and CZ_alpha alpha, Cm_alpha alpha are the integrals of their tables from 0).
alpha' is the backward difference of alpha over the last cycle (``AirState``), held
with the loads over the next one, as the motor forces are.
"""

from __future__ import annotations

import math

import numpy as np

from .aero_params import AERO_COEFFICIENTS, TABLE_POINTS, AeroParams, table_integral, table_value
from .geometry import angular_velocity_map, rotation
from .jit import KernelRecord, njit

BODY = np.array([1.0, -1.0, -1.0])  # C_bp: platform axes -> body axes (a diagonal)
# What the air kernels read (``jit.KernelRecord``): the flow, the reference values and point, the coefficients.
# Each coefficient as its table over alpha_table[:table_points] (aero_params; a number: one point).
AIR = KernelRecord("Air", "airspeed", "air_density", "reference_area", "reference_chord", "reference_span",
                   ("moment_reference", np.float64, 3), ("table_points", np.int64, 0),
                   ("alpha_table", np.float64, TABLE_POINTS),
                   *((n, np.float64, TABLE_POINTS) for n in AERO_COEFFICIENTS))


def air_record(p: AeroParams):
    """The AIR record of a wind-tunnel model's parameters."""
    n = len(p.alpha_table)
    tables = {name: np.pad(p.table(name), (0, TABLE_POINTS - n), mode="edge") for name in AERO_COEFFICIENTS}
    return AIR(**{name: getattr(p, name) for name in AIR.names[:6]}, table_points=n,
               alpha_table=np.pad(np.asarray(p.alpha_table, float), (0, TABLE_POINTS - n), mode="edge"), **tables)


@njit
def air_data(pose, twist, ref, V):
    """(body velocity u, v, w relative to the air, alpha, beta, body rates p, q, r) of the moment reference."""
    R = rotation(pose[3], pose[4], pose[5])
    w = twist[3:]
    r = R @ ref
    vel = twist[:3] + np.cross(w, r)  # velocity of the reference point, fixed axes
    rel = R.T @ np.array([vel[0] + V, vel[1], vel[2]])
    ub, vb, wb = rel[0], -rel[1], -rel[2]
    rates = R.T @ w
    speed = math.sqrt(ub * ub + vb * vb + wb * wb)
    alpha = math.atan2(wb, ub)
    beta = math.asin(vb / speed) if speed > 0.0 else 0.0
    return ub, vb, wb, alpha, beta, rates[0], -rates[1], -rates[2]


@njit
def air_loads(pose, twist, alpha_dot, air):
    """Body-axis air loads [X, Y, Z, L, M, N] (N, N m) about the moment reference (``air``: the AIR record);
    zeros without wind."""
    a = air[0]
    V, c, b = a.airspeed, a.reference_chord, a.reference_span
    out = np.zeros(6)
    if V <= 0.0:
        return out
    ub, vb, wb, alpha, beta, p, q, r = air_data(pose, twist, a.moment_reference, V)
    qS = 0.5 * a.air_density * (ub * ub + vb * vb + wb * wb) * a.reference_area
    kc, kb = c / (2.0 * V), b / (2.0 * V)
    n, at = a.table_points, a.alpha_table  # each coefficient at this alpha (aero_params.table_value)
    out[0] = qS * table_value(alpha, at, a.CX_0, n)
    out[1] = qS * table_value(alpha, at, a.CY_beta, n) * beta
    out[2] = qS * (a.CZ_0[0] + table_integral(alpha, at, a.CZ_alpha, n))
    out[3] = qS * b * (table_value(alpha, at, a.Cl_beta, n) * beta
                       + kb * (table_value(alpha, at, a.Cl_p, n) * p + table_value(alpha, at, a.Cl_r, n) * r))
    out[4] = qS * c * (a.Cm_0[0] + table_integral(alpha, at, a.Cm_alpha, n)
                       + kc * (table_value(alpha, at, a.Cm_q, n) * q + table_value(alpha, at, a.Cm_alpha_dot, n)
                               * alpha_dot))
    out[5] = qS * b * (table_value(alpha, at, a.Cn_beta, n) * beta
                       + kb * (table_value(alpha, at, a.Cn_p, n) * p + table_value(alpha, at, a.Cn_r, n) * r))
    return out


@njit
def platform_wrench(pose, body_loads, ref):
    """Body-axis loads at the moment reference -> wrench [f; m] on the platform about its origin, fixed axes."""
    R = rotation(pose[3], pose[4], pose[5])
    f = R @ (BODY * body_loads[:3])
    m = R @ (BODY * body_loads[3:]) + np.cross(R @ ref, f)
    out = np.empty(6)
    out[:3], out[3:] = f, m
    return out


@njit
def balance_loads(pose, twist, twist_dot, body_air, ref, mass, inertia, g):
    """What a six-component balance at the moment reference reads (body axes): the load the model puts on it,
    ``air + m g - m a_ref`` and ``air_moment - (I w' + w x I w)`` (centre of mass at the reference; I body
    axes, diagonal)."""
    R = rotation(pose[3], pose[4], pose[5])
    w, wd = twist[3:], twist_dot[3:]
    r = R @ ref
    acc = twist_dot[:3] + np.cross(wd, r) + np.cross(w, np.cross(w, r))  # of the reference point, fixed axes
    f = BODY * (R.T @ (mass * (g - acc)))
    wb, wdb = BODY * (R.T @ w), BODY * (R.T @ wd)
    Iw = inertia * wb
    out = body_air.copy()
    out[:3] += f
    out[3:] -= inertia * wdb + np.cross(wb, Iw)
    return out


def air_from_balance(measured, pose, twist, twist_dot, ref, mass, inertia, g):
    """The air loads [X, Y, Z, L, M, N] (body axes, about the moment reference) in a balance reading: the reading
    less what ``balance_loads`` puts there without air, the model's weight and inertia in the motion (pose, twist,
    twist_dot) that reading was taken in (the inverse of ``balance_loads``)."""
    return np.asarray(measured, float) - balance_loads(pose, twist, twist_dot, np.zeros(6), ref, mass, inertia, g)


@njit
def air_step(pose, twist, alpha_prev, dt, air):
    """One cycle's air: (wrench on the platform, body-axis loads, alpha) from the state at the cycle's start;
    alpha' = (alpha - alpha_prev) / dt (alpha_prev = nan at the first cycle: alpha' = 0). Zeros without wind."""
    a = air[0]
    if a.airspeed <= 0.0:
        return np.zeros(6), np.zeros(6), 0.0
    alpha = air_data(pose, twist, a.moment_reference, a.airspeed)[3]
    alpha_dot = 0.0 if math.isnan(alpha_prev) else (alpha - alpha_prev) / dt
    loads = air_loads(pose, twist, alpha_dot, air)
    return platform_wrench(pose, loads, a.moment_reference), loads, alpha


class AirState:
    """The air of a running simulation: carries alpha from one cycle (``dt``) to the next for alpha'."""

    def __init__(self, p: AeroParams, dt: float):
        self.air = air_record(p)
        self.dt = dt
        self.alpha = math.nan

    def wrench(self, pose: np.ndarray, twist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(wrench on the platform for the next cycle, body-axis air loads now)."""
        wrench, loads, self.alpha = air_step(pose, twist, self.alpha, self.dt, self.air)
        return wrench, loads


class BalanceModel:
    """The six-component internal balance at the moment reference: ``balance_loads`` of every cycle averaged
    over each output sample (its amplifier's anti-alias filter: a boxcar over the sample period), plus noise
    (gaussian, rms per component, seeded) and resolution (quantised). [Fx, Fy, Fz, Mx, My, Mz] in body axes."""

    def __init__(self, p: AeroParams, seed: int = 0):
        self.ref = np.asarray(p.moment_reference, float)
        self.mass, self.inertia = p.model_mass, np.asarray(p.model_inertia, float)
        self.noise = np.repeat([p.balance_force_noise, p.balance_moment_noise], 3)
        self.step = np.repeat([p.balance_force_resolution, p.balance_moment_resolution], 3)
        self.rng = np.random.default_rng(seed)
        self.total, self.count = np.zeros(6), 0

    def add(self, pose, twist, twist_dot, body_air, g: float = 9.81) -> None:
        """One cycle's loads into the sample in progress."""
        self.total += balance_loads(pose, twist, twist_dot, body_air, self.ref, self.mass, self.inertia,
                                    np.array([0.0, 0.0, -g]))
        self.count += 1

    def read(self) -> np.ndarray:
        """The sample: the mean of the cycles since the last one, with noise and resolution; starts the next."""
        loads = self.total / max(self.count, 1) + self.noise * self.rng.standard_normal(6)
        self.total, self.count = np.zeros(6), 0
        return np.where(self.step > 0.0, np.round(loads / np.where(self.step > 0.0, self.step, 1.0)) * self.step,
                        loads)


def air_wrenches(p: AeroParams, poses: np.ndarray, twists: np.ndarray, dt: float) -> np.ndarray:
    """(N, 6) wrenches on the platform along a sampled motion (``AirState`` cycle by cycle); zeros without wind."""
    out = np.zeros_like(poses)
    if p.airspeed > 0.0:
        air = AirState(p, dt)
        for k in range(poses.shape[0]):
            out[k] = air.wrench(poses[k], twists[k])[0]
    return out


def linearised_wrench(p: AeroParams, pose0: np.ndarray, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(K, C): d wrench / d pose and d wrench / d pose rate at rest at ``pose0`` (central differences; the
    alpha' term through d alpha / d pose), for the linearised closed loop. Zeros without wind."""
    air = air_record(p)
    ref, V = np.asarray(p.moment_reference, float), p.airspeed
    K, C = np.zeros((6, 6)), np.zeros((6, 6))
    if V <= 0.0:
        return K, C
    pose0 = np.asarray(pose0, float)
    steps = h * np.eye(6)
    d_alpha = np.array([air_data(pose0 + e, np.zeros(6), ref, V)[3] - air_data(pose0 - e, np.zeros(6), ref, V)[3]
                        for e in steps]) / (2 * h)

    def wrench(pose, rates):
        twist = np.concatenate([rates[:3], angular_velocity_map(pose[3], pose[4], pose[5]) @ rates[3:]])
        return platform_wrench(pose, air_loads(pose, twist, float(d_alpha @ rates), air), ref)

    for i, e in enumerate(steps):
        K[:, i] = (wrench(pose0 + e, np.zeros(6)) - wrench(pose0 - e, np.zeros(6))) / (2 * h)
        C[:, i] = (wrench(pose0, e) - wrench(pose0, -e)) / (2 * h)
    return K, C
