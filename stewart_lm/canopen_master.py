"""The master's side of a CiA 402 drive on CANopen (a python-canopen ``RemoteNode``): what the rig's drive node does
at ``configure``, from the rig's configuration, as ros2_canopen's master does from its bus configuration: the
process data of the drive mode (``canbus.PDO_MAPPING``) mapped by SDO, synchronous (transmission type 1: applied
and sampled at each SYNC), the interpolation period (0x60C2) set to the bus cycle, the drive's heartbeat (0x1017)
and its watch on the master's (0x1016), and the mode of operation set and confirmed (0x6060 / 0x6061).
"""

from __future__ import annotations

import math
import time

import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from . import cia402 as c
from .canbus import mapping_of


def interpolation_period(bus_cycle: float) -> tuple[int, int]:
    """0x60C2 (value, index) for ``bus_cycle`` [s]: value x 10^index s, value 1-255, the coarsest exact one."""
    if not (isinstance(bus_cycle, (int, float)) and math.isfinite(bus_cycle) and bus_cycle > 0):
        raise ValueError(f"bus cycle {bus_cycle!r} s; allowed: a finite time > 0")
    for index in range(0, -7, -1):
        value = bus_cycle / 10.0**index
        if abs(value - round(value)) < 1e-9 * max(1.0, value) and 1 <= round(value) <= 255:
            return round(value), index
    raise ValueError(f"bus cycle {bus_cycle!r} s is no whole 1-255 x 10^n s (n = 0..-6) for 0x60C2")


def map_pdos(node: canopen.RemoteNode, mode: str) -> None:
    """Write ``mode``'s PDO mapping into the drive by SDO; the drive's other PDOs disabled. ValueError when its
    EDS cannot take it (no such PDO or object, more objects than mapping entries, a read-only entry, > 64 bits)."""
    mapping = mapping_of(mode)
    for kind, maps in (("rpdo", node.rpdo), ("tpdo", node.tpdo)):
        maps.read(from_od=True)  # the COB-IDs of the EDS ($NODEID based)
        wanted = mapping[kind]
        if len(wanted) > len(maps.map):
            raise ValueError(f"drive {node.id}: {mode} needs {len(wanted)} {kind.upper()}s, its EDS has "
                             f"{len(maps.map)}")
        for n, pdo in enumerate(maps.map.values()):
            pdo.clear()
            pdo.enabled = n < len(wanted)
            objects = wanted[n] if pdo.enabled else ()
            entries = [pdo.map_array[sub] for sub in range(1, len(objects) + 1) if sub in pdo.map_array]
            if len(entries) < len(objects) or not all(entry.od.writable for entry in entries):
                raise ValueError(f"drive {node.id}: its {kind.upper()} {n + 1} takes fewer than the {len(objects)} "
                                 f"writable mapping entries {mode} needs")
            for index, _ in objects:
                if pdo.add_variable(index) is None:
                    raise ValueError(f"drive {node.id}: its EDS has no 0x{index:04X} to map for {mode}")
            if pdo.length > 64:
                raise ValueError(f"drive {node.id}: {kind.upper()} {n + 1} would carry {pdo.length} bits (> 64)")
            pdo.trans_type = 1
            pdo.save()
            if not pdo.enabled and pdo.on_message in node.network.subscribers.get(pdo.cob_id, []):
                node.network.unsubscribe(pdo.cob_id, pdo.on_message)  # subscribed by read() from the EDS


def heartbeat_times(heartbeat: float, master_id: int, master_timeout: float) -> tuple[int, int]:
    """(0x1017, 0x1016 sub 1): the drive's heartbeat [ms] (0: none) and its watch on node ``master_id``'s
    heartbeat, ``master_timeout`` s (0: no watch); ValueError for what they cannot hold."""
    produce, consume = round(heartbeat * 1e3), math.ceil(master_timeout * 1e3)
    if not (heartbeat == 0 or 1 <= produce <= 0xFFFF):
        raise ValueError(f"drive heartbeat {heartbeat!r} s; allowed: 0 (none) or 0.001 .. 65.535 s")
    if not 0 <= consume <= 0xFFFF or not 1 <= master_id <= 127:
        raise ValueError(f"the master's heartbeat watch {master_timeout!r} s of node {master_id!r}; allowed: "
                         "0 .. 65.535 s, node 1 .. 127")
    return produce, master_id << 16 | consume


def configure(node: canopen.RemoteNode, mode: str, bus_cycle: float, heartbeat: float, master_id: int,
              master_timeout: float, confirm_within: float = 1.0, interpolation: str = "quadratic") -> None:
    """Set up a drive in pre-operational for ``mode`` at ``bus_cycle`` [s]: its PDOs, interpolation period and
    ``interpolation`` (0x60C0, ``cia402.INTERPOLATION``),
    heartbeat every ``heartbeat`` s, its watch on ``master_id``'s heartbeat (``master_timeout`` s, longer than the
    master's period), and the mode of operation, confirmed in 0x6061 within ``confirm_within`` s (a drive switches
    modes in its own time). ValueError naming the drive and what it refused, or that it was silent."""
    value, index = interpolation_period(bus_cycle)
    produce, consume = heartbeat_times(heartbeat, master_id, master_timeout)
    wanted = c.DRIVE_MODE.get(mode)
    try:
        map_pdos(node, mode)
        node.sdo[0x60C2][1].raw, node.sdo[0x60C2][2].raw = value, index
        node.sdo[c.INTERPOLATION_SUB_MODE].raw = c.INTERPOLATION[interpolation]
        node.sdo[0x1017].raw = produce
        node.sdo[0x1016][1].raw = consume
        node.sdo[c.MODES_OF_OPERATION].raw = wanted
        end = time.monotonic() + confirm_within
        while (shown := node.sdo[c.MODES_OF_OPERATION_DISPLAY].raw) != wanted and time.monotonic() < end:
            time.sleep(0.01)
    except SdoAbortedError as exc:
        raise ValueError(f"drive {node.id} refused its set-up for {mode}: {exc}") from exc
    except SdoCommunicationError as exc:
        raise ValueError(f"drive {node.id} did not answer its set-up for {mode}: {exc}") from exc
    if shown != wanted:
        raise ValueError(f"drive {node.id}: mode of operation {mode} ({wanted}) not confirmed within "
                         f"{confirm_within} s, 0x6061 shows {shown}")
