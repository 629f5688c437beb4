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

from ..params import ParameterError
from ..recording import read_recording
from . import interface as ifc
from .diagnostics import Diagnostics
from .executor import main_for
from .parameters import declare, declare_mode, declare_preview
from .timing import on_time


def recorded_setpoints(folder) -> tuple[np.ndarray, np.ndarray]:
    """(stamps [s] from the first, poses (n, 6)) of a recording's setpoints (any namespace), in stamp order."""
    setpoints = read_recording(folder, ("poses",)).setpoint
    if not len(setpoints):
        raise ValueError(f"{folder}: no {ifc.POSE_SETPOINT} messages in the recording")
    return setpoints.t - setpoints.t[0], setpoints.values


class Player(Node):
    def __init__(self, **kwargs):
        super().__init__("player", **kwargs)
        bag = declare(self, "bag", "", "the recording whose setpoints are played")
        self.rate = declare(self, "rate", 1.0, "playback speed factor", 1e-3, 1e3)
        self.start_delay = declare(self, "start_delay", 0.1, "[s] from the first tick of time to the first setpoint",
                                   0.0, 3600.0)
        self.preview_ns = declare_preview(self)  # as the manoeuvre node
        try:
            self.times, self.poses = recorded_setpoints(bag)
        except (ValueError, FileNotFoundError, OSError) as exc:
            raise ParameterError(f"parameter 'bag' = {bag!r}: {exc}") from None
        self.next = 0
        self.t0_ns = None
        self.finished = False
        self.diag = Diagnostics(self)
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
