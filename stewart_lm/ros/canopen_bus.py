"""``canopen_bus``: the rig's CANopen bus and its six CiA 402 drives in one process, as ros2_canopen's device
container runs them: one bus master (``bus_master.BusMaster``, node ``canopen_master`` in the platform's
namespace) and a driver node per drive (``cia402_drive.Cia402Drive``, ``<platform>/actuator_j/cia402_drive``),
spun together.
"""

from __future__ import annotations

import sys

import rclpy

from ..params import ParameterError
from .bus_master import SWITCH_INTERVAL, BusMaster
from .cia402_drive import Cia402Drive
from .executor import init_stoppable, spin


def main(argv=None) -> int:
    """The bus master and its six drivers, spun together (the device container)."""
    sys.setswitchinterval(SWITCH_INTERVAL)
    stop = init_stoppable(sys.argv if argv is None else argv, end_on_second=True)
    try:
        master = BusMaster()
        namespace = master.get_namespace().rstrip("/")
        drivers = [Cia402Drive(master, j, namespace=f"{namespace}/actuator_{j}") for j in range(1, 7)]
    except ParameterError as exc:
        print(f"canopen_bus: parameter error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    spin([master, *drivers], until=stop.is_set)
    for node in (*drivers, master):
        node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

