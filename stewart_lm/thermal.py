"""The winding's heat and the drive's I²t limit: a first-order thermal model of each motor's winding.

    C_th dtheta/dt = P_cu - theta / R_th,    P_cu = 3/2 R_s (i_d^2 + i_q^2)

theta [K] the winding's rise over the ambient, P_cu the copper loss (the loss term of eq. 25 in amplitude-invariant
dq). The continuous rating fixes R_th: held for ever, i_continuous settles at the winding limit theta_max, so
R_th = theta_max / (3/2 R_s i_continuous^2); C_th = tau_th / R_th. At a constant current i from theta_0:

    theta(t) = theta_inf + (theta_0 - theta_inf) exp(-t / tau_th),   theta_inf = R_th P_cu(i)

and the limit comes at t = tau_th ln((theta_inf - theta_0) / (theta_inf - theta_max)) when theta_inf > theta_max.
The drive's I²t limit (``motor.thermal_protection`` foldback, as servo drives fold their current back; ``trip``:
none, the drive only trips): the current it allows,
in i², falls linearly in theta from i_peak^2 at ``foldback_from`` theta_max to i_continuous^2 at ``FOLDED``
theta_max, where it stays (a platform on its motors is not let go): i_continuous settles at the limit, and the
current loop's overshoot and i_d can take the winding just past it. A winding at the limit trips the drive (ERROR),
its current still folded back.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import njit
from .params import MotorParams


def thermal_resistance(motor: MotorParams) -> float:
    """R_th [K/W]: i_continuous held for ever settles at the winding limit."""
    return motor.winding_limit / copper_loss(motor.i_continuous, 0.0, motor.R_s)


@njit
def copper_loss(i_q, i_d, R_s):
    """P_cu = 3/2 R_s (i_d^2 + i_q^2) [W] (amplitude-invariant dq currents [A])."""
    return 1.5 * R_s * (i_d * i_d + i_q * i_q)


FOLDED = 0.95  # [of the winding limit] where the foldback has brought the current limit down to i_continuous


@njit
def winding_step(theta, i_sq, dt, R_s, R_th, tau_th):
    """The winding's rise [K] dt [s] after theta with the mean i_d^2 + i_q^2 ``i_sq`` [A^2] held: the exact step."""
    theta_inf = R_th * 1.5 * R_s * i_sq
    return theta_inf + (theta - theta_inf) * math.exp(-dt / tau_th)


@njit
def allowed_current(theta, theta_fold, theta_max, i_peak, i_continuous):
    """The current amplitude [A] a drive allows with its winding at theta [K]: i_peak up to theta_fold, then in i^2
    linearly down to i_continuous at ``FOLDED`` theta_max and beyond (module docstring; theta_fold infinite: no
    foldback)."""
    if theta <= theta_fold:
        return i_peak
    share = min((theta - theta_fold) / (FOLDED * theta_max - theta_fold), 1.0)
    return math.sqrt(i_peak * i_peak - share * (i_peak * i_peak - i_continuous * i_continuous))


def foldback_start(motor: MotorParams) -> float:
    """[K] where the drive's current limit starts to fall (inf with ``thermal_protection: trip``)."""
    return motor.foldback_from * motor.winding_limit if motor.thermal_protection == "foldback" else math.inf


def settled_rise(motor: MotorParams, i: float) -> float:
    """theta_inf [K]: where a constant current amplitude i [A] takes the winding, R_th P_cu(i)."""
    return thermal_resistance(motor) * copper_loss(i, 0.0, motor.R_s)


def rise_at(motor: MotorParams, i: float, t, theta_0: float = 0.0):
    """The closed form: the rise [K] after t [s] at a constant current amplitude i [A] from theta_0 [K]."""
    theta_inf = settled_rise(motor, i)
    return theta_inf + (theta_0 - theta_inf) * np.exp(-np.asarray(t, float) / motor.thermal_time_constant)


def time_to_limit(motor: MotorParams, i: float, theta_0: float = 0.0) -> float:
    """[s] at a constant current i [A] from theta_0 [K] to the winding limit (inf if it never gets there)."""
    theta_inf = settled_rise(motor, i)
    if theta_inf <= motor.winding_limit:
        return math.inf
    return motor.thermal_time_constant * math.log((theta_inf - theta_0) / (theta_inf - motor.winding_limit))


def rise_along(motor: MotorParams, i_sq: np.ndarray, dt: float, theta_0=0.0) -> np.ndarray:
    """The rise (len, n) [K] along samples of i_d^2 + i_q^2 (len, n) [A^2] dt [s] apart, from theta_0 [K] (n,): the
    exact step per sample, each sample's current held over its period (a first-order filter, ``scipy.signal``)."""
    from scipy.signal import lfilter

    a = math.exp(-dt / motor.thermal_time_constant)
    gain = settled_rise(motor, 1.0) * (1.0 - a)  # per A^2
    cold = lfilter([gain], [1.0, -a], np.asarray(i_sq, float), axis=0)
    decay = a ** np.arange(1, cold.shape[0] + 1)
    return cold + np.outer(decay, np.broadcast_to(np.asarray(theta_0, float), cold.shape[1:]))


def repeats_to_limit(motor: MotorParams, i_sq: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, float]:
    """A manoeuvre of current samples (i_d^2 + i_q^2, (len, n)) flown back to back from cold: (the peak rise [K] per
    motor of the first flight, the rise it settles at after many, the number of whole flights before one takes a
    winding to the limit: inf if none ever does). Flight m starts at theta_m = theta_1 (1 - A^m) / (1 - A), theta_1
    the rise after one flight from cold and A = exp(-T / tau_th) over its duration T."""
    cold = rise_along(motor, i_sq, dt)
    decay = math.exp(-dt / motor.thermal_time_constant) ** np.arange(1, cold.shape[0] + 1)
    A = decay[-1]
    start = cold[-1] / (1.0 - A)  # where the flights start once settled

    def peak(theta_start):
        return (cold + np.outer(decay, theta_start)).max(axis=0)

    settled = peak(start)
    if settled.max() < motor.winding_limit:
        return cold.max(axis=0), settled, math.inf
    m = 0
    while peak(cold[-1] * (1.0 - A ** m) / (1.0 - A)).max() < motor.winding_limit:
        m += 1
    return cold.max(axis=0), settled, float(m)
