"""Permanent-magnet synchronous linear motor (eq. 14-33).

dq quantities are amplitude-invariant (the 2/3 in eq. 15): i_q is the phase-current amplitude, and
F = K_F i_q with K_F = 3/2 (pi/tau) psi_M (eq. 31). A catalogue K_F quoted per A rms is sqrt(2) times larger.

Phase order: the Clarke transform of eq. 15 puts phase b at +120 degrees, so the PM flux of phase b lags
by 2 pi/3, psi_b = psi_M cos(theta_e - 2 pi/3). The paper prints +2 pi/3 for b (eq. 21) and -2 pi/3 for c
(eq. 22), a negative sequence that eq. 15-16 would not turn into a constant psi_d; we use the sequence
that makes eq. 15-16 and eq. 23-24 consistent.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import njit

TWO_THIRDS_PI = 2.0 * math.pi / 3.0


def pole_radius(tau: float, p: int) -> float:
    """Eq. 14: radius r = tau p / pi of the rotary motor that unrolls into the linear one (2 pi r = 2 p tau)."""
    return tau * p / math.pi


def clarke(x_abc: np.ndarray) -> np.ndarray:
    """Eq. 15: amplitude-invariant Clarke transform, (..., 3) abc -> (..., 2) alpha-beta."""
    C = (2.0 / 3.0) * np.array([[1.0, -0.5, -0.5], [0.0, math.sqrt(3.0) / 2.0, -math.sqrt(3.0) / 2.0]])
    return np.asarray(x_abc, float) @ C.T


def inverse_clarke(x_ab: np.ndarray) -> np.ndarray:
    """Inverse of eq. 15 for a zero-sequence-free set: alpha-beta -> abc."""
    Ci = np.array([[1.0, 0.0], [-0.5, math.sqrt(3.0) / 2.0], [-0.5, -math.sqrt(3.0) / 2.0]])
    return np.asarray(x_ab, float) @ Ci.T


def park(x_ab: np.ndarray, theta_e) -> np.ndarray:
    """Eq. 16: alpha-beta -> dq at electrical angle theta_e (broadcast over leading axes)."""
    x = np.asarray(x_ab, float)
    c, s = np.cos(theta_e), np.sin(theta_e)
    return np.stack([c * x[..., 0] + s * x[..., 1], -s * x[..., 0] + c * x[..., 1]], axis=-1)


def inverse_park(x_dq: np.ndarray, theta_e) -> np.ndarray:
    """Inverse of eq. 16: dq -> alpha-beta."""
    x = np.asarray(x_dq, float)
    c, s = np.cos(theta_e), np.sin(theta_e)
    return np.stack([c * x[..., 0] - s * x[..., 1], s * x[..., 0] + c * x[..., 1]], axis=-1)


@njit
def electrical_speed(v: float, tau: float) -> float:
    """Eq. 27: omega_e = p v / r = (pi / tau) v [rad/s]; its integral gives theta_e = pi x / tau."""
    return math.pi / tau * v


def pm_flux(theta_e, psi_M: float) -> np.ndarray:
    """PM terms of eq. 20-22: psi_M cos(theta_e - k 2 pi/3), k = 0, 1, 2 (phase order: module docstring)."""
    th = np.asarray(theta_e, float)[..., None] - np.array([0.0, TWO_THIRDS_PI, -TWO_THIRDS_PI])
    return psi_M * np.cos(th)


def abc_current_derivative(i_abc, u_abc, theta_e: float, omega_e: float, R_s: float, L_s: float, psi_M: float):
    """Eq. 17-19 with the fluxes of eq. 20-22 solved for di/dt: L_s di/dt = u - R_s i - d(psi_PM)/dt."""
    th = theta_e - np.array([0.0, TWO_THIRDS_PI, -TWO_THIRDS_PI])
    back_emf = -psi_M * omega_e * np.sin(th)
    return (np.asarray(u_abc, float) - R_s * np.asarray(i_abc, float) - back_emf) / L_s


def abc_force(i_abc, theta_e: float, psi_M: float, tau: float) -> float:
    """Thrust from the co-energy of eq. 20-22: F = sum_x i_x d(psi_PM,x)/dx, with d theta_e / dx = pi / tau."""
    th = theta_e - np.array([0.0, TWO_THIRDS_PI, -TWO_THIRDS_PI])
    return float(np.asarray(i_abc, float) @ (-psi_M * np.sin(th)) * math.pi / tau)


@njit
def dq_current_derivative(i_d, i_q, u_d, u_q, omega_e, R_s, L_s, psi_M):
    """Eq. 23-24 (rotary) = eq. 29-30 (linear, omega_e = pi v / tau by eq. 27), solved for di/dt."""
    did = (u_d - R_s * i_d + L_s * omega_e * i_q) / L_s
    diq = (u_q - R_s * i_q - L_s * omega_e * i_d - psi_M * omega_e) / L_s
    return did, diq


@njit
def force(i_q, K_F):
    """Eq. 31 / 33: F = K_F i_q."""
    return K_F * i_q


# Force ripple of a real motor (not in the paper; issue 22): what x is a carriage's position dV on its rail [m],
# the magnet track's origin at dV = 0 on every rail.
@njit
def detent_force(x, pole_pitch, cogging_force, cogging_periods, end_force):
    """The detent force [N] at x [m], independent of the current: the slots' cogging, cogging_periods periods
    per pole pitch tau, F_cog sin(2 pi n x / tau), and the finite primary's end effect, one period per pole pitch,
    F_end sin(2 pi x / tau + pi / 4). Conservative: each term's mean over its period is zero."""
    k = 2.0 * math.pi / pole_pitch
    return cogging_force * math.sin(k * cogging_periods * x) + end_force * math.sin(k * x + 0.25 * math.pi)


@njit
def force_constant_at(x, K_F, pole_pitch, ripple):
    """The force constant [N/A] at x [m]: K_F (1 + ripple cos 6 theta_e), theta_e = pi x / tau (eq. 27's
    integral); the sixth harmonic is what the back-EMF's fifth and seventh harmonics leave in a three-phase motor's
    force."""
    return K_F * (1.0 + ripple * math.cos(6.0 * math.pi * x / pole_pitch))


@njit
def thrust(i_q, x, K_F, pole_pitch, ripple, cogging_force, cogging_periods, end_force):
    """Eq. 31 with the ripple: F = K_F(x) i_q + F_det(x) [N] (``force_constant_at``, ``detent_force``)."""
    return (force(i_q, force_constant_at(x, K_F, pole_pitch, ripple))
            + detent_force(x, pole_pitch, cogging_force, cogging_periods, end_force))


@njit
def anti_cogging_current(i_q, x, K_F, pole_pitch, ripple, cogging_force, cogging_periods, end_force):
    """The current [A] that makes ``thrust`` at x the force K_F i_q asked for: (K_F i_q - F_det(x)) / K_F(x), the
    drive's compensation from the motor's known ripple profile."""
    return ((K_F * i_q - detent_force(x, pole_pitch, cogging_force, cogging_periods, end_force))
            / force_constant_at(x, K_F, pole_pitch, ripple))


def rotary_torque(psi_M: float, p: int, i_q: float) -> float:
    """Eq. 26: M = 3/2 psi_M p i_q."""
    return 1.5 * psi_M * p * i_q


def force_from_torque(M: float, tau: float, p: int) -> float:
    """Eq. 28: M = F r with r = tau p / pi (eq. 14), so F = M / r."""
    return M / pole_radius(tau, p)


def electrical_power(u_d, u_q, i_d, i_q):
    """Left side of eq. 25: 3/2 Re{U_s I_s*} = 3/2 (u_d i_d + u_q i_q) [W]; it balances F v + 3/2 R_s |i|^2
    (= 3 R_s I_rms^2, the paper's 3 R_s I_s^2 with I_s rms) plus the rate of 3/4 L_s |i|^2."""
    return 1.5 * (np.asarray(u_d) * np.asarray(i_d) + np.asarray(u_q) * np.asarray(i_q))


def iq_derivative_id0(i_q, u_q, v, R_s: float, L_s: float, K_F: float):
    """Eq. 32: di_q/dt = -R_s/L_s i_q + u_q/L_s - 2/3 K_F/L_s v (i_d = 0)."""
    return -R_s / L_s * i_q + u_q / L_s - 2.0 / 3.0 * K_F / L_s * v


@njit
def dq_zoh_step(i_d, i_q, u_d, u_q, omega_e, h, R_s, L_s, psi_M):
    """Exact solution of eq. 29-30 over h for u and omega_e held: (i_d(h), i_q(h), mean i_q over h).

    x' = A x + b with A = -a I + omega J (a = R_s/L_s, J = [[0, 1], [-1, 0]]), so
    e^{A h} = e^{-a h} (cos(omega h) I + sin(omega h) J) and A^-1 = -(a I + omega J) / (a^2 + omega^2).
    """
    a = R_s / L_s
    w = omega_e
    bd = u_d / L_s
    bq = (u_q - psi_M * w) / L_s
    den = a * a + w * w
    # steady state x_ss = -A^-1 b = (a I + w J) b / den
    sd = (a * bd + w * bq) / den
    sq = (-w * bd + a * bq) / den
    ed = i_d - sd
    eq = i_q - sq
    decay = math.exp(-a * h)
    c, s = decay * math.cos(w * h), decay * math.sin(w * h)
    # e^{Ah} e  with J e = [e_q, -e_d]
    nd = c * ed + s * eq
    nq = -s * ed + c * eq
    # mean = x_ss + A^-1 (e^{Ah} - I) e / h
    pd = nd - ed
    pq = nq - eq
    mean_q = sq - (-w * pd + a * pq) / den / h
    return sd + nd, sq + nq, mean_q
