"""Running nodes: the executor loop every node and the composed graph spin in, signals, a console script's main."""

from __future__ import annotations

import ctypes
import faulthandler
import gc
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from ..params import ParameterError
from .timing import wall_timer


def spin(nodes: Sequence[Node], until: Callable[[], bool] = lambda: False, linger: float = 1.0) -> None:
    """Spin with the EventsExecutor until shutdown or ``until()`` (checked every 20 ms on a steady timer); then
    ``linger`` s more, so that subscribers still get the last messages. The executor runs its own loop in C++
    (``spin_until_future_complete``): no Python round per event. A callback that raises is logged and
    reported as ERROR on /diagnostics, and spinning goes on. What the process built before (rclpy, numba's
    kernels, numpy, the nodes: ~130 k objects) is frozen out of the garbage collector (``gc.freeze``): a full
    collection through them took 87 ms here, up to ~0.4 s with both cores shared, and stopped every thread of
    the process meanwhile (docs/performance.md); they are given back to it when spinning ends (a process that
    builds graph after graph, the suite's, keeps no garbage of the ones before)."""
    gc.collect()
    gc.freeze()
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
        gc.unfreeze()


def init_stoppable(args: list[str], end_on_second: bool = False) -> threading.Event:
    """rclpy.init without rclpy's signal handlers; SIGINT and SIGTERM only set the returned event, which the
    spin loop checks. (Shutting the context down inside a signal handler can deadlock when the signal lands
    while a callback runs, rclpy issues #944 / #1646; seen here as a recorder hanging on SIGTERM.) With
    ``end_on_second`` (a node's process) a second signal (the stop asked and not yet done: a process that does not
    end, as ProcessGraph.stop's SIGTERM after its SIGINT finds it) ends the process by that signal, as without a
    handler, after printing every thread's stack: seen by a thread (``signal.set_wakeup_fd``), so that it works
    where the main thread is stuck in C and Python's handler would never run (an inverse_kinematics in CI lived
    through SIGINT and SIGTERM, and only SIGKILL ended it)."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda _sig, _frame: stop.set())
    if end_on_second:
        read, write = os.pipe()
        os.set_blocking(write, False)
        signal.set_wakeup_fd(write, warn_on_full_buffer=False)
        threading.Thread(target=_end_on_second_signal, args=(read,), daemon=True, name="second_signal").start()
    return stop


def _end_on_second_signal(read: int) -> None:
    """The signals as the C handler writes them (one byte each): the second ends the process by itself."""
    seen = 0
    while True:
        for sig in os.read(read, 16):
            seen += 1
            if seen >= 2:
                os.write(2, f"signal {sig} while still stopping: ending now; the threads were at:\n".encode())
                faulthandler.dump_traceback(all_threads=True)
                libc = ctypes.CDLL(None)
                libc.signal.restype = ctypes.c_void_p
                libc.signal(sig, ctypes.c_void_p(0))  # SIG_DFL, set from this thread (signal.signal: main only)
                os.kill(os.getpid(), sig)


def main_for(factory: Callable[[], Node], argv: list[str] | None = None) -> int:
    """Console-script body: init, build the node (a parameter error ends it with a message), spin until the
    node is finished or SIGINT / SIGTERM, clean up."""
    stop = init_stoppable(sys.argv if argv is None else argv, end_on_second=True)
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

