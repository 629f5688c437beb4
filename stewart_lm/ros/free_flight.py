"""``free_flight``: the tunnel in the loop. From each balance sample (/balance/wrench, body axes) and the measured
motion (/platform/pose, and /platform/twist where ``measured_twist``) the air loads are taken out (the model's
weight and inertia removed), the freed degrees of freedom of an emulated aircraft are flown under them, and the
result goes out as PoseStamped setpoints about the moment reference (``free_flight.Pilot``; the plan: a manoeuvre
file of kind free_flight, ``flight_plan``).

Each setpoint is stamped ``setpoint_delay`` s after the end of the balance sample it comes from: the inverse
kinematics follows it on that time (a preview), so the loop's delay is known, and the emulated motion is predicted
over it (the plan's ``compensation``). In lockstep the node reports its progress like a recorder
(/sim/recorder_progress, every sample) and platform_sim, with ``recorders`` counting it, never runs more than its
``recorder_window`` ahead: ``setpoint_delay`` must exceed that window, a /clock period and the smoother's path lead
(20 + 4 + 7.5 cycles at 4 kHz: 7.9 ms; 12 ms shipped), so that every setpoint is in before it is due. The emulated
state (coordinate [rad], rate [rad/s], freed load less the trim [N m]) goes out on /free_flight/state at every
step in flight, stamped with the emulated time.
"""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ..flight_plan import load_flight_plan
from ..free_flight import Pilot
from ..manoeuvre import ManoeuvreError
from ..params import ParameterError
from . import interface as ifc
from .diagnostics import Diagnostics
from .executor import main_for
from .parameters import declare, declare_mode, declare_observation_decimation, declare_platform
from .timing import servo_period_ns
from .warmup import warm_platform

# the freed coordinate's name on /free_flight/state
COORDINATE = {"pitch": "theta", "roll": "phi", "yaw": "psi", "plunge": "z"}


class FreeFlightNode(Node):
    def __init__(self, **kwargs):
        super().__init__("free_flight", **kwargs)
        self.plat = warm_platform(declare_platform(self))
        name = declare(self, "manoeuvre", "free_flight_pitch", "a free-flight file (kind free_flight) or a shipped "
                                                               "name (config/manoeuvres)")
        try:
            self.plan = load_flight_plan(name)
        except ManoeuvreError as exc:
            raise ParameterError(f"parameter 'manoeuvre': {exc}") from None
        problems = self.plat.workspace_violations(self.plan.release_pose(self.plat.home))
        if problems:
            raise ParameterError(f"free flight '{self.plan.name}' refused: its release pose breaks the workspace: "
                                 + "; ".join(problems))
        delay = declare(self, "setpoint_delay", 0.012, "[s] from a balance sample's end to its setpoint's stamp (the "
                                                       "loop's known delay)", 0.0, 0.1)
        servo_lag = declare(self, "servo_lag", 0.0, "[s] the platform's lag behind a setpoint, added to the lead",
                            0.0, 0.05)
        self.mode = declare_mode(self)
        n, period_ns = declare_observation_decimation(self), servo_period_ns(self.plat.params)
        try:
            self.pilot = Pilot(self.plat, self.plan, period_ns * 1e-9, n, delay, servo_lag)
        except ValueError as exc:
            raise ParameterError(f"free flight '{self.plan.name}': {exc}") from None
        self.delay_ns, self.half_window_ns = int(round(delay * 1e9)), (n - 1) * period_ns // 2
        self.poses: list[tuple[int, np.ndarray]] = []  # measured poses not yet given to the pilot
        self.with_twist = declare(self, "measured_twist", True, "take the measured twist from platform/twist (false: "
                                                                "from the poses alone)")
        self.twists: dict[int, np.ndarray] = {}  # measured twists not yet given to the pilot, by stamp
        self.readings: list[tuple[int, np.ndarray]] = []  # balance samples (window end [ns], loads) waiting
        self.done = False  # home after the flight (the node stays up: platform_sim counts its progress)
        qos = ifc.cycle_qos(self.mode)
        self.pub = self.create_publisher(PoseStamped, ifc.POSE_SETPOINT, ifc.SETPOINT_QOS)
        self.pub_state = self.create_publisher(JointState, ifc.FREE_FLIGHT_STATE, qos)
        self.create_subscription(PoseStamped, ifc.POSE, self.on_pose, qos)
        self.create_subscription(WrenchStamped, ifc.BALANCE, self.on_balance, qos)
        if self.with_twist:
            self.create_subscription(TwistStamped, ifc.TWIST, self.on_twist, qos)
        self.progress = ifc.RecorderProgress(self, 1) if self.mode == "lockstep" else None
        self.diag = Diagnostics(self)
        self.phase = ""
        self.say(DiagnosticStatus.OK, f"'{self.plan.name}' ({self.plan.freed} freed, lead "
                                      f"{self.pilot.lead * 1e3:.3f} ms): waiting for the balance")

    def say(self, level: int, message: str) -> None:
        self.diag.set(level, message)
        if level == DiagnosticStatus.OK:
            self.get_logger().info(message)
        else:
            self.get_logger().warning(message)

    def on_pose(self, msg: PoseStamped) -> None:
        p, o = msg.pose.position, msg.pose.orientation
        if not all(math.isfinite(v) for v in (p.x, p.y, p.z, o.x, o.y, o.z, o.w)) or ifc.quaternion_norm(msg) < 0.5:
            self.diag.reject("pose", "measured pose rejected: need a finite position and a unit quaternion")
            return
        self.poses.append((ifc.time_ns(msg.header.stamp), ifc.pose_from_msg(msg)))
        self.fly()

    def on_twist(self, msg: TwistStamped) -> None:
        v, w = msg.twist.linear, msg.twist.angular
        twist = np.array([v.x, v.y, v.z, w.x, w.y, w.z])
        if not np.all(np.isfinite(twist)):
            self.diag.reject("twist", f"measured twist rejected: need finite values, got {twist.tolist()}")
            return
        self.twists[ifc.time_ns(msg.header.stamp)] = twist
        self.fly()

    def ready(self) -> bool:
        """The oldest balance sample waiting has the measured motion at its end: the pose, and the twist if taken
        (a twist that never comes, rejected or lost, is not waited for once a later one is in)."""
        if not self.readings or not self.poses or self.poses[-1][0] < self.readings[0][0]:
            return False
        end = self.readings[0][0]
        return not self.with_twist or end in self.twists or any(ns > end for ns in self.twists)

    def on_balance(self, msg: WrenchStamped) -> None:
        f, m = msg.wrench.force, msg.wrench.torque
        loads = np.array([f.x, f.y, f.z, m.x, m.y, m.z])
        if msg.header.frame_id != ifc.BALANCE_FRAME or not np.all(np.isfinite(loads)):
            self.diag.reject("balance", f"balance sample rejected: need finite loads in frame '{ifc.BALANCE_FRAME}', "
                                        f"got frame '{msg.header.frame_id}', loads {loads.tolist()}")
            return
        self.readings.append((ifc.time_ns(msg.header.stamp) + self.half_window_ns, loads))
        self.fly()

    def fly(self) -> None:
        """Each balance sample once the measured pose at its end is in, in order of time."""
        while self.ready():
            end_ns, loads = self.readings.pop(0)
            while self.poses and self.poses[0][0] <= end_ns:
                ns, pose = self.poses.pop(0)
                self.pilot.measured(ns * 1e-9, pose, self.twists.pop(ns, None))
            for ns in [ns for ns in self.twists if ns < end_ns]:  # a twist whose pose was rejected or lost
                del self.twists[ns]
            pose = self.pilot.sample(end_ns * 1e-9, loads)
            if not self.done:
                self.pub.publish(ifc.pose_msg(pose, end_ns + self.delay_ns))
            if self.pilot.state is not None:
                t, x, xd, load = self.pilot.state
                self.pub_state.publish(ifc.joint_state(int(round(t * 1e9)), [COORDINATE[self.plan.freed]], [x],
                                                       [xd], [load]))
            if self.progress is not None:
                self.progress.heard(end_ns)
            self.report()

    def report(self) -> None:
        pilot = self.pilot
        phase = ("home" if pilot.finished else "captured" if pilot.guard.captured else
                 "free" if pilot.flight is not None else "trim")
        if phase == self.phase:
            return
        self.phase, self.done = phase, pilot.finished
        if phase == "trim":
            self.say(DiagnosticStatus.OK, f"'{self.plan.name}': trimming {self.plan.trim:g} s, then to the release")
        elif phase == "free":
            self.say(DiagnosticStatus.OK, f"'{self.plan.name}': released, {self.plan.freed} free (trim loads "
                                          f"{np.round(pilot.flight.trim, 4).tolist()})")
        elif phase == "captured":
            ended = pilot.guard.reason.startswith("free flight ended")
            self.say(DiagnosticStatus.OK if ended else DiagnosticStatus.WARN, pilot.guard.reason)
        else:
            self.say(DiagnosticStatus.OK, f"'{self.plan.name}' done, home")


def main(argv=None) -> int:
    return main_for(FreeFlightNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
