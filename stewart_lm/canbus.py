"""The rig's CAN bus: the process data of each drive mode (the PDO mapping) and what it costs a bus cycle.

Each bus cycle carries one SYNC and, per drive, its receive PDOs (master -> drive) and transmit PDOs (drive ->
master), at most 8 data bytes each. A CAN 2.0A frame of s data bytes is, with the 3-bit interframe space,
47 + 8 s bits without stuffing and 47 + 8 s + floor((34 + 8 s - 1) / 4) with the worst-case bit stuffing
(Davis, Burns, Bril, Lukkien, "Controller Area Network (CAN) schedulability analysis: refuted, revisited and
revised", Real-Time Systems 35, 2007, eq. 1: 34 of the 47 framing bits are stuffed). A cycle's load is its
bits over the bit time; a bus is sized on the worst case.
"""

from __future__ import annotations

import re
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import can
import canopen

from . import cia402 as c

# (object, bits) in the order they are mapped; each PDO <= 64 bits. The modes carry what drive_modes gives them:
# csp position, velocity and force offsets (0x607A, 0x60B1, 0x60B2) and the scheduled mass (0x2110), csv speed,
# both offsets and the mass, cst the force;
# every mode returns the statusword (its limit bit 11 is the drive's "limited"), position and force.
STATE_PDO = ((c.STATUSWORD, 16), (c.POSITION_ACTUAL, 32), (c.TORQUE_ACTUAL, 16))
PDO_MAPPING = {
    "csp": {"rpdo": (((c.CONTROLWORD, 16), (c.TARGET_POSITION, 32), (c.TORQUE_OFFSET, 16)),
                     ((c.VELOCITY_OFFSET, 32), (c.LOAD_MASS, 16))),
            "tpdo": (STATE_PDO,)},
    "csv": {"rpdo": (((c.CONTROLWORD, 16), (c.TARGET_VELOCITY, 32), (c.TORQUE_OFFSET, 16)),
                     ((c.VELOCITY_OFFSET, 32), (c.LOAD_MASS, 16))),
            "tpdo": (STATE_PDO,)},
    "cst": {"rpdo": (((c.CONTROLWORD, 16), (c.TARGET_TORQUE, 16)),),
            "tpdo": (STATE_PDO,)},
}
LOAD_LIMIT = 0.7  # the bus load a rig is sized for: room for SDO, EMCY, heartbeats and retransmissions


def frame_bits(data_bytes: int, worst_case: bool = True) -> int:
    """Bits on the bus of one CAN 2.0A data frame with ``data_bytes`` (0-8), interframe space included."""
    if not 0 <= data_bytes <= 8:
        raise ValueError(f"a CAN frame carries 0 to 8 data bytes, not {data_bytes}")
    bits = 47 + 8 * data_bytes
    return bits + (34 + 8 * data_bytes - 1) // 4 if worst_case else bits


@dataclass(frozen=True)
class BusCycle:
    """What one bus cycle of ``drives`` drives in ``mode`` puts on the bus."""

    mode: str
    drives: int
    frames: int
    bits: int  # worst-case stuffing
    bits_unstuffed: int

    def load(self, rate: float, bitrate: float) -> float:
        """The bus load at ``rate`` bus cycles a second on a bus of ``bitrate`` bit/s (worst case)."""
        return self.bits * rate / bitrate

    def max_rate(self, bitrate: float, load_limit: float = LOAD_LIMIT) -> float:
        """[Hz] the fastest bus cycle that keeps the worst-case load at ``load_limit``."""
        return load_limit * bitrate / self.bits


class BitrateBus(can.BusABC):
    """A simulated bus (python-can ``virtual`` or ``udp_multicast``, ``inner``) that carries no more than its
    ``bitrate``: each frame holds the medium for its worst-case bits (``frame_bits``), a frame sent waits until
    the medium is free of the frames this station sent and saw, and is handed on when its bits have passed (at
    most ``BURST`` s early: Python's sleep overshoots a 130 us frame by more than the frame). Every station sees
    every frame, so each one's medium is the bus's; two that start within one delivery (~55 us between
    processes) overlap, where a real bus arbitrates. ``bits`` counts the bits carried (sent and seen): the load
    over a time is its bits over that time and the bitrate."""

    BURST = 1e-3  # [s]

    def __init__(self, inner: can.BusABC, bitrate: float, own_echo: bool = False):
        self.inner, self.bit_time, self.own_echo = inner, 1.0 / bitrate, own_echo  # own_echo: own frames come back
        self.channel_info = f"{inner.channel_info}, at most {bitrate / 1e3:g} kbit/s"
        self.free_at = 0.0  # [s, time.monotonic] the medium is busy until then
        self.bits = 0
        self.lock = threading.Lock()  # the senders' threads and the receiving one
        super().__init__(channel=getattr(inner, "channel", None))

    @staticmethod
    def frame(msg: can.Message) -> int:
        """The bits ``msg`` holds the medium for."""
        return frame_bits(0 if msg.is_remote_frame else len(msg.data))

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        bits = self.frame(msg)
        with self.lock:
            self.free_at = max(self.free_at, time.monotonic()) + bits * self.bit_time
            done = self.free_at
            self.bits += 0 if self.own_echo else bits
        wait = done - time.monotonic() - self.BURST
        if wait > 0.0:
            time.sleep(wait)
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg = self.inner.recv(timeout)
        if msg is not None:
            with self.lock:
                self.free_at = max(self.free_at, time.monotonic())
                self.bits += self.frame(msg)
        return msg, False

    def shutdown(self) -> None:
        super().shutdown()
        self.inner.shutdown()


def mapping_of(mode: str) -> dict:
    """``PDO_MAPPING`` of a drive mode; ValueError naming the modes that have one."""
    if mode not in PDO_MAPPING:
        raise ValueError(f"drive mode '{mode}' has no PDO mapping; allowed: {', '.join(PDO_MAPPING)}")
    return PDO_MAPPING[mode]


def bus_cycle(mode: str, drives: int) -> BusCycle:
    """One SYNC (no data) and every drive's PDOs of ``mode`` (``PDO_MAPPING``)."""
    mapping = mapping_of(mode)
    if not isinstance(drives, int) or drives < 1:
        raise ValueError(f"drives on a bus = {drives!r}; allowed: a whole number >= 1")
    sizes = [sum(bits for _, bits in pdo) // 8 for kind in ("rpdo", "tpdo") for pdo in mapping[kind]]
    return BusCycle(mode, drives, 1 + drives * len(sizes),
                    frame_bits(0) + drives * sum(frame_bits(s) for s in sizes),
                    frame_bits(0, False) + drives * sum(frame_bits(s, False) for s in sizes))


def bus_report(drive_mode: str, exchange_rate: float, bitrate: float) -> str:
    """What ``stewart-lm bus`` prints: for each drive mode, six drives on one bus and three on each of two, the
    frames and bits a bus cycle, the load at ``exchange_rate`` and the fastest bus cycle under ``LOAD_LIMIT``."""
    if not bitrate > 0:
        raise ValueError(f"bitrate = {bitrate!r}; allowed: bit/s > 0, e.g. 1000000")
    lines = [f"CAN 2.0A at {bitrate / 1e3:g} kbit/s; bus cycle {exchange_rate:g} Hz (control.exchange_rate); "
             f"worst-case bit stuffing; sized for {LOAD_LIMIT:.0%} load",
             f"{'mode':<5} {'drives/bus':>10} {'frames':>7} {'bits (no stuffing)':>20} "
             f"{f'load at {exchange_rate:g} Hz':>18} {f'max rate at {LOAD_LIMIT:.0%}':>16}"]
    for mode in PDO_MAPPING:
        for drives in (6, 3):
            cycle = bus_cycle(mode, drives)
            mark = " <- configured" if mode == drive_mode and drives == 6 else ""
            lines.append(f"{mode:<5} {drives:>10} {cycle.frames:>7} {f'{cycle.bits} ({cycle.bits_unstuffed})':>20} "
                         f"{cycle.load(exchange_rate, bitrate):>18.0%} {cycle.max_rate(bitrate):>13.0f} Hz{mark}")
    return "\n".join(lines)


def eds_problems(eds: str | Path, mode: str) -> list[str]:
    """What keeps the drive of an EDS file from carrying ``mode``'s process data (``PDO_MAPPING``): a missing
    PDO (communication and mapping objects), an object it does not have, cannot map or has in another size; an
    empty list when it can. Read with python-canopen, as the rig's master reads it."""
    wanted = mapping_of(mode)
    od = canopen.import_od(str(eds), node_id=1)
    problems = []
    for kind, com, mapping in (("rpdo", 0x1400, 0x1600), ("tpdo", 0x1800, 0x1A00)):
        for n, pdo in enumerate(wanted[kind]):
            if com + n not in od or mapping + n not in od:
                problems.append(f"no {kind.upper()} {n + 1} (0x{com + n:04X} / 0x{mapping + n:04X})")
            else:
                entries = [od[mapping + n][sub] for sub in range(1, len(pdo) + 1) if sub in od[mapping + n]]
                if len(entries) < len(pdo) or not all(entry.writable for entry in entries):
                    problems.append(f"{kind.upper()} {n + 1} has fewer than {len(pdo)} writable mapping entries "
                                    f"(0x{mapping + n:04X})")
            for index, bits in pdo:
                if index not in od:
                    problems.append(f"no object 0x{index:04X}")
                elif not od[index].pdo_mappable:
                    problems.append(f"0x{index:04X} {od[index].name} is not PDO-mappable")
                elif len(od[index]) != bits:
                    problems.append(f"0x{index:04X} {od[index].name} has {len(od[index])} bits, not {bits}")
    return problems


BUS_DRILLS = ("silent", "fault", "cut")  # silent:J@T, fault:J@T (the rig's drive J), cut@T (the master's bus)
DRILL_FAULT_CODE = 0x2310  # the 0x603F / EMCY code of a fault drill: continuous over-current
_DRILL = re.compile(r"^(silent|fault):(\d+)@([0-9.eE+-]+)$|^(cut)@([0-9.eE+-]+)$")


@dataclass(frozen=True)
class BusDrill:
    """A fault drill of the CAN rig: ``kind`` (``BUS_DRILLS``) of drive ``drive`` (1-6; 0 for cut) at ``t`` wall
    seconds after the rig's first bus cycle with all six drives enabled."""

    kind: str
    drive: int
    t: float

    def __str__(self) -> str:
        what = {"silent": f"drive {self.drive} goes silent (no heartbeat, no PDOs)",
                "fault": f"drive {self.drive} faults (0x{DRILL_FAULT_CODE:04X})", "cut": "the master's bus drops"}
        return f"{what[self.kind]} at {self.t:g} s"


def parse_bus_drills(text: str) -> list[BusDrill]:
    """``"silent:3@1.0,cut@2"`` -> drills; "" -> none. ValueError names the bad one and what is allowed."""
    drills = []
    for item in (part.strip() for part in text.split(",") if part.strip()):
        m = _DRILL.match(item)
        try:
            t = float(m.group(3) or m.group(5)) if m else -1.0
        except ValueError:
            t = -1.0
        drive = int(m.group(2)) if m and m.group(2) else 0
        if m is None or not t >= 0.0 or (m.group(1) and not 1 <= drive <= 6):
            raise ValueError(f"bus drill {item!r}: expected silent:J@T, fault:J@T (J 1-6) or cut@T, T >= 0 [s] "
                             "after all six drives are enabled")
        drills.append(BusDrill(m.group(1) or m.group(4), drive, t))
    return drills
