"""The rig over CANopen with its nodes composed in this process (``stewart-lm sim --rig canopen --composed``):
inverse_kinematics, controller, forward_kinematics and the bus master with its six drivers (canopen_bus) spun
together, the drivers and the controller brought up (bringup.bring_up); the simulated CAN rig, the world behind
the bus, is a process of its own as a rig's drives and mechanics are (``simulated``; on a real bus there is
none). The process graph of the same is ``graph.ProcessGraph(rig="canopen")``.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from rclpy.parameter import Parameter

from . import graph
from .bringup import bring_up
from .bus_master import BusMaster
from .cia402_drive import Cia402Drive
from .controller import Controller
from .forward_kinematics import ForwardKinematics
from .inverse_kinematics import InverseKinematics

WORLD = "can_rig"


@dataclass
class ComposedRig:
    """The rig's nodes here (``nodes``, to spin in one executor) and the simulated rig's process (or None)."""

    rig: ClassVar[str] = "canopen"
    nodes: list
    world: subprocess.Popen | None
    overrides: str = ""
    logs: list = field(default_factory=list)

    def running(self) -> bool:
        """The rig goes on: its world runs (a real rig runs until stopped)."""
        return self.world is None or self.world.poll() is None

    def failed(self) -> list[str]:
        return [WORLD] if self.world is not None and self.world.poll() not in (None, 0) else []

    def stop(self) -> dict[str, int]:
        for node in self.nodes:
            node.destroy_node()
        codes = {}
        if self.world is not None:
            for sig, grace in graph.STOP_SIGNALS:
                if self.world.poll() is None:
                    self.world.send_signal(sig)
                    try:
                        self.world.wait(grace)
                    except subprocess.TimeoutExpired:
                        continue
            codes[WORLD] = self.world.returncode
        for log in self.logs:
            log.close()
        Path(self.overrides).unlink(missing_ok=True)
        return codes


def composed_rig(files: list[str], overrides: dict[str, object], env: dict[str, str], log_dir: Path | None = None,
                 node_overrides=None, extra: tuple[str, ...] = (), namespace: str = "",
                 simulated: bool = True) -> ComposedRig:
    """The rig's nodes in this process (rclpy initialised with the same ``files``) in ``namespace``, brought up,
    ``extra`` node modules after them; with ``simulated`` the simulated CAN rig started first, as a process."""
    node_overrides = node_overrides or {}
    names = (*graph.RIG_MODULES, *extra, "canopen_master", "cia402_drive")
    rig = ComposedRig([], None, graph.overrides_file(overrides, node_overrides, names))
    if simulated:
        out = subprocess.DEVNULL
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
            out = open(log_dir / f"{WORLD}.log", "w")  # noqa: SIM115 - closed in stop()
            rig.logs.append(out)
        argv = [sys.executable, "-m", f"stewart_lm.ros.{WORLD}", *graph.ros_args([*files, rig.overrides], {}),
                *graph.namespace_args(namespace)]
        rig.world = subprocess.Popen(argv, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
                                     preexec_fn=graph._die_with_parent)

    def params(name):
        return [Parameter(k, value=v) for k, v in {**overrides, **node_overrides.get(name, {})}.items()]

    def where(node_namespace: str = "") -> dict:
        args = graph.namespace_args(namespace, node_namespace)
        return {"cli_args": ["--ros-args", *args]} if args else {}

    master = BusMaster(parameter_overrides=params("canopen_master"), **where())
    drivers = [Cia402Drive(master, j, parameter_overrides=params("cia402_drive"), **where(f"actuator_{j}"))
               for j in range(1, graph.DRIVES + 1)]
    controller = Controller(parameter_overrides=params("controller"), **where())
    rig.nodes = [InverseKinematics(parameter_overrides=params("inverse_kinematics"), **where()), controller,
                 ForwardKinematics(parameter_overrides=params("forward_kinematics"), **where()), master, *drivers]
    bring_up([*drivers, controller])
    for module in extra:
        factory = getattr(__import__(f"stewart_lm.ros.{module}", fromlist=["x"]), graph.EXTRA_NODES[module])
        rig.nodes.append(factory(parameter_overrides=params(module), **where()))
    return rig
