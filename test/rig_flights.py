"""The rig over CANopen as processes, flown from an outside node on the wall clock (the drill tests,
benchmarks/rig_canopen.py): its graph on the test's ROS domain and a UDP port of it, config/rig_canopen.yaml."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped

from stewart_lm import Platform
from stewart_lm.ros import graph
from stewart_lm.ros import interface as ifc

HOME = Platform.default().home
AMPLITUDE, FREQUENCY, RAMP = 0.005, 1.0, 1.5  # [m, Hz, s]: the heave, its amplitude ramped in (t / RAMP)^2
LEAD = 0.05  # [s] the setpoints are sent this much ahead of their stamps (a known path: the preview)
START_WITHIN = 300.0  # [s] for the graph to come up on a cold machine (numba compiles the rig's kernels; 180 s
# was once too short on a cold CI run with the other worker compiling too)
PATIENCE = 60.0  # [s] more for what a drill waits for (``until``): watchdogs count awake time (timing.AwakeClock),
# which runs slow in a starved process


def heave(t: float) -> float:
    return AMPLITUDE * math.sin(2 * math.pi * FREQUENCY * t) * min(1.0, t / RAMP) ** 2


class Flight:
    """What the outside node heard: the true poses (receipt wall time, stamp, pose) and every /diagnostics status
    (name, level, message, values)."""

    def __init__(self):
        self.poses: list[tuple[float, float, np.ndarray]] = []
        self.statuses: list[tuple[str, int, str, dict]] = []
        self.started: float | None = None  # wall time of the first setpoint
        self.ended: float | None = None  # and of the last

    def said(self, name: str, text: str, level: int | None = None) -> bool:
        return any(n.endswith(name) and text in m and (level is None or lv == level)
                   for n, lv, m, _ in self.statuses)

    def last(self, name: str) -> tuple[int, str, dict]:
        return next((lv, m, v) for n, lv, m, v in reversed(self.statuses) if n.endswith(name))


class ComposedSim:
    """``stewart-lm sim --rig canopen --composed`` in a process of its own (the rig's nodes composed, the simulated
    CAN rig in a process of its own), with ProcessGraph's ``failed`` and ``stop``."""

    def __init__(self, files: list[str], env: dict[str, str], log_dir: Path):
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log = open(log_dir / "sim.log", "w")  # noqa: SIM115 - closed in stop()
        argv = [sys.executable, "-m", "stewart_lm.cli", "sim", "--rig", "canopen", "--composed",
                "--log-dir", str(log_dir), *(a for f in files for a in ("--params-file", f))]
        self.proc = subprocess.Popen(argv, env=env, stdout=self.log, stderr=subprocess.STDOUT)

    def failed(self) -> list[str]:
        return ["sim"] if self.proc.poll() not in (None, 0) else []

    def stop(self) -> dict[str, int]:
        self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(20.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.log.close()
        return {"sim": self.proc.returncode}


def fly(tmp_path: Path, seconds: float, rig_faults: str = "", master_faults: str = "", move: bool = True,
        params: dict | None = None, until: Callable[[Flight], bool] | None = None, composed: bool = False) -> Flight:
    """The rig graph as processes (``composed``: its nodes in one, ``ComposedSim``), its bus on a UDP port of this
    test's domain, the heave sent (``move``) for ``seconds`` from when the controller follows and the setpoints are
    matched, then, with ``until``, heard on until ``until(flight)`` holds (for at most ``PATIENCE`` s more); the
    graph stopped after.
    ``params``: more parameter-file sections (e.g. ``{"/**/controller": {"ros__parameters": {...}}}``)."""
    env = graph.ros_environment()
    port = 43113 + int(env["ROS_DOMAIN_ID"])
    extra = tmp_path / "rig_flight.yaml"
    sections = {"/**": {"can": {"port": port}}, "/**/can_rig": {"faults": rig_faults},
                "/**/canopen_master": {"faults": master_faults}}
    for name, section in (params or {}).items():
        sections.setdefault(name, {}).update(section["ros__parameters"])
    extra.write_text(yaml.safe_dump({name: {"ros__parameters": values} for name, values in sections.items()}))
    os.environ.update({k: env[k] for k in graph.ROS_VARIABLES})
    procs = ComposedSim([str(extra)], env, tmp_path / "logs") if composed else \
        graph.ProcessGraph(graph.param_files([str(extra)], rig="canopen"), {}, env, tmp_path / "logs", rig="canopen")
    rclpy.init()
    node = rclpy.create_node("outside")
    flight = Flight()
    node.create_subscription(PoseStamped, ifc.POSE, lambda m: flight.poses.append(
        (time.time(), ifc.time_ns(m.header.stamp) * 1e-9, ifc.pose_from_msg(m))), ifc.WALL_STREAM_QOS)
    node.create_subscription(DiagnosticArray, ifc.DIAGNOSTICS, lambda m: flight.statuses.extend(
        (s.name, s.level[0], s.message, {v.key: v.value for v in s.values}) for s in m.status), ifc.DIAGNOSTICS_QOS)
    pub = node.create_publisher(PoseStamped, ifc.POSE_SETPOINT, ifc.SETPOINT_QOS)
    deadline, sent = time.monotonic() + START_WITHIN, 0.0
    try:
        while time.monotonic() < deadline and not procs.failed():
            rclpy.spin_once(node, timeout_sec=0.005)
            now = time.time()
            if flight.started is None:
                if flight.said("controller", "active: following") and pub.get_subscription_count() > 0:
                    flight.started, deadline = now, time.monotonic() + seconds
                continue
            if move and now - sent >= 0.02:
                sent, pose = now, HOME.copy()
                pose[2] += heave(now - flight.started + LEAD)
                pub.publish(ifc.pose_msg(pose, node.get_clock().now().nanoseconds + int(LEAD * 1e9)))
        flight.ended, end = time.time(), time.monotonic() + 1.0
        if until is not None and flight.started is not None:
            end += PATIENCE
            while time.monotonic() < end and not until(flight):
                rclpy.spin_once(node, timeout_sec=0.01)
            end = time.monotonic() + 1.0  # and what follows it
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        failed = procs.failed()  # before it was stopped
        codes = procs.stop()
    assert flight.started is not None, (f"the rig graph failed: {failed} ended first, exit codes {codes} (logs in "
                                        f"{tmp_path / 'logs'})" if failed else
                                        f"the rig graph did not come up within {START_WITHIN} s")
    return flight


OUTLIER = 0.5e-3  # [m] off the fitted sine: a stall of the command path (docs/performance.md), refitted without


def tracking(flight: Flight) -> dict:
    """The true pose's heave against the setpoints' over the steady part (from RAMP + 0.5 s), by the poses' stamps:
    the sine fitted (least squares), refitted without the samples more than ``OUTLIER`` off it: amplitude ratio,
    phase [deg] (negative: a lag), RMS off it [m] and the fraction kept; and the slope of the poses' stamps against
    the wall time of their receipt."""
    wall = np.array([p[0] for p in flight.poses])
    stamp = np.array([p[1] for p in flight.poses])
    z = np.array([p[2][2] for p in flight.poses]) - HOME[2]
    t = stamp - flight.started
    steady = (t > RAMP + 0.5) & (t < flight.ended - flight.started)
    A = np.column_stack([np.sin(2 * np.pi * FREQUENCY * t), np.cos(2 * np.pi * FREQUENCY * t), np.ones(t.size)])
    keep = steady.copy()
    for _ in range(2):
        fit = np.linalg.lstsq(A[keep], z[keep], rcond=None)[0]
        keep = steady & (np.abs(z - A @ fit) <= OUTLIER)
    return {"ratio": math.hypot(fit[0], fit[1]) / AMPLITUDE, "phase": math.degrees(math.atan2(fit[1], fit[0])),
            "rms": float(np.sqrt(np.mean((z[keep] - A[keep] @ fit) ** 2))), "kept": keep.sum() / steady.sum(),
            "slope": float(np.polyfit(wall, stamp, 1)[0])}
