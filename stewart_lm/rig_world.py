"""The simulated rig's physical world behind the bus: six drives' firmware (the loops of their drive mode,
``drive_modes.drive_loops``, and their current loops, ``drive.drive_cycle``) and the mechanism with its air,
stepped a bus cycle at a time, one compiled call, from the commands the drives applied at the bus instant.

The kernels and their order are those of the core's closed loop (``simulation._closed_loop``) without its
controller: the command applied at bus instant t_n was sampled at t_(n-1) (``control.command_delay`` 1), so the
rig flies what ``Platform.simulate`` flies, but for the bus's units (``cia402.DriveUnits``).
"""

from __future__ import annotations

import math

import numpy as np

from .aero import air_record, air_step
from .control import quantize
from .drive import drive_cycle, initial_drive_state
from .drive_modes import drive_loops, hold_after, mode_index, start_history
from .jit import njit
from .kinematics import OK, leg_geometry, twist_jacobian_kernel
from .mechanism import mechanism_step


@njit
def world_bus_cycle(mode, m, delay, state, history, drives, D_x, D_v, x_prev, F, T_s, T_b, resolution, drive_servo,
                    lead, tau_hold, n_c, current_loop, air, n_mech, P1, P0, U, L, mass, com, inertia, g, m_c, B):
    """m servo cycles from a bus instant: ``state`` (pose, twist, [alpha]) (3, 6) and the drives' ``drives``,
    integrals, last readings x_prev and forces F in place, on their ``history`` (3, 3, 6). Returns whether a drive's
    loops were held by a limit in the last cycle (6,), or None when the platform left the reachable workspace."""
    pose, twist, alpha = state[0].copy(), state[1].copy(), state[2, 0]
    limited = np.zeros(6, np.bool_)
    for i in range(m):
        dV, r, d, du, st = leg_geometry(pose, P1, P0, U, L)
        if np.any(st != OK):
            return None
        dVd = twist_jacobian_kernel(r, d, du) @ twist
        x_meas = quantize(dV, resolution)
        iq_ref, _, limited = drive_loops(mode, x_meas, x_prev, T_s, (delay * m + i) * T_s, history, T_b, T_b, D_x,
                                         D_v, drive_servo, lead, tau_hold)
        x_prev[:] = x_meas
        for j in range(6):
            F[j] = drive_cycle(drives[j], iq_ref[j], dVd[j], n_c, current_loop)
        wext, _, alpha = air_step(pose, twist, alpha, T_s, air)
        pose, twist = mechanism_step(pose, twist, F, wext, T_s, n_mech, P1, P0, U, L, mass, com, inertia, g, m_c, B)
    state[0], state[1], state[2, 0] = pose, twist, alpha
    return limited


class RigWorld:
    """The world of a rig of ``plat`` at rest at ``pose0``, its drives holding it there: ``sample`` what drive j's
    encoder and current read at the bus instant, ``step`` a bus cycle with the six commands (3, 6) applied there."""

    def __init__(self, plat, pose0: np.ndarray):
        ctrl = plat.params.control
        self.plat, self.mode = plat, mode_index(ctrl.drive_mode)
        self.m, self.delay, self.T_s = ctrl.servo_steps_per_exchange, ctrl.command_delay, 1.0 / ctrl.servo_rate
        self.T_b, self.resolution = self.m * self.T_s, ctrl.encoder_resolution
        self.state = np.zeros((3, 6))
        self.state[0], self.state[2, 0] = pose0, math.nan
        self.F = plat.static_forces(pose0)
        self.drives = np.array([initial_drive_state(self.F[j] / plat.params.motor.K_F, 0.0, plat.current_loop)
                                for j in range(6)])
        self.D_x, self.D_v = np.zeros(6), np.zeros(6)
        self.x_prev = quantize(plat.inverse_kinematics(pose0, check_stroke=False), self.resolution)
        self.history: np.ndarray | None = None
        self.limited = np.zeros(6, bool)
        self.air = air_record(plat.params.aero)

    @property
    def pose(self) -> np.ndarray:
        return self.state[0].copy()

    def sample(self, j: int) -> tuple[float, float, bool]:
        """Drive j's (1-6) reading at the bus instant: its encoder [m], its force [N], whether a limit held it."""
        x = self.plat.inverse_kinematics(self.state[0], check_stroke=False)[j - 1]
        return float(quantize(x, self.resolution)), float(self.F[j - 1]), bool(self.limited[j - 1])

    def step(self, command: np.ndarray) -> None:
        """A bus cycle on the commands the six drives applied at its start (3, 6: the rows of the drive mode,
        ``drive_modes``); the first one starts each drive's history (``start_history``)."""
        command = np.ascontiguousarray(command, float)
        if self.history is None:
            self.history = start_history(self.mode, command, self.T_b)
        else:
            self.history[1:] = self.history[:2].copy()
            self.history[0] = command
        plat, args = self.plat, self.plat.mechanism.args
        limited = world_bus_cycle(self.mode, self.m, self.delay, self.state, self.history, self.drives, self.D_x,
                                  self.D_v, self.x_prev, self.F, self.T_s, self.T_b, self.resolution, plat.servo,
                                  plat.drive_lead, hold_after(self.delay, self.T_b),
                                  plat.params.control.current_steps_per_servo, plat.current_loop, self.air, 1, *args)
        if limited is None:
            raise ValueError(f"the rig's platform left the reachable workspace at pose {self.pose.tolist()}")
        self.limited = limited
