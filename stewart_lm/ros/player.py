"""``player``: plays a recording's /platform/pose_setpoint stream back onto the graph, so that a recorded
manoeuvre can be flown again against a changed controller or, later, the hardware.

In simulated time it publishes each setpoint when the sim clock reaches its recorded offset divided by
``rate`` (2.0 = twice as fast), counted from ``start_delay`` s after the first /clock (in wall_clock mode:
after start-up, on the system clock: the rig); each goes out
``preview`` s early, stamped with the time it is due (the inverse kinematics' preview); ``finished`` once the
last one is out.
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from ..bag import read_messages
from ..geometry import quaternion_to_angles
from ..params import ParameterError
from . import interface as ifc
from .node_support import declare, declare_mode, main_for, on_time


def recorded_setpoints(folder) -> tuple[np.ndarray, np.ndarray]:
    """(stamps [s] from the first, poses (n, 6)) of a recording's setpoints, in stamp order."""
    rows = []
    for _, _, msg in read_messages(folder, lambda name: name.endswith("/" + ifc.POSE_SETPOINT)):  # any namespace
        p, o = msg.pose.position, msg.pose.orientation
        rows.append([msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, p.x, p.y, p.z,
                     *quaternion_to_angles(o.x, o.y, o.z, o.w)])
    if not rows:
        raise ValueError(f"{folder}: no {ifc.POSE_SETPOINT} messages in the recording")
    arr = np.array(rows)[np.argsort(np.array(rows)[:, 0], kind="stable")]
    return arr[:, 0] - arr[0, 0], arr[:, 1:]


class Player(Node):
    def __init__(self, **kwargs):
        super().__init__("player", **kwargs)
        bag = declare(self, "bag", "")
        self.rate = declare(self, "rate", 1.0, 1e-3, 1e3)
        self.start_delay = declare(self, "start_delay", 0.1, 0.0, 3600.0)
        self.preview_ns = int(round(declare(self, "preview", 0.02, 0.0, 0.1) * 1e9))  # as the manoeuvre node
        try:
            self.times, self.poses = recorded_setpoints(bag)
        except (ValueError, FileNotFoundError, OSError) as exc:
            raise ParameterError(f"parameter 'bag' = {bag!r}: {exc}") from None
        self.next = 0
        self.t0_ns = None
        self.finished = False
        self.diag = ifc.Diagnostics(self)
        self.pub = self.create_publisher(PoseStamped, ifc.POSE_SETPOINT, ifc.SETPOINT_QOS)
        on_time(self, declare_mode(self), 0.002, self.advance)
        self.diag.set(DiagnosticStatus.OK, f"{len(self.times)} setpoints over {self.times[-1]:.2f} s from {bag}")

    def advance(self, ns: int) -> None:
        if self.t0_ns is None:
            self.t0_ns = ns + int(self.start_delay * 1e9)
        ahead = (ns + self.preview_ns - self.t0_ns) * 1e-9 * self.rate
        while self.next < len(self.times) and self.times[self.next] <= ahead:  # ``preview`` s early, stamped due
            due = self.t0_ns + int(round(self.times[self.next] / self.rate * 1e9))
            self.pub.publish(ifc.pose_msg(self.poses[self.next], max(due, ns)))
            self.next += 1
        if self.next == len(self.times) and not self.finished:
            self.finished = True
            self.diag.set(DiagnosticStatus.OK, f"played {len(self.times)} setpoints")


def main(argv=None) -> int:
    return main_for(Player, argv)


if __name__ == "__main__":
    raise SystemExit(main())
