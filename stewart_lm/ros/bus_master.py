"""``canopen_master``: the rig's CANopen bus master (``BusMaster``), in the platform's namespace: it owns the bus
(``can.*``, config/rig_canopen.yaml) and every bus cycle (``control.exchange_rate``, its own thread on an absolute
schedule) sends the drivers' RPDOs (``cia402_drive``), then the SYNC with its counter (a cycle the thread misses is
skipped and counted, and the counter says so to the drives); its own heartbeat every ``master_heartbeat`` s.
/diagnostics carries the SYNC's mean rate and p99 period deviation, and on a simulated bus (``canbus.BitrateBus``)
the bus load it measured over the last second (``bus_load``: bits carried over the bitrate). The drill ``cut@T``
drops its bus connection T s after all six drives are enabled. It runs in ``canopen_bus`` with its drivers.
"""

from __future__ import annotations

import threading
import time
from collections import deque

import canopen
import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node

from .. import cia402 as c
from ..canbus import parse_bus_drills
from ..canopen_drive import DRIVE_EDS
from ..canopen_rig import COMMAND_ROWS, SYNC_OVERFLOW
from ..cia402 import State
from ..params import ParameterError
from ..platform import Platform
from .diagnostics import Diagnostics
from .parameters import connect, declare, declare_can, declare_mode, declare_platform
from .timing import wall_timer

SWITCH_INTERVAL = 0.0005  # [s] the bus's threads (SYNC, the notifier) get the interpreter this often, not 5 ms


class BusMaster(Node):
    def __init__(self, **kwargs):
        super().__init__("canopen_master", **kwargs)
        self.params = declare_platform(self)
        self.mode = declare_mode(self)
        if self.mode != "wall_clock":
            raise ParameterError("parameter 'mode' = 'lockstep': a CAN bus runs on the wall clock (wall_clock)")
        ctrl = self.params.control
        self.hold_mass = Platform(self.params).gains.tuning_mass  # [kg] a drive's scheduled mass before a command
        if ctrl.drive_mode not in COMMAND_ROWS or ctrl.current_loop != "drive":
            raise ParameterError("a CiA 402 drive closes its current loop (control.current_loop: drive) in csp, csv "
                                 f"or cst (control.drive_mode); got {ctrl.drive_mode}, {ctrl.current_loop}")
        self.bus = declare_can(self)
        self.master_id = declare(self, "master_id", 127, "the master's node id (its heartbeat)", 1, 127)
        self.heartbeat = declare(self, "heartbeat", 0.01, "[s] each drive's heartbeat (0x1017)", 0.001, 65.0)
        self.heartbeat_timeout = declare(self, "heartbeat_timeout", 0.03, "[s] a drive silent this long is lost",
                                         0.002, 65.0)
        self.master_heartbeat = declare(self, "master_heartbeat", 0.01, "[s] the master's heartbeat", 0.001, 65.0)
        self.master_timeout = declare(self, "master_timeout", 0.03, "[s] the drives' watch on the master's "
                                                                    "heartbeat (0x1016)", 0.002, 65.0)
        self.boot_timeout = declare(self, "boot_timeout", 30.0, "[s] configure waits this long for a drive's "
                                                                "boot-up", 0.1, 600.0)
        self.interpolation = declare(self, "interpolation", "quadratic", "csp between bus cycles (0x60C0): linear, "
                                     "or quadratic through the three newest (the core's)",
                                     choices=tuple(c.INTERPOLATION))
        self.ride_through = declare(self, "ride_through", 0.1, "[s] csp: a command's path is followed this long "
                                    "past its sample at most, then held (a late controller is bridged; a stalled "
                                    "one is not extrapolated far)", 0.001, 10.0)
        self.per_metre = declare(self, "increments_per_metre", 1.0e9, "the drives' position unit", 1.0, 1.0e12)
        self.home_offsets = declare(self, "home_offsets", [0.0] * 6, "[m] dV_j less the drive's position "
                                                                     "(homing by a stored offset)")
        try:
            drills = parse_bus_drills(declare(self, "faults", "", "bus drills: cut@T (the rig plays silent, fault)"))
        except ValueError as exc:
            raise ParameterError(f"parameter 'faults': {exc}") from None
        self.cut_at = min((d.t for d in drills if d.kind == "cut"), default=None)
        self.T_b, self.delay = 1.0 / ctrl.exchange_rate, ctrl.command_delay
        self.diag = Diagnostics(self, hardware_id=f"can:{self.bus['channel']}")
        self.network = canopen.Network()
        connect(self.network, self.bus)
        self.nodes = []
        for node_id in self.bus["node_ids"]:
            node = canopen.RemoteNode(node_id, str(DRIVE_EDS))
            node.sdo.RESPONSE_TIMEOUT = 1.0
            self.network.add_node(node)
            self.nodes.append(node)
        self.drivers: list = []  # its cia402_drive nodes, which send their RPDOs each bus cycle
        self.up = True  # the bus connection (the drill cut@T drops it)
        self.syncs: deque[int] = deque(maxlen=16)  # the ROS (system) times of the newest SYNCs [ns]
        self.syncs_lock = threading.Lock()  # the SYNC thread appends, the bus's thread reads
        self.periods: deque[float] = deque(maxlen=1000)  # [s] between SYNCs, the newest
        self.skipped = 0  # bus cycles the thread missed
        self.enabled_at: float | None = None
        self.counted = (time.monotonic(), 0)  # (when, bits) the bus load is measured from
        self.heartbeat_task = self.network.send_periodic(0x700 + self.master_id, [0x05], self.master_heartbeat)
        self.running = True
        self.thread = threading.Thread(target=self._bus_cycles, name="sync", daemon=True)
        self.thread.start()
        self.diag.set(DiagnosticStatus.OK, f"bus {self.bus['interface']} {self.bus['channel']} at "
                                           f"{self.bus['bitrate'] / 1e3:g} kbit/s, SYNC every {self.T_b * 1e3:g} ms")
        wall_timer(self, 0.1, self.on_timer)

    def _bus_cycles(self) -> None:
        """The bus cycle: every driver's RPDOs, then the SYNC with its counter, on an absolute schedule."""
        slot, start = 0, time.monotonic()
        last = None
        while self.running:
            due = start + slot * self.T_b
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            now = time.monotonic()
            late = int((now - due) / self.T_b)
            if late:  # cycles missed: skipped, the counter tells the drives
                slot, self.skipped = slot + late, self.skipped + late
            if not self.up:
                slot += 1
                continue
            sync_ns = self.get_clock().now().nanoseconds
            for driver in self.drivers:
                driver.send_rpdos(sync_ns)
            with self.syncs_lock:  # after the RPDOs (an answer to the SYNC before may come meanwhile), before
                self.syncs.append(sync_ns)  # any answer to this one can come
            self.network.sync.transmit(slot % SYNC_OVERFLOW + 1)
            if last is not None:
                self.periods.append(now - last)
            last, slot = now, slot + 1

    def sync_before(self, received: float) -> int:
        """The ROS time [ns] of the SYNC a frame received at ``received`` [s, system time: python-can's kernel
        receive stamp] answers: the newest SYNC sent before it (0: none yet)."""
        t = received * 1e9
        with self.syncs_lock:
            return next((ns for ns in reversed(self.syncs) if ns <= t), 0)

    def on_timer(self) -> None:
        enabled = len(self.drivers) == 6 and all(d.cia is State.OPERATION_ENABLED for d in self.drivers)
        if self.enabled_at is None and enabled:
            self.enabled_at = time.monotonic()
        if (self.up and self.cut_at is not None and self.enabled_at is not None
                and time.monotonic() - self.enabled_at >= self.cut_at):
            self.up = False
            self.heartbeat_task.stop()
            message = f"bus drill: the master's bus connection dropped (cut@{self.cut_at:g})"
            self.get_logger().error(message)
            self.diag.set(DiagnosticStatus.ERROR, message)
        now, bits = time.monotonic(), getattr(self.network.bus, "bits", None)
        if bits is not None and now - self.counted[0] >= 1.0:  # a simulated bus counts what it carries
            load = (bits - self.counted[1]) / self.bus["bitrate"] / (now - self.counted[0])
            self.diag.values["bus_load"] = f"{load:.3f}"
            self.counted = (now, bits)
        if self.periods:
            p = np.array(self.periods)
            self.diag.values.update(sync_rate_hz=f"{1.0 / p.mean():.1f}", skipped_cycles=str(self.skipped),
                                    sync_p99_deviation_ms=f"{np.percentile(np.abs(p - self.T_b), 99) * 1e3:.3f}")

    def destroy_node(self) -> None:
        self.running = False
        self.thread.join(1.0)
        self.heartbeat_task.stop()
        self.network.disconnect()
        super().destroy_node()

