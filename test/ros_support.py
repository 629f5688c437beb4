"""Test helpers for the ROS graph: a recorder node, a setpoint publisher, graph runs (processes or composed)."""

from __future__ import annotations

import os
import re
import signal
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import Log
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from stewart_lm import Platform
from stewart_lm.ros import graph
from stewart_lm.ros import interface as ifc
from stewart_lm.ros.executor import spin

PERIOD_NS = 250_000  # default servo cycle
# A reader of /rosout (the log): transient local like the nodes' rosout publishers (depth 1000, lifespan 10 s), so
# that it gets the lines published before it matched them. Fast DDS matches endpoints in its discovery thread,
# within one process too, and on a loaded machine that can come after the first cycles: a volatile reader lost the
# rejections a drive logged in a run's first 25 ms (test_ros_commands, seen only under load).
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
EVERY_CYCLE = (ifc.REFERENCE, ifc.CARRIAGES, *(ifc.actuator_topic(j, leaf) for j in range(1, 7)
                                               for leaf in ("state", "command", "motor")),
               *(ifc.force_topic(j) for j in range(1, 7)))  # the per-cycle topics a test may keep


class Recorder(Node):
    """Keeps every message of the per-cycle topics it is given (``lockstep_topics``, of EVERY_CYCLE: each costs a
    typed delivery a cycle), keyed by stamp [ns], the poses, every diagnostic status and every log line of the
    nodes (/rosout: where each rejected input is told, /diagnostics counts them). It reports its progress like
    the recorder node once it hears the platform's nodes on /diagnostics and /rosout (``report_when_heard``), and
    the graph runs below make platform_sim wait for that, so that no status or line of a run is missed and no
    message is lost however far this process falls behind."""

    def __init__(self, setpoint_at=None, lockstep_topics=(), listen=(), initial_setpoint=None, **kwargs):
        super().__init__("test_recorder", **kwargs)
        self.initial_setpoint, self.offered = initial_setpoint, float("-inf")  # (wall time of the newest offer)
        self.inverse_kinematics = self.get_namespace().rstrip("/") + "/inverse_kinematics"  # its status name
        self.tracking = False  # the inverse kinematics has reported tracking setpoints
        self.heard = {topic: [] for _, topic, *_ in listen}  # every message of the extra (type, topic[, QoS])
        for cls, topic, *qos in listen:  # default volatile: matches volatile and transient-local publishers alike
            self.create_subscription(cls, topic, self.heard[topic].append, qos[0] if qos else ifc.DIAGNOSTICS_QOS)
        self.joint = defaultdict(dict)  # topic -> {ns: JointState}
        self.poses = defaultdict(dict)  # topic -> {ns: PoseStamped}
        self.diagnostics: list[tuple[str, int, str]] = []
        self.diagnostics_wall: list[float] = []
        self.clock_ns = None
        self.carriages_ns = None
        unknown = set(lockstep_topics) - set(EVERY_CYCLE)
        assert not unknown, f"not per-cycle topics: {unknown}"
        for topic in lockstep_topics:
            self.create_subscription(JointState, topic, lambda m, t=topic: self._on_joint(t, m), ifc.LOCKSTEP_QOS)
        for topic in (ifc.POSE, ifc.POSE_REFERENCE, ifc.POSE_ESTIMATE):
            self.create_subscription(PoseStamped, topic, lambda m, t=topic: self._on_pose(t, m), ifc.LOCKSTEP_QOS)
        self.diagnostics_in = self.create_subscription(DiagnosticArray, ifc.DIAGNOSTICS, self._on_diag,
                                                       ifc.DIAGNOSTICS_QOS)
        self.logs: list[tuple[str, str]] = []  # (logger name, message)
        self.rosout = self.create_subscription(Log, "/rosout", self._on_log, ROSOUT_QOS)
        self.create_subscription(Clock, ifc.CLOCK, self._on_clock, ifc.LOCKSTEP_QOS)
        self.setpoints = self.create_publisher(PoseStamped, ifc.POSE_SETPOINT, ifc.SETPOINT_QOS)
        self.setpoint_at = setpoint_at  # callable(clock_ns) -> list of PoseStamped to publish, or None
        self.last_rx = time.monotonic()
        self.on_carriages = ifc.CARRIAGES in lockstep_topics
        self.progress = None

    def report_when_heard(self, nodes: int) -> bool:
        """Start the progress reports (and so let platform_sim start) once /diagnostics and /rosout have matched
        ``nodes`` publishers and the inverse kinematics tracks the initial setpoint; True from then on. Without
        /sim/carriages it reports every /clock it takes (one per clock_decimation = 4 cycles)."""
        if self.progress is None and self.initial_setpoint_taken() and min(
                self.diagnostics_in.get_publisher_count(), self.rosout.get_publisher_count()) >= nodes:
            self.progress = ifc.RecorderProgress(self, ifc.PROGRESS_EVERY if self.on_carriages else 1)
        return self.progress is not None

    def initial_setpoint_taken(self, again: float = 2.0) -> bool:
        """Offer the initial setpoint (one the platform can take) until the inverse kinematics reports that it
        tracks it, again after ``again`` wall s without that report. Sent once, when this publisher first counts
        the subscription, it can be lost: Fast DDS matches the two sides apart, and the volatile subscription,
        matching this publisher later, gets nothing sent before (seen as a platform that stayed at home, with
        the suite loading the machine). Not more often: two setpoints before a cycle are a flood to it."""
        if self.initial_setpoint is None:
            return True
        if self.tracking:
            self.initial_setpoint = None
            return True
        if self.setpoints.get_subscription_count() > 0 and time.monotonic() - self.offered >= again:
            self.setpoints.publish(self.initial_setpoint)
            self.offered = time.monotonic()
        return False

    def _on_log(self, msg):
        self.last_rx = time.monotonic()
        self.logs.append((msg.name, msg.msg))

    def _on_joint(self, topic, msg):
        self.last_rx = time.monotonic()
        self.joint[topic][ifc.time_ns(msg.header.stamp)] = msg
        if topic == ifc.CARRIAGES:
            self.carriages_ns = ifc.time_ns(msg.header.stamp)
            self.progress.heard(self.carriages_ns)

    def _on_pose(self, topic, msg):
        self.last_rx = time.monotonic()
        self.poses[topic][ifc.time_ns(msg.header.stamp)] = msg

    def drain(self, quiet: float = 1.5, limit: float = 60.0) -> None:
        """Take what is still queued (the recorder lags the graph) until nothing arrived for ``quiet`` s."""
        end = time.monotonic() + limit
        while time.monotonic() - self.last_rx < quiet and time.monotonic() < end:
            rclpy.spin_once(self, timeout_sec=0.05)

    def _on_diag(self, msg):
        for s in msg.status:
            self.diagnostics.append((s.name, s.level[0] if isinstance(s.level, bytes) else int(s.level), s.message))
            self.tracking |= s.name == self.inverse_kinematics and s.message.startswith("tracking setpoints")
            self.diagnostics_wall.append(time.monotonic())  # when each arrived

    def _on_clock(self, msg):
        self.clock_ns = ifc.time_ns(msg.clock)
        if self.setpoint_at is not None:
            for sp in self.setpoint_at(self.clock_ns):
                self.setpoints.publish(sp)
        if not self.on_carriages and self.progress is not None:  # report the clock (after the setpoints, so
            self.progress.heard(self.clock_ns)  # that the gate bounds their latency too)

    def series(self, topic: str, field: str) -> tuple[np.ndarray, np.ndarray]:
        """(stamps [ns], values (n, k)) of a JointState topic, sorted by stamp."""
        items = sorted(self.joint[topic].items())
        return np.array([k for k, _ in items]), np.array([list(getattr(m, field)) for _, m in items])

    def pose_series(self, topic: str) -> tuple[np.ndarray, np.ndarray]:
        items = sorted(self.poses[topic].items())
        return np.array([k for k, _ in items]), np.array([ifc.pose_from_msg(m) for _, m in items])

    def messages(self, name_part: str) -> list[str]:
        return [m for n, _, m in self.diagnostics if name_part in n]

    def logged(self, name_part: str) -> list[str]:
        """The log lines of the loggers whose name contains ``name_part`` (e.g. 'actuator_1.linear_motor')."""
        return [m for n, m in self.logs if name_part in n]


def setpoint(pose, ns: int = 0, frame: str = ifc.FIXED_FRAME) -> PoseStamped:
    return ifc.pose_msg(np.asarray(pose, float), ns, frame)


def sim_overrides(duration: float, start_delay: float, node_overrides=None) -> dict:
    """Per-node overrides of a test run: platform_sim runs ``duration`` s and waits for the test recorder."""
    node_overrides = dict(node_overrides or {})
    sim = {"duration": duration, "start_delay": start_delay, "recorders": 1, **node_overrides.get("platform_sim", {})}
    return {**node_overrides, "platform_sim": sim}


def run_processes(duration: float, initial_setpoint=None, setpoint_at=None, node_overrides=None, log_dir=None,
                  during=None, timeout: float = 240.0, start_delay: float = 1.5, lockstep_topics=(),
                  extra_params=None):
    """The platform's node processes plus an in-test recorder (keeping ``lockstep_topics``); the initial setpoint
    is published before cycle 0.
    ``during(recorder, procs)`` is called repeatedly while the graph runs; ``extra_params``: more parameter
    files, after config/. Returns (recorder, return codes)."""
    overrides = {"real_time_factor": 0.0}
    node_overrides = sim_overrides(duration, start_delay, node_overrides)
    env = graph.ros_environment(int(os.environ["ROS_DOMAIN_ID"]))
    procs = graph.ProcessGraph(graph.param_files(extra_params), overrides, env, Path(log_dir) if log_dir else None,
                               node_overrides)
    rclpy.init()
    rec = Recorder(setpoint_at, lockstep_topics, initial_setpoint=initial_setpoint)
    try:
        t0 = time.monotonic()
        while procs.poll()["platform_sim"] is None and time.monotonic() - t0 < timeout:
            rclpy.spin_once(rec, timeout_sec=0.01)
            rec.report_when_heard(graph.PLATFORM_NODES)
            if during is not None:
                during(rec, procs)
        rec.drain()  # the other nodes are still up: the sim's last cycles reach the recorder
    finally:
        codes = procs.stop()
        rec.destroy_node()
        rclpy.try_shutdown()
    return rec, codes


def run_composed(duration: float, initial_setpoint=None, setpoint_at=None, node_overrides=None,
                 extra_params=None, timeout: float = 240.0, start_delay: float = 0.5, during=None,
                 ros_args=(), extra_nodes=None, lockstep_topics=(), listen=(), linger: float = 0.0):
    """The platform's nodes and the recorder (keeping ``lockstep_topics``) in this process (EventsExecutor); returns
    (recorder, the
    ``graph.ComposedGraph``). ``ros_args``: more ROS arguments for this process, e.g. node-specific remappings
    ``["-r", "controller:/a:=/b"]``; ``extra_nodes()`` builds more nodes (after rclpy.init) to spin with the
    graph: they are its ``others``. ``listen``: (message type, topic[, QoS]) the recorder also keeps, in
    ``rec.heard[topic]``; ``linger``: wall seconds the nodes are spun on after the run."""
    files = graph.param_files(extra_params)
    rclpy.init(args=["test", *graph.ros_args(files, {}), *ros_args])
    node_overrides = sim_overrides(duration, start_delay, node_overrides)
    platform = graph.composed_nodes(files, {"real_time_factor": 0.0}, node_overrides)
    platform.others = list(extra_nodes()) if extra_nodes is not None else []
    nodes = platform.nodes
    rec = Recorder(setpoint_at, lockstep_topics, listen, initial_setpoint)
    t0 = time.monotonic()

    def until():
        rec.report_when_heard(graph.PLATFORM_NODES)
        if during is not None:
            during(rec, platform)
        return platform.sim.finished or time.monotonic() - t0 > timeout

    try:
        spin([*nodes, rec], until)
        if linger > 0.0:  # a status held back by Diagnostics.min_interval at the end of a short run is published
            done = time.monotonic()
            spin([*nodes, rec], lambda: time.monotonic() - done > linger)
        rec.drain()
    finally:
        for node in [*nodes, rec]:
            node.destroy_node()
        rclpy.try_shutdown()
    return rec, platform


MS = 1_000_000  # ns
ERROR = 2  # DiagnosticStatus.ERROR
OK_EXIT = (0, -signal.SIGINT, -signal.SIGTERM)  # a clean exit, or the signal ProcessGraph.stop() sent
# A stand-in adds one hop to the command path; runs through one use a long command_timeout, so that what reaches
# the drive is decided by the stand-in alone, not by a watchdog (test_drive_does_not_hold_on_a_late_first_command).
PATIENT_DRIVES = {"linear_motor": {"command_timeout": 5.0}}
# Watchdogs out of the way, for a test of something else on a starved machine: two platforms, one as eleven
# processes, beside the suite's other worker and a busy core took more than the 3 s of config/graph.yaml for one
# cycle (every drive in HOLD at cycle 1, the platform left at home).
PATIENT_GRAPH = {"linear_motor": {"command_timeout": 30.0}, "controller": {"feedback_timeout": 30.0},
                 "platform_sim": {"drive_timeout": 30.0}}


def node_params(path, sections: dict[str, dict]) -> str:
    """A parameter file with a section per node (``/**/<node>``). Unlike a '-p' override it also wins over the
    node sections of config/graph.yaml in process mode (test_process_overrides_reach_per_node_parameters)."""
    Path(path).write_text(yaml.safe_dump({f"/**/{n}": {"ros__parameters": v} for n, v in sections.items()}))
    return str(path)


def platform_params(path, sections: dict[str, dict]) -> str:
    """A parameter file of platform parameters for every node (``/**``), e.g. {"control": {"drive_mode": "csp"}}."""
    Path(path).write_text(yaml.safe_dump({"/**": {"ros__parameters": sections}}))
    return str(path)


def pose_error(poses: np.ndarray, pose: np.ndarray) -> tuple[float, float]:
    """Largest position [m] and angle [rad] deviation of a pose series from one pose."""
    d = np.abs(poses - pose)
    return float(d[:, :3].max()), float(d[:, 3:].max())


def said(diagnostics, node, pattern, level=None) -> bool:
    """Whether a node (by the end of its name) said something matching ``pattern`` on /diagnostics."""
    return any(n.endswith(node) and re.search(pattern, m) and (level is None or lvl == level)
               for n, lvl, m in diagnostics)


def heave_stream(amplitude: float = 0.005, frequency: float = 4.0):
    """A ``setpoint_at`` of a heave sine about home, one stamped setpoint per millisecond of simulated time."""
    home = Platform.default().home

    def setpoints(ns):
        t = ns * 1e-9
        return [setpoint(home + np.array([0, 0, amplitude * np.sin(2 * np.pi * frequency * t), 0, 0, 0]), ns)] \
            if ns % 1_000_000 == 0 else []

    return setpoints
