"""``manoeuvre``: plays a wind-tunnel manoeuvre (config/manoeuvres/*.yaml) as PoseStamped setpoints.

Before anything moves the manoeuvre is checked against the workspace, the stroke and the motors' force,
current, voltage and speed limits (`sizing.manoeuvre_requirements`); a manoeuvre that would break one is
refused at start-up with the limit, the actuator and the time named. Then, in simulated time, it publishes the
setpoint of t - t_0 at ``rate`` Hz from ``start_delay`` s after the first /clock (in wall_clock mode: after
start-up, on the system clock, or, with ``start_after``, after that lifecycle node is active: on the rig, the
controller, which bringup activates after the six drives), each ``preview`` s before it is
due and stamped with that time (the inverse kinematics then follows the manoeuvre on its own time: amplitude
and phase as defined), and ``finished`` is set (and /diagnostics says so) once the manoeuvre is back home.
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from lifecycle_msgs.msg import State
from lifecycle_msgs.srv import GetState
from rclpy.node import Node

from ..manoeuvre import ManoeuvreError, load_manoeuvre
from ..params import ParameterError
from ..sizing import manoeuvre_requirements
from . import interface as ifc
from .diagnostics import Diagnostics
from .executor import main_for
from .parameters import declare, declare_mode, declare_platform, declare_preview
from .timing import on_time
from .warmup import warm_platform


class ManoeuvrePlayer(Node):
    def __init__(self, **kwargs):
        super().__init__("manoeuvre", **kwargs)
        self.plat = warm_platform(declare_platform(self))
        name = declare(self, "manoeuvre", "pitch_oscillation", "a manoeuvre YAML file or a shipped name "
                                                               "(config/manoeuvres)")
        self.rate = declare(self, "rate", 250.0, "setpoints per second", 1.0, 10000.0)
        self.start_delay = declare(self, "start_delay", 0.1, "[s] from the first tick of time to the first setpoint",
                                   0.0, 3600.0)
        # each setpoint goes out this early, stamped with the time it is due, so that the inverse kinematics'
        # smoother can follow the manoeuvre without its own delay (below its max_setpoint_future)
        self.preview_ns = declare_preview(self)
        try:
            self.man = load_manoeuvre(name)
        except ManoeuvreError as exc:
            raise ParameterError(f"parameter 'manoeuvre': {exc}") from None
        report = manoeuvre_requirements(self.plat, self.man)
        if report.violations:
            raise ParameterError(f"manoeuvre '{self.man.name}' refused, it would break: "
                                 + "; ".join(str(v) for v in report.violations))
        after = declare(self, "start_after", "", "wall_clock: a lifecycle node (relative to the namespace, e.g. "
                                                 "controller) whose being active starts the clock; '': none")
        self.mode = declare_mode(self)
        self.active = self.create_client(GetState, f"{after}/get_state") if after and self.mode != "lockstep" \
            else None
        self.asked, self.asked_at = None, 0.0  # the GetState call in flight, and when the last went out
        self.period_ns = int(round(1e9 / self.rate))
        self.t0_ns = None
        self.next_ns = 0
        self.finished = False
        self.diag = Diagnostics(self)
        self.pub = self.create_publisher(PoseStamped, ifc.POSE_SETPOINT, ifc.SETPOINT_QOS)
        on_time(self, self.mode, min(1.0 / self.rate, 0.005), self.advance)
        self.diag.set(DiagnosticStatus.OK, f"'{self.man.name}' checked, all limits kept; waiting for the clock"
                      + (f" and {after} active" if self.active else ""))

    def started(self) -> bool:
        """``start_after`` is active (asked every 0.1 s, one call at a time); without it, at once."""
        if self.active is None:
            return True
        if self.asked is not None and self.asked.done():
            state, self.asked = self.asked.result(), None
            if state is not None and state.current_state.id == State.PRIMARY_STATE_ACTIVE:
                self.active = None
                return True
        if self.asked is None and time.monotonic() - self.asked_at >= 0.1 and self.active.service_is_ready():
            self.asked, self.asked_at = self.active.call_async(GetState.Request()), time.monotonic()
        return False

    def advance(self, ns: int) -> None:
        if self.t0_ns is None:
            if not self.started():
                return
            self.t0_ns = ns + int(self.start_delay * 1e9)
            self.next_ns = self.t0_ns
        while not self.finished and self.next_ns <= ns + self.preview_ns:  # each setpoint ``preview`` s early
            t = (self.next_ns - self.t0_ns) * 1e-9
            pose = self.man.poses(self.plat.home, np.array([min(t, self.man.duration)]))[0]
            self.pub.publish(ifc.pose_msg(pose, self.next_ns))  # stamped with the time it is due
            self.next_ns += self.period_ns
            if t >= self.man.duration:
                self.finished = True
                self.diag.set(DiagnosticStatus.OK, f"'{self.man.name}' done ({self.man.duration} s), back home")
            elif self.diag.message.endswith("the clock"):
                self.diag.set(DiagnosticStatus.OK, f"playing '{self.man.name}'")


def main(argv=None) -> int:
    return main_for(ManoeuvrePlayer, argv)


if __name__ == "__main__":
    raise SystemExit(main())
