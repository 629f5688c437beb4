"""The ROS 2 contract of stewart_lm: QoS, message conversions, the per-cycle CDR layouts, the recording gate's
progress (docs/ros_interface.md); the names themselves are ``stewart_lm.topics``."""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from ..geometry import angles_to_quaternion, quaternion_to_angles
from ..topics import (  # noqa: F401 - the names, for the nodes as ifc.<NAME>
    ACTUATORS_STATE,
    BALANCE,
    BALANCE_FRAME,
    CARRIAGES,
    CLOCK,
    CONTROLLER_RESET,
    DIAGNOSTICS,
    FIXED_FRAME,
    FREE_FLIGHT_STATE,
    MARKERS,
    MOTOR_FIELDS,
    PLATFORM_HOME,
    PLATFORM_RESUME,
    PLATFORM_STATE,
    PLATFORM_STOP,
    POSE,
    POSE_ESTIMATE,
    POSE_REFERENCE,
    POSE_SETPOINT,
    RAILS,
    RECORDER_PROGRESS,
    REFERENCE,
    TWIST,
    actuator_topic,
    force_topic,
    join,
)
from . import cdr

MANAGED_NODES = tuple(f"actuator_{j}/linear_motor" for j in range(1, 7)) + ("controller",)  # lifecycle nodes,
# relative to the platform's namespace, in the order of their activation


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
# A state (platform/state): the newest one, latched for whoever joins later.
STATE_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Recorder progress: reaches a late-matching platform_sim too; deep enough for the reports of many recorders
# that arrive between two of its callbacks (a keep-last reader keeps the newest n of all writers together).
PROGRESS_QOS = QoSProfile(depth=64, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
PROGRESS_EVERY = 10  # cycles between a recorder's progress reports (platform_sim's window must be larger)

# The CDR layouts of the per-cycle topics (published and taken serialized, stewart_lm/ros/cdr.py).
CARRIAGES_CDR = cdr.JointStateLayout(RAILS, 6, 6, 0)  # position, velocity
REFERENCE_CDR = cdr.JointStateLayout(RAILS, 6, 6, 6)  # position, velocity feed-forward, force feed-forward
ACTUATORS_STATE_CDR = cdr.JointStateLayout(RAILS, 6, 6, 6)  # encoder position, speed, force
MOTOR_CDR = cdr.JointStateLayout(MOTOR_FIELDS, 0, 0, len(MOTOR_FIELDS))
POSE_CDR = cdr.PoseStampedLayout(FIXED_FRAME)


def state_cdr(j: int, drive_mode: str = "cst") -> cdr.JointStateLayout:
    """/actuator_j/state: encoder position [m], speed [m/s], force [N] of rail_j; a csv or csp drive adds its
    limit flag to effort (1: a limit held its loops, statusword bit 11)."""
    return cdr.JointStateLayout([RAILS[j - 1]], 1, 1, 1 if drive_mode == "cst" else 2)


def effort_cdr(j: int, n: int = 1) -> cdr.JointStateLayout:
    """rail_j with n efforts: a force command or force (n = 1), a voltage command [u_d, u_q] (n = 2)."""
    return cdr.JointStateLayout([RAILS[j - 1]], 0, 0, n)


COMMAND_FIELDS = {"cst": "effort [force]",
                  "csv": "velocity [speed, velocity offset], effort [force offset, scheduled mass]",
                  "csp": "position [position], velocity [velocity offset], effort [force offset, scheduled mass]"}


def command_cdr(j: int, drive_mode: str, voltage: bool = False) -> cdr.JointStateLayout:
    """/actuator_j/command of ``drive_mode`` (``COMMAND_FIELDS``; docs/ros_interface.md, "Drive contract"): its
    values in the rows of ``drive_modes``' command; [u_d, u_q] [V] in effort when the controller runs the current
    loop."""
    if voltage or drive_mode == "cst":
        return effort_cdr(j, 2 if voltage else 1)
    return cdr.JointStateLayout([RAILS[j - 1]], *((0, 2, 2) if drive_mode == "csv" else (1, 1, 2)))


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


def read_command(layout: cdr.JointStateLayout, data: bytes, j: int, fields: str,
                 mass: bool = False) -> tuple[int, tuple] | str:
    """(stamp [ns], values) of drive j's serialized command, or why it is rejected (not ``layout``, not finite, or
    with ``mass`` its last value, the scheduled mass, not > 0; ``fields`` says what it must carry)."""
    got = read(layout, data)
    if isinstance(got, str) or not all(math.isfinite(v) for v in got[1]) or (mass and not got[1][-1] > 0.0):
        return (f"command rejected: {RAILS[j - 1]} needs {fields} (finite{', the mass > 0 kg' if mass else ''}), "
                f"got {got if isinstance(got, str) else list(got[1])}")
    return got


def out_of_order(ns: int, newest_ns: int) -> str | None:
    """Why a wall-clock command stamped ``ns`` is rejected when the newest one taken was ``newest_ns``, or None."""
    if ns > newest_ns:
        return None
    return f"command stamped {ns} ns rejected: not after the newest one ({newest_ns} ns), a duplicate or out of order"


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


def twist_msg(twist: np.ndarray, ns: int, frame: str = FIXED_FRAME) -> TwistStamped:
    """[vx, vy, vz, wx, wy, wz] (m/s, rad/s) -> TwistStamped in ``frame``."""
    msg = TwistStamped()
    msg.header.stamp = time_msg(ns)
    msg.header.frame_id = frame
    v, w = msg.twist.linear, msg.twist.angular
    v.x, v.y, v.z, w.x, w.y, w.z = (float(x) for x in twist)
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
