"""The simulated platform as a graph of nodes: every node in its own process, or all composed in this process.

The platform is ``PLATFORM_NODES``: platform_sim, inverse_kinematics, controller, forward_kinematics and six
linear_motor drives (namespace <platform>/actuator_j, the index from there); as processes ``bringup`` takes the
drives and the controller through their lifecycle (composed, the same transitions are called directly). The rig
over CANopen (``rig="canopen"``, config/rig_canopen.yaml) is ``RIG_MODULES``: the simulated CAN rig in its own
process (the world), inverse_kinematics, controller, forward_kinematics, and canopen_bus (the bus master and
its six drivers in one process, composed or not). A run
adds node modules (``EXTRA_NODES``: a recorder, a manoeuvre, a player). No ``ros2 launch`` here, so this is the
launcher (``stewart-lm sim``, ``run``); on a full install ``launch/stewart_lm.launch.py`` starts the same processes.
"""

from __future__ import annotations

import ctypes
import importlib
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import yaml
from rclpy.parameter import Parameter

from ..params import config_dir
from .bringup import bring_up
from .controller import Controller
from .forward_kinematics import ForwardKinematics
from .inverse_kinematics import InverseKinematics
from .linear_motor import LinearMotor
from .platform_sim import PlatformSim

NODE_MODULES = ("platform_sim", "inverse_kinematics", "controller", "forward_kinematics")
DRIVES = 6  # linear_motor nodes, one per actuator
PLATFORM_NODES = len(NODE_MODULES) + DRIVES  # the nodes of the simulated platform (ten)
RIG_MODULES = ("can_rig", "inverse_kinematics", "controller", "forward_kinematics", "canopen_bus")
RIGS = ("sim", "canopen")  # the simulated platform (platform_sim and linear_motor drives), the rig over CANopen
EXTRA_NODES = {"recorder": "Recorder", "manoeuvre": "ManoeuvrePlayer", "player": "Player",
               "free_flight": "FreeFlightNode"}  # module: node class
ROS_VARIABLES = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTDDS_BUILTIN_TRANSPORTS")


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


def use_ros_environment() -> dict[str, str]:
    """``ros_environment()``, also set in this process (for the nodes it composes or talks to); returns it."""
    env = ros_environment()
    os.environ.update({k: env[k] for k in ROS_VARIABLES})
    return env


def param_files(extra: list[str] | None = None, rig: str = "sim") -> list[str]:
    """config/platform.yaml, config/graph.yaml (and config/rig_canopen.yaml for the rig over CANopen), then any
    ``extra`` parameter files, in that order (a later wins)."""
    cfg = config_dir()
    return [str(cfg / "platform.yaml"), str(cfg / "graph.yaml"), *rig_files(rig), *(extra or [])]


def rig_files(rig: str) -> list[str]:
    """The parameter file of a rig over ``platform.yaml`` and ``graph.yaml``: config/rig_canopen.yaml, or none."""
    return [str(config_dir() / "rig_canopen.yaml")] if rig == "canopen" else []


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


def node_commands(files: list[str], extra: tuple[str, ...] = (), namespace: str = "",
                  rig: str = "sim") -> list[tuple[str, list]]:
    """(name, argv) of the platform's processes (``rig``: ``RIGS``) and bringup, and of the ``extra`` node modules
    (e.g. recorder, manoeuvre), with the parameter ``files``; every node in ``namespace`` (default: the root)."""
    commands = []
    for module in (*(RIG_MODULES if rig == "canopen" else NODE_MODULES), *extra, "bringup"):
        commands.append((module, [sys.executable, "-m", f"stewart_lm.ros.{module}", *ros_args(files, {}),
                                  *namespace_args(namespace)]))
    for j in range(1, DRIVES + 1 if rig == "sim" else 1):
        argv = [sys.executable, "-m", "stewart_lm.ros.linear_motor", *ros_args(files, {}),
                *namespace_args(namespace, f"actuator_{j}")]
        commands.append((f"linear_motor_{j}", argv))
    return commands


# How the processes are ended: each signal, then the wall seconds they have to exit before the next. SIGINT, the
# clean end, has the longest: with 5 s, two nodes of a run were still spinning 3 s after it and got SIGTERM
# (seen once, a cold clone with the suite on both cores: thirteen processes ending at once on loaded cores).
STOP_SIGNALS = ((signal.SIGINT, 15.0), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0))


class ProcessGraph:
    """The platform's processes (and ``extra`` ones) started here; ``stop()`` ends them (SIGINT, then SIGTERM,
    then SIGKILL), gives their exit codes and removes the run's overrides file. Their nodes are not in this
    process: ``nodes`` is empty."""

    nodes: list = []

    def __init__(self, files: list[str], overrides: dict[str, object], env: dict[str, str], log_dir: Path | None,
                 node_overrides=None, extra: tuple[str, ...] = (), namespace: str = "", rig: str = "sim"):
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs = []
        self.namespace, self.rig = namespace, rig
        self.world = "can_rig" if rig == "canopen" else "platform_sim"  # the process that is the platform's world
        names = (*NODE_MODULES, *RIG_MODULES, *extra, "linear_motor", "canopen_master", "cia402_drive")
        self.overrides = overrides_file(overrides, node_overrides, names)
        for name, argv in node_commands([*files, self.overrides], extra, namespace, rig):
            out = subprocess.DEVNULL
            if log_dir is not None:
                log_dir.mkdir(parents=True, exist_ok=True)
                out = open(log_dir / f"{name}.log", "w")  # noqa: SIM115 - closed in stop()
                self.logs.append(out)
            self.procs[name] = subprocess.Popen(argv, env=env, stdout=out, stderr=subprocess.STDOUT,
                                                start_new_session=True, preexec_fn=_die_with_parent)

    def poll(self) -> dict[str, int | None]:
        return {name: p.poll() for name, p in self.procs.items()}

    def failed(self) -> list[str]:
        """The processes that have ended with an error (a node that finishes its job ends with 0)."""
        return [name for name, code in self.poll().items() if code not in (None, 0)]

    def running(self) -> bool:
        """The simulation goes on: the world (platform_sim, can_rig) runs and no process has failed."""
        return self.procs[self.world].poll() is None and not self.failed()

    def stop(self) -> dict[str, int]:
        """All at once; on the rig the nodes first, then the world: a rig's drives outlive their drivers (the world
        first, the drivers would call them lost). (The simulated platform's drives, stopped before platform_sim,
        once did not end on SIGINT or SIGTERM: all at once there, as it always was.)"""
        procs, world = list(self.procs.values()), self.procs[self.world]
        for group in ([p for p in procs if p is not world], [world]) if self.rig == "canopen" else (procs,):
            for sig, grace in STOP_SIGNALS:
                alive = [p for p in group if p.poll() is None]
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
        Path(self.overrides).unlink(missing_ok=True)
        return {name: p.returncode for name, p in self.procs.items()}


@dataclass
class ComposedGraph:
    """The platform's nodes in this process, by role; ``extra``: the extra node modules' nodes; ``others``: more
    nodes spun with them (a caller's own). ``nodes``: all of them, to spin in one executor."""

    rig: ClassVar[str] = "sim"
    sim: object
    inverse_kinematics: object
    controller: object
    forward_kinematics: object
    drives: list
    extra: dict = field(default_factory=dict)
    others: list = field(default_factory=list)

    @property
    def nodes(self) -> list:
        return [self.sim, self.inverse_kinematics, self.controller, self.forward_kinematics, *self.drives,
                *self.extra.values(), *self.others]

    def running(self) -> bool:
        """The simulation goes on (platform_sim has not finished)."""
        return not self.sim.finished

    def failed(self) -> list[str]:
        """Nothing ends early here: a node's failed callback is reported and the node goes on."""
        return []

    def stop(self) -> None:
        for node in self.nodes:
            node.destroy_node()


def composed_nodes(files: list[str], overrides: dict[str, object], node_overrides=None, extra: tuple[str, ...] = (),
                   namespace: str = "") -> ComposedGraph:
    """The platform's nodes in this process (rclpy must be initialised with the same parameter files), in
    ``namespace``, the drives and the controller brought up (configured, then activated: bringup.bring_up);
    ``extra`` adds node modules after them, as in ``ProcessGraph`` (e.g. recorder, manoeuvre)."""
    node_overrides = node_overrides or {}

    def params(name):
        return [Parameter(k, value=v) for k, v in {**overrides, **node_overrides.get(name, {})}.items()]

    def where(node_namespace: str = "") -> dict:
        args = namespace_args(namespace, node_namespace)
        return {"cli_args": ["--ros-args", *args]} if args else {}

    graph = ComposedGraph(
        PlatformSim(parameter_overrides=params("platform_sim"), **where()),
        InverseKinematics(parameter_overrides=params("inverse_kinematics"), **where()),
        Controller(parameter_overrides=params("controller"), **where()),
        ForwardKinematics(parameter_overrides=params("forward_kinematics"), **where()),
        [LinearMotor(parameter_overrides=params("linear_motor"), **where(f"actuator_{j}"))
         for j in range(1, DRIVES + 1)])
    bring_up([*graph.drives, graph.controller])
    for module in extra:
        factory = getattr(importlib.import_module(f"stewart_lm.ros.{module}"), EXTRA_NODES[module])
        graph.extra[module] = factory(parameter_overrides=params(module), **where())
    return graph
