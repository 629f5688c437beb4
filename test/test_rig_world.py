"""The simulated rig's world (stewart_lm/rig_world.py) is the core's closed loop without its controller: driven
bus cycle by bus cycle by the core's controller (``drive_modes.bus_command``), one command cycle late as the bus
brings it, it flies what ``run_cascade`` flies, to rounding, in every drive mode."""

from __future__ import annotations

import numpy as np
import pytest

from stewart_lm import Platform
from stewart_lm.control import quantize
from stewart_lm.drive_modes import bus_command, mode_index, start_command
from stewart_lm.rig_world import RigWorld
from stewart_lm.simulation import run_cascade
from stewart_lm.supervision import FOLLOWING, bumpless_speed_integral, new_stop, trip_guard

AMPLITUDE, FREQUENCY, BUS_CYCLES = 0.004, 2.0, 400  # heave [m], [Hz]; 0.4 s at a 1 kHz bus


def references(plat: Platform):
    """The heave at the bus instants 0 .. BUS_CYCLES: carriage positions, velocities (central differences),
    holding forces."""
    T_b = plat.params.control.servo_steps_per_exchange / plat.params.control.servo_rate
    t = np.maximum(np.arange(BUS_CYCLES + 3) * T_b - T_b, 0.0)  # BUS_CYCLES + 1 instants, one each side
    poses = np.tile(plat.home, (t.size, 1))
    poses[:, 2] += AMPLITUDE * np.sin(2 * np.pi * FREQUENCY * t) * np.minimum(t / 0.1, 1.0)  # faded in over 0.1 s
    dV = plat.inverse_kinematics(poses)
    v = (dV[2:] - dV[:-2]) / (2 * T_b)
    F = np.array([plat.static_forces(p) for p in poses[1:-1]])
    return dV[1:-1], v, F


class Flight:
    """The heave of ``references`` in ``mode`` at a 1 kHz bus: the core's run of it (``core``), and the core's
    controller (``drive_modes.bus_command`` with its state, as the controller node keeps it) for another plant."""

    def __init__(self, mode: str):
        self.plat = Platform.default().with_control(drive_mode=mode, exchange_rate=1000.0)
        ctrl = self.plat.params.control
        self.mode, self.m, self.T_b = mode_index(mode), ctrl.servo_steps_per_exchange, 1.0 / ctrl.exchange_rate
        self.x_ref, self.v_ref, self.F_ff = references(self.plat)
        self.pose0, self.F0 = self.plat.home.copy(), self.plat.static_forces(self.plat.home)
        self.core = run_cascade(self.plat, self.x_ref, self.v_ref, self.F_ff, self.pose0, np.zeros(6), self.F0)
        self.since, self.stop, self.guard = FOLLOWING, new_stop(), trip_guard(ctrl)
        self.I_x, self.I_v = np.zeros(6), bumpless_speed_integral(self.F0, self.F_ff[0])
        x0 = self.plat.inverse_kinematics(self.pose0)
        self.x_bus = quantize(x0, ctrl.encoder_resolution)
        self.start = start_command(self.mode, x0, np.zeros(6), self.F0, self.T_b)  # the command before the first

    def command(self, n: int, x: np.ndarray, limited: np.ndarray) -> np.ndarray:
        """Bus cycle n's command (3, 6) from the encoders x at t_n and the drives' limit flags; no trip."""
        self.since, command, _, tripped = bus_command(
            self.mode, n, self.since, x, self.x_bus, self.T_b, limited, self.x_ref[n], self.v_ref[n], self.F_ff[n],
            False, self.stop, self.guard, self.plat.bus_servo, self.I_x, self.I_v)
        assert tripped < 0
        self.x_bus = x
        return command

    def core_poses(self) -> np.ndarray:
        """The core's poses at the bus instants 0 .. BUS_CYCLES."""
        return self.core.pose[::self.m][:BUS_CYCLES + 1]


@pytest.mark.parametrize("mode", ["csp", "csv", "cst"])
def test_the_rig_s_world_flies_what_the_core_flies(mode):
    flight = Flight(mode)
    world = RigWorld(flight.plat, flight.pose0)
    pending, poses = flight.start, [world.pose]
    for n in range(BUS_CYCLES):
        x = np.array([world.sample(j)[0] for j in range(1, 7)])  # the encoders at t_n, as the TPDOs bring them
        command = flight.command(n, x, world.limited)
        world.step(pending)  # what the drives applied at t_n: the command sampled at t_(n-1)
        pending = command
        poses.append(world.pose)
    rig = np.array(poses)
    np.testing.assert_allclose(rig, flight.core_poses(), rtol=0, atol=1e-12)
    assert np.ptp(rig[:, 2]) > 1.9 * AMPLITUDE  # it moved: the heave was flown
