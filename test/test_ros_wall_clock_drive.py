"""A drive on the wall clock, as on a rig: the command watchdog at its timeout, duplicate commands rejected
(docs/ros_interface.md, "A late, lost or duplicate bus cycle"). The drive node is real; the test feeds it the
carriage states and commands a rig's bus would bring, serialized as on the wire, at the servo rate."""

from __future__ import annotations

import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from stewart_lm import Platform  # noqa: E402
from stewart_lm.drive import WINDING  # noqa: E402
from stewart_lm.ros import graph  # noqa: E402
from stewart_lm.ros import interface as ifc  # noqa: E402
from stewart_lm.ros.linear_motor import LinearMotor  # noqa: E402

PLAT = Platform.default()
X0 = PLAT.inverse_kinematics(PLAT.home)
F0 = PLAT.static_forces(PLAT.home)
M0 = PLAT.gains.tuning_mass  # [kg] the scheduled mass in a csp command
TIMEOUT = 1.0  # [s] the drive's command_timeout here


@pytest.fixture
def drive():
    rclpy.init(args=["test", *graph.ros_args(graph.param_files(), {})])
    node = LinearMotor(namespace="/wcd/actuator_2", parameter_overrides=[
        Parameter("mode", value="wall_clock"), Parameter("use_sim_time", value=False),
        Parameter("command_timeout", value=TIMEOUT), Parameter("control.drive_mode", value="csp"),
        Parameter("control.exchange_rate", value=1000.0)])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    node.trigger_configure()
    node.trigger_activate()
    yield node, executor
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


def run(drive, executor, seconds: float, commands: bool) -> None:
    """``seconds`` of servo cycles (every 250 us of wall time, as best this process can): carriage states at rest
    at home, and every fourth a csp command to hold there (stamped with the sample's time)."""
    command_cdr = ifc.command_cdr(2, "csp")
    end, k = time.monotonic() + seconds, 0
    while time.monotonic() < end:
        ns = drive.get_clock().now().nanoseconds
        drive.on_carriages(ifc.CARRIAGES_CDR.encode(ns, [*map(float, X0), *[0.0] * 6]))
        if commands and k % 4 == 0:
            drive.on_command(command_cdr.encode(ns, (float(X0[1]), 0.0, float(F0[1]), M0)))
        executor.spin_once(timeout_sec=0.00025)
        k += 1


def test_the_wall_clock_command_watchdog_holds_at_its_timeout(drive):
    """Commands stop: the drive goes on extrapolating, then holding its setpoint, and enters HOLD once no command
    came for ``command_timeout`` s of its awake time (its own pauses do not count), and before 1.5 times it (the
    watchdog ticks every 10 ms; a starved process ticks late, by 0.16 s here with ten other processes on the two
    cores): a watchdog at twice the timeout fails."""
    node, executor = drive
    run(node, executor, 0.3, commands=True)
    assert node.state == "ENABLED" and node.history is not None
    last = node.last_command_wall
    run(node, executor, 0.3, commands=False)
    assert node.state == "ENABLED"  # the setpoint held, the watchdog not yet due
    end = time.monotonic() + 10.0
    while node.state != "HOLD" and time.monotonic() < end:
        run(node, executor, 0.05, commands=False)
    assert node.state == "HOLD" and node.diag.message == f"HOLD: no command for {TIMEOUT} s"
    waited = node.last_command_wall - last  # entering HOLD stamps the awake time
    print(f"HOLD after {waited:.3f} s of awake time without a command (timeout {TIMEOUT} s)")
    assert TIMEOUT <= waited <= 1.5 * TIMEOUT
    held = node.force
    run(node, executor, 0.05, commands=False)
    assert node.force == pytest.approx(held, abs=5.0)  # its own loops hold the carriage: no jump


def test_a_wall_clock_command_not_newer_than_the_newest_is_rejected(drive):
    """A duplicate (the same stamp again) or an older command is rejected and counted; the newest stands."""
    node, executor = drive
    run(node, executor, 0.1, commands=True)
    newest = node.history_ns[0]
    command_cdr = ifc.command_cdr(2, "csp")
    node.on_command(command_cdr.encode(newest, (float(X0[1]) + 0.01, 0.0, float(F0[1]), M0)))
    node.on_command(command_cdr.encode(newest - 1_000_000, (float(X0[1]) - 0.01, 0.0, float(F0[1]), M0)))
    assert node.diag.counts == {"command": 2} and node.history_ns[0] == newest
    assert node.history[0, 0, 0] == pytest.approx(X0[1], abs=1e-12) and node.state == "ENABLED"
    assert np.isfinite(node.force)


def test_a_winding_at_its_thermal_limit_puts_the_drive_into_hold_with_error():
    """A drive whose winding reaches its limit within a second of holding the platform (a 0.1 s time constant and a
    0.5 A continuous rating against the 2 A it holds, no foldback) enters HOLD, latched, its diagnostics at ERROR
    naming the winding and its limit; its motor values carry the winding's rise."""
    rclpy.init(args=["test", *graph.ros_args(graph.param_files(), {})])
    node = LinearMotor(namespace="/wcd/actuator_2", parameter_overrides=[
        Parameter("mode", value="wall_clock"), Parameter("use_sim_time", value=False),
        Parameter("command_timeout", value=TIMEOUT), Parameter("control.drive_mode", value="csp"),
        Parameter("control.exchange_rate", value=1000.0), Parameter("motor.thermal_time_constant", value=0.1),
        Parameter("motor.i_continuous", value=0.5), Parameter("motor.thermal_protection", value="trip")])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        node.trigger_configure()
        node.trigger_activate()
        run(node, executor, 1.5, commands=True)
        assert node.state == "HOLD" and "winding at its thermal limit" in node.latched, (node.state, node.latched)
        assert "motor.winding_limit 80 K" in node.latched
        assert node.diag.level == DiagnosticStatus.ERROR
        assert node.el[WINDING] >= 80.0 * 0.99
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
