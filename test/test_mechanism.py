"""Closed-chain mechanism (``stewart_lm.mechanism``) against results derived independently of the package.

Independent pieces used throughout (none of them calls the package's Jacobians or dynamics):
- ``ik``: the inverse kinematics written from scratch (|joint - carriage| = L with the carriage at P0 + dV u,
  the root with the carriage on the negative side of the joint's foot point), checked against the package IK;
- rotations from ``scipy.spatial.transform.Rotation`` (intrinsic ZYX = Rz(psi) Ry(theta) Rx(phi));
- every velocity map (d dV / d pose, the angular-velocity map E, the COM Jacobian) by central differences;
- kinetic and potential energy of the rigid platform + point carriages written out directly, and the
  equations of motion from Lagrange's equations with finite-difference derivatives of that Lagrangian.

Geometry and masses are the shipped defaults (config/platform.yaml): L = 0.7 m, home z = 0.45 m, joints right
above the rail origins at home (r0 = r1, f0 = f1), m = 150 kg, m_c = 5 kg, Ixx = Iyy = 9.40625, Izz = 18.75.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import simpson, solve_ivp
from scipy.spatial.transform import Rotation

from stewart_lm.mechanism import (
    MassModel,
    actuator_state_space,
    linearised_reduced_mass,
    reduced_mass_acceleration,
)
from stewart_lm.platform import Platform

M_LOAD, M_C, G, L_ARM, Z_HOME = 150.0, 5.0, 9.81, 0.7, 0.45
INERTIA = np.diag([9.40625, 9.40625, 18.75])
COM_OFFSET = (0.03, -0.02, 0.05)


# --------------------------------------------------------------------------------------------------------------
# fixtures and independent helpers


@pytest.fixture(scope="module")
def plat() -> Platform:
    return Platform.default()


def custom_platform(base: Platform, **mass_changes) -> Platform:
    """The shipped platform with some mass parameters changed (the geometry stays that of the yaml)."""
    params = base.params
    return Platform(dataclasses.replace(params, mass=dataclasses.replace(params.mass, **mass_changes)))


@pytest.fixture(scope="module")
def plat_com(plat) -> Platform:
    return custom_platform(plat, com_offset=COM_OFFSET)


def rot(pose) -> np.ndarray:
    return Rotation.from_euler("ZYX", [pose[5], pose[4], pose[3]]).as_matrix()


def ik(geom, pose) -> np.ndarray:
    """Independent IK: carriage c = P0 + dV u with |p + R P1 - c| = L, the root with dV < u.s."""
    s = np.asarray(pose[:3]) + geom.P1 @ rot(pose).T - geom.P0
    a = np.sum(s * geom.U, axis=1)
    return a - np.sqrt(geom.L**2 - (np.sum(s * s, axis=1) - a * a))


def fd_jacobian(f, q, eps=1e-6) -> np.ndarray:
    q = np.asarray(q, float)
    cols = []
    for k in range(q.size):
        e = np.zeros_like(q)
        e[k] = eps
        cols.append((np.asarray(f(q + e)) - np.asarray(f(q - e))) / (2.0 * eps))
    return np.stack(cols, axis=-1)


def omega_map(pose, eps=1e-6) -> np.ndarray:
    """E with omega = E d(phi, theta, psi)/dt, column k = vee(dR/dq_k R^T) by central differences."""
    R = rot(pose)
    E = np.empty((3, 3))
    for k in range(3):
        e = np.zeros(6)
        e[3 + k] = eps
        W = (rot(pose + e) - rot(pose - e)) / (2.0 * eps) @ R.T
        E[:, k] = [W[2, 1], W[0, 2], W[1, 0]]
    return E


def com_position(pose, com) -> np.ndarray:
    return np.asarray(pose[:3]) + rot(pose) @ np.asarray(com, float)


def potential(pose, m, com, g=G) -> float:
    """m g z_com (carriages on horizontal rails add a constant, taken as 0 here)."""
    return m * g * com_position(pose, com)[2]


def twist_from_rates(pose, qd) -> np.ndarray:
    return np.concatenate([qd[:3], omega_map(pose) @ qd[3:]])


def rates_from_twist(pose, twist) -> np.ndarray:
    return np.concatenate([twist[:3], np.linalg.solve(omega_map(pose), twist[3:])])


def kinetic_energy(geom, pose, qd, m, com, inertia, m_c) -> float:
    """Rigid platform (mass m, COM com in the platform frame, inertia at the COM) + six point carriages."""
    R = rot(pose)
    w = omega_map(pose) @ qd[3:]
    v_com = qd[:3] + np.cross(w, R @ np.asarray(com, float))
    dV_dot = fd_jacobian(lambda q: ik(geom, q), pose) @ qd
    return 0.5 * m * v_com @ v_com + 0.5 * w @ (R @ inertia @ R.T) @ w + 0.5 * m_c * dV_dot @ dV_dot


def random_poses(plat, n, seed) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    poses = []
    while len(poses) < n:
        q = np.concatenate([rng.uniform(-0.06, 0.06, 2), rng.uniform(0.38, 0.56, 1), rng.uniform(-0.12, 0.12, 3)])
        if not plat.workspace_violations(q):
            poses.append(q)
    return poses


def heave_pose(z) -> np.ndarray:
    return np.array([0.0, 0.0, z, 0.0, 0.0, 0.0])


def test_independent_ik_matches_package(plat):
    """Sanity of the independent helper the other tests lean on."""
    for q in random_poses(plat, 20, seed=1):
        np.testing.assert_allclose(ik(plat.geometry, q), plat.inverse_kinematics(q), rtol=0, atol=1e-13)
    # joints right above the rail origins at home: dV = -sqrt(L^2 - z^2)
    np.testing.assert_allclose(ik(plat.geometry, plat.home), -math.sqrt(L_ARM**2 - Z_HOME**2), atol=1e-15)


# --------------------------------------------------------------------------------------------------------------
# statics


def test_home_static_forces_pure_heave(plat):
    F = plat.static_forces(plat.home)
    expected = M_LOAD * G / 6.0 * math.sqrt(L_ARM**2 - Z_HOME**2) / Z_HOME
    assert expected == pytest.approx(292.2237, abs=1e-4)
    np.testing.assert_allclose(F, expected, rtol=1e-12)


@pytest.mark.parametrize("z", [0.25, 0.35, 0.45, 0.55, 0.65])
def test_static_forces_other_heave_heights(plat, z):
    F = plat.static_forces(heave_pose(z))
    np.testing.assert_allclose(F, M_LOAD * G / 6.0 * math.sqrt(L_ARM**2 - z**2) / z, rtol=1e-12)


def test_virtual_work_vertical_displacement(plat):
    """sum_j F_j d(dV_j)/dz = m g, the derivative by central differences of the independent IK."""
    geom = plat.geometry
    for q in random_poses(plat, 40, seed=2):
        F = plat.static_forces(q)
        eps = 1e-6
        e = np.zeros(6)
        e[2] = eps
        ddV_dz = (ik(geom, q + e) - ik(geom, q - e)) / (2 * eps)
        assert F @ ddV_dz == pytest.approx(M_LOAD * G, rel=1e-8)


@pytest.mark.parametrize("which", ["default", "com_offset"])
def test_virtual_work_all_coordinates(plat, plat_com, which):
    """F . d(dV)/dq_k = dU/dq_k, U = m g z_com, for all six pose coordinates (both by central differences)."""
    p = plat if which == "default" else plat_com
    com = (0.0, 0.0, 0.0) if which == "default" else COM_OFFSET
    geom = p.geometry
    for q in random_poses(p, 30, seed=3):
        F = p.static_forces(q)
        work = F @ fd_jacobian(lambda x: ik(geom, x), q)
        dU = fd_jacobian(lambda x: np.array([potential(x, M_LOAD, com)]), q)[0]
        np.testing.assert_allclose(work, dU, rtol=0, atol=1e-6)
    if which == "com_offset":
        # the offset moves the load: at home the tilt moments are -m g c_x (theta) and m g c_y (phi) ...
        F = p.static_forces(p.home)
        work = F @ fd_jacobian(lambda x: ik(geom, x), p.home)
        assert work[4] == pytest.approx(-M_LOAD * G * COM_OFFSET[0], rel=1e-7)
        assert work[3] == pytest.approx(M_LOAD * G * COM_OFFSET[1], rel=1e-7)
        # ... and with the COM moved along +x only, the actuators with joints at x > 0 carry more than
        # 292.22 N and pair (1, 2) at x < 0 less, the total (all heave rows are equal at home) unchanged
        px = custom_platform(plat, com_offset=(0.05, 0.0, 0.0))
        Fx = px.static_forces(px.home)
        F_home = plat.static_forces(plat.home)[0]
        side = geom.P1[:, 0] > 0
        assert Fx[side].min() > F_home + 20.0 and Fx[~side].max() < F_home - 20.0
        assert Fx.sum() == pytest.approx(6.0 * F_home, rel=1e-12)


# --------------------------------------------------------------------------------------------------------------
# masses


def test_mass_model_from_params_default_and_com(plat, plat_com):
    mm = plat.mechanism.mass
    assert mm.m == M_LOAD and mm.m_c == M_C and mm.B == 0.0
    np.testing.assert_array_equal(mm.com, 0.0)
    np.testing.assert_allclose(mm.inertia, INERTIA, rtol=1e-15)
    np.testing.assert_allclose(mm.g, [0.0, 0.0, -G])
    np.testing.assert_allclose(plat_com.mechanism.mass.com, COM_OFFSET)
    np.testing.assert_allclose(plat_com.mechanism.mass.inertia, INERTIA, rtol=1e-15)  # inertia is at the COM


def test_mass_model_arm_mass_lumping(plat):
    """An arm of mass m_a: half into its carriage, half into the platform joint P1_j (a point mass)."""
    m_arm = 4.0
    mm = custom_platform(plat, arm_mass=m_arm).mechanism.mass
    assert mm.m == pytest.approx(M_LOAD + 3.0 * m_arm)
    assert mm.m_c == pytest.approx(M_C + m_arm / 2.0)
    np.testing.assert_allclose(mm.com, 0.0, atol=1e-15)  # the six joints are symmetric about the centre
    P1 = plat.geometry.P1
    extra = sum(m_arm / 2.0 * (p @ p * np.eye(3) - np.outer(p, p)) for p in P1)
    np.testing.assert_allclose(mm.inertia, INERTIA + extra, rtol=1e-13, atol=1e-13)
    # with a COM offset too: the combined COM is the mass-weighted mean
    mm2 = custom_platform(plat, arm_mass=m_arm, com_offset=COM_OFFSET).mechanism.mass
    np.testing.assert_allclose(mm2.com, M_LOAD * np.array(COM_OFFSET) / (M_LOAD + 3 * m_arm), rtol=1e-13)


@pytest.mark.parametrize("z", [0.35, 0.45, 0.6])
def test_arm_mass_adds_3_m_arm_to_the_weight_carried(plat, z):
    m_arm = 4.0
    p = custom_platform(plat, arm_mass=m_arm)
    q = heave_pose(z)
    F = p.static_forces(q)
    heave = (ik(p.geometry, q + [0, 0, 1e-6, 0, 0, 0]) - ik(p.geometry, q - [0, 0, 1e-6, 0, 0, 0])) / 2e-6
    assert F @ heave == pytest.approx((M_LOAD + 3 * m_arm) * G, rel=1e-8)
    np.testing.assert_allclose(F, (M_LOAD + 3 * m_arm) * G / 6 * math.sqrt(L_ARM**2 - z**2) / z, rtol=1e-12)
    # heave-mode reduced mass: (m_c + m_a/2) + (m + 3 m_a)/6 (dV/z)^2
    Ma = p.reduced_mass(q)
    expected = M_C + m_arm / 2 + (M_LOAD + 3 * m_arm) / 6 * (L_ARM**2 - z**2) / z**2
    assert Ma.sum() / 6 == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("which", ["default", "com_offset"])
def test_reduced_mass_kinetic_energy_identity(plat, plat_com, which):
    """1/2 dV'^T M_a dV' = Mechanism.energy - potential = an independently computed kinetic energy."""
    p = plat if which == "default" else plat_com
    com = (0.0, 0.0, 0.0) if which == "default" else COM_OFFSET
    geom, mech = p.geometry, p.mechanism
    rng = np.random.default_rng(4)
    for q in random_poses(p, 25, seed=5):
        twist = rng.normal(size=6) * [0.3, 0.3, 0.3, 0.5, 0.5, 0.5]
        qd = rates_from_twist(q, twist)
        dV_dot = fd_jacobian(lambda x: ik(geom, x), q) @ qd  # independent of the package Jacobian
        np.testing.assert_allclose(dV_dot, p.jacobian(q) @ qd, rtol=0, atol=1e-9)
        Ma = p.reduced_mass(q)
        T_a = 0.5 * dV_dot @ Ma @ dV_dot
        T_pkg = mech.energy(q, twist) - mech.energy(q, np.zeros(6))
        T_ind = kinetic_energy(geom, q, qd, M_LOAD, com, INERTIA, M_C)
        assert T_a == pytest.approx(T_pkg, rel=1e-8)
        assert T_a == pytest.approx(T_ind, rel=1e-8)
        # the potential part of Mechanism.energy is m g z_com (+ a constant from the carriages, 0 for rails at z=0)
        assert mech.energy(q, np.zeros(6)) == pytest.approx(potential(q, M_LOAD, com), rel=1e-12)
        np.testing.assert_allclose(Ma, Ma.T, rtol=0, atol=1e-10 * np.abs(Ma).max())
        assert np.linalg.eigvalsh(Ma).min() > M_C * 0.999  # M_a = J^-T M_t J^-1 + m_c I >= m_c I


def test_reduced_mass_at_home_and_eq36(plat):
    Ma = plat.reduced_mass(plat.home)
    diag = np.diag(Ma)
    np.testing.assert_allclose(diag, diag[0], rtol=1e-12)  # all six equal by the 3-fold + mirror symmetry
    assert diag[0] == pytest.approx(37.2436, abs=1e-4)  # "others locked" mass of one actuator
    assert Ma.sum() / 6 == pytest.approx(40.4938, abs=1e-4)  # symmetric heave mode, per actuator
    # heave mode analytically: m_c + (m/6) (dz/d dV)^2, with dV = -sqrt(L^2 - z^2): (dz/d dV)^2 = (L^2 - z^2)/z^2
    assert Ma.sum() / 6 == pytest.approx(M_C + M_LOAD / 6 * (L_ARM**2 - Z_HOME**2) / Z_HOME**2, rel=1e-12)
    # others force-controlled (free): 1/(M_a^-1)_jj
    free = 1.0 / np.diag(np.linalg.inv(Ma))
    np.testing.assert_allclose(free, 32.0559, atol=1e-4)
    # Eq. 36 gives m_load/6 = 25 kg. The full model's diagonal at home is 37.24 kg, 12.24 kg (49 %) more:
    # 5 kg is the carriage, which the paper's m_load leaves out, and the platform part J^-T M_t J^-1 gives
    # 32.24 kg instead of 25 kg because of the arm geometry. In heave the lever (dz/d dV)^2 = (L^2 - z^2)/z^2
    # = 1.42 makes that part 35.49 kg, so the heave-mode value 40.49 kg is 62 % above 25 kg. With the other
    # five motors force-controlled (free), one actuator feels 32.06 kg (28 % above 25 kg).
    assert linearised_reduced_mass(M_LOAD) == 25.0
    assert diag[0] / linearised_reduced_mass(M_LOAD) == pytest.approx(1.4897, abs=1e-4)


@pytest.mark.parametrize("z", [0.3, 0.4, 0.5, 0.6])
def test_heave_reduced_mass_at_other_heights(plat, z):
    Ma = plat.reduced_mass(heave_pose(z))
    assert Ma.sum() / 6 == pytest.approx(M_C + M_LOAD / 6 * (L_ARM**2 - z**2) / z**2, rel=1e-12)
    np.testing.assert_allclose(np.diag(Ma), np.diag(Ma)[0], rtol=1e-12)


def test_diag_reduced_mass_is_the_mass_with_the_others_locked(plat_com):
    """Force to accelerate actuator j at a with the other five held (dV_k'' = 0) = M_a[j, j] a (at rest)."""
    p = plat_com
    geom = p.geometry
    for q in random_poses(p, 5, seed=6):
        Ma = p.reduced_mass(q)
        Jq = fd_jacobian(lambda x: ik(geom, x), q)
        F0 = p.static_forces(q)
        for j in (0, 3):
            a = np.zeros(6)
            a[j] = 0.7
            qdd = np.linalg.solve(Jq, a)  # at rest: dV'' = Jq q''
            twist_dot = np.concatenate([qdd[:3], omega_map(q) @ qdd[3:]])
            dF = p.mechanism.inverse_dynamics(q, np.zeros(6), twist_dot) - F0
            np.testing.assert_allclose(dF, Ma @ a, rtol=0, atol=1e-6)
            assert dF[j] == pytest.approx(Ma[j, j] * 0.7, rel=1e-7)


# --------------------------------------------------------------------------------------------------------------
# dynamics


def lagrange_twist_dot(p, pose, twist, F, m, com, inertia, m_c, B) -> np.ndarray:
    """Forward dynamics from Lagrange's equations in pose coordinates, every derivative by central differences:
    Mq q'' = Jq^T (F - B dV') - dU/dq - Mq' q' + 1/2 q'^T (dMq/dq) q'; then twist' = [x''; E a'' + E' a']."""
    geom = p.geometry

    def mass_matrix(q):
        Jd = fd_jacobian(lambda x: ik(geom, x), q, 1e-5)
        Jc = fd_jacobian(lambda x: com_position(x, com), q, 1e-5)
        Jw = np.hstack([np.zeros((3, 3)), omega_map(q, 1e-5)])
        R = rot(q)
        return m * Jc.T @ Jc + Jw.T @ (R @ inertia @ R.T) @ Jw + m_c * Jd.T @ Jd

    qd = rates_from_twist(pose, twist)
    h = 1e-4
    Mq = mass_matrix(pose)
    Mq_dot = (mass_matrix(pose + h * qd) - mass_matrix(pose - h * qd)) / (2 * h)
    dT_dq = np.empty(6)
    for k in range(6):
        e = np.zeros(6)
        e[k] = h
        dT_dq[k] = 0.5 * qd @ ((mass_matrix(pose + e) - mass_matrix(pose - e)) / (2 * h)) @ qd
    dU_dq = fd_jacobian(lambda x: np.array([potential(x, m, com)]), pose)[0]
    Jq = fd_jacobian(lambda x: ik(geom, x), pose)
    Q = Jq.T @ (F - B * (Jq @ qd))
    qdd = np.linalg.solve(Mq, Q - dU_dq - Mq_dot @ qd + dT_dq)
    E_dot = (omega_map(pose + h * qd) - omega_map(pose - h * qd)) / (2 * h)
    return np.concatenate([qdd[:3], omega_map(pose) @ qdd[3:] + E_dot @ qd[3:]])


@pytest.mark.parametrize("which", ["default", "com_offset_friction"])
def test_forward_dynamics_matches_lagrange(plat, which):
    """The package's closed-chain twist' against Lagrange's equations of an independently written Lagrangian."""
    B = 0.0 if which == "default" else 150.0
    com = (0.0, 0.0, 0.0) if which == "default" else COM_OFFSET
    p = plat if which == "default" else custom_platform(plat, com_offset=COM_OFFSET, viscous_friction=B)
    rng = np.random.default_rng(7)
    for q in random_poses(p, 6, seed=8):
        twist = rng.normal(size=6) * [0.4, 0.4, 0.4, 0.8, 0.8, 0.8]
        F = p.static_forces(q) + rng.normal(size=6) * 100.0
        pose_dot, twist_dot = p.mechanism.derivative(q, twist, F)
        expected = lagrange_twist_dot(p, q, twist, F, M_LOAD, com, INERTIA, M_C, B)
        # measured agreement 5e-9 .. 2.6e-7 of max |twist'| (the finite differences of the Lagrangian limit it)
        np.testing.assert_allclose(twist_dot, expected, rtol=0, atol=5e-6 * np.abs(expected).max())
        np.testing.assert_allclose(pose_dot, rates_from_twist(q, twist), rtol=0, atol=1e-9)


def test_inverse_dynamics_inverts_forward_dynamics(plat):
    p = custom_platform(plat, com_offset=COM_OFFSET, viscous_friction=80.0, arm_mass=2.0)
    rng = np.random.default_rng(9)
    for q in random_poses(p, 25, seed=10):
        twist = rng.normal(size=6) * [0.4, 0.4, 0.4, 0.8, 0.8, 0.8]
        twist_dot = rng.normal(size=6) * [3.0, 3.0, 3.0, 6.0, 6.0, 6.0]
        F = p.mechanism.inverse_dynamics(q, twist, twist_dot)
        _, back = p.mechanism.derivative(q, twist, F)
        np.testing.assert_allclose(back, twist_dot, rtol=0, atol=1e-9 * np.abs(twist_dot).max())  # measured 5e-15
        # the static forces (inverse dynamics at rest) hold the platform: no acceleration
        _, at_rest = p.mechanism.derivative(q, np.zeros(6), p.static_forces(q))
        np.testing.assert_allclose(at_rest, 0.0, atol=1e-10)


TWIST0 = np.array([0.05, -0.03, 0.1, 0.3, -0.2, 0.4])  # [m/s, rad/s]: translation and rotation about all axes


def _energies(p, res):
    return np.array([p.mechanism.energy(q, t) for q, t in zip(res.pose, res.twist, strict=True)])


@pytest.mark.parametrize("which", ["default", "com_offset"])
def test_energy_conserved_in_free_fall(plat, plat_com, which):
    """F = 0, B = 0: the platform falls from home (spinning); RK4 at dt = 1e-4 over 0.2 s.

    Measured: max |E(t) - E(0)| = 1.8e-12 J (default) and 1.3e-12 J (COM offset) against |E(0)| = 666 J / 740 J
    (relative 2.7e-15 / 1.7e-15), while about 232 J of potential energy (a 0.158 m drop) turns into kinetic
    energy; asserted: drift < 1e-11 of |E(0)| and < 1e-10 of the energy converted.
    """
    p = plat if which == "default" else plat_com
    com = (0.0, 0.0, 0.0) if which == "default" else COM_OFFSET
    res = p.simulate_mechanism(lambda t, dV, dVd: np.zeros(6), 0.2, p.home, dt=1e-4, twist0=TWIST0)
    E = _energies(p, res)
    drop = res.pose[0, 2] - res.pose[-1, 2]
    assert drop > 0.1  # it really fell (and rotated)
    assert np.ptp(res.pose[:, 3:], axis=0).min() > 0.01
    converted = M_LOAD * G * drop
    drift = np.abs(E - E[0]).max()
    assert drift / abs(E[0]) < 1e-11
    assert drift / converted < 1e-10
    # the energy the package reports is the independently computed one along the way
    for k in (0, 700, 1400, 2000):
        q, t = res.pose[k], res.twist[k]
        E_ind = kinetic_energy(p.geometry, q, rates_from_twist(q, t), M_LOAD, com, INERTIA, M_C) + potential(
            q, M_LOAD, com)
        assert E[k] == pytest.approx(E_ind, rel=1e-8)
    # the reported carriage speeds are the time derivative of the carriage positions
    np.testing.assert_allclose(np.gradient(res.dV, 1e-4, axis=0)[1:-1], res.dV_dot[1:-1], rtol=0, atol=1e-6)


@pytest.mark.parametrize("forces", ["zero", "constant"])
def test_energy_balance_with_friction(plat, forces):
    """B = 150 N s/m: E(0) - E(T) = integral of B |dV'|^2 dt (- the motor work sum F_j Delta dV_j if F != 0).

    The integral is Simpson's rule on the dt = 1e-4 samples. Measured: dissipated 46.89 J (F = 0) and 7.65 J
    (constant F, motor work -27.94 J); the balance closes to 7e-15 and 7e-14 relative; asserted 1e-9.
    """
    B = 150.0
    p = custom_platform(plat, viscous_friction=B)
    F = np.zeros(6) if forces == "zero" else 0.7 * p.static_forces(p.home) * [1.0, 0.9, 1.1, 1.0, 0.8, 1.05]
    res = p.simulate_mechanism(lambda t, dV, dVd: F, 0.2, p.home, dt=1e-4, twist0=TWIST0)
    E = _energies(p, res)
    dissipated = simpson(B * np.sum(res.dV_dot**2, axis=1), x=res.t)
    motor_work = F @ (res.dV[-1] - res.dV[0])
    assert dissipated > 5.0
    if forces == "zero":
        assert np.all(np.diff(E) < 0.0)  # friction only ever removes energy
    assert E[0] - E[-1] + motor_work == pytest.approx(dissipated, rel=1e-9)
    # the balance holds along the way, not just at the end
    k = 1000
    dis_k = simpson(B * np.sum(res.dV_dot[: k + 1] ** 2, axis=1), x=res.t[: k + 1])
    assert E[0] - E[k] + F @ (res.dV[k] - res.dV[0]) == pytest.approx(dis_k, rel=1e-9)


# --------------------------------------------------------------------------------------------------------------
# eq. 34: the 1-DOF reduced-mass model recovered from the full model in pure heave


def _heave_force_schedule(F0):
    """Piecewise-constant equal force on all six motors: (t_start, t_end, F) aligned with dt = 1e-4."""
    return [(0.0, 0.06, 1.6 * F0), (0.06, 0.14, 0.55 * F0), (0.14, 0.2, 1.1 * F0)]


def _heave_ode(plat, schedule, dV0, with_dm=True):
    L = plat.geometry.L

    def pose_of(dV):
        return heave_pose(math.sqrt(L * L - dV * dV))  # dV = -sqrt(L^2 - z^2) in heave

    def m_red(dV):
        return plat.reduced_mass(pose_of(dV)).sum() / 6.0

    def rhs(t, y, F):
        dV, v = y
        h = 1e-6
        dm = (m_red(dV + h) - m_red(dV - h)) / (2 * h) if with_dm else 0.0
        F_load = plat.static_forces(pose_of(dV))[0]
        return [v, reduced_mass_acceleration(m_red(dV), dm, v, F, F_load, plat.mechanism.mass.B)]

    ts, ys = [], []
    y = [dV0, 0.0]
    for t0, t1, F in schedule:
        t_eval = np.round(np.arange(t0, t1 + 1e-12, 1e-4), 10)
        sol = solve_ivp(rhs, (t0, t1), y, method="DOP853", t_eval=t_eval, args=(F,), rtol=1e-12, atol=1e-14)
        assert sol.success
        ts.append(sol.t[:-1])
        ys.append(sol.y[:, :-1])
        y = sol.y[:, -1]
    ts.append([schedule[-1][1]])
    ys.append(np.asarray(y)[:, None])
    return np.concatenate(ts), np.concatenate(ys, axis=1)


@pytest.fixture(scope="module")
def heave_run(plat):
    F0 = plat.static_forces(plat.home)[0]
    schedule = _heave_force_schedule(F0)

    def forces(t, dV, dVd):
        for _t0, t1, F in schedule:
            if t < t1 - 1e-9:
                return np.full(6, F)
        return np.full(6, schedule[-1][2])

    res = plat.simulate_mechanism(forces, 0.2, plat.home, dt=1e-4)
    return schedule, res


def test_equal_forces_keep_pure_heave(heave_run):
    _, res = heave_run
    np.testing.assert_allclose(res.pose[:, [0, 1, 3, 4, 5]], 0.0, atol=1e-12)
    np.testing.assert_allclose(res.dV - res.dV[:, :1], 0.0, atol=1e-13)
    assert np.ptp(res.pose[:, 2]) > 0.02  # it really moved (z from 0.45 m up to 0.479 m and back)
    assert np.abs(res.dV_dot).max() > 0.2  # 0.276 m/s


def test_eq34_matches_full_model_in_heave(plat, heave_run):
    """dV(t) of the closed chain vs eq. 34 integrated with scipy, m_red(dV) = 1^T M_a 1 / 6 at the heave pose.

    Measured: max |dV_full - dV_eq34| = 7.4e-13 m over 0.2 s (velocity 6.7e-12 m/s) while m_red runs from
    40.49 kg (home) to 33.40 kg (z = 0.479 m); asserted 1e-9 m and 1e-8 m/s. Without the
    1/2 dm_red/d dV dV'^2 term the ODE misses by 2.1e-3 m, so the test does see that term.
    """
    schedule, res = heave_run
    t, y = _heave_ode(plat, schedule, res.dV[0, 0])
    np.testing.assert_allclose(t, res.t, atol=1e-12)
    err = np.abs(y[0] - res.dV[:, 0]).max()
    assert err < 1e-9
    assert np.abs(y[1] - res.dV_dot[:, 0]).max() < 1e-8
    _, y_no_dm = _heave_ode(plat, schedule, res.dV[0, 0], with_dm=False)
    assert np.abs(y_no_dm[0] - res.dV[:, 0]).max() > 1000 * max(err, 1e-9)


# --------------------------------------------------------------------------------------------------------------
# eq. 37: the linearised actuator model against the full model in small signal


def test_small_force_step_initial_acceleration(plat_com):
    """From static equilibrium a force step dF on one motor: dV'' = M_a^-1 dF (all six), the actuator's own
    acceleration dF (M_a^-1)_jj; eq. 37's mechanical row reproduces it with m_red = 1/(M_a^-1)_jj."""
    p = plat_com
    geom, motor = p.geometry, p.params.motor
    for q in [p.home] + random_poses(p, 4, seed=11):
        Ma = p.reduced_mass(q)
        F0 = p.static_forces(q)
        Jq = fd_jacobian(lambda x: ik(geom, x), q)
        for j in (0, 4):
            dF = np.zeros(6)
            dF[j] = 2.0
            _, twist_dot = p.mechanism.derivative(q, np.zeros(6), F0 + dF)
            # at rest: dV'' = Jq q'', q'' from twist' (x'' = v', a'' = E^-1 w' since E' a' = 0)
            dV_ddot = Jq @ rates_from_twist(q, twist_dot)
            np.testing.assert_allclose(dV_ddot, np.linalg.solve(Ma, dF), rtol=0, atol=1e-9)
            m_free = 1.0 / np.linalg.inv(Ma)[j, j]
            # eq. 37 with i_q = F/K_F and the load input g = F_load / m_red
            A, B_in = actuator_state_space(motor, m_free, 0.0)
            x = np.array([(F0[j] + dF[j]) / motor.K_F, 0.0, 0.0])
            x_dot = A @ x + B_in @ np.array([0.0, F0[j] / m_free])
            assert x_dot[1] == pytest.approx(dV_ddot[j], rel=1e-9)
            # the "others locked" diag(M_a) is the wrong mass here: it predicts a smaller acceleration
            assert dF[j] / Ma[j, j] < 0.95 * dV_ddot[j]


def test_small_force_step_simulated(plat):
    """The same in time: 5 ms of the full model after a 2 N step on motor 1 follows dV = 1/2 (M_a^-1 dF) t^2."""
    q = plat.home
    Ma = plat.reduced_mass(q)
    F0 = plat.static_forces(q)
    dF = np.array([2.0, 0, 0, 0, 0, 0])
    res = plat.simulate_mechanism(lambda t, dV, dVd: F0 + dF, 0.005, q, dt=1e-4)
    expected = 0.5 * np.linalg.solve(Ma, dF)[None, :] * res.t[:, None] ** 2
    # measured: 5.9e-5 of the largest displacement (0.78 um); asserted 1e-3
    np.testing.assert_allclose(res.dV - res.dV[0], expected, rtol=0, atol=1e-3 * np.abs(expected).max())
    # at home the step accelerates actuator 1 as a mass of 32.06 kg (eq. 36: 25 kg, diag(M_a): 37.24 kg)
    assert dF[0] / np.linalg.solve(Ma, dF)[0] == pytest.approx(32.0559, abs=1e-4)


def test_linearised_eq37_matrices(plat):
    motor = plat.params.motor
    m_red = 37.0
    A, B_in = actuator_state_space(motor, m_red, 20.0)
    expected_A = [[-motor.R_s / motor.L_s, -2 / 3 * motor.K_F / motor.L_s, 0], [motor.K_F / m_red, -20 / m_red, 0],
                  [0, 1, 0]]
    np.testing.assert_allclose(A, expected_A, rtol=1e-15)
    np.testing.assert_allclose(B_in, [[1 / motor.L_s, 0], [0, -1], [0, 0]], rtol=1e-15)
    # a vertical actuator of eq. 34 (g as load input) at rest with F = m_red g has no acceleration
    x = np.array([m_red * G / motor.K_F, 0.0, 0.1])
    assert (A @ x + B_in @ [motor.R_s * x[0], G])[1] == pytest.approx(0.0, abs=1e-12)
    # eq. 34 at rest, without velocity: m_red dV'' = F - F_load
    assert reduced_mass_acceleration(40.0, 3.0, 0.0, 300.0, 292.0, 10.0) == pytest.approx(8.0 / 40.0)
    assert reduced_mass_acceleration(40.0, 3.0, 2.0, 300.0, 292.0, 10.0) == pytest.approx((8.0 - 20 - 6) / 40)


def test_mass_model_is_used_by_mechanism(plat):
    """MassModel.from_params feeds the Mechanism: a heavier platform needs proportionally more static force."""
    heavy = custom_platform(plat, platform_mass=300.0)
    assert isinstance(heavy.mechanism.mass, MassModel)
    np.testing.assert_allclose(heavy.static_forces(plat.home), 2 * plat.static_forces(plat.home), rtol=1e-12)
