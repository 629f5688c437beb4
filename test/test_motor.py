"""Tests of the linear PMSM model (paper Section III, eq. 14-33), its current loop and eq. 37.

Every check compares the package against an independent result: a transform identity, a brute-force
simulation of the abc model with scipy, scipy.linalg.expm, numerical quadrature, a hand-derived
characteristic polynomial, or a separately written discrete model of the current loop.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.linalg import expm

from stewart_lm.control import current_step, pi_step, tune_current_loop
from stewart_lm.drive import I_Q, U_D, U_Q, WINDING, drive_cycle, initial_drive_state, voltage_period
from stewart_lm.jit import fields, replaced
from stewart_lm.mechanism import actuator_state_space, linearised_reduced_mass, reduced_mass_acceleration
from stewart_lm.motor import (
    abc_current_derivative,
    abc_force,
    clarke,
    dq_current_derivative,
    dq_zoh_step,
    electrical_power,
    electrical_speed,
    force,
    force_from_torque,
    inverse_clarke,
    inverse_park,
    iq_derivative_id0,
    park,
    pm_flux,
    pole_radius,
    rotary_torque,
)
from stewart_lm.params import MotorParams
from stewart_lm.platform import Platform

MOTOR = MotorParams()
R_S, L_S, K_F, TAU = MOTOR.R_s, MOTOR.L_s, MOTOR.K_F, MOTOR.pole_pitch
PSI_M = MOTOR.psi_M
T_C = 1.0 / 16000.0  # default current-loop period, 62.5 us
SHIFT = np.array([0.0, 2.0 * math.pi / 3.0, -2.0 * math.pi / 3.0])  # phase a, b (lags 120 deg), c


@pytest.fixture(scope="module")
def cg():
    return Platform.default().current_loop


def omega(v: float) -> float:
    """Eq. 27, written out independently of the package."""
    return math.pi / TAU * v


# ---------------------------------------------------------------------------------------------------------
# Parameters and eq. 14, 26-28, 31
# ---------------------------------------------------------------------------------------------------------


def test_default_motor_parameters_and_derived_values():
    assert (R_S, L_S, K_F, TAU) == (5.7, 0.040, 145.5, 0.024)
    # K_F = 3/2 (pi / tau) psi_M (eq. 31) -> psi_M = 2 K_F tau / (3 pi) = 0.741025 Wb
    assert PSI_M == pytest.approx(0.7410254149, rel=1e-9)
    assert 1.5 * math.pi / TAU * PSI_M == pytest.approx(K_F, rel=1e-14)
    assert MOTOR.u_max == pytest.approx(600.0 / math.sqrt(3.0), rel=1e-14)  # 346.41 V
    assert electrical_speed(1.7, TAU) == pytest.approx(omega(1.7), rel=1e-15)


@pytest.mark.parametrize("p", [1, 2, 3, 4, 7, 12])
def test_pole_radius_eq14(p):
    r = pole_radius(TAU, p)
    assert 2.0 * math.pi * r == pytest.approx(2.0 * p * TAU, rel=1e-14)  # 2 pi r = 2 p tau


@pytest.mark.parametrize("p", [1, 2, 3, 4, 7, 12])
@pytest.mark.parametrize("i_q", [-3.5, 0.25, 2.0, 15.0])
def test_rotary_torque_eq26_unrolled_by_eq28_gives_eq31(p, i_q):
    M = rotary_torque(PSI_M, p, i_q)
    assert M == pytest.approx(1.5 * PSI_M * p * i_q, rel=1e-14)  # eq. 26
    F = force_from_torque(M, TAU, p)  # eq. 28 with r from eq. 14
    assert F == pytest.approx(K_F * i_q, rel=1e-12)  # eq. 31: independent of p
    assert force(i_q, K_F) == pytest.approx(K_F * i_q, rel=1e-15)  # eq. 33


# ---------------------------------------------------------------------------------------------------------
# Clarke / Park (eq. 15-16), phase order, PM flux
# ---------------------------------------------------------------------------------------------------------


def test_clarke_matches_eq15_matrix():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(50, 3))
    C = 2.0 / 3.0 * np.array([[1.0, -0.5, -0.5], [0.0, math.sqrt(3.0) / 2.0, -math.sqrt(3.0) / 2.0]])
    np.testing.assert_allclose(clarke(x), x @ C.T, rtol=0, atol=1e-14)


def test_clarke_inverse_clarke_identities():
    rng = np.random.default_rng(2)
    ab = rng.normal(size=(200, 2)) * 10.0
    np.testing.assert_allclose(clarke(inverse_clarke(ab)), ab, rtol=0, atol=1e-12)
    abc = rng.normal(size=(200, 3)) * 10.0
    abc -= abc.mean(axis=1, keepdims=True)  # zero-sequence-free, as a star winding without neutral carries
    np.testing.assert_allclose(inverse_clarke(clarke(abc)), abc, rtol=0, atol=1e-12)
    np.testing.assert_allclose(inverse_clarke(ab).sum(axis=1), 0.0, atol=1e-12)
    # a zero-sequence component is dropped by eq. 15 (what the inverse cannot restore)
    np.testing.assert_allclose(clarke(np.ones((1, 3)) * 4.2), 0.0, atol=1e-14)


def test_park_inverse_park_identities():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(200, 2)) * 10.0
    th = rng.uniform(-20.0, 20.0, size=200)
    np.testing.assert_allclose(inverse_park(park(x, th), th), x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(park(inverse_park(x, th), th), x, rtol=0, atol=1e-12)
    # rotation: norm kept, and Park at theta = 0 is the identity
    np.testing.assert_allclose(np.linalg.norm(park(x, th), axis=1), np.linalg.norm(x, axis=1), rtol=1e-13)
    np.testing.assert_allclose(park(x, 0.0), x, atol=1e-15)
    # scalar angle, matrix of eq. 16 written out
    t = 0.7
    P = np.array([[math.cos(t), math.sin(t)], [-math.sin(t), math.cos(t)]])
    np.testing.assert_allclose(park(x, t), x @ P.T, atol=1e-13)


@pytest.mark.parametrize("th", [0.0, 0.3, 1.0, 2.5, -1.7, 4.0, 11.0])
@pytest.mark.parametrize("I", [1.0, 2.5, 15.0])
def test_balanced_set_is_amplitude_invariant(th, I):
    i_abc = I * np.cos(th - SHIFT)  # i_b = I cos(th - 2 pi/3), i_c = I cos(th + 2 pi/3)
    i_dq = park(clarke(i_abc), th)
    np.testing.assert_allclose(i_dq, [I, 0.0], rtol=0, atol=1e-12 * I)
    # a phase lead phi puts I cos(phi) on d and I sin(phi) on q
    phi = 0.9
    i_dq = park(clarke(I * np.cos(th + phi - SHIFT)), th)
    np.testing.assert_allclose(i_dq, [I * math.cos(phi), I * math.sin(phi)], atol=1e-12 * I)


def test_pm_flux_is_constant_on_d_axis():
    th = np.linspace(-3.0 * math.pi, 5.0 * math.pi, 401)
    psi = pm_flux(th, PSI_M)
    assert psi.shape == (401, 3)
    np.testing.assert_allclose(psi, PSI_M * np.cos(th[:, None] - SHIFT[None, :]), atol=1e-15)
    psi_dq = park(clarke(psi), th)
    np.testing.assert_allclose(psi_dq[:, 0], PSI_M, rtol=0, atol=1e-13)
    np.testing.assert_allclose(psi_dq[:, 1], 0.0, rtol=0, atol=1e-13)


def test_paper_printed_phase_order_is_negative_sequence():
    """The module docstring's claim: eq. 21-22 as printed (b at +2 pi/3, c at -2 pi/3) would give a psi_d
    pulsating at 2 theta_e through eq. 15-16, not the constant psi_M of eq. 23-24."""
    th = np.linspace(0.0, 2.0 * math.pi, 91)
    printed = PSI_M * np.cos(th[:, None] + SHIFT[None, :])
    psi_dq = park(clarke(printed), th)
    np.testing.assert_allclose(psi_dq[:, 0], PSI_M * np.cos(2.0 * th), atol=1e-13)
    np.testing.assert_allclose(psi_dq[:, 1], -PSI_M * np.sin(2.0 * th), atol=1e-13)


# ---------------------------------------------------------------------------------------------------------
# dq model (eq. 23-24 / 29-30) against the abc model (eq. 17-22)
# ---------------------------------------------------------------------------------------------------------


def _u_abc(u_dq, th):
    return inverse_clarke(inverse_park(np.asarray(u_dq, float), th))


@pytest.mark.parametrize("v", [0.0, 0.4, 1.2, -2.0])
def test_dq_model_matches_abc_model(v):
    u_dq = (-25.0, 150.0)
    x0 = 0.013
    i_dq0 = np.array([0.5, -1.0])
    w = omega(v)
    t_end = 5e-3
    n = 80
    t_eval = np.arange(n + 1) * (t_end / n)  # every 62.5 us

    def theta(t):
        return math.pi * (x0 + v * t) / TAU  # theta_e = pi x / tau

    def rhs_abc(t, i):
        th = theta(t)
        return abc_current_derivative(i, _u_abc(u_dq, th), th, w, R_S, L_S, PSI_M)

    i_abc0 = inverse_clarke(inverse_park(i_dq0, theta(0.0)))
    sol_abc = solve_ivp(rhs_abc, (0.0, t_end), i_abc0, method="DOP853", t_eval=t_eval, rtol=1e-10, atol=1e-12)
    assert sol_abc.success
    i_abc = sol_abc.y.T
    th = np.array([theta(t) for t in t_eval])
    dq_from_abc = park(clarke(i_abc), th)
    np.testing.assert_allclose(i_abc.sum(axis=1), 0.0, atol=1e-9)  # no zero sequence builds up

    def rhs_dq(t, i):
        return dq_current_derivative(i[0], i[1], u_dq[0], u_dq[1], w, R_S, L_S, PSI_M)

    sol_dq = solve_ivp(rhs_dq, (0.0, t_end), i_dq0, method="DOP853", t_eval=t_eval, rtol=1e-10, atol=1e-12)
    assert sol_dq.success
    err_ivp = np.max(np.abs(sol_dq.y.T - dq_from_abc))

    zoh = [i_dq0]
    i_d, i_q = i_dq0
    for _ in range(n):
        i_d, i_q, _ = dq_zoh_step(i_d, i_q, u_dq[0], u_dq[1], w, T_C, R_S, L_S, PSI_M)
        zoh.append((i_d, i_q))
    err_zoh = np.max(np.abs(np.array(zoh) - dq_from_abc))

    # the trajectory moves well away from the start, so the comparison means something
    assert np.max(np.abs(dq_from_abc - i_dq0)) > 1.0
    assert err_ivp < 1e-6, f"dq (solve_ivp) vs abc: max |delta i| = {err_ivp:.3e} A"
    assert err_zoh < 1e-6, f"dq_zoh_step vs abc: max |delta i| = {err_zoh:.3e} A"

    # thrust from the abc co-energy equals K_F i_q (eq. 31) at every instant
    F_abc = np.array([abc_force(i, t, PSI_M, TAU) for i, t in zip(i_abc, th, strict=True)])
    np.testing.assert_allclose(F_abc, K_F * dq_from_abc[:, 1], rtol=0, atol=1e-9 * K_F)


def test_abc_force_equals_kf_iq_on_random_states():
    rng = np.random.default_rng(4)
    for _ in range(50):
        i_dq = rng.normal(size=2) * 5.0
        th = rng.uniform(-10.0, 10.0)
        i_abc = inverse_clarke(inverse_park(i_dq, th))
        assert abc_force(i_abc, th, PSI_M, TAU) == pytest.approx(K_F * i_dq[1], rel=1e-12, abs=1e-10)


def test_eq32_equals_eq30_with_id0():
    rng = np.random.default_rng(5)
    for _ in range(100):
        i_q, u_q, u_d = rng.normal() * 5.0, rng.normal() * 200.0, rng.normal() * 50.0
        v = rng.uniform(-3.0, 3.0)
        w = electrical_speed(v, TAU)
        _, diq = dq_current_derivative(0.0, i_q, u_d, u_q, w, R_S, L_S, PSI_M)
        ref = iq_derivative_id0(i_q, u_q, v, R_S, L_S, K_F)
        assert ref == pytest.approx(diq, rel=1e-12, abs=1e-9)
        # and eq. 32 written out by hand
        assert ref == pytest.approx(-R_S / L_S * i_q + u_q / L_S - 2.0 / 3.0 * K_F / L_S * v, rel=1e-13, abs=1e-9)


def test_dq_derivative_matches_eq29_eq30_written_out():
    i_d, i_q, u_d, u_q, v = 0.7, -2.1, 33.0, -120.0, 1.3
    w = omega(v)
    did, diq = dq_current_derivative(i_d, i_q, u_d, u_q, w, R_S, L_S, PSI_M)
    # residuals of eq. 29-30
    assert u_d - (R_S * i_d + L_S * did - L_S * math.pi / TAU * v * i_q) == pytest.approx(0.0, abs=1e-10)
    assert u_q - (R_S * i_q + L_S * diq + L_S * math.pi / TAU * v * i_d + PSI_M * math.pi / TAU * v) == (
        pytest.approx(0.0, abs=1e-10))


# ---------------------------------------------------------------------------------------------------------
# Power balance (eq. 25)
# ---------------------------------------------------------------------------------------------------------


def test_energy_balance_eq25():
    def u(t):
        return 30.0 * math.sin(2.0 * math.pi * 150.0 * t), 200.0 + 80.0 * math.cos(2.0 * math.pi * 90.0 * t)

    def vel(t):
        return 0.3 + 1.5 * math.sin(2.0 * math.pi * 20.0 * t)

    def rhs(t, y):
        i_d, i_q = y[0], y[1]
        u_d, u_q = u(t)
        v = vel(t)
        did, diq = dq_current_derivative(i_d, i_q, u_d, u_q, electrical_speed(v, TAU), R_S, L_S, PSI_M)
        p_el = float(electrical_power(u_d, u_q, i_d, i_q))
        p_mech = force(i_q, K_F) * v
        p_cu = 1.5 * R_S * (i_d * i_d + i_q * i_q)
        return [did, diq, p_el, p_mech, p_cu]

    i0 = [0.3, -0.2]
    sol = solve_ivp(rhs, (0.0, 0.03), [*i0, 0.0, 0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12)
    assert sol.success
    i_d, i_q, E_el, E_mech, E_cu = sol.y[:, -1]
    dW = 0.75 * L_S * (i_d**2 + i_q**2 - i0[0] ** 2 - i0[1] ** 2)
    # every term is substantial, so a wrong factor in any of them shows
    assert abs(E_mech) > 1.0 and E_cu > 1.0 and abs(dW) > 0.1 and abs(E_el) > 1.0
    residual = E_el - (E_mech + E_cu + dW)
    assert abs(residual) < 1e-8 * (abs(E_el) + abs(E_mech) + E_cu), (
        f"E_el={E_el:.9g} E_mech={E_mech:.9g} E_cu={E_cu:.9g} dW={dW:.9g} residual={residual:.3e} J")
    # the power with the paper's rms convention: 3/2 (u_d i_d + u_q i_q) = 3 Re{U I*} with rms phasors
    assert float(electrical_power(3.0, 4.0, 2.0, -1.0)) == pytest.approx(1.5 * (3.0 * 2.0 - 4.0), rel=1e-15)


# ---------------------------------------------------------------------------------------------------------
# dq_zoh_step: exact solution of eq. 29-30 over one period
# ---------------------------------------------------------------------------------------------------------


def _augmented(u_d, u_q, w):
    """z = [i_d, i_q, integral of i_q, 1]: z' = M z."""
    a = R_S / L_S
    M = np.zeros((4, 4))
    M[0, 0], M[0, 1], M[0, 3] = -a, w, u_d / L_S
    M[1, 0], M[1, 1], M[1, 3] = -w, -a, (u_q - PSI_M * w) / L_S
    M[2, 1] = 1.0
    return M


@pytest.mark.parametrize("v", [0.0, 1e-6, 0.05, 0.5, -1.3, 3.0, 10.0])
@pytest.mark.parametrize("h", [T_C, 2.5e-4, 5e-3])
def test_dq_zoh_step_against_expm_and_quadrature(v, h):
    w = omega(v)
    i_d0, i_q0, u_d, u_q = 1.3, -4.0, -40.0, 180.0
    M = _augmented(u_d, u_q, w)
    z = expm(M * h) @ np.array([i_d0, i_q0, 0.0, 1.0])
    i_d, i_q, mean_q = dq_zoh_step(i_d0, i_q0, u_d, u_q, w, h, R_S, L_S, PSI_M)
    assert i_d == pytest.approx(z[0], rel=1e-10, abs=1e-11)
    assert i_q == pytest.approx(z[1], rel=1e-10, abs=1e-11)
    assert mean_q == pytest.approx(z[2] / h, rel=1e-9, abs=1e-10)

    def iq_at(t):
        return (expm(M * t) @ np.array([i_d0, i_q0, 0.0, 1.0]))[1]

    integral, _ = quad(iq_at, 0.0, h, epsabs=1e-14, epsrel=1e-12, limit=200)
    assert mean_q == pytest.approx(integral / h, rel=1e-8, abs=1e-9)
    # the state moved (the test is not trivially satisfied by i(h) = i(0))
    assert abs(i_q - i_q0) > 1e-2


def test_dq_zoh_step_fixed_point_is_steady_state():
    v = 1.1
    w = omega(v)
    # steady state of eq. 29-30 solved by hand: u = Z i + [0, psi_M w], Z = [[R, -L w], [L w, R]]
    i_ss = np.array([-0.8, 3.0])
    u_d = R_S * i_ss[0] - L_S * w * i_ss[1]
    u_q = R_S * i_ss[1] + L_S * w * i_ss[0] + PSI_M * w
    i_d, i_q, mean_q = dq_zoh_step(i_ss[0], i_ss[1], u_d, u_q, w, T_C, R_S, L_S, PSI_M)
    np.testing.assert_allclose([i_d, i_q, mean_q], [i_ss[0], i_ss[1], i_ss[1]], atol=1e-11)


# ---------------------------------------------------------------------------------------------------------
# Eq. 37
# ---------------------------------------------------------------------------------------------------------


def test_eq37_rows_match_eq32_and_eq34():
    m_red = linearised_reduced_mass(150.0)
    assert m_red == pytest.approx(25.0)  # eq. 36 for the Table I load
    A, B_in = actuator_state_space(MOTOR, m_red, 3.0)
    assert A.shape == (3, 3) and B_in.shape == (3, 2)
    rng = np.random.default_rng(6)
    for _ in range(30):
        i_q, v, dV = rng.normal() * 5.0, rng.normal(), rng.normal() * 0.1
        u_q, g = rng.normal() * 200.0, 9.81 * rng.uniform(-1.0, 1.0)
        xdot = A @ np.array([i_q, v, dV]) + B_in @ np.array([u_q, g])
        assert xdot[0] == pytest.approx(iq_derivative_id0(i_q, u_q, v, R_S, L_S, K_F), rel=1e-12, abs=1e-9)
        assert xdot[1] == pytest.approx(
            reduced_mass_acceleration(m_red, 0.0, v, K_F * i_q, m_red * g, 3.0), rel=1e-12, abs=1e-9)
        assert xdot[2] == pytest.approx(v, rel=1e-15)


@pytest.mark.parametrize(
    ("B", "re", "im"),
    [
        # det(lambda I - A) = lambda [(lambda + R/L)(lambda + B/m) + 2 K_F^2 / (3 L m)]
        # B = 0:  lambda^2 + 142.5 lambda + 14113.5 -> -71.25 +- j sqrt(14113.5 - 71.25^2) = -71.25 +- 95.06281j
        (0.0, -71.25, 95.06280818490478),
        # B = 50: lambda^2 + 144.5 lambda + 14398.5 -> -72.25 +- 95.80416j
        (50.0, -72.25, 95.80416222690954),
    ],
)
def test_eq37_eigenvalues(B, re, im):
    A, _ = actuator_state_space(MOTOR, 25.0, B)
    eig = np.linalg.eigvals(A)
    expected = np.array([complex(re, -im), 0.0, complex(re, im)])  # sorted by imaginary part
    eig = eig[np.argsort(eig.imag)]
    np.testing.assert_allclose(eig, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.poly(A), [1.0, -2.0 * re, re * re + im * im, 0.0], rtol=1e-12, atol=1e-9)


# ---------------------------------------------------------------------------------------------------------
# Current loop: technical optimum through drive_cycle
# ---------------------------------------------------------------------------------------------------------


def test_tune_current_loop_technical_optimum(cg):
    kp, ki, T_sigma = tune_current_loop(MOTOR, T_C)
    assert T_sigma == pytest.approx(1.5 * T_C)  # 93.75 us
    assert kp == pytest.approx(L_S / (3.0 * T_C), rel=1e-14)  # 213.33 V/A
    assert ki == pytest.approx(kp * R_S / L_S, rel=1e-14)  # T_n = L_s / R_s: 30400 V/(A s)
    # the record the drive uses carries the same numbers
    c = fields(cg)
    np.testing.assert_allclose([c.kp, c.ki_dt, c.T_c, c.R_s, c.L_s, c.psi_M, c.pole_pitch, c.u_max, c.i_peak, c.K_F],
                               [kp, ki * T_C, T_C, R_S, L_S, PSI_M, TAU, MOTOR.u_max, MOTOR.i_peak, K_F], rtol=1e-14)


def _step_response(cg, ref, n, v=0.0):
    state = initial_drive_state(0.0, v, cg)
    i_q = [state[I_Q]]
    u = []
    for _ in range(n):
        drive_cycle(state, ref, 0.0, v, 1, cg)
        i_q.append(state[I_Q])
        u.append((state[U_D], state[U_Q]))
    return np.array(i_q), np.array(u)


def _reference_loop(ref, n, kp, ki_dt, u_max=math.inf):
    """Independent discrete model: exact ZOH plant 1/(R + s L), one-period voltage delay, PI with conditional
    integration, |u| <= u_max (v = 0, q axis only)."""
    a = R_S / L_S
    phi = math.exp(-a * T_C)
    gam = (1.0 - phi) / R_S
    i, u_applied, integ = 0.0, 0.0, 0.0
    out = [i]
    for _ in range(n):
        e = ref - i
        trial = integ + ki_dt * e
        u_new = kp * e + trial
        if abs(u_new) > u_max and e * u_new > 0.0:
            trial = integ
        integ = trial
        u_new = min(max(kp * e + integ, -u_max), u_max)
        i = phi * i + gam * u_applied
        u_applied = u_new
        out.append(i)
    return np.array(out)


def _overshoot(i_q, ref):
    return (np.max(i_q) / ref - 1.0) * 100.0


def _t63(i_q, ref):
    k = int(np.argmax(i_q >= (1.0 - math.exp(-1.0)) * ref))
    y0, y1 = i_q[k - 1], i_q[k]
    return (k - 1 + ((1.0 - math.exp(-1.0)) * ref - y0) / (y1 - y0)) * T_C


def test_current_step_technical_optimum_linear(cg):
    """0 -> 2 A step at the locked motor with the voltage limit lifted (the loop stays linear)."""
    assert np.all(initial_drive_state(0.0, 0.0, cg) == 0.0)
    ref, n = 2.0, 2400
    cg_lin = replaced(cg, u_max=1e6)  # u_max: kp * 2 A = 427 V would exceed the default 346 V in the first periods
    i_q, u = _step_response(cg_lin, ref, n)
    os = _overshoot(i_q, ref)
    assert 3.0 < os < 7.0, f"overshoot {os:.3f} % (technical optimum: ~4 %, 4.3 % in continuous time)"
    assert abs(i_q[-1] - ref) < 1e-6 * ref, f"steady-state error {i_q[-1] - ref:.3e} A"
    np.testing.assert_allclose(u[-1], [0.0, R_S * ref], atol=1e-5)  # holds R_s i at standstill
    # the equivalent lag: the integral of the error is exactly L_s / kp = 2 T_sigma per unit step
    T_sigma = 1.5 * T_C
    area = np.sum(ref - i_q[:-1]) * T_C / ref
    assert area == pytest.approx(2.0 * T_sigma, rel=1e-6), f"equivalent lag {area * 1e6:.2f} us"
    t63 = _t63(i_q, ref)
    assert 0.75 < t63 / (2.0 * T_sigma) < 1.25, f"t63 = {t63 * 1e6:.1f} us, 2 T_sigma = {2e6 * T_sigma:.1f} us"
    # agreement with an independently written discrete model of the loop
    ref_model = _reference_loop(ref, n, L_S / (3.0 * T_C), L_S / (3.0 * T_C) * R_S / L_S * T_C)
    np.testing.assert_allclose(i_q, ref_model, rtol=0, atol=1e-10)
    # the d axis is not excited
    np.testing.assert_allclose(u[:, 0], 0.0, atol=1e-12)


def test_current_step_small_step_default_limits_is_linear(cg):
    """Below u_max / (kp + ki T_c) = 1.61 A the default drive is linear: same normalised response."""
    i1, _ = _step_response(cg, 1.0, 400)
    cg_lin = replaced(cg, u_max=1e6)
    i2, _ = _step_response(cg_lin, 2.0, 400)
    np.testing.assert_allclose(i1, i2 / 2.0, atol=1e-12)
    os = _overshoot(i1, 1.0)
    assert 3.0 < os < 7.0, f"overshoot {os:.3f} %"


def test_current_step_2A_default_drive(cg):
    """0 -> 2 A with the default limits, as the drive runs it: kp * 2 A = 427 V > u_max = 346 V, so the first
    two computed voltages saturate and the conditional integration freezes the integral there."""
    ref, n = 2.0, 2400
    i_q, u = _step_response(cg, ref, n)
    u_max = MOTOR.u_max
    np.testing.assert_allclose(u[:2, 1], u_max, rtol=1e-14)
    assert np.all(np.hypot(u[:, 0], u[:, 1]) <= u_max * (1.0 + 1e-12))
    os = _overshoot(i_q, ref)
    cg_lin = replaced(cg, u_max=1e6)
    lin, _ = _step_response(cg_lin, ref, 200)
    os_lin = _overshoot(lin, ref)
    assert 0.5 < os < os_lin, f"overshoot {os:.3f} % (saturated) vs {os_lin:.3f} % (linear loop)"
    assert abs(i_q[-1] - ref) < 1e-6 * ref, f"steady-state error {i_q[-1] - ref:.3e} A"
    # the integral of the error: 2 T_sigma per unit of reference plus the two frozen periods (error = ref)
    area = np.sum(ref - i_q[:-1]) * T_C
    assert area == pytest.approx(2.0 * 1.5 * T_C * ref + 2.0 * T_C * ref, rel=1e-6)
    # and the independent model with the same limit and anti-windup agrees
    kp = L_S / (3.0 * T_C)
    ref_model = _reference_loop(ref, n, kp, kp * R_S / L_S * T_C, u_max)
    np.testing.assert_allclose(i_q, ref_model, rtol=0, atol=1e-10)


def test_drive_cycle_force_and_multi_period(cg):
    """drive_cycle returns K_F times the mean i_q over its n_c periods; n_c = 4 equals four single steps (the
    winding, heated once by the mean over the four, to 1e-6 of its rise: the losses held over 250 us against a 150 s
    time constant)."""
    v = 0.8
    s1 = initial_drive_state(1.0, v, cg)
    s4 = s1.copy()
    forces = []
    for _ in range(4):
        before = s1.copy()
        F = drive_cycle(s1, 3.0, 0.0, v, 1, cg)
        _, _, mean_q = dq_zoh_step(before[0], before[1], before[2], before[3], omega(v), T_C, R_S, L_S, PSI_M)
        assert F == pytest.approx(K_F * mean_q, rel=1e-14)
        forces.append(F)
    F4 = drive_cycle(s4, 3.0, 0.0, v, 4, cg)
    np.testing.assert_allclose(s4[:WINDING], s1[:WINDING], rtol=1e-13, atol=1e-12)
    assert s4[WINDING] == pytest.approx(s1[WINDING], rel=1e-6) and s1[WINDING] > 0.0
    assert F4 == pytest.approx(np.mean(forces), rel=1e-13)


def test_initial_drive_state_is_steady(cg):
    for i_q0, v in [(0.0, 0.0), (2.0, 0.0), (-3.0, 1.5), (4.0, -2.0)]:
        state = initial_drive_state(i_q0, v, cg)
        for _ in range(200):
            F = drive_cycle(state, i_q0, 0.0, v, 1, cg)
        np.testing.assert_allclose(state[:2], [0.0, i_q0], atol=1e-9)
        assert F == pytest.approx(K_F * i_q0, abs=1e-7)


def _plant_zoh(w: float, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 29-30 sampled with the voltage held, from scipy's expm of the augmented system
    [i_d, i_q, integral of i_q, u_d, u_q, 1]: (Phi 2x2, Gamma 2x3 on [u_d, u_q, 1], integral row 1x5)."""
    a = R_S / L_S
    M = np.zeros((6, 6))
    M[0, :] = [-a, w, 0.0, 1.0 / L_S, 0.0, 0.0]
    M[1, :] = [-w, -a, 0.0, 0.0, 1.0 / L_S, -PSI_M * w / L_S]
    M[2, 1] = 1.0
    E = expm(M * h)
    return E[:2, :2], E[:2, 3:], E[2, [0, 1, 3, 4, 5]]


def _closed_current_loop(cg, v: float, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The drive's current loop as one affine map z' = Phi_c z + c r + d on z = [i_d, i_q, u_d, u_q (applied in
    this period), I_d, I_q], written from the control law (PI, e = ref - i, back-EMF / cross-coupling
    feed-forward, the new voltage applied one period later) and _plant_zoh; with the integral row."""
    kp, ki_dt = fields(cg).kp, fields(cg).ki_dt
    w = omega(v)
    Phi, Gam, integ = _plant_zoh(w, h)
    P = np.zeros((6, 6))
    P[:2, :2] = Phi
    P[:2, 2:4] = Gam[:, :2]
    # e = [-i_d, r - i_q]; I' = I + ki_dt e; u' = ff + kp e + I'
    # ff_d = -L_s w i_q, ff_q = L_s w i_d + psi_M w
    P[4, 0], P[4, 4] = -ki_dt, 1.0
    P[5, 1], P[5, 5] = -ki_dt, 1.0
    P[2, :] = [-(kp + ki_dt), -L_S * w, 0.0, 0.0, 1.0, 0.0]
    P[3, :] = [L_S * w, -(kp + ki_dt), 0.0, 0.0, 0.0, 1.0]
    c = np.array([0.0, 0.0, 0.0, kp + ki_dt, 0.0, ki_dt])
    d = np.zeros(6)
    d[:2] = Gam[:, 2]
    d[3] = PSI_M * w
    row = np.zeros(7)  # integral of i_q over the period from [z, 1]
    row[:4] = integ[:4]
    row[6] = integ[4]
    return P, c, d, row


@pytest.mark.parametrize("v, ref", [(0.0, 3.0), (2.0, 3.0), (-1.3, -4.0), (3.0, 1.0)])
def test_whole_current_step_response_against_the_closed_form_of_the_loop(cg, v, ref):
    """A drive's whole current step response at constant speed (the current loop of the drive with its
    feed-forward and delay, eq. 29-30 between the samples) against the closed form of the sampled loop:
    z_k = z_ss + V diag(lambda)^k V^-1 (z_0 - z_ss), built from scipy's expm and the control law written out,
    with the voltage limit lifted (the loop linear). The mean force of each servo cycle (four periods) is
    K_F times the integral of i_q from the same matrices. Measured: currents to 2e-14 A, voltages to 4e-12 V;
    the drive without its feed-forward misses by 0.6-1.3 A moving."""
    cg_lin = replaced(cg, u_max=1e6)
    n_c, cycles = 4, 150
    P, c, d, row = _closed_current_loop(cg_lin, v, T_C)
    z0 = initial_drive_state(0.0, v, cg_lin)[[0, 1, 2, 3, 4, 5]]
    forcing = c * ref + d
    z_ss = np.linalg.solve(np.eye(6) - P, forcing)
    lam, V = np.linalg.eig(P)
    coeff = np.linalg.solve(V, z0 - z_ss)
    # stable; the slowest pair (|lambda| = e^{-R_s T_c / L_s}) is the plant pole the PI zero cancels
    assert np.max(np.abs(lam)) < 1.0
    k = np.arange(n_c * cycles + 1)
    closed = (z_ss[:, None] + (V @ (coeff[:, None] * lam[:, None] ** k[None, :])).real).T

    state = initial_drive_state(0.0, v, cg_lin)
    drive, forces = [state[:6].copy()], []
    for _ in range(cycles):
        forces.append(drive_cycle(state, ref, 0.0, v, n_c, cg_lin))
        drive.append(state[:6].copy())
    drive = np.array(drive)
    np.testing.assert_allclose(drive[:, :2], closed[::n_c, :2], rtol=0.0, atol=1e-12)  # currents [A]
    np.testing.assert_allclose(drive[:, 2:], closed[::n_c, 2:], rtol=0.0, atol=1e-10)  # voltages, integrals [V]
    np.testing.assert_allclose(z_ss[:2], [0.0, ref], atol=1e-12)  # i_d -> 0, i_q -> ref: no steady error
    integral = np.array([row[:6] @ closed[i] + row[6] for i in range(n_c * cycles)]).reshape(cycles, n_c).sum(1)
    np.testing.assert_allclose(forces, K_F * integral / (n_c * T_C), rtol=0.0, atol=1e-8)
    # the step is really there and, moving, couples into the d axis
    assert abs(drive[1, 1]) > 0.3 * abs(ref)
    if v != 0.0:
        assert np.max(np.abs(drive[:, 0])) > 1e-3


@pytest.mark.parametrize("v", [0.0, 1.5, -3.0])
def test_a_drive_commanded_in_voltage_follows_the_closed_form_of_eq29_30(cg, v):
    """A drive commanded in voltage (voltage_period, the controller running the current loop), the voltage held
    for 2000 periods at constant speed: its currents against the closed form of eq. 29-30 at t = k T_c,
    i(t) = i_ss + e^{-a t} (cos(w t) I + sin(w t) J) (i_0 - i_ss), evaluated at each t (not stepped), and the
    steady state i_ss solved from the steady dq equations by hand."""
    w = omega(v)
    u_d, u_q = -35.0, 120.0 + PSI_M * w
    state = initial_drive_state(2.0, v, cg)
    i0 = state[:2].copy()
    # steady state: u_d = R i_d - L w i_q, u_q = R i_q + L w i_d + psi w
    Z = np.array([[R_S, -L_S * w], [L_S * w, R_S]])
    i_ss = np.linalg.solve(Z, [u_d, u_q - PSI_M * w])
    a = R_S / L_S
    n = 2000
    got, want = [], []
    for k in range(1, n + 1):
        voltage_period(state, u_d, u_q, 0.0, v, cg)
        t = k * T_C
        rot = np.array([[math.cos(w * t), math.sin(w * t)], [-math.sin(w * t), math.cos(w * t)]])
        got.append(state[:2].copy())
        want.append(i_ss + math.exp(-a * t) * rot @ (i0 - i_ss))
    np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-11)
    assert np.hypot(u_d, u_q) < MOTOR.u_max  # the inverter did not limit it
    assert np.linalg.norm(got[-1] - i0) > 0.5  # and the currents moved


# ---------------------------------------------------------------------------------------------------------
# Limits
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_drive_cycle_clamps_current_reference(cg, sign):
    i_peak = MOTOR.i_peak
    a = initial_drive_state(0.0, 0.0, cg)
    b = a.copy()
    for _ in range(1500):
        drive_cycle(a, sign * 1e4, 0.0, 0.0, 1, cg)
        drive_cycle(b, sign * i_peak, 0.0, 0.0, 1, cg)
        np.testing.assert_array_equal(a, b)
    assert a[1] == pytest.approx(sign * i_peak, abs=1e-6), f"i_q settled at {a[1]:.6f} A"


@pytest.mark.parametrize("v", [3.0, -3.0])
@pytest.mark.parametrize("ref", [1e4, -1e4])
def test_voltage_stays_in_circle_at_high_speed(cg, v, ref):
    u_max = MOTOR.u_max
    state = initial_drive_state(0.0, v, cg)
    mags = []
    for _ in range(800):
        drive_cycle(state, ref, 0.0, v, 1, cg)
        assert np.all(np.isfinite(state))
        mags.append(math.hypot(state[U_D], state[U_Q]))
    mags = np.array(mags)
    assert mags.max() <= u_max * (1.0 + 1e-12), f"max |u_dq| = {mags.max():.6f} V > u_max = {u_max:.6f} V"
    assert mags.max() > 0.999 * u_max  # the limit is really active in this scenario
    assert abs(state[I_Q]) <= MOTOR.i_peak * (1.0 + 1e-9)


def test_current_step_voltage_circle_d_axis_first(cg):
    """current_step keeps the d-axis voltage (the full circle is available to it) and gives q what is left."""
    u_max = MOTOR.u_max
    u_d, u_q, _, _ = current_step(-3.0, 0.0, 15.0, 0.0, 0.0, 0.0, cg)  # d error +3 A -> kp 3 A = 640 V
    assert u_d == pytest.approx(u_max, rel=1e-14)
    assert u_q == pytest.approx(0.0, abs=1e-6)
    u_d, u_q, _, _ = current_step(-1.0, 0.0, 15.0, 0.0, 0.0, 0.0, cg)  # kp 1 A = 215 V on d
    assert u_d == pytest.approx(fields(cg).kp + fields(cg).ki_dt, rel=1e-12)
    assert math.hypot(u_d, u_q) == pytest.approx(u_max, rel=1e-12)
    assert u_q > 0.0


def test_pi_step_clamps_and_matches_pi_law_when_unsaturated():
    u, integ = pi_step(0.5, 0.2, 2.0, 0.1, 0.3, -10.0, 10.0)
    assert integ == pytest.approx(0.25)
    assert u == pytest.approx(0.3 + 2.0 * 0.5 + 0.25)
    u, _ = pi_step(100.0, 0.0, 2.0, 0.1, 0.0, -10.0, 10.0)
    assert u == 10.0
    u, _ = pi_step(-100.0, 0.0, 2.0, 0.1, 0.0, -10.0, 10.0)
    assert u == -10.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_pi_step_anti_windup(sign):
    kp, ki_dt, lo, hi = 1.0, 0.1, -1.0, 1.0

    def naive(e, integ):
        integ = integ + ki_dt * e
        return min(max(kp * e + integ, lo), hi), integ

    I_aw = I_nv = 0.0
    for _ in range(2000):  # long saturation: the error pushes the output into the limit
        u_aw, I_aw = pi_step(sign * 2.0, I_aw, kp, ki_dt, 0.0, lo, hi)
        u_nv, I_nv = naive(sign * 2.0, I_nv)
        assert u_aw == sign * hi and u_nv == sign * hi
    assert abs(I_aw) <= hi  # the integral did not wind up
    assert abs(I_nv) > 100.0
    # error reverses
    leave_aw = leave_nv = None
    for k in range(5000):
        u_aw, I_aw = pi_step(-sign * 0.5, I_aw, kp, ki_dt, 0.0, lo, hi)
        u_nv, I_nv = naive(-sign * 0.5, I_nv)
        if leave_aw is None and abs(u_aw) < hi:
            leave_aw = k
        if leave_nv is None and abs(u_nv) < hi:
            leave_nv = k
    assert leave_aw is not None and leave_aw <= 1, f"anti-windup PI left saturation after {leave_aw} steps"
    assert leave_nv is None or leave_nv > 1000, f"naive PI left saturation after {leave_nv} steps"
