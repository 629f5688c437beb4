"""Node parameters (docs/ros_interface.md, "Parameters"): the overrides of a process graph reach each node, a value
out of range stops a node at start-up with a message naming it and the allowed range, only platform_sim's
duration changes while running, and mode and use_sim_time must agree."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

import rclpy  # noqa: E402

from stewart_lm import Platform  # noqa: E402
from stewart_lm.ros import graph  # noqa: E402

PLAT = Platform.default()


def write_params(path, text: str) -> str:
    path.write_text(text)
    return str(path)


def test_process_overrides_reach_per_node_parameters():
    """The exact arguments ProcessGraph gives platform_sim, resolved by rcl for a node of that name."""
    overrides = graph.overrides_file({}, {"platform_sim": {"drive_timeout": 0.3, "start_delay": 1.5}},
                                     graph.NODE_MODULES)
    argv = dict(graph.node_commands([*graph.param_files(), overrides]))["platform_sim"]
    context = rclpy.Context()
    try:
        rclpy.init(args=["platform_sim", *argv[argv.index("--ros-args"):]], context=context)
        node = rclpy.create_node("platform_sim", context=context)
        values = {n: node.declare_parameter(n, -1.0).value for n in ("drive_timeout", "start_delay")}
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        Path(overrides).unlink()
    print("platform_sim parameters in process mode:", values)
    assert values == {"drive_timeout": 0.3, "start_delay": 1.5}


@pytest.mark.parametrize("module, args, names, with_config", [
    ("linear_motor", ["-p", "actuator:=7"], ["'actuator'", "allowed [0, 6]"], False),
    ("platform_sim", ["--params-file", "K_F"], ["'motor.K_F'", "allowed (0.0, 100000.0]"], False),
    ("platform_sim", ["-p", "mode:=fast"], ["'mode'", "allowed: lockstep, wall_clock"], False),
    ("platform_sim", ["-p", "mode:=fast"], ["'mode'", "allowed: lockstep, wall_clock"], True),  # over graph.yaml
    ("platform_sim", ["-p", "recorder_window:=150"], ["'recorder_window'", "allowed [20, 100]"], False),
    ("platform_sim", ["-p", "clock_decimation:=20"], ["recorder_window = 50", "at least 4 x clock_decimation = 80"],
     False),
    ("recorder", ["-p", "profile:=everything"], ["'profile'", "allowed: analysis, all"], False),
    ("controller", ["-p", "control.drive_mode:=csp", "-p", "control.exchange_rate:=3000.0"],
     ["'control.servo_rate' / 'control.exchange_rate'", "must be a whole number"], False),
], ids=["actuator", "K_F", "mode", "mode-over-config", "recorder-window", "window-vs-clock", "recorder-profile",
        "exchange-rate"])
def test_parameter_out_of_range_stops_the_node(tmp_path, capfd, module, args, names, with_config):
    """The node's console-script body (``main``, as ``ros2 run`` starts it, here in this process): exit code 2 and
    one message naming the parameter and what is allowed, no traceback."""
    import importlib
    import signal

    bad_kf = write_params(tmp_path / "bad.yaml", "/**:\n  ros__parameters:\n    motor:\n      K_F: -1.0\n")
    args = [bad_kf if a == "K_F" else a for a in args]
    files = [a for f in graph.param_files() for a in ("--params-file", f)] if with_config else []
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        code = importlib.import_module(f"stewart_lm.ros.{module}").main([module, "--ros-args", *files, *args])
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    err = capfd.readouterr().err
    print(err.strip())
    assert code == 2
    assert "parameter error" in err and "Traceback" not in err
    for name in names:
        assert name in err


def test_a_bad_parameter_ends_the_process_with_its_message():
    """The same as a process of its own (what ``ros2 run`` starts): exit code 2, the message, no traceback."""
    env = graph.ros_environment(int(os.environ["ROS_DOMAIN_ID"]))
    result = subprocess.run([sys.executable, "-m", "stewart_lm.ros.linear_motor", "--ros-args", "-p", "actuator:=7"],
                            env=env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert "parameter error" in result.stderr and "'actuator'" in result.stderr and "allowed [0, 6]" in result.stderr
    assert "Traceback" not in result.stderr


def test_platform_sim_takes_only_a_duration_while_running():
    """`duration` may change while running (0: run on, as `stewart-lm run` does to bring the platform home after
    Ctrl-C); any other parameter (read-only, described with its range), or a duration out of range, is refused
    with the reason, and nothing changes."""
    from rclpy.parameter import Parameter

    from stewart_lm.ros.platform_sim import PlatformSim

    rclpy.init(args=["test", *graph.ros_args(graph.param_files(), {})])
    try:
        sim = PlatformSim()
        ok, negative, other, platform = (sim.set_parameters([p])[0] for p in (
            Parameter("duration", value=0.0), Parameter("duration", value=-1.0), Parameter("mode", value="wall_clock"),
            Parameter("motor.K_F", value=1.0)))
        assert ok.successful and sim.duration == 0.0
        assert not negative.successful and "allowed: seconds in [0, 1e9]" in negative.reason
        assert not other.successful and other.reason == "Trying to set a read-only parameter: mode."
        assert not platform.successful and "read-only" in platform.reason
        assert sim.mode == "lockstep" and sim.get_parameter("mode").value == "lockstep"
        assert sim.get_parameter("motor.K_F").value == PLAT.params.motor.K_F
        timeout = sim.describe_parameter("drive_timeout")
        assert timeout.read_only and timeout.additional_constraints == "allowed: [0.01, 3600.0]"
        assert not sim.describe_parameter("duration").read_only
        sim.destroy_node()
    finally:
        rclpy.try_shutdown()


@pytest.mark.parametrize("mode, sim_time", [("lockstep", False), ("wall_clock", True)])
def test_mode_and_use_sim_time_must_agree(mode, sim_time):
    """A lockstep node on the wall clock would find every simulated stamp stale (and the reverse): refused at
    start-up, naming both."""
    from rclpy.parameter import Parameter

    from stewart_lm.params import ParameterError
    from stewart_lm.ros.inverse_kinematics import InverseKinematics

    rclpy.init(args=["test", *graph.ros_args(graph.param_files(), {})])
    try:
        with pytest.raises(ParameterError, match=f"'mode' = '{mode}' needs use_sim_time = {str(not sim_time).lower()}"):
            InverseKinematics(parameter_overrides=[Parameter("mode", value=mode),
                                                   Parameter("use_sim_time", value=sim_time)])
    finally:
        rclpy.try_shutdown()
