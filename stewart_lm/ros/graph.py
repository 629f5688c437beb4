"""Start the whole simulated platform: every node in its own process, or all composed in one process.

No ``ros2 launch`` here, so this is the launcher (``stewart-lm sim``); on a full install
``launch/stewart_lm.launch.py`` starts the same processes.
"""

from __future__ import annotations

import ctypes
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from ..params import config_dir

NODE_MODULES = ("platform_sim", "inverse_kinematics", "controller", "forward_kinematics")
EXTRA_NODES = {"recorder": "Recorder", "manoeuvre": "ManoeuvrePlayer", "player": "Player"}  # module: node class


def _die_with_parent() -> None:
    """Child processes get SIGTERM when the launcher dies, however it dies (Linux prctl PR_SET_PDEATHSIG)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)
    except OSError:
        pass


def ros_environment(domain_id: int | None = None) -> dict[str, str]:
    """This environment with a private ROS_DOMAIN_ID (kept if already set), localhost-only discovery and Fast
    DDS on its UDP loopback transport (kept if FASTDDS_BUILTIN_TRANSPORTS is set): a process killed while it
    holds a shared-memory port's lock stalls every writer to that port for ~2 s (seen when a test kills the
    controller), and between processes on this machine UDP loopback costs no more than shared memory."""
    env = dict(os.environ)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    elif "ROS_DOMAIN_ID" not in env:
        env["ROS_DOMAIN_ID"] = str(random.Random(os.getpid()).randint(1, 200))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
    return env


def param_files(extra: list[str] | None = None) -> list[str]:
    cfg = config_dir()
    return [str(cfg / "platform.yaml"), str(cfg / "graph.yaml"), *(extra or [])]


def ros_args(files: list[str], overrides: dict[str, object]) -> list[str]:
    args = ["--ros-args"]
    for f in files:
        args += ["--params-file", f]
    for name, value in overrides.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        args += ["-p", f"{name}:={text}"]
    return args


def overrides_file(overrides: dict[str, object], node_overrides: dict[str, dict] | None, names) -> str:
    """A parameter file (given last, so it wins) with the run's overrides, in a section per node: ``overrides``
    for every node, ``node_overrides[name]`` for node ``name``. (A '-p name:=value' would rank below the node
    sections of config/graph.yaml.)"""
    node_overrides = node_overrides or {}
    doc = {f"/**/{name}": {"ros__parameters": {**overrides, **node_overrides.get(name, {})}} for name in names}
    doc = {key: value for key, value in doc.items() if value["ros__parameters"]}
    handle, path = tempfile.mkstemp(prefix="stewart_lm_overrides_", suffix=".yaml")
    with os.fdopen(handle, "w") as stream:
        yaml.safe_dump(doc, stream)
    return path


def namespace_args(namespace: str, node_namespace: str = "") -> list[str]:
    """ROS arguments that put a node into ``namespace`` (+ ``node_namespace``, e.g. actuator_3 for a drive);
    a namespaced lockstep platform keeps its simulated time on <namespace>/clock (remapped from /clock), so
    that two platforms in one domain do not share a clock."""
    ns = "/" + "/".join(p for p in (namespace.strip("/"), node_namespace) if p)
    args = ["-r", f"__ns:={ns}"] if ns != "/" else []
    if namespace.strip("/"):
        args += ["-r", f"/clock:=/{namespace.strip('/')}/clock"]
    return args


def node_commands(files: list[str], overrides: dict[str, object], node_overrides=None,
                  extra: tuple[str, ...] = (), namespace: str = "") -> list[tuple[str, list]]:
    """(name, argv) of the eleven processes: platform_sim, inverse_kinematics, controller, forward_kinematics,
    linear_motor 1..6 (namespace <namespace>/actuator_j, the index from there) and bringup (which takes the
    drives and the controller through their lifecycle); ``extra`` adds more node modules (e.g. recorder,
    manoeuvre). Every node in ``namespace`` (default: the root)."""
    files = [*files, overrides_file(overrides, node_overrides, (*NODE_MODULES, *extra, "linear_motor"))]
    commands = []
    for module in (*NODE_MODULES, *extra, "bringup"):
        commands.append((module, [sys.executable, "-m", f"stewart_lm.ros.{module}", *ros_args(files, {}),
                                  *namespace_args(namespace)]))
    for j in range(1, 7):
        argv = [sys.executable, "-m", "stewart_lm.ros.linear_motor", *ros_args(files, {}),
                *namespace_args(namespace, f"actuator_{j}")]
        commands.append((f"linear_motor_{j}", argv))
    return commands


class ProcessGraph:
    """The eleven node processes (and ``extra`` ones); ``stop()`` ends them (SIGINT, then SIGTERM, then SIGKILL)."""

    def __init__(self, files: list[str], overrides: dict[str, object], env: dict[str, str], log_dir: Path | None,
                 node_overrides=None, extra: tuple[str, ...] = (), namespace: str = ""):
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs = []
        for name, argv in node_commands(files, overrides, node_overrides, extra, namespace):
            out = subprocess.DEVNULL
            if log_dir is not None:
                log_dir.mkdir(parents=True, exist_ok=True)
                out = open(log_dir / f"{name}.log", "w")  # noqa: SIM115 - closed in stop()
                self.logs.append(out)
            self.procs[name] = subprocess.Popen(argv, env=env, stdout=out, stderr=subprocess.STDOUT,
                                                start_new_session=True, preexec_fn=_die_with_parent)

    def poll(self) -> dict[str, int | None]:
        return {name: p.poll() for name, p in self.procs.items()}

    def wait_sim(self, timeout: float | None = None) -> int | None:
        return self.procs["platform_sim"].wait(timeout)

    def stop(self, grace: float = 5.0) -> dict[str, int]:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in self.procs.values() if p.poll() is None]
            for p in alive:
                try:
                    p.send_signal(sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + grace
            while time.monotonic() < deadline and any(p.poll() is None for p in alive):
                time.sleep(0.05)
        for log in self.logs:
            log.close()
        return {name: p.returncode for name, p in self.procs.items()}


def composed_nodes(files: list[str], overrides: dict[str, object], node_overrides=None, extra: tuple[str, ...] = (),
                   namespace: str = ""):
    """All ten nodes in this process (rclpy must be initialised with the same parameter files), in
    ``namespace``, the drives and the controller brought up (configured, then activated: bringup.bring_up);
    ``extra`` adds more node modules after them, as in ``ProcessGraph`` (e.g. recorder, manoeuvre)."""
    import importlib

    from rclpy.parameter import Parameter

    from .bringup import bring_up
    from .controller import Controller
    from .forward_kinematics import ForwardKinematics
    from .inverse_kinematics import InverseKinematics
    from .linear_motor import LinearMotor
    from .platform_sim import PlatformSim

    node_overrides = node_overrides or {}

    def params(name, **extra):
        values = {**overrides, **node_overrides.get(name, {}), **extra}
        return [Parameter(k, value=v) for k, v in values.items()]

    def where(node_namespace: str = "") -> dict:
        args = namespace_args(namespace, node_namespace)
        return {"cli_args": ["--ros-args", *args]} if args else {}

    nodes = [PlatformSim(parameter_overrides=params("platform_sim"), **where()),
             InverseKinematics(parameter_overrides=params("inverse_kinematics"), **where()),
             Controller(parameter_overrides=params("controller"), **where()),
             ForwardKinematics(parameter_overrides=params("forward_kinematics"), **where())]
    nodes += [LinearMotor(parameter_overrides=params("linear_motor"), **where(f"actuator_{j}")) for j in range(1, 7)]
    bring_up([*nodes[4:10], nodes[2]])
    for module in extra:
        factory = getattr(importlib.import_module(f"stewart_lm.ros.{module}"), EXTRA_NODES[module])
        nodes.append(factory(parameter_overrides=params(module), **where()))
    return nodes


def run_composed(files: list[str], overrides: dict[str, object], node_overrides=None, extra: tuple[str, ...] = (),
                 progress=None, linger: float = 1.0, stop_then_home: bool = False, namespace: str = "") -> bool:
    """Spin all nodes (and the ``extra`` node modules) in one process with the EventsExecutor until
    platform_sim finishes or SIGINT / SIGTERM; ``progress(sim)`` is called every 2 s of wall time. With
    ``stop_then_home`` the first SIGINT / SIGTERM ends the manoeuvre and asks for /platform/home (the reference
    brakes to rest, then goes home at the motion limits; the simulation runs on until it is home) before the
    nodes end; a second one ends at once. Returns whether the simulation finished (False: stopped by a
    signal)."""
    import rclpy

    from .node_support import init_stoppable, spin, wall_timer

    stop = init_stoppable(["stewart_lm_graph", *ros_args(files, {})])
    nodes = composed_nodes(files, overrides, node_overrides, extra, namespace)
    if progress is not None:
        wall_timer(nodes[0], 2.0, lambda: progress(nodes[0]))
    ik, homing = nodes[1], {"asked": False}

    def until() -> bool:
        if nodes[0].finished:
            return True
        if not stop.is_set():
            return homing["asked"] and ik.homed()
        if not stop_then_home or homing["asked"]:
            return True  # a second signal, or no controlled stop asked for
        stop.clear()
        for node in nodes[10:]:
            if type(node).__name__ == "ManoeuvrePlayer":
                node.finished = True  # no more setpoints
        ik.home()
        nodes[0].duration = 0.0  # run on until home
        homing["asked"] = True
        return False

    try:
        spin(nodes, until=until, linger=linger)
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return nodes[0].finished
