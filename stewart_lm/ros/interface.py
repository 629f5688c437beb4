"""The ROS 2 contract of stewart_lm: topic names, QoS, message conversions, diagnostics (docs/ros_interface.md)."""

from __future__ import annotations

import math
import time

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from ..geometry import angles_to_quaternion, quaternion_to_angles
from . import cdr
from .node_support import wall_timer

FIXED_FRAME = "world"
RAILS = tuple(f"rail_{j}" for j in range(1, 7))
MOTOR_FIELDS = ("i_d", "i_q", "u_d", "u_q", "i_q_peak", "u_peak")

# Names are relative: every node of a platform runs in the platform's namespace (``-r __ns:=/rig_a``, a launch
# namespace, ``stewart-lm sim --namespace``) and a drive in ``<platform>/actuator_<j>``; in the root namespace they
# resolve to /platform/pose_setpoint etc. /clock and /diagnostics stay absolute (rclpy's time source and the
# diagnostic aggregator read them there); a namespaced lockstep platform remaps /clock into its namespace.
POSE_SETPOINT = "platform/pose_setpoint"
POSE = "platform/pose"
POSE_REFERENCE = "platform/pose_reference"
POSE_ESTIMATE = "platform/pose_estimate"
REFERENCE = "actuators/reference"
ACTUATORS_STATE = "actuators/state"
CARRIAGES = "sim/carriages"
CLOCK = "/clock"
DIAGNOSTICS = "/diagnostics"
MARKERS = "platform/markers"
RECORDER_PROGRESS = "sim/recorder_progress"
BALANCE = "balance/wrench"
PLATFORM_STOP = "platform/stop"  # std_srvs/Trigger, served by inverse_kinematics
PLATFORM_RESUME = "platform/resume"
PLATFORM_HOME = "platform/home"  # std_srvs/Trigger: the controlled stop, then home at the motion limits
CONTROLLER_RESET = "controller/reset"  # std_srvs/Trigger: clears a following-error trip or a feedback stop
MANAGED_NODES = tuple(f"actuator_{j}/linear_motor" for j in range(1, 7)) + ("controller",)  # lifecycle nodes,
# relative to the platform's namespace, in the order of their activation


def actuator_topic(j: int, leaf: str) -> str:
    """``actuator_<j>/<leaf>`` for state, command, motor, reset; j = 1..6 (the drive's own namespace)."""
    return f"actuator_{j}/{leaf}"


def force_topic(j: int) -> str:
    """Simulation-only coupling: the mean force drive j puts on the mechanism over a cycle."""
    return f"sim/actuator_{j}/force"


def join(namespace: str, name: str) -> str:
    """The absolute name of ``name`` in ``namespace`` (an absolute name stays as it is)."""
    return name if name.startswith("/") else f"{namespace.rstrip('/')}/{name}"


# Lockstep traffic: reliable and deep enough that no cycle's message is ever dropped under load; transient
# local, so that a node whose subscription matches late still receives the first cycles (start-up races).
# Exactness needs every message: this is what makes the graph equal the in-process simulation.
LOCKSTEP_QOS = QoSProfile(depth=200, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Wall-clock commands: volatile (never latched: a drive that (re)starts gets no old command), keep-last 1 (only
# the newest counts), reliable, and a lifespan: a command older than COMMAND_LIFESPAN is never delivered.
COMMAND_LIFESPAN = 0.1  # [s]
WALL_COMMAND_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE,
                              lifespan=Duration(nanoseconds=int(COMMAND_LIFESPAN * 1e9)))
# Wall-clock measurements and the other per-cycle streams: sensor-data style (best effort, volatile, keep-last
# 5): a lost sample is replaced by the next one and never holds a writer back.
WALL_STREAM_QOS = QoSProfile(depth=5, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)


def cycle_qos(mode: str, command: bool = False) -> QoSProfile:
    """The QoS of a per-cycle topic in ``mode`` (docs/ros_interface.md, "QoS"): lockstep: every message,
    latched for late joiners; wall_clock: commands volatile keep-last 1 with a lifespan, the rest sensor-data."""
    if mode == "lockstep":
        return LOCKSTEP_QOS
    return WALL_COMMAND_QOS if command else WALL_STREAM_QOS


# User setpoints: reliable, a short queue (only the newest matters).
SETPOINT_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
DIAGNOSTICS_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
# Recorder progress: reaches a late-matching platform_sim too; deep enough for the reports of many recorders
# that arrive between two of its callbacks (a keep-last reader keeps the newest n of all writers together).
PROGRESS_QOS = QoSProfile(depth=64, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
PROGRESS_EVERY = 10  # cycles between a recorder's progress reports (platform_sim's window must be larger)

# The CDR layouts of the per-cycle topics (published and taken serialized, stewart_lm/ros/cdr.py).
CARRIAGES_CDR = cdr.JointStateLayout(RAILS, 6, 6, 0)  # position, velocity
REFERENCE_CDR = cdr.JointStateLayout(RAILS, 6, 6, 6)  # position, velocity feed-forward, force feed-forward
ACTUATORS_STATE_CDR = cdr.JointStateLayout(RAILS, 6, 6, 6)  # encoder position, speed, force
MOTOR_CDR = cdr.JointStateLayout(MOTOR_FIELDS, 0, 0, 6)
POSE_CDR = cdr.PoseStampedLayout(FIXED_FRAME)


def state_cdr(j: int) -> cdr.JointStateLayout:
    """/actuator_j/state: encoder position [m], speed [m/s], force [N] of rail_j."""
    return cdr.JointStateLayout([RAILS[j - 1]], 1, 1, 1)


def effort_cdr(j: int, n: int = 1) -> cdr.JointStateLayout:
    """rail_j with n efforts: a force command or force (n = 1), a voltage command [u_d, u_q] (n = 2)."""
    return cdr.JointStateLayout([RAILS[j - 1]], 0, 0, n)


def read(layout: cdr.JointStateLayout, data: bytes) -> tuple[int, tuple[float, ...]] | str:
    """(stamp [ns], values) of a serialized JointState of ``layout``, or why it is not one."""
    got = layout.decode(data)
    if got is not None:
        return got
    try:
        f = cdr.decode_joint_state(data)
    except cdr.CdrError as exc:
        return f"not a sensor_msgs/JointState ({exc})"
    return (f"names {list(f.name)} with {len(f.position)} positions, {len(f.velocity)} velocities, "
            f"{len(f.effort)} efforts (effort {list(f.effort)}); need names {list(layout.names)} with "
            "{} positions, {} velocities, {} efforts".format(*layout.counts))


def pose_bytes(pose: np.ndarray, ns: int) -> bytes:
    """Paper pose -> serialized PoseStamped in the fixed frame (what ``pose_msg`` builds, without the object)."""
    return POSE_CDR.encode(ns, pose[:3].tolist(), angles_to_quaternion(*pose[3:]).tolist())


def time_msg(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def time_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def pose_msg(pose: np.ndarray, ns: int, frame: str = FIXED_FRAME) -> PoseStamped:
    """Paper pose [x, y, z, phi, theta, psi] -> PoseStamped (orientation quaternion of Rz Ry Rx)."""
    msg = PoseStamped()
    msg.header.stamp = time_msg(ns)
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in pose[:3])
    q = angles_to_quaternion(*pose[3:])
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in q)
    return msg


def wrench_msg(loads: np.ndarray, ns: int, frame: str) -> WrenchStamped:
    """[Fx, Fy, Fz, Mx, My, Mz] (N, N m) -> WrenchStamped in ``frame``."""
    msg = WrenchStamped()
    msg.header.stamp = time_msg(ns)
    msg.header.frame_id = frame
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, m.x, m.y, m.z = (float(v) for v in loads)
    return msg


def quaternion_norm(msg: PoseStamped) -> float:
    o = msg.pose.orientation
    return math.sqrt(o.x * o.x + o.y * o.y + o.z * o.z + o.w * o.w)


def pose_from_msg(msg: PoseStamped) -> np.ndarray:
    """PoseStamped -> paper pose; the caller has checked finiteness and the quaternion norm."""
    p, o = msg.pose.position, msg.pose.orientation
    return np.concatenate([[p.x, p.y, p.z], quaternion_to_angles(o.x, o.y, o.z, o.w)])


def joint_state(ns: int, names, position=(), velocity=(), effort=()) -> JointState:
    msg = JointState()
    msg.header.stamp = time_msg(ns)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


class RecorderProgress:
    """What a recorder tells platform_sim so that the lockstep never outruns it (docs/ros_interface.md):
    a ``std_msgs/Header`` on /sim/recorder_progress, frame_id = the recorder's node name, stamp = the newest
    cycle it has written of its densest topic (/sim/carriages, the first message of every cycle, for a recorder
    of every topic: /clock, every ``clock_decimation`` cycles, would overstate one that takes its topics in
    turns; /clock for one that records only observation-rate topics); sent at start-up (stamp 0) and on every
    ``every``-th message of that topic."""

    def __init__(self, node: Node, every: int = PROGRESS_EVERY):
        self._pub = node.create_publisher(Header, RECORDER_PROGRESS, PROGRESS_QOS)
        self._name = node.get_fully_qualified_name()
        self._heard, self._every = 0, every
        self._send(0)

    def heard(self, stamp_ns: int) -> None:
        """A message of the cycle stamped ``stamp_ns`` is written; report every ``every``-th."""
        self._heard += 1
        if self._heard % self._every == 0:
            self._send(stamp_ns)

    def _send(self, ns: int) -> None:
        self._pub.publish(Header(stamp=time_msg(ns), frame_id=self._name))


class Diagnostics:
    """One node's /diagnostics status, in diagnostic_updater's manner (docs/ros_interface.md, "Diagnostics"),
    named by the node's fully qualified name (two platforms in one domain keep theirs apart).

    The node's state (``set``: level, message, values: what it is doing, its safe state included) and its
    rejected inputs (``reject``: counted per kind) make one DiagnosticStatus, recomputed and published every
    ``period`` (1 s), and at once when the state changes or a period's first rejection comes, at most every
    ``min_interval`` (0.1 s): a fault that repeats every cycle cannot flood /diagnostics. A period with
    rejections is WARN at least and says so ("...; rejected in the last 1.0 s: setpoint 3"); the next period
    without drops back to the state. Values: the state's, ``rejected_<kind>`` (since start) with the newest
    reason (``newest_<kind>``), and ``loop_rate_hz``: the node's cycles (``cycle()``) over the last period. The
    log gets the first ``LOG_PER_PERIOD`` rejections of a kind per period in full, then one line that the rest
    are only counted."""

    LOG_PER_PERIOD = 10

    def __init__(self, node: Node, hardware_id: str = "stewart_lm", period: float = 1.0, min_interval: float = 0.1):
        self.node, self.name, self.hardware_id = node, node.get_fully_qualified_name(), hardware_id
        self.period, self.min_interval = period, min_interval
        self.level = DiagnosticStatus.OK
        self.message = "starting"
        self.values: dict[str, str] = {}
        self.counts: dict[str, int] = {}  # rejections since start, per kind
        self.in_period: dict[str, int] = {}  # rejections of the current period
        self.cycles, self._cycles0 = 0, 0
        self._period0 = self._published = time.monotonic()
        self._dirty = False
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        wall_timer(node, min_interval, self._on_timer)

    def set(self, level: int, message: str, **values) -> None:
        changed = level != self.level or message != self.message
        self.level, self.message = level, message
        self.values.update({k: str(v) for k, v in values.items()})
        if changed:
            self._dirty = True
            self._flush()

    def reject(self, kind: str, message: str) -> None:
        """Count and report a rejected input; the node carries on."""
        self.counts[kind] = self.counts.get(kind, 0) + 1
        n = self.in_period[kind] = self.in_period.get(kind, 0) + 1
        self.values[f"rejected_{kind}"], self.values[f"newest_{kind}"] = str(self.counts[kind]), message
        if n <= self.LOG_PER_PERIOD:
            self.node.get_logger().warning(message)
        elif n == self.LOG_PER_PERIOD + 1:
            self.node.get_logger().warning(f"more '{kind}' rejections this period: counted on /diagnostics only")
        if n == 1:
            self._dirty = True
            self._flush()

    def cycle(self) -> None:
        """One loop cycle of the node done (for ``loop_rate_hz``)."""
        self.cycles += 1

    def status(self, rejected: dict[str, int]) -> DiagnosticStatus:
        """The state, raised to WARN at least by ``rejected`` (counts per kind of the period)."""
        level, message = self.level, self.message
        if rejected:
            level = bytes([max(level[0] if isinstance(level, bytes) else int(level), DiagnosticStatus.WARN[0])])
            message += f"; rejected in the last {self.period:g} s: " + ", ".join(
                f"{k} {n}" for k, n in sorted(rejected.items()))
        status = DiagnosticStatus(level=level, name=self.name, message=message, hardware_id=self.hardware_id)
        status.values = [KeyValue(key=k, value=v) for k, v in sorted(self.values.items())]
        return status

    def publish(self, rejected: dict[str, int] | None = None) -> None:
        msg = DiagnosticArray(status=[self.status(self.in_period if rejected is None else rejected)])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self._pub.publish(msg)
        self._published, self._dirty = time.monotonic(), False

    def _flush(self) -> None:
        if time.monotonic() - self._published >= self.min_interval:
            self.publish()

    def _on_timer(self) -> None:
        now = time.monotonic()
        if now - self._period0 >= self.period:
            self.values["loop_rate_hz"] = f"{(self.cycles - self._cycles0) / (now - self._period0):.1f}"
            ended, self.in_period = self.in_period, {}
            self._period0, self._cycles0 = now, self.cycles
            self.publish(ended)
        elif self._dirty:
            self._flush()


def platform_markers(geometry, pose: np.ndarray, ns: int):
    """visualization_msgs/MarkerArray of the platform for RViz / Foxglove: rails, arms, carriages, the top."""
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker, MarkerArray

    from ..kinematics import leg_points

    _, carriages, joints = leg_points(geometry, pose)

    def marker(mid, kind, points, rgb, width):
        m = Marker(id=mid, type=kind, action=Marker.ADD, ns="stewart_lm")
        m.header.stamp = time_msg(ns)
        m.header.frame_id = FIXED_FRAME
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = width
        m.color.r, m.color.g, m.color.b, m.color.a = (*rgb, 1.0)
        m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points]
        return m

    rails = geometry.rail_ends().reshape(12, 3)
    arms = [p for j in range(6) for p in (carriages[j], joints[j])]
    return MarkerArray(markers=[
        marker(0, Marker.LINE_LIST, rails, (0.6, 0.6, 0.6), 0.01),
        marker(1, Marker.LINE_LIST, arms, (0.1, 0.4, 0.9), 0.008),
        marker(2, Marker.CUBE_LIST, carriages, (0.9, 0.2, 0.2), 0.04),
        marker(3, Marker.LINE_STRIP, [*joints, joints[0]], (0.1, 0.7, 0.2), 0.015),
    ])
