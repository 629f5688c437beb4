"""The cascade split between controller and drives (``control.drive_mode``, the CiA 402 cyclic synchronous modes).

Every exchange (bus) cycle T_b the drives sample their encoders; the controller takes those states, runs the
supervision and the loops it closes, and sends each drive a command, which takes effect ``command_delay`` bus
cycles after the sample (``bus_command``). Every servo cycle T_s = T_b / m the drive runs the loops it closes on
the newest command it has (``drive_loops``), then its current loop (``drive.drive_cycle``):

- cst: command = force [N] (0x6071 target torque); the controller closes position and speed at T_b; the drive
  holds the force over the bus cycle.
- csv: command = (speed [m/s] from the controller's position loop (0x60FF), velocity offset (0x60B1), force
  offset (0x60B2)); the drive adds the offset, extrapolated (``extrapolate``), and closes speed at T_s.
- csp: command = (position [m] (0x607A), velocity offset, force offset), the reference and its feed-forward; the
  drive extrapolates them to each servo instant and closes position and speed at T_s.

Between bus cycles a csv or csp drive extrapolates from its newest commands, tau seconds after the newest was
sampled (tau = (d m + i) T_s in its i-th servo cycle of a bus cycle, d the command delay): the position through
the three newest (the second-order backward-difference (Newton) polynomial, exact for a quadratic path), the
velocity and force offsets through the two newest (linearly). The drive's history is (3, 3, 6): the newest
command first.
"""

from __future__ import annotations

import numpy as np

from .control import position_loop, servo_step, speed_loop
from .jit import njit
from .params import DRIVE_MODES
from .supervision import supervise

CST, CSV, CSP = (DRIVE_MODES.index(name) for name in ("cst", "csv", "csp"))


@njit
def extrapolate(x, x_1, x_2, v, v_1, F, F_1, tau, T_b, T_s, lead):
    """One actuator's setpoint tau [s] after the newest command was sampled, from its position x and the two
    before (x_1, x_2, a bus cycle T_b apart), its velocity offset v and force offset F and the ones before (v_1,
    F_1); the velocity offsets are backward differences over T_b (of the path at the middle of their bus cycle).
    Returns (position at tau, the velocity offset at tau - T_s/2 (where the drive's backward-difference speed
    over T_s refers to), the force offset at tau + lead (``lead`` [s]: from the servo sample to the middle of the
    force it causes))."""
    d1, d2 = x - x_1, x - 2.0 * x_1 + x_2
    s = tau / T_b
    x_t = x + d1 * s + 0.5 * d2 * s * (s + 1.0)
    v_t = v + (v - v_1) * (tau + 0.5 * (T_b - T_s)) / T_b
    F_t = F + (F - F_1) * (tau + lead) / T_b
    return x_t, v_t, F_t


@njit
def bus_command(mode, n, since, x, x_prev, dt, limited, x_ref, v_ref, F_ref, hold, stop, guard, servo, I_x, I_v):
    """The controller's part of bus cycle n, dt [s] after the one before: the supervision (``supervise``) on the
    drives' encoder positions x, then the loops it closes (``servo``: its SERVO record, period T_b; I_x, I_v: its
    integrals, in place; csv's position integral stands still for a drive whose state says ``limited``, its
    force or its braking curve binding: CiA 402 statusword bit 11, internal limit active). Returns (since, the
    (3, 6) command of ``mode`` (rows: see the module docstring; cst: the force in row 0), the speed command of
    cst's speed loop (else zeros), the actuator that tripped now or -1)."""
    since, xr, vr, Fr, tripped = supervise(n, since, x, x_prev, dt, x_ref, v_ref, F_ref, hold, stop, guard, servo)
    command = np.zeros((3, 6))
    if mode == CST:
        iq, v_cmd = servo_step(x, x_prev, dt, xr, vr, Fr, I_x, I_v, servo)
        command[0] = iq * servo[0].K_F
        return since, command, v_cmd, tripped
    if mode == CSV:
        for j in range(6):
            command[0, j], I_new = position_loop(x[j], xr[j], 0.0, I_x[j], dt, servo[0])
            if not limited[j]:
                I_x[j] = I_new
    else:
        command[0] = xr
    command[1] = vr
    command[2] = Fr
    return since, command, np.zeros(6), tripped


@njit
def drive_loops(mode, x_meas, x_prev, dt, tau, history, I_x, I_v, servo, T_b, lead):
    """The drives' own loops of one servo cycle, dt [s] after the previous one, tau [s] after the newest command
    of ``history`` ((3, 3, 6), the newest first) was sampled; ``servo``: the drives' SERVO record (period T_s),
    I_x, I_v their integrals (in place). Returns (the six i_q references [A], the speed commands of the drives'
    speed loops [m/s] (zeros in cst, where the controller closes speed), whether a drive's loops were held by a
    limit (its force, or in csv its braking curve): what its state reports)."""
    s = servo[0]
    n = x_meas.shape[0]
    now, before = history[0], history[1]
    if mode == CST:
        return now[0] / s.K_F, np.zeros(n), np.zeros(n, np.bool_)
    x_t, v_t, F_t = np.empty(n), np.empty(n), np.empty(n)
    for j in range(n):  # in csv row 0 is a speed: its x_t is not used
        x_t[j], v_t[j], F_t[j] = extrapolate(now[0, j], before[0, j], history[2, 0, j], now[1, j], before[1, j],
                                             now[2, j], before[2, j], tau, T_b, s.T_s, lead)
    if mode == CSP:
        iq, v_cmd = servo_step(x_meas, x_prev, dt, x_t, v_t, F_t, I_x, I_v, servo)
        return iq, v_cmd, np.abs(iq) * s.K_F >= s.F_max
    iq, v_cmd, limited = np.empty(n), np.empty(n), np.empty(n, np.bool_)
    v_meas = (x_meas - x_prev) / dt
    for j in range(n):
        v = min(max(now[0, j] + v_t[j], -s.v_max), s.v_max)
        v_cmd[j], F, I_v[j] = speed_loop(v, x_meas[j], v_meas[j], F_t[j], I_v[j], dt, s)
        iq[j] = F / s.K_F
        limited[j] = abs(F) >= s.F_max or v_cmd[j] != v
    return iq, v_cmd, limited


def mode_index(name: str) -> int:
    """CST, CSV or CSP of a ``control.drive_mode``."""
    return DRIVE_MODES.index(name)


def start_commands(mode: int, delay: int, x0: np.ndarray, v_path: np.ndarray, v0: np.ndarray, F0: np.ndarray,
                   T_b: float):
    """The commands the drives hold before the first bus cycle's takes effect, from the first reference sample
    (x0, velocity offset v0, force F0): (history (3, 3, 6), the command under way (3, 6)). cst: the force F0.
    csv, csp: the samples n = -1, -2, ... of a path that had moved at v_path (the carriages' speed at the start:
    x0 + n T_b v_path), with v0 and F0; csv's speed correction 0."""
    def sample(n: int) -> np.ndarray:
        if mode == CST:
            return np.vstack([F0, np.zeros(6), np.zeros(6)])
        x = np.zeros(6) if mode == CSV else x0 + n * T_b * v_path
        return np.vstack([x, v0, F0])

    return np.array([sample(-1 - delay - age) for age in range(3)]), sample(-1)
