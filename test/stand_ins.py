"""Test nodes that stand between two nodes of the graph and change what passes: rogue traffic on the lockstep
topics, injected in order. The real publisher's topic is remapped for that one node (``remap``) to a private
topic; the stand-in takes it there and forwards, replaces or adds messages on the real topic, so that which
message the receiver gets first is decided by the test, not by a race."""

from __future__ import annotations

import time

from rclpy.node import Node
from ros_support import PERIOD_NS
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from stewart_lm.ros import interface as ifc
from stewart_lm.ros.timing import wall_timer

CTRL_CMD_1 = "/test/controller/actuator_1/command"  # where the controller's commands for drive 1 go
IK_REFERENCE = "/test/inverse_kinematics/reference"  # where inverse_kinematics' references go
ROGUE = 1e6  # [N] a rogue force command


def cycle(msg) -> int:
    return ifc.time_ns(msg.header.stamp) // PERIOD_NS


def remap(node: str, topic: str, private: str) -> list[str]:
    """ROS arguments that move ``node``'s ``topic`` (only that node's) to ``private``."""
    return ["-r", f"{node}:{topic}:={private}"]


class RogueCommands(Node):
    """Between the controller and drive 1: forwards the controller's commands, except for the cycles in
    ``rogue``: it sends the drive [1e6 N] instead, and the controller's own command only after the drive has
    run that cycle (it hears the drive's force), as a late duplicate."""

    def __init__(self, rogue):
        super().__init__("test_rogue_commands")
        self.rogue = set(rogue)
        self.held = {}
        self.pub = self.create_publisher(JointState, ifc.actuator_topic(1, "command"), ifc.LOCKSTEP_QOS)
        self.create_subscription(JointState, CTRL_CMD_1, self.on_command, ifc.LOCKSTEP_QOS)
        self.create_subscription(JointState, ifc.force_topic(1), self.on_force, ifc.LOCKSTEP_QOS)

    def on_command(self, msg):
        k = cycle(msg)
        if k in self.rogue:
            self.held[k] = msg
            self.pub.publish(ifc.joint_state(k * PERIOD_NS, [ifc.RAILS[0]], effort=[ROGUE]))
        else:
            self.pub.publish(msg)

    def on_force(self, msg):
        late = self.held.pop(cycle(msg), None)
        if late is not None:
            self.pub.publish(late)


class DuplicateCommand(Node):
    """Between the controller and drive 1: for cycle ``k`` it sends a rogue command and then the controller's,
    both before drive 1 can run cycle k (the controller's command for k - 1 is held back and sent after them,
    and drive 1 cannot run k before it ran k - 1); all else is forwarded."""

    def __init__(self, k):
        super().__init__("test_duplicate_command")
        self.k = k
        self.held = None
        self.pub = self.create_publisher(JointState, ifc.actuator_topic(1, "command"), ifc.LOCKSTEP_QOS)
        self.create_subscription(JointState, CTRL_CMD_1, self.on_command, ifc.LOCKSTEP_QOS)

    def on_command(self, msg):
        c = cycle(msg)
        if c == self.k - 1:
            self.held = msg
            return
        if c == self.k:
            self.pub.publish(ifc.joint_state(c * PERIOD_NS, [ifc.RAILS[0]], effort=[ROGUE]))
            self.pub.publish(msg)
            self.pub.publish(self.held)
            return
        self.pub.publish(msg)


class RogueReference(Node):
    """Between inverse_kinematics and the controller: from cycle ``start`` on, rail 1's position reference is
    replaced by ``position`` (the velocity and force feed-forward are left alone)."""

    def __init__(self, start: int, position: float):
        super().__init__("test_rogue_reference")
        self.start, self.position = start, position
        self.pub = self.create_publisher(JointState, ifc.REFERENCE, ifc.LOCKSTEP_QOS)
        self.create_subscription(JointState, IK_REFERENCE, self.on_reference, ifc.LOCKSTEP_QOS)

    def on_reference(self, msg):
        if cycle(msg) >= self.start:
            msg.position = [self.position, *list(msg.position)[1:]]
        self.pub.publish(msg)


class LateCommand(Node):
    """Between the controller and drive 1: forwards everything, the command for cycle 1 ``delay`` s late."""

    def __init__(self, delay):
        super().__init__("test_late_command")
        self.delay, self.late, self.due = delay, None, 0.0
        self.pub = self.create_publisher(JointState, ifc.actuator_topic(1, "command"), ifc.LOCKSTEP_QOS)
        self.create_subscription(JointState, CTRL_CMD_1, self.on_command, ifc.LOCKSTEP_QOS)
        wall_timer(self, 0.002, self.on_timer)

    def on_command(self, msg):
        if cycle(msg) == 1:
            self.late, self.due = msg, time.monotonic() + self.delay
        else:
            self.pub.publish(msg)

    def on_timer(self):
        if self.late is not None and time.monotonic() >= self.due:
            self.pub.publish(self.late)
            self.late = None


class ServiceCaller(Node):
    """Calls std_srvs/Trigger services of the platform: ``call(name)`` returns the future."""

    def __init__(self, *names: str):
        super().__init__("test_service_caller")
        self.request = Trigger.Request
        self.clients_by_name = {name: self.create_client(Trigger, name) for name in names}

    def call(self, name: str):
        return self.clients_by_name[name].call_async(self.request())
