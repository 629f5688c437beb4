"""A simulated CiA 402 drive's CANopen side, as its firmware runs it (the slave; the master's side is
``canopen_master``).

The object dictionary comes from the drive's EDS (``config/drives/linear_drive.eds``) behind python-canopen's
``LocalNode`` (SDO server, NMT, heartbeat producer, EMCY). The state machine (``cia402.Device``) takes every
controlword, by SDO or RPDO; a mode of operation written to 0x6060 is confirmed in 0x6061 when 0x6502 supports it
(else the SDO is aborted, 0x06090030). The process data are synchronous (transmission type 1): at each SYNC the
newest RPDO data received since the SYNC before are applied, and the TPDOs go out with what the drive samples.
A drive operational and enabled that misses ``rpdo_timeout`` SYNCs' RPDOs, or its master's heartbeat for the
consumer time of 0x1016, quick-stops itself and says why by EMCY (0x8250 RPDO timeout, 0x8130 heartbeat). What
the drive's loops do with the commands, and the physics behind the samples, are the rig's: ``sample`` gives
(position [m], force [N], limited), ``commands`` holds the newest applied command in SI, per ``canbus.PDO_MAPPING``.
"""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Callable
from pathlib import Path

import canopen
from canopen.sdo import SdoAbortedError

from . import cia402 as c
from .cia402 import Device, DriveUnits
from .params import config_dir

DRIVE_EDS = config_dir() / "drives" / "linear_drive.eds"
SYNC_COB_ID, NMT_OPERATIONAL = 0x80, 5
RPDO_TIMEOUT_CODE, HEARTBEAT_CODE = 0x8250, 0x8130
VALUE_RANGE_EXCEEDED = 0x06090030
SI = {c.TARGET_POSITION: "metres", c.TARGET_VELOCITY: "metres_per_second", c.VELOCITY_OFFSET: "metres_per_second",
      c.TARGET_TORQUE: "newtons", c.TORQUE_OFFSET: "newtons"}  # command object -> DriveUnits' conversion to SI


class SimulatedDrive:
    """One drive at ``node_id`` on a CANopen network; ``sample`` () -> (position [m], force [N], limited)."""

    def __init__(self, node_id: int, units: DriveUnits, sample: Callable[[], tuple[float, float, bool]],
                 eds: str | Path = DRIVE_EDS, rpdo_timeout: int = 3):
        self.node = canopen.LocalNode(node_id, str(eds))
        self.device, self.units, self.sample, self.rpdo_timeout = Device(), units, sample, rpdo_timeout
        self.lock = threading.Lock()  # the bus's thread and the rig's
        self.received: dict[int, int] | None = None  # the newest RPDO data since the last SYNC: object -> raw
        self.commands: dict[int, float] = {}  # applied at the last SYNC: command object -> SI
        self.missed = 0  # SYNCs without RPDO data, operational and enabled
        self.master_heard: float | None = None  # time.monotonic() of the master's last heartbeat
        self.node.add_write_callback(self._on_write)

    def connect(self, network: canopen.Network) -> None:
        """Join ``network`` and boot: the boot-up message, then pre-operational (the heartbeat, if 0x1017 says)."""
        network.add_node(self.node)
        network.subscribe(0, self._on_nmt)  # after the NMT slave's own: its state is the new one here
        network.subscribe(SYNC_COB_ID, self._on_sync)
        self.device.boot()
        self._store(c.STATUSWORD, self.device.statusword())
        self.node.nmt.send_command(0x81)  # reset node: boot-up
        self.node.nmt.send_command(0x80)  # pre-operational

    @property
    def operational(self) -> bool:
        return self.node.nmt.state == "OPERATIONAL"

    def fault(self, code: int) -> None:
        """A fault of the drive (``code``: its 0x603F): fault reaction, then fault, and the EMCY."""
        with self.lock:
            self.device.fault(code)
            self.device.reaction_done()
            self._store(c.ERROR_CODE, code)
            self._store(c.STATUSWORD, self.device.statusword())
        self.node.emcy.send(code, 1)

    def watch(self, now: float) -> None:
        """The drive's watchdog on the master's heartbeat (0x1016), called by the rig between SYNCs."""
        value = struct.unpack("<I", self.node.get_data(0x1016, 1))[0]
        timeout = (value & 0xFFFF) * 1e-3
        if timeout and self.master_heard is not None and now - self.master_heard > timeout and self.device.enabled:
            self._lose_connection(HEARTBEAT_CODE)

    # the bus's thread
    def _on_write(self, index: int, subindex: int, od, data: bytes) -> None:
        if index == c.CONTROLWORD:
            with self.lock:
                self.device.control(struct.unpack("<H", data)[0])
                self._store(c.STATUSWORD, self.device.statusword())
        elif index == c.MODES_OF_OPERATION:
            mode = struct.unpack("<b", data)[0]
            supported = struct.unpack("<I", self.node.get_data(0x6502, 0))[0]
            if not 1 <= mode <= 32 or not supported >> (mode - 1) & 1:
                raise SdoAbortedError(VALUE_RANGE_EXCEEDED)
            self.node.data_store.setdefault(c.MODES_OF_OPERATION_DISPLAY, {})[0] = bytes(data)
        elif index == 0x1016:
            master = struct.unpack("<I", data)[0] >> 16 & 0x7F
            self.node.network.subscribe(0x700 + master, self._on_master_heartbeat)

    def _on_master_heartbeat(self, can_id: int, data: bytes, timestamp: float) -> None:
        self.master_heard = time.monotonic()

    def _on_nmt(self, can_id: int, data: bytes, timestamp: float) -> None:
        if self.operational:  # the master has mapped the PDOs by SDO: take them from the object dictionary
            self.node.rpdo.read(from_od=False)
            self.node.tpdo.read(from_od=False)
            for pdo in self.node.rpdo.map.values():
                pdo.callbacks.clear()
                if pdo.enabled:
                    pdo.add_callback(self._on_rpdo)

    def _on_rpdo(self, pdo) -> None:
        with self.lock:
            self.received = {**(self.received or {}), **{var.index: var.raw for var in pdo}}

    def _on_sync(self, can_id: int, data: bytes, timestamp: float) -> None:
        if not self.operational:
            return
        with self.lock:
            received, self.received = self.received, None
            if received is not None:
                self.missed = 0
                if c.CONTROLWORD in received:
                    self.device.control(received[c.CONTROLWORD])
                self.commands = {index: getattr(self.units, SI[index])(raw) for index, raw in received.items()
                                 if index in SI}
            elif self.device.enabled:
                self.missed += 1
                if self.missed >= self.rpdo_timeout:
                    self._lose_connection(RPDO_TIMEOUT_CODE)
            position, force, limited = self.sample()
            values = {c.STATUSWORD: self.device.statusword(c.INTERNAL_LIMIT if limited else 0),
                      c.POSITION_ACTUAL: self.units.position(position), c.TORQUE_ACTUAL: self.units.force(force)}
            for index, value in values.items():
                self._store(index, value)
        for pdo in self.node.tpdo.map.values():
            if pdo.enabled:
                for var in pdo:
                    var.raw = values[var.index]
                pdo.transmit()

    def _lose_connection(self, code: int) -> None:
        """The reaction to a lost master (0x6007 abort connection option 3): quick stop, and the EMCY (error
        register 0x11: generic and communication)."""
        if self.device.quick_stop():
            self.node.emcy.send(code, 0x11)
            self._store(c.STATUSWORD, self.device.statusword())

    def _store(self, index: int, value: int) -> None:
        od = self.node.object_dictionary[index]
        self.node.data_store.setdefault(index, {})[0] = od.encode_raw(value)
