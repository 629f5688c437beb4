"""Loops that are right when a cycle comes late: the cascade on a wall clock whose cycles come up to 2 ms late
takes each period from the stamps (``ros.timing.sample_period`` in wall-clock mode, what the controller and the
drive nodes call) for its speed estimate and its integrals; with the nominal period a late cycle reads as a
speed 1 + late / T times the true one and is integrated into the loop. The plant, the current loop and the
reference run on the true time; the loops are the nodes' kernels (``drive_modes.bus_command``)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")  # the nodes' timing (stewart_lm.ros.timing)

from stewart_lm import Platform  # noqa: E402
from stewart_lm.control import quantize  # noqa: E402
from stewart_lm.drive import drive_cycle, initial_drive_state  # noqa: E402
from stewart_lm.drive_modes import CST, bus_command  # noqa: E402
from stewart_lm.mechanism import mechanism_step  # noqa: E402
from stewart_lm.ros.timing import sample_period  # noqa: E402
from stewart_lm.simulation import carriage_velocities  # noqa: E402
from stewart_lm.supervision import FOLLOWING, bumpless_speed_integral, new_stop, trip_guard  # noqa: E402

# What wall-clock mode runs here (the 4 kHz servo cannot be held by Python on a timer): cst at 1 kHz, the trip off
# (this measures the loop itself).
PLAT = Platform.default().with_control(servo_rate=1000.0, exchange_rate=1000.0, following_error_limit=1.0)
AMPLITUDE, FREQUENCY = 0.005, 1.0  # heave [m], [Hz]: the new user's trial of the drive-modes issue


def heave(t: float) -> tuple[np.ndarray, np.ndarray]:
    """The reference pose and its rates at t [s]."""
    pose, rates = PLAT.home.copy(), np.zeros(6)
    pose[2] += AMPLITUDE * np.sin(2 * np.pi * FREQUENCY * t)
    rates[2] = AMPLITUDE * 2 * np.pi * FREQUENCY * np.cos(2 * np.pi * FREQUENCY * t)
    return pose, rates


def wall_clock_run(late: np.ndarray, measured: bool) -> np.ndarray:
    """The closed loop over len(late) cycles, cycle k lasting T_s + late[k] [s] (the plant, the current loop's
    periods and the reference run on the true time), the loops given the measured period or the nominal one.
    Returns the carriages' tracking errors [m] at the samples."""
    ctrl, motor = PLAT.params.control, PLAT.params.motor
    T, T_c = 1.0 / ctrl.servo_rate, 1.0 / ctrl.current_rate
    current_loop, servo, margs = PLAT.current_loop, PLAT.bus_servo, PLAT.mechanism.args
    pose, twist = PLAT.home.copy(), np.zeros(6)
    F0 = PLAT.static_forces(pose)
    drives = [initial_drive_state(F0[j] / motor.K_F, 0.0, current_loop) for j in range(6)]
    I_x, I_v = np.zeros(6), bumpless_speed_integral(F0, F0)
    x_prev = quantize(PLAT.inverse_kinematics(pose), ctrl.encoder_resolution)
    since, stop, guard, limited = FOLLOWING, new_stop(), trip_guard(ctrl), np.zeros(6, bool)
    schedule = PLAT.schedule(pose)
    force, applied, ns, ns_prev = np.zeros(6), F0.copy(), 0, None
    errors = []
    for k, extra in enumerate(late):
        t = ns * 1e-9
        ref_pose, ref_rates = heave(t)
        x_ref = PLAT.inverse_kinematics(ref_pose)
        v_ref = carriage_velocities(PLAT, ref_pose, ref_rates)
        x = quantize(PLAT.inverse_kinematics(pose, False), ctrl.encoder_resolution)
        errors.append(x - x_ref)
        dt = sample_period(ns, ns_prev, T, "wall_clock") if measured else T
        since, command, _, _ = bus_command(CST, k, since, x, x_prev, dt, limited, x_ref, v_ref,
                                           PLAT.static_forces(ref_pose), False, stop, guard, servo, I_x, I_v,
                                           schedule, *PLAT.mechanism.args[:4])
        x_prev, ns_prev = x, ns
        period = T + extra
        v = carriage_velocities(PLAT, pose, twist)
        for j in range(6):  # the command of the cycle before (command_delay 1), the current loop on its own clock
            force[j] = drive_cycle(drives[j], applied[j] / motor.K_F, x[j], v[j], int(round(period / T_c)),
                                  current_loop)
        applied = command[0].copy()
        pose, twist = mechanism_step(pose, twist, force, np.zeros(6), period, 1, *margs)
        ns += int(round(period * 1e9))
    return np.array(errors)


@pytest.fixture(scope="module")
def late_cycles() -> np.ndarray:
    """1.5 s of cycles, one in ten late by up to 2 ms (uniform), the rest on time."""
    rng = np.random.default_rng(20)
    n = 1500
    return np.where(rng.random(n) < 0.1, rng.uniform(0.0, 2e-3, n), 0.0)


def test_late_cycles_read_as_the_speed_they_are_and_the_platform_tracks(late_cycles):
    """With the measured period the heave is tracked as on time (RMS carriage error after the first 0.5 s, all six:
    measured 0.89 um on time, 1.11 um with the late cycles; bound 3 um); with the nominal period the same late
    cycles give 44 um (each reads as a speed error of up to 3x, kicks the speed integral): the bound fails."""
    keep = slice(500, None)
    on_time = np.sqrt(np.mean(wall_clock_run(np.zeros_like(late_cycles), True)[keep] ** 2))
    measured = np.sqrt(np.mean(wall_clock_run(late_cycles, True)[keep] ** 2))
    nominal = np.sqrt(np.mean(wall_clock_run(late_cycles, False)[keep] ** 2))
    print(f"RMS carriage error: on time {on_time * 1e6:.2f} um, late cycles measured {measured * 1e6:.2f} um, "
          f"nominal {nominal * 1e6:.2f} um")
    assert on_time < 3e-6 and measured < 3e-6
    assert nominal > 3e-6  # today's nominal-period speed fails the same bound
