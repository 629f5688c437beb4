"""``inverse_kinematics``: PoseStamped setpoints -> smooth, feasible actuator references at the servo rate.

Each setpoint is checked (frame, finite values, unit quaternion, stamp age, workspace: reach, stroke,
conditioning) and, if good, becomes the target of the jerk-limited smoother (``motion.*`` limits); at every
cycle the smoothed pose goes through the inverse kinematics and the feed-forward of ``control.feedforward``
to /actuators/reference (position [m], velocity [m/s], effort = force feed-forward [N]). A rejected setpoint
changes nothing: the platform keeps going to (or stays at) the last good target. More than one setpoint per
cycle: the newest wins and /diagnostics counts the flood. Stamped setpoints closer than ``stream_gap`` form
a stream whose velocity the smoother follows (no lag on a feasible stream). Setpoints stamped ahead of time
(more than a cycle: a manoeuvre or a replay that knows its future) are queued and joined into the smoother's
target read ahead by the smoother's own delay, so that the reference follows them on their own time
(``trajectory.SetpointPreview``; a setpoint for now drops the queue). Lockstep: /clock comes every
``clock_decimation`` cycles, and each one makes the references of the servo cycles up to the next (a
setpoint is taken from the next /clock on). Quaternion -> angles: docs/ros_interface.md.
"""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from .. import topics
from ..control import servo_feedforward
from ..kinematics import UnreachablePoseError
from ..trajectory import MotionLimits, SetpointPreview, SetpointSmoother
from . import cdr
from . import interface as ifc
from .diagnostics import Diagnostics
from .executor import main_for
from .parameters import (
    declare,
    declare_clock_decimation,
    declare_initial_pose,
    declare_mode,
    declare_observation_decimation,
    declare_platform,
)
from .timing import bus_period_ns, cycle_of, servo_period_ns, wall_timer
from .warmup import warm_platform


class InverseKinematics(Node):
    def __init__(self, **kwargs):
        super().__init__("inverse_kinematics", **kwargs)
        self.plat = warm_platform(declare_platform(self))
        p = self.plat.params
        self.mode = declare_mode(self)
        self.frame = declare(self, "fixed_frame", ifc.FIXED_FRAME, "the frame setpoints must be in")
        self.max_age = declare(self, "max_setpoint_age", 1.0, "[s] setpoints stamped longer ago are stale", 0.0, 3600.0)
        self.max_future = declare(self, "max_setpoint_future", 0.1, "[s] setpoints stamped further ahead are rejected "
                                                                    "(up to it: a preview)", 0.0, 3600.0)
        self.quat_tol = declare(self, "quaternion_tolerance", 1e-3, "allowed |1 - |q|| of a setpoint's orientation",
                                0.0, 0.5)
        self.min_cond = declare(self, "min_conditioning", 0.05, "setpoints whose Jacobian conditioning is below are "
                                                                "rejected (near a singularity)", 0.0, 1.0)
        self.pose_every = declare_observation_decimation(self)
        self.stream_gap = declare(self, "stream_gap", 0.05, "[s] setpoints closer than this form a stream whose "
                                                            "velocity is followed", 0.0, 10.0)
        self.clock_every = declare_clock_decimation(self)
        self.last_setpoint = None  # (pose, stamp ns) of the last accepted setpoint
        self.ticks = 0  # servo cycles (the observation grid) at the bus cycles it has ticked
        pose0 = np.array(declare_initial_pose(self, self.plat.home))
        self.period_ns = bus_period_ns(p)  # the reference stream's period: the bus cycle
        self.servo_ns = servo_period_ns(p)
        limits = MotionLimits(p.motion.velocity, p.motion.acceleration, p.motion.jerk)
        self.smoother = SetpointSmoother(pose0, limits, self.period_ns * 1e-9)
        self.preview = SetpointPreview(self.smoother.path_lead)  # setpoints stamped ahead: a known future
        self.model = self.plat.reference_model(pose0, np.zeros(6), np.zeros(6))  # (dV, model force) of t_k-1
        self.last_good = pose0.copy()
        self.per_cycle = 0
        self.diag = Diagnostics(self)
        self.pub_ref = self.create_publisher(JointState, ifc.REFERENCE, ifc.cycle_qos(self.mode))
        self.pub_pose = self.create_publisher(PoseStamped, ifc.POSE_REFERENCE, ifc.cycle_qos(self.mode))
        self.create_subscription(PoseStamped, ifc.POSE_SETPOINT, self.on_setpoint, ifc.SETPOINT_QOS)
        self.stopped, self.refused = False, 0  # /platform/stop: braking or at rest, setpoints refused until resume
        self.pose, self.rates = pose0.copy(), np.zeros(6)
        self.create_service(Trigger, ifc.PLATFORM_STOP, self.on_stop)
        self.create_service(Trigger, ifc.PLATFORM_RESUME, self.on_resume)
        self.homing: str | None = None  # /platform/home: "braking", then "returning"; None when home or not asked
        self.went_home = False  # the stop under way is /platform/home's
        self.create_service(Trigger, ifc.PLATFORM_HOME, self.on_home)
        self.pub_state = self.create_publisher(String, ifc.PLATFORM_STATE, ifc.STATE_QOS)
        self.state = ""
        self.publish_state()
        if self.mode == "lockstep":
            self.create_subscription(Clock, ifc.CLOCK, self.on_clock, ifc.LOCKSTEP_QOS, raw=True)
        else:
            wall_timer(self, self.period_ns * 1e-9, self.on_wall_tick)
        self.grid: list[int] | None = None  # wall clock: [first tick's time, bus cycles since] [ns, -]
        self.diag.set(DiagnosticStatus.OK, "holding the initial pose")

    def check(self, msg: PoseStamped) -> str | None:
        """Why a setpoint is rejected, or None."""
        if msg.header.frame_id != self.frame:
            return f"frame '{msg.header.frame_id}' is not the fixed frame '{self.frame}'"
        p, o = msg.pose.position, msg.pose.orientation
        if not all(math.isfinite(v) for v in (p.x, p.y, p.z, o.x, o.y, o.z, o.w)):
            return "position or orientation is not finite"
        n = ifc.quaternion_norm(msg)
        if abs(n - 1.0) > self.quat_tol:
            return f"quaternion norm {n:.6f} is not 1 (tolerance {self.quat_tol})"
        stamp = ifc.time_ns(msg.header.stamp)
        if stamp != 0:  # an unstamped setpoint (0) counts as 'now'
            age = (self.get_clock().now().nanoseconds - stamp) * 1e-9
            if age > self.max_age:
                return f"stale: stamped {age:.3f} s ago (max_setpoint_age {self.max_age} s)"
            if -age > self.max_future:
                return f"stamped {-age:.3f} s in the future (max_setpoint_future {self.max_future} s)"
        problems = self.plat.workspace_violations(ifc.pose_from_msg(msg), self.min_cond)
        if problems:
            return "outside the workspace: " + "; ".join(problems)
        return None

    def stop(self) -> str:
        """The controlled stop: the reference brakes to rest with the motion limits (no jump, no turning back)
        and stays there; setpoints are refused until ``resume``. Returns what it did."""
        if self.stopped:
            return "already stopped"
        self.stopped, self.refused = True, 0
        self.preview.clear()
        self.last_setpoint = None
        stop = self.smoother.brake()
        self.publish_state()
        message = (f"stopped on request (/platform/stop): braking to rest at {np.round(stop, 6).tolist()}; "
                   "setpoints refused until /platform/resume")
        self.get_logger().warning(message)
        self.diag.set(DiagnosticStatus.WARN, message)
        return message

    def home(self) -> str:
        """The controlled stop, then back home at the motion limits, held there (setpoints refused until
        ``resume``). Returns what it did."""
        if self.homing is not None:
            return "already returning home"
        self.homing, self.went_home = "braking", True
        braking = self.stop()
        self.publish_state()
        return f"{braking}; then home at the motion limits"

    def motion_state(self) -> str:
        """What the reference does (``topics.PLATFORM_STATES``)."""
        if not self.stopped:
            return topics.FOLLOWING
        if self.homing == "returning":
            return topics.HOMING
        if self.homing == "braking" or not self.at_rest():
            return topics.STOPPING
        return topics.AT_HOME if self.went_home else topics.STOPPED

    def publish_state(self) -> None:
        """PLATFORM_STATE, when it changed."""
        state = self.motion_state()
        if state != self.state:
            self.state = state
            self.pub_state.publish(String(data=state))

    def _homing_step(self) -> None:
        if self.homing == "braking" and self.at_rest():
            self.go_to(self.plat.home)
            self.homing = "returning"
            self.get_logger().warning("stopped (/platform/home); returning home at the motion limits")
        elif self.homing == "returning" and self.at_rest(self.plat.home):
            self.homing = None
            message = "at home (/platform/home): holding; setpoints refused until /platform/resume"
            self.get_logger().warning(message)
            self.diag.set(DiagnosticStatus.WARN, message)

    def resume(self) -> str:
        """Back to following setpoints, from where the reference stands (bumpless: the smoother never jumped);
        a way home under way ends where it stands."""
        was, self.stopped, self.homing, self.went_home = self.stopped, False, None, False
        self.publish_state()
        self.diag.set(DiagnosticStatus.OK, "resumed: following setpoints from where the platform stands")
        return "resumed" if was else "was not stopped"

    def at_rest(self, pose: np.ndarray | None = None) -> bool:
        """The reference of the last cycle stood still (at ``pose``, if given, to 1 nm / 1 nrad)."""
        return not np.any(self.rates) and (pose is None or np.abs(self.pose - pose).max() <= 1e-9)

    def go_to(self, pose: np.ndarray) -> None:
        """A target of our own (the way home after a stop), at the motion limits."""
        self.last_setpoint = None
        self.smoother.set_target(np.asarray(pose, float))

    def on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = True, self.stop()
        return response

    def on_home(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = True, self.home()
        return response

    def on_resume(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = True, self.resume()
        return response

    def on_setpoint(self, msg: PoseStamped) -> None:
        if self.stopped:  # said once per stop (a manoeuvre keeps streaming), counted in /diagnostics
            self.refused += 1
            if self.refused == 1:
                self.get_logger().warning("setpoints refused while stopped (/platform/stop); /platform/resume "
                                          "follows them again")
            self.diag.values["refused_while_stopped"] = str(self.refused)
            return
        reason = self.check(msg)
        if reason is not None:
            self.diag.reject("setpoint", f"setpoint rejected ({reason}); keeping the last good target")
            return
        pose, stamp = ifc.pose_from_msg(msg), ifc.time_ns(msg.header.stamp)
        if stamp > self.get_clock().now().nanoseconds + self.period_ns:  # ahead of time: a known future
            self.preview.add(stamp * 1e-9, pose)
            if not self.diag.message.endswith("(preview)"):
                self.diag.set(DiagnosticStatus.OK, "tracking setpoints (preview)")
            return
        self.preview.clear()
        self.per_cycle += 1
        if self.per_cycle == 2:
            self.diag.reject("flood", "more than one setpoint per control cycle: only the newest is used")
        velocity = None
        if self.last_setpoint is not None and 0 < stamp - self.last_setpoint[1] <= self.stream_gap * 1e9:
            velocity = (pose - self.last_setpoint[0]) / ((stamp - self.last_setpoint[1]) * 1e-9)
        self.last_setpoint = (pose, stamp)
        self.smoother.set_target(pose, velocity)
        if self.per_cycle == 1:
            self.diag.set(DiagnosticStatus.OK, "tracking setpoints")

    def on_clock(self, raw: bytes) -> None:
        """/clock t: the references of the bus cycles in [t, t + clock_decimation lockstep cycles)."""
        try:
            ns = cdr.decode_clock(raw)
        except cdr.CdrError as exc:
            self.diag.reject("clock", f"/clock rejected: {exc}")
            return
        if cycle_of(ns, self.servo_ns * self.clock_every) is None:
            self.diag.reject("clock", f"/clock {ns} ns is off the grid of every {self.clock_every} lockstep cycles")
            return
        first = -(-ns // self.period_ns) * self.period_ns  # /clock may fall between bus cycles
        for tick_ns in range(first, ns + self.servo_ns * self.clock_every, self.period_ns):
            self.tick(tick_ns)

    def on_wall_tick(self) -> None:
        """Wall clock: the reference keeps a grid of bus cycles from its first tick; a late tick steps it over the
        cycles it missed, an early one waits, and each is stamped on the grid (its stamps and its path agree, the
        wall's time within a cycle)."""
        now = self.get_clock().now().nanoseconds
        if self.grid is None:
            self.grid = [now, 0]
        steps = (now - self.grid[0]) // self.period_ns + 1 - self.grid[1]
        if steps < 1:  # an early tick: its cycle is not due yet (stepping it would run the grid ahead of the wall)
            return
        self.grid[1] += steps
        self.tick(self.grid[0] + (self.grid[1] - 1) * self.period_ns, steps)

    def tick(self, ns: int, steps: int = 1) -> None:
        self.diag.cycle()
        self.per_cycle = 0
        for missed in range(steps - 1, -1, -1):  # the cycles a late wall-clock tick missed, each on its own target
            t_ns = ns - missed * self.period_ns
            ahead = self.preview.target(t_ns * 1e-9)
            if ahead is not None:
                self.smoother.follow(*ahead)
            elif self.preview.last is not None and t_ns * 1e-9 + self.preview.lead.max() >= self.preview.last[0]:
                self.smoother.set_target(self.preview.last[1])  # the previewed path ends: its last pose, at rest
                self.preview.clear()
            elif self.last_setpoint is not None and t_ns - self.last_setpoint[1] > self.stream_gap * 1e9:
                self.smoother.target_velocity[:] = 0.0  # the stream stopped: stay at its last target
            pose, rates, rate_dots = self.smoother.step()
        self.pose, self.rates = pose, rates
        if self.homing is not None:
            self._homing_step()
        if self.stopped:
            self.publish_state()
        previous = self.model
        try:
            self.model = self.plat.reference_model(pose, rates, rate_dots)
            self.last_good = pose
            if self.diag.level == DiagnosticStatus.ERROR:
                self.diag.set(DiagnosticStatus.OK, "tracking setpoints")
        except UnreachablePoseError as exc:  # the smoothed path between two good targets left the workspace
            self.smoother.hold(self.last_good)
            pose = self.last_good
            self.model = (previous[0], self.plat.reference_model(pose, np.zeros(6), np.zeros(6))[1])
            self.diag.set(DiagnosticStatus.ERROR, f"smoothed reference unreachable ({exc}); holding the last "
                                                  "reachable pose until a new setpoint")
        ctrl = self.plat.params.control
        v, F = servo_feedforward(ctrl.feedforward, self.model[0], previous[0], self.model[1], previous[1],
                                 steps * self.period_ns * 1e-9, self.plat.feedforward_lead / steps)
        self.pub_ref.publish(ifc.REFERENCE_CDR.encode(ns, self.model[0].tolist() + v.tolist() + F.tolist()))
        if self.ticks % self.pose_every == 0:
            self.pub_pose.publish(ifc.pose_bytes(pose, ns))
        self.ticks += self.period_ns // self.servo_ns


def main(argv=None) -> int:
    return main_for(InverseKinematics, argv)


if __name__ == "__main__":
    raise SystemExit(main())
