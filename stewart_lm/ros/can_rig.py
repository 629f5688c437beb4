"""``can_rig``: the simulated CAN rig as a process, the physical world behind a CAN bus
(``canopen_rig.SimulatedRig``: the mechanism, its air, six simulated CiA 402 drives), paced by the master's SYNC
and so by the wall clock, on a python-can bus (``can.*``, config/rig_canopen.yaml). It publishes the true pose
on ``platform/pose`` on the observation grid (every ``observation_decimation`` servo cycles, at most every bus
cycle; every ``STILL_POSE_EVERY`` s while the world stands), stamped with the wall clock, as a
motion-capture system would, and plays the rig's bus drills (``faults``: silent:J@T, fault:J@T; cut@T is the
master's), T wall seconds after the first bus cycle with all six drives enabled. It ends ``duration`` wall
seconds after that (0: when stopped; it may change while running, as platform_sim's does).
"""

from __future__ import annotations

import sys
import time

import canopen
import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..canbus import DRILL_FAULT_CODE, parse_bus_drills
from ..canopen_rig import SimulatedRig
from ..params import ParameterError
from ..rig_world import RigWorld
from . import interface as ifc
from .diagnostics import Diagnostics
from .executor import main_for
from .parameters import (
    connect,
    declare,
    declare_can,
    declare_initial_pose,
    declare_observation_decimation,
    declare_platform,
)
from .timing import wall_timer
from .warmup import warm_platform

STILL_POSE_EVERY = 0.02  # [s] the pose while the world stands (braked), as a motion-capture system goes on
SWITCH_INTERVAL = 0.0005  # [s] the bus's threads (its notifier, the heartbeats) get the interpreter this often


class CanRig(Node):
    WATCH = 0.005  # [s] the drives' heartbeat watch, their quick stops' end, the world's cycles without SYNC
    FINISH_GRACE = 3.0  # [s] the world runs on after saying finished: its drives outlive their drivers' nodes

    def __init__(self, **kwargs):
        super().__init__("can_rig", **kwargs)
        self.plat = warm_platform(declare_platform(self))
        if self.plat.params.control.drive_mode not in ("csp", "csv", "cst"):
            raise ParameterError("the CAN rig needs control.drive_mode csp, csv or cst")
        bus = declare_can(self)
        pose0 = np.array(declare_initial_pose(self, self.plat.home))
        rpdo_timeout = declare(self, "rpdo_timeout", 5, "[SYNCs] a drive enabled that misses its RPDOs this many "
                                                        "SYNCs quick-stops (0x6007)", 1, 1000)
        self.every = declare_observation_decimation(self)
        self.servo_per_bus = self.plat.params.control.servo_steps_per_exchange
        try:
            self.drills = parse_bus_drills(declare(self, "faults", "", "bus drills: silent:J@T, fault:J@T[,...]"))
        except ValueError as exc:
            raise ParameterError(f"parameter 'faults': {exc}") from None
        self.drills = [d for d in self.drills if d.kind != "cut"]  # the master's
        self.duration = declare(self, "duration", 0.0, "[s] of wall time after all six drives are enabled; 0: until "
                                                       "stopped", 0.0, 1e9, read_only=False)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.finished = False
        RigWorld(self.plat, pose0).step(np.vstack([np.zeros((3, 6)), np.diag(self.plat.speed_inertia(pose0))]))
        # (the world's kernel compiled before the bus is joined)
        self.pub_pose = self.create_publisher(PoseStamped, ifc.POSE, ifc.WALL_STREAM_QOS)
        self.diag = Diagnostics(self, hardware_id="can_rig")
        self.network = canopen.Network()
        connect(self.network, bus)
        self.rig = SimulatedRig(self.plat, self.network, bus["node_ids"], pose0, self.on_cycle, rpdo_timeout)
        self.enabled_at: float | None = None  # time.monotonic() of the first bus cycle with all six enabled
        self.shown = 0.0  # time.monotonic() of the last pose published while the world stands
        self.diag.set(DiagnosticStatus.OK, f"six drives (node ids {list(bus['node_ids'])}) on {bus['interface']} "
                                           f"{bus['channel']}, waiting for their master")
        wall_timer(self, self.WATCH, self.on_watch)

    def on_cycle(self, world: RigWorld, t: float) -> None:
        """After each bus cycle the world ran (the bus's thread): the pose stamped with the wall time t [s] it is
        of (the world runs a bus cycle ahead, from the SYNC to the next)."""
        if self.rig.cycles * self.servo_per_bus % self.every < self.servo_per_bus:
            self.pub_pose.publish(ifc.pose_msg(world.pose, round(t * 1e9)))
        self.diag.cycle()

    def on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Only ``duration`` may change while running."""
        for p in params:
            if p.name != "duration" or not isinstance(p.value, (int, float)) or not 0.0 <= p.value <= 1e9:
                return SetParametersResult(successful=False, reason=f"{p.name} = {p.value!r}; allowed: duration, "
                                                                    "seconds in [0, 1e9]")
        self.duration = float(params[-1].value) if params else self.duration
        return SetParametersResult(successful=True)

    def on_watch(self) -> None:
        self.rig.watch()
        now = time.monotonic()
        if not self.rig.running and now - self.shown >= STILL_POSE_EVERY:  # braked: the pose still measured
            self.shown = now
            self.pub_pose.publish(ifc.pose_msg(self.rig.world.pose, self.get_clock().now().nanoseconds))
        if self.enabled_at is not None and self.duration and now - self.enabled_at >= self.duration:
            if not self.diag.message.startswith("finished"):  # said first, the world runs on a while: a run stops
                self.diag.set(DiagnosticStatus.OK, f"finished: {self.duration:g} s after all six drives were "
                                                   "enabled")  # its nodes on this, then the world (the rig last)
            self.finished = now - self.enabled_at >= self.duration + self.FINISH_GRACE
        enabled = all(drive.device.enabled for drive in self.rig.drives)
        if self.enabled_at is None and enabled:
            self.enabled_at = time.monotonic()
            self.diag.set(DiagnosticStatus.OK, "all six drives enabled: the world moves")
        for drill in list(self.drills):
            if self.enabled_at is None or time.monotonic() - self.enabled_at < drill.t:
                continue
            self.drills.remove(drill)
            drive = self.rig.drives[drill.drive - 1]
            self.get_logger().warning(f"bus drill: {drill}")
            if drill.kind == "silent":
                drive.go_silent()
            else:
                drive.fault(DRILL_FAULT_CODE)
        self.diag.values.update(bus_cycles=str(self.rig.cycles), missed_syncs=str(self.rig.missed),
                                drive_states=", ".join(d.device.state.label for d in self.rig.drives))

    def destroy_node(self) -> None:
        self.network.disconnect()
        super().destroy_node()


def main(argv=None) -> int:
    sys.setswitchinterval(SWITCH_INTERVAL)
    return main_for(CanRig, argv)


if __name__ == "__main__":
    raise SystemExit(main())
