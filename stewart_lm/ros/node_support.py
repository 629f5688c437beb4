"""What every stewart_lm node shares: parameters from the config files, lockstep cycle arithmetic, main()."""

from __future__ import annotations

import re
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock as RclClock
from rclpy.clock import ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from ..params import ParameterError, PlatformParams, params_from_dict

MODES = ("lockstep", "wall_clock")


def warm_platform(params: PlatformParams):
    """The node's Platform, with every compiled kernel the nodes call loaded, so that a node is only seen on
    the graph once it can keep its cycle: a first numba call can take seconds under load."""
    from ..control import quantize, servo_step
    from ..drive import drive_cycle, initial_drive_state, voltage_period
    from ..mechanism import mechanism_step
    from ..platform import Platform
    from ..trajectory import MotionLimits, SetpointSmoother

    plat = Platform(params)
    home, zeros = plat.home, np.zeros(6)
    m = params.motion
    SetpointSmoother(home, MotionLimits(m.velocity, m.acceleration, m.jerk), 1.0 / params.control.servo_rate).step()
    plat.forward_kinematics(plat.inverse_kinematics(home))
    plat.workspace_violations(home)
    plat.reference_model(home, zeros, zeros, "full")
    quantize(zeros, plat.servo_array[10])
    quantize(0.0, plat.servo_array[10])
    servo_step(zeros + 0.0, zeros + 0.0, zeros, zeros, zeros, zeros.copy(), zeros.copy(), plat.servo_array)
    state = initial_drive_state(0.0, 0.0, plat.current_array)
    drive_cycle(state, 0.0, 0.0, 1, plat.current_array)
    voltage_period(state, 0.0, 0.0, 0.0, plat.current_array)
    mechanism_step(home, zeros, plat.static_forces(home), zeros, 1e-4, 1, *plat.mechanism.args)
    return plat


def declare_platform(node: Node) -> PlatformParams:
    """Declare every platform parameter (``section.name``, defaults from the dataclasses, values from the
    ``--params-file`` config, read-only: read at start-up) and validate them with the core's one loader."""
    values = {}
    for name, default in PlatformParams().as_ros_parameters().items():
        descriptor = ParameterDescriptor(dynamic_typing=True, read_only=True,
                                         description=f"platform parameter {name} (config/platform.yaml, SI units; "
                                                     "docs/model.md) (read at start-up)")
        values[name] = node.declare_parameter(name, default, descriptor).value
    return params_from_dict(values)


# What each node parameter means (``ros2 param describe``); units SI, the ranges are in the declarations.
DESCRIPTIONS = {
    "mode": "lockstep: simulated time, cycle by cycle; wall_clock: timers, what hardware needs",
    "actuator": "the actuator index j (1..6); 0: from the namespace <platform>/actuator_<j>",
    "command_timeout": "[s] wall time without a command before the drive goes to HOLD",
    "feedback_timeout": "[s] wall time without actuator states before the controller stops commanding",
    "drive_timeout": "[s] wall time a drive may stay silent before the simulation counts it unpowered",
    "recorder_timeout": "[s] wall time a recorder may stay silent while the simulation waits on it",
    "recorder_window": "[cycles] how far the simulation may run ahead of the slowest recorder",
    "recorders": "how many recorders must have reported before cycle 0",
    "initial_pose": "[m, m, m, rad, rad, rad] the pose at start-up (x, y, z, phi, theta, psi)",
    "observation_decimation": "observation-rate topics (poses, actuators/state, motor values) every n cycles",
    "clock_decimation": "lockstep: /clock every n cycles",
    "real_time_factor": "simulated over wall time to keep; 0: as fast as possible",
    "mechanism_substeps": "RK4 steps of the mechanism per cycle",
    "start_delay": "[s] wall time between everything being ready and the first cycle / setpoint",
    "balance_seed": "seed of the balance's measurement noise",
    "marker_decimation": "platform/markers every n cycles",
    "faults": "fault drills, KIND:ACTUATOR@T[,...] (jam, power, encoder, overload)",
    "tolerance": "[m] forward kinematics: Newton's tolerance on the actuator positions",
    "fixed_frame": "the frame setpoints must be in",
    "max_setpoint_age": "[s] setpoints stamped longer ago are stale",
    "max_setpoint_future": "[s] setpoints stamped further ahead are rejected (up to it: a preview)",
    "quaternion_tolerance": "allowed |1 - |q|| of a setpoint's orientation",
    "min_conditioning": "setpoints whose Jacobian conditioning is below are rejected (near a singularity)",
    "stream_gap": "[s] setpoints closer than this form a stream whose velocity is followed",
    "manoeuvre": "a manoeuvre YAML file or a shipped name (config/manoeuvres)",
    "rate": "setpoints per second (manoeuvre) or playback speed factor (player)",
    "preview": "[s] how long before its time a setpoint is sent, stamped with its time",
    "bag": "the recording whose setpoints are played",
    "output": "the bag folder to write (never overwritten)",
    "split_seconds": "[s] wall time per MCAP file of the bag",
    "profile": "analysis: the observation-rate topics; all: every topic",
    "node_names": "the managed nodes, in the order of activation, relative to this node's namespace",
    "exit_when_done": "end once every managed node is active",
}


def declare(node: Node, name: str, default, low=None, high=None, choices: Sequence | None = None,
            description: str = "", read_only: bool = True):
    """Declare a node parameter and check it; raises ParameterError naming it and the allowed values. Read-only
    (rclpy refuses a later set, saying so) unless ``read_only`` is False: then the node's on-set callback
    decides."""
    allowed = (", ".join(map(str, choices)) if choices is not None else
               f"[{low}, {high}]" if low is not None or high is not None else "")
    description = description or DESCRIPTIONS.get(name, "")
    descriptor = ParameterDescriptor(
        dynamic_typing=True, read_only=read_only, additional_constraints=f"allowed: {allowed}" if allowed else "",
        description=" ".join(filter(None, [description, "(read at start-up)" if read_only else "(may change live)"])))
    value = node.declare_parameter(name, default, descriptor).value
    if choices is not None:
        if value not in choices:
            raise ParameterError(f"parameter '{name}' = {value!r}; allowed: {', '.join(map(str, choices))}")
        return value
    if isinstance(default, list) and default and isinstance(default[0], str):
        if not isinstance(value, (list, tuple)) or not value or not all(isinstance(v, str) for v in value):
            raise ParameterError(f"parameter '{name}' = {value!r}; allowed: a list of names")
        return list(value)
    if isinstance(default, list):
        if not isinstance(value, (list, tuple)) or len(value) != len(default):
            raise ParameterError(f"parameter '{name}' = {value!r}; allowed: a list of {len(default)} numbers")
        return [float(v) for v in value]
    kind = type(default)
    if kind is bool:
        if not isinstance(value, bool):
            raise ParameterError(f"parameter '{name}' = {value!r}; allowed: true, false")
        return value
    try:
        if isinstance(value, bool) or (kind is int and float(value) != int(value)):
            raise TypeError
        value = kind(value)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"parameter '{name}' = {value!r} is not a {kind.__name__}") from None
    if (low is not None and not value >= low) or (high is not None and not value <= high):
        raise ParameterError(f"parameter '{name}' = {value!r} is out of range; allowed [{low}, {high}]")
    return value


def declare_mode(node: Node, owns_clock: bool = False) -> str:
    """``mode`` (lockstep | wall_clock), checked against ``use_sim_time``: lockstep nodes run on platform_sim's
    /clock (use_sim_time true; platform_sim, which owns the clock, either), wall_clock nodes on the system clock
    (false). Without the match a lockstep node would judge simulated stamps by the wall clock (every setpoint
    stale) or the reverse."""
    mode = declare(node, "mode", "lockstep", choices=MODES)
    sim_time = bool(node.get_parameter("use_sim_time").value)
    if mode == "wall_clock" and sim_time or mode == "lockstep" and not sim_time and not owns_clock:
        want = "false" if mode == "wall_clock" else "true"
        raise ParameterError(f"parameter 'mode' = {mode!r} needs use_sim_time = {want} (it is {str(sim_time).lower()}"
                             "): config/graph.yaml sets both")
    return mode


def drive_index(node: Node) -> tuple[int, str]:
    """(j, the platform's namespace) of a drive: a drive runs in ``<platform>/actuator_<j>`` (j from there) or
    names j in its ``actuator`` parameter (then its namespace is the platform's); both given must agree, and one
    is required: a drive that guessed would publish beside another drive's topics."""
    given = declare(node, "actuator", 0, 0, 6)
    namespace = node.get_namespace()
    parent, _, last = namespace.rpartition("/")
    match = re.fullmatch(r"actuator_([1-6])", last)
    if match is None:
        if not given:
            raise ParameterError(f"parameter 'actuator' is required: this drive's namespace {namespace!r} does not "
                                 "name it (<platform>/actuator_<j>); allowed: 1..6")
        return given, namespace
    if given and given != int(match.group(1)):
        raise ParameterError(f"parameter 'actuator' = {given} but the namespace {namespace!r} says "
                             f"{match.group(1)}; allowed: the namespace's index, or 0 (from the namespace)")
    return int(match.group(1)), parent or "/"


def destroy_entities(node: Node, entities) -> None:
    """Destroy a lifecycle node's publishers, subscriptions and services (its ``on_cleanup``)."""
    for entity in entities:
        {"Publisher": node.destroy_publisher, "Subscription": node.destroy_subscription,
         "Service": node.destroy_service}[type(entity).__name__](entity)


def wall_timer(node: Node, period: float, callback: Callable[[], None]):
    """A timer on the steady (wall) clock: supervision must tick while simulated time stands still."""
    return node.create_timer(period, callback, clock=RclClock(clock_type=ClockType.STEADY_TIME))


class AwakeClock:
    """The wall time a watchdog counts: steady time less this node's own pauses. The node's supervision timer
    (period ``period``) calls ``tick``; a tick more than ``pause`` late means the process itself stood still
    (the machine busy, a first compile, a debugger), and that time is no peer's silence: a watchdog that counted
    it would declare a live peer lost on waking (measured: a drive counted silent during a compile pause)."""

    def __init__(self, period: float, pause: float = 0.1, clock: Callable[[], float] = time.monotonic):
        self.period, self.pause, self.clock = period, pause, clock
        self.paused = 0.0
        self._last = clock()

    def tick(self) -> None:
        now = self.clock()
        late = now - self._last - self.period
        if late > self.pause:
            self.paused += late
        self._last = now

    def now(self) -> float:
        return self.clock() - self.paused


def on_time(node: Node, mode: str, period: float, callback: Callable[[int], None]) -> None:
    """Call ``callback(now [ns])`` as time goes on: on every /clock in lockstep (simulated time), every
    ``period`` s of the node's clock in wall_clock mode. For the nodes that only follow time (manoeuvre, player)."""
    if mode == "lockstep":
        from rosgraph_msgs.msg import Clock

        from .interface import CLOCK, LOCKSTEP_QOS, time_ns

        node.create_subscription(Clock, CLOCK, lambda msg: callback(time_ns(msg.clock)), LOCKSTEP_QOS)
    else:
        node.create_timer(period, lambda: callback(node.get_clock().now().nanoseconds))


def cycle_of(ns: int, period_ns: int) -> int | None:
    """The lockstep cycle a stamp names, or None when it is not on the cycle grid."""
    k, rem = divmod(ns, period_ns)
    return k if rem == 0 else None


def exchange_period_ns(params: PlatformParams) -> int:
    """Lockstep period: the servo cycle, or the current period when the controller runs the current loop."""
    rate = params.control.servo_rate if params.control.current_loop == "drive" else params.control.current_rate
    return int(round(1e9 / rate))


def spin(nodes: Sequence[Node], until: Callable[[], bool] = lambda: False, linger: float = 1.0) -> None:
    """Spin with the EventsExecutor until shutdown or ``until()`` (checked every 20 ms on a steady timer); then
    ``linger`` s more, so that subscribers still get the last messages. The executor runs its own loop in C++
    (``spin_until_future_complete``): no Python round per event. A callback that raises is logged and
    reported as ERROR on /diagnostics, and spinning goes on."""
    executor = EventsExecutor()
    for node in nodes:
        executor.add_node(node)

    def spin_until(done: Callable[[], bool]) -> None:
        future = Future()
        timer = wall_timer(nodes[0], 0.02, lambda: done() and not future.done() and future.set_result(True))
        try:
            while rclpy.ok() and not future.done():
                try:
                    executor.spin_until_future_complete(future, timeout_sec=0.5)  # None would block here
                except (KeyboardInterrupt, ExternalShutdownException):
                    raise
                except Exception:  # noqa: BLE001 - a node must not die on one bad callback: log, report, go on
                    nodes[0].get_logger().error("callback failed, node carries on:\n" + traceback.format_exc())
                    reason = traceback.format_exc(limit=1).splitlines()[-1]
                    for node in nodes:
                        diag = getattr(node, "diag", None)
                        if diag is not None:
                            diag.set(DiagnosticStatus.ERROR, f"a callback failed: {reason}")
        finally:
            nodes[0].destroy_timer(timer)

    try:
        spin_until(until)
        end = time.monotonic() + linger
        spin_until(lambda: time.monotonic() >= end)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()


def init_stoppable(args: list[str]) -> threading.Event:
    """rclpy.init without rclpy's signal handlers; SIGINT and SIGTERM only set the returned event, which the
    spin loop checks. (Shutting the context down inside a signal handler can deadlock when the signal lands
    while a callback runs, rclpy issues #944 / #1646; seen here as a recorder hanging on SIGTERM.)"""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def main_for(factory: Callable[[], Node], argv: list[str] | None = None) -> int:
    """Console-script body: init, build the node (a parameter error ends it with a message), spin until the
    node is finished or SIGINT / SIGTERM, clean up."""
    stop = init_stoppable(sys.argv if argv is None else argv)
    try:
        node = factory()
    except ParameterError as exc:
        print(f"{factory.__name__}: parameter error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    spin([node], until=lambda: stop.is_set() or getattr(node, "finished", False))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0
