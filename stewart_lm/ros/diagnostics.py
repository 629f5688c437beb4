"""A node's status on /diagnostics, in diagnostic_updater's manner (docs/ros_interface.md, "Diagnostics")."""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from ..topics import DIAGNOSTICS
from .interface import DIAGNOSTICS_QOS
from .timing import wall_timer


class Diagnostics:
    """One node's /diagnostics status, in diagnostic_updater's manner (docs/ros_interface.md, "Diagnostics"),
    named by the node's fully qualified name (two platforms in one domain keep theirs apart).

    The node's state (``set``: level, message, values: what it is doing, its safe state included) and its
    rejected inputs (``reject``: counted per kind) make one DiagnosticStatus, recomputed and published every
    ``period`` (1 s), and at once when the state changes or a period's first rejection comes, at most every
    ``min_interval`` (0.1 s): a fault that repeats every cycle cannot flood /diagnostics. A period with
    rejections is WARN at least and says so ("...; rejected in the last 1.0 s: setpoint 3"); the next period
    without drops back to the state. Values: the state's, ``rejected_<kind>`` (since start) with the newest
    reason (``newest_<kind>``), and ``loop_rate_hz``: the node's cycles (``cycle()``) over the last period. The
    log gets the first ``LOG_PER_PERIOD`` rejections of a kind per period in full, then one line that the rest
    are only counted."""

    LOG_PER_PERIOD = 10

    def __init__(self, node: Node, hardware_id: str = "stewart_lm", period: float = 1.0, min_interval: float = 0.1):
        self.node, self.name, self.hardware_id = node, node.get_fully_qualified_name(), hardware_id
        self.period, self.min_interval = period, min_interval
        self.level = DiagnosticStatus.OK
        self.message = "starting"
        self.values: dict[str, str] = {}
        self.counts: dict[str, int] = {}  # rejections since start, per kind
        self.in_period: dict[str, int] = {}  # rejections of the current period
        self.cycles, self._cycles0 = 0, 0
        self._period0 = self._published = time.monotonic()
        self._dirty = False
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        wall_timer(node, min_interval, self._on_timer)

    def set(self, level: int, message: str, **values) -> None:
        changed = level != self.level or message != self.message
        self.level, self.message = level, message
        self.values.update({k: str(v) for k, v in values.items()})
        if changed:
            self._dirty = True
            self._flush()

    def reject(self, kind: str, message: str) -> None:
        """Count and report a rejected input; the node carries on."""
        self.counts[kind] = self.counts.get(kind, 0) + 1
        n = self.in_period[kind] = self.in_period.get(kind, 0) + 1
        self.values[f"rejected_{kind}"], self.values[f"newest_{kind}"] = str(self.counts[kind]), message
        if n <= self.LOG_PER_PERIOD:
            self.node.get_logger().warning(message)
        elif n == self.LOG_PER_PERIOD + 1:
            self.node.get_logger().warning(f"more '{kind}' rejections this period: counted on /diagnostics only")
        if n == 1:
            self._dirty = True
            self._flush()

    def cycle(self) -> None:
        """One loop cycle of the node done (for ``loop_rate_hz``)."""
        self.cycles += 1

    def status(self, rejected: dict[str, int]) -> DiagnosticStatus:
        """The state, raised to WARN at least by ``rejected`` (counts per kind of the period)."""
        level, message = self.level, self.message
        if rejected:
            level = bytes([max(level[0] if isinstance(level, bytes) else int(level), DiagnosticStatus.WARN[0])])
            message += f"; rejected in the last {self.period:g} s: " + ", ".join(
                f"{k} {n}" for k, n in sorted(rejected.items()))
        status = DiagnosticStatus(level=level, name=self.name, message=message, hardware_id=self.hardware_id)
        status.values = [KeyValue(key=k, value=v) for k, v in sorted(self.values.items())]
        return status

    def publish(self, rejected: dict[str, int] | None = None) -> None:
        msg = DiagnosticArray(status=[self.status(self.in_period if rejected is None else rejected)])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self._pub.publish(msg)
        self._published, self._dirty = time.monotonic(), False

    def _flush(self) -> None:
        if time.monotonic() - self._published >= self.min_interval:
            self.publish()

    def _on_timer(self) -> None:
        now = time.monotonic()
        if now - self._period0 >= self.period:
            self.values["loop_rate_hz"] = f"{(self.cycles - self._cycles0) / (now - self._period0):.1f}"
            ended, self.in_period = self.in_period, {}
            self._period0, self._cycles0 = now, self.cycles
            self.publish(ended)
        elif self._dirty:
            self._flush()
