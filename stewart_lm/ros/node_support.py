"""What every stewart_lm node shares: parameters from the config files, lockstep cycle arithmetic, main()."""

from __future__ import annotations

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
                                                     "docs/model.md), read at start-up")
        values[name] = node.declare_parameter(name, default, descriptor).value
    return params_from_dict(values)


def declare(node: Node, name: str, default, low=None, high=None, choices: Sequence | None = None,
            description: str = "", read_only: bool = True):
    """Declare a node parameter and check it; raises ParameterError naming it and the allowed values. Read-only
    (rclpy refuses a later set, saying so) unless ``read_only`` is False: then the node's on-set callback
    decides."""
    allowed = (", ".join(map(str, choices)) if choices is not None else
               f"[{low}, {high}]" if low is not None or high is not None else "")
    descriptor = ParameterDescriptor(
        dynamic_typing=True, read_only=read_only, additional_constraints=f"allowed: {allowed}" if allowed else "",
        description=" ".join(filter(None, [description, "(read at start-up)" if read_only else "(may change live)"])))
    value = node.declare_parameter(name, default, descriptor).value
    if choices is not None:
        if value not in choices:
            raise ParameterError(f"parameter '{name}' = {value!r}; allowed: {', '.join(map(str, choices))}")
        return value
    if isinstance(default, list):
        if not isinstance(value, (list, tuple)) or len(value) != len(default):
            raise ParameterError(f"parameter '{name}' = {value!r}; allowed: a list of {len(default)} numbers")
        return [float(v) for v in value]
    kind = type(default)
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
    mode = declare(node, "mode", "lockstep", choices=MODES,
                   description="lockstep: simulated time, cycle by cycle; wall_clock: timers, what hardware needs")
    sim_time = bool(node.get_parameter("use_sim_time").value)
    if mode == "wall_clock" and sim_time or mode == "lockstep" and not sim_time and not owns_clock:
        want = "false" if mode == "wall_clock" else "true"
        raise ParameterError(f"parameter 'mode' = {mode!r} needs use_sim_time = {want} (it is {str(sim_time).lower()}"
                             "): config/graph.yaml sets both")
    return mode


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
