"""The master's side of a CiA 402 drive on CANopen (a python-canopen ``RemoteNode``): what the rig's drive node does
at ``configure``, from the rig's configuration, as ros2_canopen's master does from its bus configuration: the
process data of the drive mode (``canbus.PDO_MAPPING``) mapped by SDO, synchronous (transmission type 1: applied
and sampled at each SYNC), the interpolation period (0x60C2) set to the bus cycle, the drive's heartbeat (0x1017)
and its watch on the master's (0x1016), and the mode of operation set and confirmed (0x6060 / 0x6061).
"""

from __future__ import annotations

import math

import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from . import cia402 as c
from .canbus import PDO_MAPPING


def interpolation_period(bus_cycle: float) -> tuple[int, int]:
    """0x60C2 (value, index) for ``bus_cycle`` [s]: value x 10^index s, value 1-255, the coarsest exact one."""
    for index in range(0, -7, -1):
        value = bus_cycle / 10.0**index
        if abs(value - round(value)) < 1e-9 * max(1.0, value) and 1 <= round(value) <= 255:
            return round(value), index
    raise ValueError(f"bus cycle {bus_cycle!r} s is no whole 1-255 x 10^n s (n = 0..-6) for 0x60C2")


def map_pdos(node: canopen.RemoteNode, mode: str) -> None:
    """Write ``mode``'s PDO mapping into the drive by SDO; the drive's other PDOs disabled."""
    for kind, maps in (("rpdo", node.rpdo), ("tpdo", node.tpdo)):
        maps.read(from_od=True)  # the COB-IDs of the EDS ($NODEID based)
        wanted = PDO_MAPPING[mode][kind]
        if len(wanted) > len(maps.map):
            raise ValueError(f"drive {node.id}: {mode} needs {len(wanted)} {kind.upper()}s, its EDS has "
                             f"{len(maps.map)}")
        for n, pdo in enumerate(maps.map.values()):
            pdo.clear()
            pdo.enabled = n < len(wanted)
            for index, _ in wanted[n] if pdo.enabled else ():
                if pdo.add_variable(index) is None:
                    raise ValueError(f"drive {node.id}: its EDS has no 0x{index:04X} to map for {mode}")
            pdo.trans_type = 1
            pdo.save()


def configure(node: canopen.RemoteNode, mode: str, bus_cycle: float, heartbeat: float, master_id: int,
              master_timeout: float) -> None:
    """Set up a drive in pre-operational for ``mode`` at ``bus_cycle`` [s]: its PDOs, interpolation period,
    heartbeat every ``heartbeat`` s, its watch on ``master_id``'s heartbeat (``master_timeout`` s), and the mode
    of operation, confirmed. ValueError naming the drive and the object when the drive refuses or is silent."""
    try:
        map_pdos(node, mode)
        value, index = interpolation_period(bus_cycle)
        node.sdo[0x60C2][1].raw, node.sdo[0x60C2][2].raw = value, index
        node.sdo[0x1017].raw = int(round(heartbeat * 1e3))
        node.sdo[0x1016][1].raw = master_id << 16 | int(math.ceil(master_timeout * 1e3))
        wanted = c.DRIVE_MODE[mode]
        node.sdo[c.MODES_OF_OPERATION].raw = wanted
        shown = node.sdo[c.MODES_OF_OPERATION_DISPLAY].raw
    except SdoAbortedError as exc:
        raise ValueError(f"drive {node.id} refused its set-up for {mode}: {exc}") from exc
    except SdoCommunicationError as exc:
        raise ValueError(f"drive {node.id} did not answer its set-up for {mode}: {exc}") from exc
    if shown != wanted:
        raise ValueError(f"drive {node.id}: mode of operation {mode} ({wanted}) not confirmed, 0x6061 shows {shown}")
