"""One simulated servo drive: current controller, inverter (voltage limit, one-period delay) and the
linear motor's electrical dynamics (eq. 29-31), advanced one servo cycle at a time.

The drive samples its currents every current period T_c, computes the next voltage and applies it one
period later (the computation delay of a real drive); the inverter is an average-value model (no PWM
ripple) held over each period (ZOH). The motor speed v is the one measured at the start of the servo
cycle, held for the cycle's n_c current periods: the force / velocity exchange with the mechanism happens
once per servo cycle, which is the scheme the ROS graph uses too (docs/model.md, "Discrete-time scheme").
"""

from __future__ import annotations

import numpy as np

from ._jit import njit
from .control import current_step
from .motor import dq_zoh_step, electrical_speed, force

# A drive's state (8,): i_d, i_q [A], u_d, u_q [V] (applied in the next period), integrals of the d and q PI
# [V], peak |i_q| [A] and peak |u_dq| [V] over the last cycle.


@njit
def drive_cycle(state, iq_ref, v, n_c, cg):
    """Advance one drive by n_c current periods; returns the mean force over the cycle [N].

    ``state`` (8,) is updated in place; cg = CascadeGains.current_array(). The drive clamps its current
    reference to +-i_peak whatever it is sent.
    """
    T_c, R_s, L_s, psi_M, tau, i_peak, K_F = cg[2], cg[3], cg[4], cg[5], cg[6], cg[9], cg[10]
    ref = min(max(iq_ref, -i_peak), i_peak)
    w = electrical_speed(v, tau)
    total = 0.0
    state[6] = 0.0
    state[7] = 0.0
    for _ in range(n_c):
        u_d, u_q, state[4], state[5] = current_step(state[0], state[1], ref, v, state[4], state[5], cg)
        state[7] = max(state[7], (state[2] ** 2 + state[3] ** 2) ** 0.5)  # the voltage applied this period
        i_d, i_q, mean_iq = dq_zoh_step(state[0], state[1], state[2], state[3], w, T_c, R_s, L_s, psi_M)
        state[0] = i_d
        state[1] = i_q
        state[2] = u_d
        state[3] = u_q
        state[6] = max(state[6], abs(i_q))
        total += force(mean_iq, K_F)
    return total / n_c


def initial_drive_state(i_q: float, v: float, cg: np.ndarray) -> np.ndarray:
    """A drive in steady state at current i_q and speed v: the voltage that holds it, integrals matching."""
    R_s, L_s, psi_M, tau = cg[3], cg[4], cg[5], cg[6]
    w = float(electrical_speed(v, tau))
    u_d = -L_s * w * i_q
    u_q = R_s * i_q + psi_M * w
    ff_d = -L_s * w * i_q * cg[8]
    ff_q = psi_M * w * cg[8]
    return np.array([0.0, i_q, u_d, u_q, u_d - ff_d, u_q - ff_q, abs(i_q), float(np.hypot(u_d, u_q))])


@njit
def voltage_period(state, u_d, u_q, v, cg):
    """One current period of a drive commanded in voltage (the controller runs the current loop): the
    inverter applies the commanded voltage, limited to the circle |u_dq| <= u_max; returns the mean force."""
    T_c, R_s, L_s, psi_M, tau, u_max, K_F = cg[2], cg[3], cg[4], cg[5], cg[6], cg[7], cg[10]
    scale = min(1.0, u_max / max(1e-300, (u_d * u_d + u_q * u_q) ** 0.5))
    u_d *= scale
    u_q *= scale
    i_d, i_q, mean_iq = dq_zoh_step(state[0], state[1], u_d, u_q, electrical_speed(v, tau), T_c, R_s, L_s, psi_M)
    state[0] = i_d
    state[1] = i_q
    state[2] = u_d
    state[3] = u_q
    state[6] = abs(i_q)
    state[7] = (u_d * u_d + u_q * u_q) ** 0.5
    return force(mean_iq, K_F)
