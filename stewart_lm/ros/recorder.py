"""``recorder``: the stewart_lm topics of a recording profile into one rosbag2 bag (`stewart_lm/bag.py`).

Profiles: ``analysis`` (default) keeps what an engineer analyses, all at the observation rate or slower:
setpoints, the true, reference and estimated poses, the six actuator states together (/actuators/state), each
drive's motor values, the balance, a free flight's state, /clock, diagnostics and markers; ``all`` adds every
lockstep topic of every cycle (carriage states, references, per-drive states, commands and forces: for debugging
the graph).

The bag is ``output/`` with split MCAP files ``output/<name>_N.mcap`` (zstd chunks) and one metadata.yaml,
rewritten after every split. Messages are taken serialized (no decoding in Python) and stamped with the
node's clock (simulated time in the simulated graph); each topic's offered QoS is that of its publishers when
its first message arrives, as rosbag2 records it. The full parameter set and the manoeuvre go into the
metadata (``custom_data``). A file is closed once it is ``split_seconds`` of wall time old (default 60 s),
quiet or not. SIGINT / SIGTERM close the file in progress; after a SIGKILL the file in progress is cut, and
``stewart-lm bag repair`` salvages all its complete chunks (all but the last 256 kB at most). In
lockstep it reports its progress (/sim/recorder_progress), and platform_sim never runs so far ahead of it that
a writer's queue would drop a message (the recording gate, docs/ros_interface.md).
"""

from __future__ import annotations

import datetime
from pathlib import Path

import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from ..bag import BagWriter
from ..flight_plan import is_free_flight, load_flight_plan
from ..manoeuvre import ManoeuvreError, load_manoeuvre
from ..params import ParameterError
from . import cdr
from . import interface as ifc
from .diagnostics import Diagnostics
from .executor import main_for
from .parameters import declare, declare_mode, declare_platform
from .timing import wall_timer

# lockstep: reliable (with the recording gate, nothing is lost); wall_clock: best effort, which matches the
# sensor-data streams as well as the reliable topics (a reliable reader would not match a best-effort writer)
RECORD_QOS = {"lockstep": QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                                     reliability=ReliabilityPolicy.RELIABLE),
              "wall_clock": QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                                       reliability=ReliabilityPolicy.BEST_EFFORT)}

PROFILES = ("analysis", "all")
# the recording gate's progress (interface.RecorderProgress): the densest recorded topic that names the cycle,
# and every how many of its messages a report goes out (about every 8-10 cycles)
PROGRESS_TOPIC = {"analysis": (ifc.CLOCK, 2), "all": (ifc.CARRIAGES, ifc.PROGRESS_EVERY)}


def stewart_topics(profile: str = "all") -> dict[str, type]:
    """Topic -> message class of a recording profile (``PROFILES``)."""
    if profile not in PROFILES:
        raise ValueError(f"recording profile {profile!r}; allowed: {', '.join(PROFILES)}")
    topics = {ifc.POSE_SETPOINT: PoseStamped, ifc.POSE: PoseStamped, ifc.POSE_REFERENCE: PoseStamped,
              ifc.POSE_ESTIMATE: PoseStamped, ifc.ACTUATORS_STATE: JointState, ifc.CLOCK: Clock,
              ifc.DIAGNOSTICS: DiagnosticArray, ifc.MARKERS: MarkerArray, ifc.BALANCE: WrenchStamped,
              ifc.FREE_FLIGHT_STATE: JointState}
    topics.update({ifc.actuator_topic(j, "motor"): JointState for j in range(1, 7)})
    if profile == "all":
        topics.update({ifc.REFERENCE: JointState, ifc.CARRIAGES: JointState, ifc.RECORDER_PROGRESS: Header})
        for j in range(1, 7):
            topics.update({ifc.actuator_topic(j, "state"): JointState, ifc.actuator_topic(j, "command"): JointState,
                           ifc.force_topic(j): JointState})
    return topics


def offered_qos(node: Node, topic: str) -> list[Qos]:
    """The QoS profiles the publishers of ``topic`` offer (what rosbag2 records as offered_qos_profiles)."""
    def span(d) -> QosTime:
        return QosTime(*divmod(d.nanoseconds, 1_000_000_000))

    return [Qos(QosHistory(int(q.history)), q.depth, QosReliability(int(q.reliability)),
                QosDurability(int(q.durability)), span(q.deadline), span(q.lifespan),
                QosLiveliness(int(q.liveliness)), span(q.liveliness_lease_duration),
                q.avoid_ros_namespace_conventions)
            for q in (info.qos_profile for info in node.get_publishers_info_by_topic(topic))]


def msgtype_name(cls: type) -> str:
    module = cls.__module__.split(".")[0]
    return f"{module}/msg/{cls.__name__}"


class Recorder(Node):
    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        params = declare_platform(self)
        stamp = datetime.datetime.now().strftime("%Y%m%d_%H%M%S")
        out = declare(self, "output", f"out/bags/stewart_lm_{stamp}", "the bag folder to write (never overwritten)")
        seconds = declare(self, "split_seconds", 60.0, "[s] wall time per MCAP file of the bag", 0.05, 3600.0)
        manoeuvre = declare(self, "manoeuvre", "", "the manoeuvre flown, for the metadata (a file or a shipped name)")
        self.profile = declare(self, "profile", "analysis", "analysis: the observation-rate topics; all: every topic",
                               choices=PROFILES)
        info = {"parameters": yaml.safe_dump({"/**": {"ros__parameters": params.as_ros_parameters()}})}
        if manoeuvre:  # a pose trajectory, or a free flight's plan
            try:
                free = is_free_flight(manoeuvre)
                flown = load_flight_plan(manoeuvre) if free else load_manoeuvre(manoeuvre)
            except ManoeuvreError as exc:
                raise ParameterError(f"parameter 'manoeuvre': {exc}") from None
            info["free_flight" if free else "manoeuvre"] = yaml.safe_dump(
                {k: (v.tolist() if hasattr(v, "tolist") else list(v) if isinstance(v, tuple) else v)
                 for k, v in flown.__dict__.items()})
        if Path(out).exists():
            raise ParameterError(f"parameter 'output' = {out!r} exists already; a recording never overwrites")
        self.bag = BagWriter(out, seconds, info)
        self.finished = False
        qos = RECORD_QOS[declare_mode(self, owns_clock=True)]  # lockstep with either clock: it only stamps
        topics = {self.resolve_topic_name(topic): cls for topic, cls in stewart_topics(self.profile).items()}
        self.msgtypes = {topic: msgtype_name(cls) for topic, cls in topics.items()}  # the bag's names: resolved
        for topic, cls in topics.items():
            self.create_subscription(cls, topic, lambda raw, t=topic: self.on_message(t, raw), qos, raw=True)
        wall_timer(self, min(seconds / 4, 0.25), self.bag.close_if_due)  # a quiet file is closed too
        progress_topic, every = PROGRESS_TOPIC[self.profile]
        self.progress_topic = self.resolve_topic_name(progress_topic)
        self.progress = ifc.RecorderProgress(self, every)
        self.diag = Diagnostics(self)
        self.diag.set(DiagnosticStatus.OK, f"recording ({self.profile}) to {out} (MCAP, split every {seconds} s)")
        self.get_logger().info(f"recording to {Path(out).resolve()}")

    def on_message(self, topic: str, raw: bytes) -> None:
        if topic not in self.bag.topics:
            self.bag.add_topic(topic, self.msgtypes[topic], offered_qos(self, topic))
        self.bag.write(topic, self.get_clock().now().nanoseconds, raw)
        if topic == self.progress_topic:
            self.progress.heard(cdr.header_stamp(raw))  # a Clock's stamp sits where a Header's does

    def destroy_node(self):
        self.bag.close()
        return super().destroy_node()


def main(argv=None) -> int:
    return main_for(Recorder, argv)


if __name__ == "__main__":
    raise SystemExit(main())
