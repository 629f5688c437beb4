"""Ready for the rig: namespaces (two platforms in one domain, a drive's index, a duplicate index),
the drives and the controller as lifecycle nodes, QoS per mode (docs/ros_interface.md)."""

from __future__ import annotations

import gc
import math
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

import rclpy  # noqa: E402
from rcl_interfaces.msg import Log  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy  # noqa: E402
from ros_support import PATIENT_GRAPH, PERIOD_NS, ROSOUT_QOS, Recorder, setpoint, sim_overrides  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from stewart_lm import Platform  # noqa: E402
from stewart_lm.params import ParameterError  # noqa: E402
from stewart_lm.ros import graph  # noqa: E402
from stewart_lm.ros import interface as ifc  # noqa: E402
from stewart_lm.ros.controller import Controller  # noqa: E402
from stewart_lm.ros.executor import spin  # noqa: E402
from stewart_lm.ros.linear_motor import LinearMotor  # noqa: E402

PLAT = Platform.default()
HOME = PLAT.home
SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
X0 = PLAT.inverse_kinematics(HOME)  # the carriages at home [m]
F0 = PLAT.static_forces(HOME)  # and their holding forces [N]
WALL = [Parameter("mode", value="wall_clock"), Parameter("use_sim_time", value=False)]


@pytest.fixture
def ros():
    rclpy.init(args=["test", *graph.ros_args(graph.param_files(), {})])
    executor = SingleThreadedExecutor()
    yield executor
    executor.shutdown()
    rclpy.try_shutdown()


def spin_until(executor, nodes, done, timeout: float = 10.0) -> bool:
    for node in nodes:
        executor.add_node(node)
    end = time.monotonic() + timeout
    while not done() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    return done()


class Feeder(Node):
    """Stands in for the rest of the platform around one drive: the carriage state of every cycle in, the
    drive's force out (lockstep: the stamps name the cycles)."""

    def __init__(self, namespace: str, j: int):
        super().__init__("feeder", namespace=namespace)
        self.j = j
        self.carriages = self.create_publisher(JointState, ifc.CARRIAGES, ifc.LOCKSTEP_QOS)
        self.command = self.create_publisher(JointState, ifc.actuator_topic(j, "command"), ifc.LOCKSTEP_QOS)
        self.forces: dict[int, float] = {}
        self.create_subscription(JointState, ifc.force_topic(j), self._on_force, ifc.LOCKSTEP_QOS, raw=True)
        self.reset = self.create_client(Trigger, ifc.actuator_topic(j, "reset"))

    def _on_force(self, raw: bytes) -> None:
        ns, (force,) = ifc.read(ifc.effort_cdr(self.j), raw)
        self.forces[ns // PERIOD_NS] = force

    def cycle(self, executor, k: int, command: float | None) -> float:
        """Cycle k: the command for it (if any), the carriages at rest at home; returns the drive's force."""
        if command is not None:
            self.command.publish(ifc.effort_cdr(self.j).encode(k * PERIOD_NS, (command,)))
        self.carriages.publish(ifc.CARRIAGES_CDR.encode(k * PERIOD_NS, [*map(float, X0), *[0.0] * 6]))
        assert spin_until(executor, [], lambda: k in self.forces), k  # noqa: B023 - called at once
        return self.forces[k]


def test_a_drive_s_index_comes_from_its_namespace_or_is_required(ros):
    drive = LinearMotor(namespace="/rig_a/actuator_3")
    assert (drive.j, drive.platform_ns) == (3, "/rig_a")
    assert drive.names["state"] == "/rig_a/actuator_3/state" and drive.names["carriages"] == "/rig_a/sim/carriages"
    assert drive.diag.hardware_id == "rig_a/actuator_3" and drive.diag.name == "/rig_a/actuator_3/linear_motor"
    named = LinearMotor(namespace="/rig_a", parameter_overrides=[Parameter("actuator", value=4)])
    assert (named.j, named.names["force"]) == (4, "/rig_a/sim/actuator_4/force")
    with pytest.raises(ParameterError, match=r"parameter 'actuator' is required: this drive's namespace '/rig_a' "
                                             r"does not name it \(<platform>/actuator_<j>\); allowed: 1..6"):
        LinearMotor(namespace="/rig_a")
    with pytest.raises(ParameterError, match=r"'actuator' = 2 but the namespace '/actuator_5' says 5"):
        LinearMotor(namespace="/actuator_5", parameter_overrides=[Parameter("actuator", value=2)])
    for node in (drive, named):
        node.destroy_node()


def test_a_destroyed_drive_takes_no_newer_drive_s_log_lines_with_it():
    """A drive destroyed in one run and collected by the garbage collector during the next: the next run's drive of
    the same name keeps its /rosout log lines. (rclpy's LifecycleNode kept the old rcl node alive until then, and
    its finalization unregistered that name's /rosout publisher: the log lines the suite's lockstep tests lost
    now and then, ``managed.ManagedNode``.)"""
    args = ["test", *graph.ros_args(graph.param_files(), {})]
    rclpy.init(args=args)
    old = LinearMotor(namespace="/logs/actuator_1")
    old.destroy_node()
    rclpy.try_shutdown()
    rclpy.init(args=args)
    try:
        listener, heard = Node("log_listener"), []
        listener.create_subscription(Log, "/rosout", lambda m: heard.append(m.msg), ROSOUT_QOS)
        new = LinearMotor(namespace="/logs/actuator_1")
        del old
        gc.collect()  # the old drive's Python object goes now, in the middle of the new one's run
        new.get_logger().warning("the newer drive speaks")
        executor = SingleThreadedExecutor()
        assert spin_until(executor, [listener], lambda: "the newer drive speaks" in heard, 10.0), heard
        executor.shutdown()
        for node in (new, listener):
            node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_a_drive_through_its_lifecycle(ros):
    """What a drive does in each state (docs/ros_interface.md, "Drive contract"): unconfigured no topics;
    inactive it holds and does not follow commands; active it follows them; HOLD (an invalid command, a second
    drive on its index) is left only by reset, not by activate; deactivate holds where it is; cleanup takes
    its topics down. A second drive of the same index is refused at configure."""
    drive = LinearMotor(namespace="/rigt/actuator_2")
    feeder = Feeder("/rigt", 2)
    state_topic = "/rigt/actuator_2/state"
    spin_until(ros, [drive, feeder], lambda: False, 0.3)
    assert drive.state == "UNCONFIGURED" and feeder.count_publishers(state_topic) == 0
    assert drive.diag.message.startswith("UNCONFIGURED")

    assert drive.trigger_configure() == SUCCESS and drive.state == "INACTIVE"
    assert spin_until(ros, [], lambda: feeder.count_publishers(state_topic) == 1
                      and feeder.carriages.get_subscription_count() == 1 and feeder.command.get_subscription_count())
    inactive = [feeder.cycle(ros, k, 300.0) for k in range(10)]
    assert max(map(abs, inactive)) < 1.0, inactive  # holds at rest; the 300 N commands are not followed

    assert drive.trigger_activate() == SUCCESS and drive.state == "ENABLED"
    active = [feeder.cycle(ros, k, 300.0) for k in range(10, 40)]
    print("force after activation [N]:", [round(f, 2) for f in active[::5]])
    assert active[-1] == pytest.approx(300.0, rel=0.01)  # follows the command (its current loop settled)

    feeder.cycle(ros, 40, math.nan)  # an invalid command: HOLD, from the force it gave (no jump)
    assert drive.state == "HOLD" and drive.diag.message.startswith("HOLD: command rejected")
    held = [feeder.cycle(ros, k, -300.0) for k in range(41, 50)]
    assert all(f == pytest.approx(300.0, rel=0.01) for f in held), held  # -300 N not followed
    assert drive.trigger_deactivate() == SUCCESS and drive.state == "INACTIVE"
    assert drive.trigger_activate() == SUCCESS and drive.state == "HOLD"  # activate does not leave HOLD
    assert "HOLD stays until reset" in drive.diag.message

    future = feeder.reset.call_async(Trigger.Request())  # the drive's reset service
    assert spin_until(ros, [], future.done)
    assert future.result().message == "HOLD -> ENABLED" and drive.state == "ENABLED"
    following = [feeder.cycle(ros, k, -300.0) for k in range(50, 110)]  # +300 -> -300 N: 15 ms to settle
    print("force after reset [N]:", [round(f, 2) for f in following[::10]])
    assert following[-1] == pytest.approx(-300.0, rel=0.01)

    twin = LinearMotor(namespace="/rigt/actuator_2")  # a second drive claiming actuator 2
    assert twin.trigger_configure() == FAILURE and twin.state == "UNCONFIGURED"
    assert twin.diag.message == ("configure refused: actuator 2 already has a drive (/rigt/actuator_2/linear_motor "
                                 "publishes /rigt/actuator_2/state); allowed: one drive per actuator index")
    twin.destroy_node()
    rogue = Node("rogue_drive", namespace="/rigt")  # one that never asked: the running drive notices within 1 s
    rogue.create_publisher(JointState, ifc.actuator_topic(2, "state"), ifc.LOCKSTEP_QOS)
    assert spin_until(ros, [rogue], lambda: drive.state == "HOLD", 3.0)
    assert drive.latched == ("2 drives publish /rigt/actuator_2/state: two claim actuator 2 (one drive per index "
                             "allowed)")
    ros.remove_node(rogue)
    rogue.destroy_node()
    assert spin_until(ros, [], lambda: feeder.count_publishers(state_topic) == 1)
    assert drive.on_reset(Trigger.Request(), Trigger.Response()).message == "HOLD -> ENABLED"

    assert drive.trigger_deactivate() == SUCCESS and drive.state == "INACTIVE"  # a controlled stop, then held
    stopped = [feeder.cycle(ros, k, 300.0) for k in range(110, 120)]
    assert all(f == pytest.approx(-300.0, rel=0.01) for f in stopped), stopped
    assert drive.trigger_cleanup() == SUCCESS and drive.state == "UNCONFIGURED"
    assert spin_until(ros, [], lambda: feeder.count_publishers(state_topic) == 0)
    assert drive.trigger_configure() == SUCCESS and drive.state == "INACTIVE"  # and up again
    for node in (drive, feeder):
        node.destroy_node()


class States(Node):
    """Stands in for the six drives and the inverse kinematics around the controller."""

    def __init__(self, namespace: str, mode: str = "lockstep"):
        super().__init__("states", namespace=namespace)
        qos = ifc.cycle_qos(mode)
        self.states = [self.create_publisher(JointState, ifc.actuator_topic(j, "state"), qos) for j in range(1, 7)]
        self.reference = self.create_publisher(JointState, ifc.REFERENCE, qos)
        self.commands: dict[int, dict[int, float]] = {j: {} for j in range(1, 7)}
        for j in range(1, 7):
            self.create_subscription(JointState, ifc.actuator_topic(j, "command"),
                                     lambda raw, j=j: self._on_command(j, raw), ifc.cycle_qos(mode, command=True),
                                     raw=True)
        self.reset = self.create_client(Trigger, ifc.CONTROLLER_RESET)

    def _on_command(self, j: int, raw: bytes) -> None:
        ns, (force,) = ifc.read(ifc.effort_cdr(j), raw)
        self.commands[j][ns] = force

    def cycle(self, k: int, x: np.ndarray, ref: np.ndarray | None) -> None:
        ns = k * PERIOD_NS
        if ref is not None:
            self.reference.publish(ifc.REFERENCE_CDR.encode(ns, [*ref, *[0.0] * 6, *F0]))
        for j in range(6):
            self.states[j].publish(ifc.state_cdr(j + 1).encode(ns, (float(x[j]), 0.0, float(F0[j]))))


def test_the_controller_through_its_lifecycle_and_back_from_a_feedback_stop(ros):
    """Inactive it holds where the actuators are, whatever the reference; activate follows the reference and is
    refused while the reference is beyond the following-error limit of the hold; a feedback stop ends the
    commands and is resumed by reset (no restart), holding where the actuators are."""
    controller = Controller(namespace="/rigc", parameter_overrides=[Parameter("feedback_timeout", value=0.3)])
    peer = States("/rigc")
    limit = PLAT.params.control.following_error_limit
    assert controller.trigger_configure() == SUCCESS
    assert spin_until(ros, [controller, peer], lambda: controller.started)  # the six command topics matched

    def run(ks, x, ref):
        for k in ks:
            peer.cycle(k, x, ref)
            assert spin_until(ros, [], lambda k=k: (k + 1) * PERIOD_NS in peer.commands[6]), k
        return np.array([[peer.commands[j][(k + 1) * PERIOD_NS] for j in range(1, 7)] for k in ks])

    assert controller.trigger_activate() == SUCCESS
    np.testing.assert_allclose(run(range(0, 10), X0, X0), [F0] * 10, atol=1e-6)  # at rest on the reference
    away = X0 + 2 * limit
    pulled = run(range(10, 12), X0, away)  # active: 1 mm of error pulls hard at once (measured 1890 N)
    assert np.all(pulled - F0 > 1000.0), pulled - F0
    run(range(12, 13), X0, X0)
    assert controller.trigger_deactivate() == SUCCESS
    held = run(range(13, 40), X0, away)  # inactive: the reference 1 mm away is not followed
    np.testing.assert_allclose(held, [F0] * 27, rtol=0, atol=1e-9)  # the holding forces, to rounding
    assert controller.trigger_activate() == FAILURE  # 1 mm from the hold: following it would be a jump
    assert "activate refused: the reference is 0.001 m from where the actuators hold" in controller.diag.message
    run(range(40, 42), X0, X0)
    assert controller.trigger_activate() == SUCCESS  # the reference back at the hold
    run(range(42, 50), X0, X0)

    assert spin_until(ros, [], lambda: controller.stopped, 3.0)  # no states for 0.3 s: the feedback stop
    stop = r"no feedback from actuator\(s\) \[([\d, ]+)\] for 0.3 s: commands stopped"
    named = re.match(stop, controller.diag.message)
    assert named, controller.diag.message  # the first ones past 0.3 s (all six fell silent together, but a
    silent = [int(j) for j in named.group(1).split(", ")]  # starved executor takes their last states apart)
    assert silent == sorted(set(silent)) and set(silent) <= set(range(1, 7)), silent
    peer.cycle(50, X0, X0)
    spin_until(ros, [], lambda: False, 0.2)
    assert 51 * PERIOD_NS not in peer.commands[1]  # stopped: no command
    future = peer.reset.call_async(Trigger.Request())
    assert spin_until(ros, [], future.done) and future.result().success, future.result()
    assert "resumed by reset after a feedback stop: holding where the actuators are" in controller.diag.message
    resumed = run(range(51, 60), X0, X0)
    np.testing.assert_allclose(resumed, [F0] * 9, rtol=0, atol=1e-9)  # holding where they are: no jump
    future = peer.reset.call_async(Trigger.Request())  # and reset again follows the reference (it is there)
    assert spin_until(ros, [], future.done) and future.result().message == "reset"
    assert controller.hold_reason is None
    for node in (controller, peer):
        node.destroy_node()


def test_wall_clock_qos_no_stale_command_reaches_a_restarted_drive(ros):
    """Wall-clock mode (the rig): the controller's commands are volatile, keep-last 1, with a lifespan, so a drive
    that (re)starts gets no command the controller sent before it was there; the measured states are
    sensor-data (best effort). In lockstep the same topics are reliable and latched (exactness)."""
    controller = Controller(namespace="/rigw", parameter_overrides=WALL)
    peer = States("/rigw", "wall_clock")
    assert controller.trigger_configure() == SUCCESS and controller.trigger_activate() == SUCCESS
    assert spin_until(ros, [controller, peer], lambda: controller.started)
    x = X0.copy()
    end = time.monotonic() + 5.0
    while not peer.commands[3] and time.monotonic() < end:
        now = controller.get_clock().now().nanoseconds
        for j in range(6):
            peer.states[j].publish(ifc.state_cdr(j + 1).encode(now, (float(x[j]), 0.0, float(F0[j]))))
        spin_until(ros, [], lambda: False, 0.01)
    assert peer.commands[3], "the controller commands drive 3"
    spin_until(ros, [], lambda: False, 0.2)  # the states stop: so do the commands; the last one was sent
    peer.destroy_publisher(peer.states[2])  # the stand-in for drive 3 goes
    assert spin_until(ros, [], lambda: controller.count_publishers("/rigw/actuator_3/state") == 0)
    drive = LinearMotor(namespace="/rigw/actuator_3", parameter_overrides=WALL)  # drive 3 (re)starts
    assert drive.trigger_configure() == SUCCESS and drive.trigger_activate() == SUCCESS
    assert spin_until(ros, [drive], lambda: controller.pubs[2].get_subscription_count() == 2)  # peer and drive
    spin_until(ros, [], lambda: False, 1.0)
    assert drive.commands == {} and drive.diag.message == "ENABLED: waiting for the first command"

    offered = controller.get_publishers_info_by_topic("/rigw/actuator_3/command")[0].qos_profile
    assert offered.durability == DurabilityPolicy.VOLATILE and offered.reliability == ReliabilityPolicy.RELIABLE
    assert offered.lifespan.nanoseconds == int(ifc.COMMAND_LIFESPAN * 1e9)
    state = drive.get_publishers_info_by_topic("/rigw/actuator_3/state")[0].qos_profile
    assert state.reliability == ReliabilityPolicy.BEST_EFFORT and state.durability == DurabilityPolicy.VOLATILE
    lockstep = ifc.cycle_qos("lockstep", command=True)
    assert lockstep.durability == DurabilityPolicy.TRANSIENT_LOCAL and lockstep.depth == 200
    for node in (controller, peer, drive):
        node.destroy_node()


@pytest.mark.slow
def test_two_platforms_side_by_side_in_one_domain(tmp_path):
    """rig_a as eleven processes (``-r __ns:=/rig_a``), rig_b composed in this process (namespace /rig_b), one
    ROS domain: each platform follows its own setpoint on its own clock and topics; nothing of either lands on
    the root names."""
    duration, lift = 0.25, 0.002
    env = graph.ros_environment(int(os.environ["ROS_DOMAIN_ID"]))
    overrides = {"real_time_factor": 0.0}
    node_overrides = sim_overrides(duration, 0.5, PATIENT_GRAPH)
    procs = graph.ProcessGraph(graph.param_files(), overrides, env, Path(tmp_path) / "rig_a", node_overrides,
                               namespace="rig_a")
    files = graph.param_files()
    rclpy.init(args=["test", *graph.ros_args(files, {})])
    try:
        rig_b = graph.composed_nodes(files, overrides, node_overrides, namespace="rig_b")
        recorders = {ns: Recorder(namespace=f"/{ns}", cli_args=["--ros-args", *graph.namespace_args(ns)],
                                  initial_setpoint=setpoint(HOME + np.array([0, 0, sign * lift, 0, 0, 0])))
                     for ns, sign in (("rig_a", 1.0), ("rig_b", -1.0))}
        root = Node("root_listener")

        def until() -> bool:
            for rec in recorders.values():
                rec.report_when_heard(graph.PLATFORM_NODES)
            return rig_b.sim.finished and procs.poll()["platform_sim"] is not None

        spin([*rig_b.nodes, *recorders.values(), root], until, linger=1.0)
        assert procs.poll()["platform_sim"] == 0
        on_root = {t: root.count_publishers(t) for t in ("/platform/pose", "/sim/carriages", "/actuator_1/state")}
        for rec in recorders.values():
            rec.drain()
        for node in [*rig_b.nodes, *recorders.values(), root]:
            node.destroy_node()
    finally:
        procs.stop()
        rclpy.try_shutdown()
    assert on_root == {"/platform/pose": 0, "/sim/carriages": 0, "/actuator_1/state": 0}, on_root
    n = round(duration * 1e9 / PERIOD_NS)
    for ns, sign in (("rig_a", 1.0), ("rig_b", -1.0)):
        rec = recorders[ns]
        t, poses = rec.pose_series(ifc.POSE)
        np.testing.assert_array_equal(t, np.arange(0, n + 1, 4) * PERIOD_NS)  # its own clock, every cycle
        print(f"{ns}: heave moved {(poses[-1, 2] - HOME[2]) * 1e3:+.6f} mm towards {sign * lift * 1e3:+.1f} mm")
        assert abs(poses[-1, 2] - (HOME[2] + sign * lift)) < 1e-6  # its own setpoint reached (to 1 um), not the other's
        names = {name for name, _, _ in rec.diagnostics}
        assert {f"/{ns}/actuator_{j}/linear_motor" for j in range(1, 7)} | {f"/{ns}/platform_sim"} <= names


def test_every_node_parameter_says_what_it_is(ros):
    """`ros2 param describe` of every parameter: a description, and whether it can change live."""
    from stewart_lm.ros.bringup import Bringup
    from stewart_lm.ros.forward_kinematics import ForwardKinematics
    from stewart_lm.ros.inverse_kinematics import InverseKinematics
    from stewart_lm.ros.platform_sim import PlatformSim

    nodes = [LinearMotor(namespace="/actuator_1"), Controller(), InverseKinematics(), ForwardKinematics(),
             PlatformSim(), Bringup()]
    for node in nodes:
        for name in node._parameters:
            if name == "use_sim_time" or name.startswith("start_type_description_service"):
                continue  # rclpy's own
            described = node.describe_parameter(name).description
            assert described.endswith(("(read at start-up)", "(may change live)")), (node.get_name(), name)
            assert len(described) > len("(read at start-up)") + 5, (node.get_name(), name, described)
        node.destroy_node()


def test_a_wall_clock_controller_back_from_a_feedback_stop_steps_on_six_new_states(ros):
    """On the wall clock the controller steps once all six drives' states are newer than its last step's; back
    from a feedback stop it waits for six new ones (it stepped on the first that came after states heard while
    stopped, with five missing: "callback failed", seen flying the CAN rig)."""
    controller = Controller(namespace="/wcfs", parameter_overrides=[*WALL, Parameter("feedback_timeout", value=0.3)])
    peer = States("/wcfs", "wall_clock")  # its command subscriptions, and the reset
    layouts = [ifc.state_cdr(j) for j in range(1, 7)]
    assert controller.trigger_configure() == SUCCESS
    assert spin_until(ros, [controller, peer], lambda: controller.started)
    assert controller.trigger_activate() == SUCCESS

    def states(ns, drives=range(1, 7)):
        for j in drives:
            controller.on_state(j, layouts[j - 1].encode(ns, [float(X0[j - 1]), 0.0, float(F0[j - 1])]))

    ns = controller.get_clock().now().nanoseconds
    states(ns)
    assert controller.steps == 1
    assert spin_until(ros, [], lambda: controller.stopped, 3.0)  # no states for 0.3 s: the feedback stop
    states(ns + 10**8)  # states while stopped: not stepped on
    assert controller.steps == 1
    future = peer.reset.call_async(Trigger.Request())
    assert spin_until(ros, [], future.done) and future.result().success, future.result()
    assert not controller.stopped
    states(ns + 10**9, range(1, 6))  # five of the six
    assert controller.steps == 1 and controller.diag.level != 2, controller.diag.message
    states(ns + 10**9, [6])
    assert controller.steps == 2
    for node in (controller, peer):
        node.destroy_node()
