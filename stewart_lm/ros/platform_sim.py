"""``platform_sim``: the mechanism the six drives push on (closed-chain dynamics of the core).

Lockstep (simulated time, default): publishes cycle k (the true carriage states on /sim/carriages; /clock
every ``clock_decimation`` cycles; the true pose every ``observation_decimation``), waits for the six
drives' mean forces of cycle k, integrates one cycle, paces to the real-time factor, publishes cycle k+1.
The per-cycle topics are published and taken serialized (stewart_lm/ros/cdr.py). A drive silent for
``drive_timeout`` s (wall) counts as unpowered (zero force). A real-time factor it cannot hold is reported
once (log and /diagnostics).

Recording gate: with ``recorders`` = n it starts once n recorders have reported on /sim/recorder_progress
and never runs more than ``recorder_window`` cycles ahead of the slowest one (the lockstep queues hold
200), so a recording is complete however slow the recorder is; a recorder silent for ``recorder_timeout``
s (wall) while the sim waits on it is dropped with a warning.

Lockstep cycle 0 waits until the six drives and the controller are active (their lifecycle ``get_state``):
simulated time starts with the platform powered and controlled.

Wall-clock mode: integrates on a timer with the latest forces (what hardware-in-the-loop needs); there is no
/clock and no gate.
"""

from __future__ import annotations

import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from lifecycle_msgs.msg import State as LifecycleState
from lifecycle_msgs.srv import GetState
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from ..aero import AirState, BalanceModel
from ..faults import IN_PLATFORM, carriage_fault_forces
from ..kinematics import OK, leg_geometry, twist_jacobian_kernel
from ..mechanism import mechanism_step
from ..params import ParameterError
from . import cdr
from . import interface as ifc
from .diagnostics import Diagnostics
from .executor import main_for
from .markers import platform_markers
from .parameters import (
    declare,
    declare_clock_decimation,
    declare_faults,
    declare_initial_pose,
    declare_mode,
    declare_observation_decimation,
    declare_platform,
)
from .timing import AwakeClock, cycle_of, servo_period_ns, wall_timer
from .warmup import warm_platform


class PlatformSim(Node):
    def __init__(self, **kwargs):
        super().__init__("platform_sim", **kwargs)
        self.plat = warm_platform(declare_platform(self))
        self.mode = declare_mode(self, owns_clock=True)
        self.rtf = declare(self, "real_time_factor", 1.0, "simulated over wall time to keep; 0: as fast as possible",
                           0.0, 1e6)
        self.duration = declare(self, "duration", 0.0, "[s] of simulated time; 0: until stopped", 0.0, 1e9,
                                read_only=False)
        self.drive_timeout = declare(self, "drive_timeout", 5.0, "[s] wall time a drive may stay silent before the "
                                                                 "simulation counts it unpowered", 0.01, 3600.0)
        self.pose_every = declare_observation_decimation(self)
        self.clock_every = declare_clock_decimation(self)
        self.substeps = declare(self, "mechanism_substeps", 1, "RK4 steps of the mechanism per cycle", 1, 1000)
        self.start_delay = declare(self, "start_delay", 0.5, "[s] wall time between everything being ready and the "
                                                             "first cycle", 0.0, 3600.0)
        self.recorders = declare(self, "recorders", 0, "how many recorders must have reported before cycle 0", 0, 64)
        self.window = declare(self, "recorder_window", 50, "[cycles] how far the simulation may run ahead of the "
                                                           "slowest recorder", 2 * ifc.PROGRESS_EVERY,
                              ifc.LOCKSTEP_QOS.depth // 2)
        self.recorder_timeout = declare(self, "recorder_timeout", 5.0, "[s] wall time a recorder may stay silent "
                                                                       "while the simulation waits on it", 0.01, 3600.0)
        if self.window < 4 * self.clock_every:  # a recorder of the analysis profile reports on /clock
            raise ParameterError(f"recorder_window = {self.window} cycles must be at least 4 x clock_decimation "
                                 f"= {4 * self.clock_every}: a recorder reports its progress on /clock")
        self.progress: dict[str, tuple[int, float]] = {}  # recorder -> (newest clock it took [ns], wall time)
        self.gated = False  # cycle k is integrated and waits for a recorder before it is published
        self.gated_since = 0.0  # since when (AwakeClock)
        self.ready_since = None
        self.pose = np.array(declare_initial_pose(self, self.plat.home))
        self.twist = np.zeros(6)
        self.period_ns = servo_period_ns(self.plat.params)
        self.k = 0
        self.F = np.zeros(6)
        self.faults = declare_faults(self, lambda f: f.kind in IN_PLATFORM)
        self.jam_at: dict[int, float] = {}  # actuator -> where its carriage jammed [m]
        self.fault_said: set = set()
        self.got = np.zeros(6, bool)
        self.finished = False
        self.powered = False  # wall-clock mode: all six drives have reported a force
        self.diag = Diagnostics(self)
        self.legs = self._legs()  # (dV, dV') of the current state; raises on an unreachable initial pose
        aero = self.plat.params.aero
        self.air = AirState(aero, self.period_ns * 1e-9)
        self.wext, air_loads = self.air.wrench(self.pose, self.twist)  # acts over the next cycle
        self.balance = BalanceModel(aero, declare(self, "balance_seed", 0, "seed of the balance's measurement noise",
                                                  0, 2**31 - 1))
        self.balance.add(self.pose, self.twist, np.zeros(6), air_loads)
        self.pub_balance = (self.create_publisher(WrenchStamped, ifc.BALANCE, ifc.cycle_qos(self.mode))
                            if aero.model_mass > 0.0 or aero.airspeed > 0.0 else None)
        self.pub_twist = self.create_publisher(TwistStamped, ifc.TWIST, ifc.cycle_qos(self.mode)) \
            if self.pub_balance is not None else None  # published with the balance
        self.slow_reported = False
        qos = ifc.cycle_qos(self.mode)
        self.pub_clock = self.create_publisher(Clock, ifc.CLOCK, qos) if self.mode == "lockstep" else None
        self.pub_carriages = self.create_publisher(JointState, ifc.CARRIAGES, qos)
        self.pub_pose = self.create_publisher(PoseStamped, ifc.POSE, qos)
        self.pub_markers = self.create_publisher(MarkerArray, ifc.MARKERS, 10)
        self.markers_every = declare(self, "marker_decimation", 100, "platform/markers every n cycles", 1, 1000000)
        self.force_cdr = [ifc.effort_cdr(j) for j in range(1, 7)]
        for j in range(1, 7):
            self.create_subscription(JointState, ifc.force_topic(j), lambda m, j=j: self.on_force(j, m), qos,
                                     raw=True)
        if self.mode == "lockstep":
            self.create_subscription(Header, ifc.RECORDER_PROGRESS, self.on_progress, ifc.PROGRESS_QOS)
        # lockstep: cycle 0 waits until the drives and the controller are active (lifecycle GetState)
        self.managed = {name: self.create_client(GetState, f"{name}/get_state") for name in ifc.MANAGED_NODES}
        self.active: set[str] = set()
        self.asking: dict = {}  # name -> (the GetState future under way, when it was sent)
        self.started = False
        self.wall0 = 0.0
        self.cycle_wall = 0.0
        period = 0.02 if self.mode == "lockstep" else self.period_ns * 1e-9
        self.awake = AwakeClock(period)  # the watchdogs' time (timing.AwakeClock)
        wall_timer(self, period, self.on_timer)
        self.diag.set(DiagnosticStatus.OK, f"{self.mode}: waiting for the six drives")
        self.add_on_set_parameters_callback(self.on_set_parameters)

    def on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """While running only ``duration`` may change (0: run on until stopped; e.g. to bring the platform home
        after an interrupted run); the others are read at start-up."""
        for p in params:
            if p.name != "duration":
                return SetParametersResult(successful=False, reason=f"'{p.name}' is read at start-up; only "
                                                                    "'duration' can change while running")
            if not isinstance(p.value, (int, float)) or isinstance(p.value, bool) or not 0.0 <= p.value <= 1e9:
                return SetParametersResult(successful=False,
                                           reason=f"duration = {p.value!r}; allowed: seconds in [0, 1e9]")
        self.duration = float(params[-1].value) if params else self.duration
        self.get_logger().info(f"duration set to {self.duration} s while running")
        return SetParametersResult(successful=True)

    def _legs(self):
        g = self.plat.geometry
        dV, r, d, du, status = leg_geometry(self.pose, g.P1, g.P0, g.U, g.L)
        if np.any(status != OK):
            raise ValueError(f"platform pose {self.pose.tolist()} left the reachable workspace")
        return dV, twist_jacobian_kernel(r, d, du) @ self.twist

    def publish_cycle(self) -> None:
        lockstep = self.mode == "lockstep"
        ns = self.k * self.period_ns if lockstep else self.get_clock().now().nanoseconds
        if lockstep and self.k % self.clock_every == 0:
            self.pub_clock.publish(cdr.encode_clock(ns))
        dV, dV_dot = self.legs
        self.pub_carriages.publish(ifc.CARRIAGES_CDR.encode(ns, dV.tolist() + dV_dot.tolist()))
        if self.k % self.pose_every == 0:
            self.pub_pose.publish(ifc.pose_bytes(self.pose, ns))
            if self.pub_balance is not None:
                self.pub_twist.publish(ifc.twist_msg(self.twist, ns))
                centre = ns - (self.balance.count - 1) * self.period_ns // 2  # the averaging window's middle
                self.pub_balance.publish(ifc.wrench_msg(self.balance.read(), centre, ifc.BALANCE_FRAME))
        if self.k % self.markers_every == 0:
            self.pub_markers.publish(platform_markers(self.plat.geometry, self.pose, ns))
        self.cycle_wall = self.awake.now()

    def on_force(self, j: int, raw: bytes) -> None:
        if self.finished:
            return
        got = ifc.read(self.force_cdr[j - 1], raw)
        if isinstance(got, str) or not math.isfinite(got[1][0]):
            self.diag.reject("force", f"force of drive {j} rejected: need one finite effort [N], got {got}")
            return
        k = cycle_of(got[0], self.period_ns)
        if self.mode == "lockstep" and k != self.k:
            self.diag.reject("force", f"force of drive {j} for cycle {k} rejected: expected cycle {self.k}")
            return
        self.F[j - 1] = got[1][0]
        self.got[j - 1] = True
        if self.mode == "lockstep" and self.got.all():
            self.advance()

    def advance(self) -> None:
        self.diag.cycle()
        dt = self.period_ns * 1e-9
        twist = self.twist
        F = self.F
        if self.faults:  # fault drills on the carriages (a jam, an overload), from their time on
            t = self.k * self.period_ns * 1e-9 if self.mode == "lockstep" else time.monotonic() - self.wall0
            F = self.F + np.array(carriage_fault_forces(self.faults, t, *self.legs, self.jam_at))
            for fault in self.faults:
                if t >= fault.t and fault not in self.fault_said:
                    self.fault_said.add(fault)
                    self.get_logger().warning(f"fault drill: {fault}")
                    self.diag.set(DiagnosticStatus.WARN, f"fault drill: {fault}")
        self.pose, self.twist = mechanism_step(self.pose, self.twist, F, self.wext, dt, self.substeps,
                                               *self.plat.mechanism.args)
        if self.pub_balance is not None:  # a wind-tunnel model: its air and its balance (else nothing to do)
            self.wext, air_loads = self.air.wrench(self.pose, self.twist)
            self.balance.add(self.pose, self.twist, (self.twist - twist) / dt, air_loads)
        self.k += 1
        self.got[:] = False
        try:
            self.legs = self._legs()
        except ValueError as exc:
            self.diag.set(DiagnosticStatus.ERROR, str(exc))
            self.get_logger().error(str(exc))
            self.finished = True
            return
        if self.duration and self.k * self.period_ns >= self.duration * 1e9:
            self.publish_cycle()
            self.diag.set(DiagnosticStatus.OK, f"finished: {self.k} cycles")
            self.finished = True
            return
        if self.rtf > 0.0 and self.mode == "lockstep":
            delay = self.wall0 + self.k * self.period_ns * 1e-9 / self.rtf - time.monotonic()
            if delay > 0.0:
                time.sleep(delay)
            elif delay < -1.0 and not self.slow_reported:  # a second behind the asked pace: say so, once
                held = self.k * self.period_ns * 1e-9 / (time.monotonic() - self.wall0)
                self.slow_reported = True
                message = (f"real_time_factor {self.rtf:g} not held: the graph runs at {held:.2f}x real time "
                           "here (every cycle is published as soon as the drives have answered)")
                self.get_logger().warning(message)
                self.diag.set(DiagnosticStatus.WARN, message)
        self.release()

    def all_active(self) -> bool:
        """Whether every managed node (ifc.MANAGED_NODES) has said it is active; asks those that have not."""
        for name, client in self.managed.items():
            future, sent = self.asking.get(name, (None, 0.0))
            waited = time.monotonic() - sent  # ask every 0.2 s, and again after 1 s without an answer (lost)
            again = future is None or (future.done() and waited > 0.2) or waited > 1.0
            if name not in self.active and again and client.service_is_ready():
                future = client.call_async(GetState.Request())
                future.add_done_callback(lambda f, name=name: self._on_state(name, f))
                self.asking[name] = (future, time.monotonic())
        return len(self.active) == len(self.managed)

    def _on_state(self, name: str, future) -> None:
        result = future.result()
        if result is not None and result.current_state.id == LifecycleState.PRIMARY_STATE_ACTIVE:
            self.active.add(name)

    def lagging_recorders(self) -> list[str]:
        """The recorders more than ``recorder_window`` cycles behind cycle k."""
        oldest = (self.k - self.window) * self.period_ns
        return [name for name, (ns, _) in self.progress.items() if ns < oldest]

    def release(self) -> None:
        """Publish cycle k unless a recorder is too far behind (then ``on_progress`` or the timeout will)."""
        gated = self.mode == "lockstep" and bool(self.lagging_recorders())
        if gated and not self.gated:
            self.gated_since = self.awake.now()  # a recorder's silence counts from here, not from its last report
        self.gated = gated
        if not self.gated:
            self.publish_cycle()

    def on_progress(self, msg: Header) -> None:
        self.progress[msg.frame_id] = (ifc.time_ns(msg.stamp), self.awake.now())
        if self.gated and not self.finished:
            self.release()

    def on_timer(self) -> None:
        self.awake.tick()
        if self.finished:
            return
        if self.mode == "wall_clock":
            self.powered = self.powered or bool(self.got.all())
            if self.powered:
                self.advance()  # with the newest forces
            else:
                self.publish_cycle()  # the drives see the carriages; integrate once all six push
            return
        if not self.started:
            peers = [ifc.force_topic(j) for j in range(1, 7)] + [ifc.actuator_topic(j, "command") for j in
                                                                  range(1, 7)] + [ifc.REFERENCE]
            ready = (self.pub_carriages.get_subscription_count() >= 6 and len(self.progress) >= self.recorders
                     and all(self.count_publishers(t) > 0 for t in peers) and self.all_active())
            self.ready_since = (self.ready_since or time.monotonic()) if ready else None
            if ready and time.monotonic() - self.ready_since >= self.start_delay:
                self.started = True
                self.wall0 = time.monotonic()
                self.diag.set(DiagnosticStatus.OK, "running")
                self.publish_cycle()
            return
        if self.gated:
            silent = [name for name in self.lagging_recorders()
                      if self.awake.now() - max(self.progress[name][1], self.gated_since) > self.recorder_timeout]
            for name in silent:
                del self.progress[name]
                self.diag.set(DiagnosticStatus.WARN, f"recorder {name} silent for {self.recorder_timeout} s: "
                                                     "no longer waited for")
                self.get_logger().warning(f"cycle {self.k}: recorder {name} silent, no longer waited for")
            if silent:
                self.release()
            return
        if self.awake.now() - self.cycle_wall > self.drive_timeout and not self.got.all():
            silent = [j + 1 for j in range(6) if not self.got[j]]
            self.diag.set(DiagnosticStatus.WARN, f"drives {silent} silent for {self.drive_timeout} s: unpowered")
            self.get_logger().warning(f"cycle {self.k}: drives {silent} silent, treated as unpowered (zero force)")
            self.F[~self.got] = 0.0
            self.advance()


def main(argv=None) -> int:
    return main_for(PlatformSim, argv)


if __name__ == "__main__":
    raise SystemExit(main())
