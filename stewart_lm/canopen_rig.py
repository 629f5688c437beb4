"""The simulated CAN rig: the physical world behind the bus (``rig_world.RigWorld``) and its six simulated CiA 402
drives (``canopen_drive.SimulatedDrive``, node ids 1-6 by default) on one CANopen network.

Stepped by the master's SYNC (the rig's lockstep: exact, and as fast as the bus goes): at each SYNC the drives
apply the commands that came since the one before and send what they sample at that instant (their TPDOs); then
the world runs the bus cycle to the next SYNC. Until all six drives are powered (operation enabled, or stopping)
the world stands, held by its brakes.
"""

from __future__ import annotations

import numpy as np

from . import cia402 as c
from .canopen_drive import SYNC_COB_ID, SimulatedDrive
from .cia402 import DriveUnits
from .rig_world import RigWorld

COMMAND_ROWS = {  # the drive mode's command rows (drive_modes) <- the objects the drives applied (canbus.PDO_MAPPING)
    "csp": (c.TARGET_POSITION, c.VELOCITY_OFFSET, c.TORQUE_OFFSET),
    "csv": (c.TARGET_VELOCITY, c.VELOCITY_OFFSET, c.TORQUE_OFFSET),
    "cst": (c.TARGET_TORQUE, None, None),
}


POSITION_UNIT = 1e-9  # [m] an increment: setpoints finer than the encoder (csp extrapolates its three newest
#                      quadratically, which multiplies the rounding of a coarse grid: 1.4 um off the core with
#                      0.1 um increments, measured); +-2.1 m and +-2.1 m/s in int32


def rig_units(plat) -> DriveUnits:
    """The drives' units for ``plat``: ``POSITION_UNIT`` an increment, the rated force K_F i_continuous."""
    motor = plat.params.motor
    return DriveUnits(1.0 / POSITION_UNIT, motor.K_F * motor.i_continuous)


class SimulatedRig:
    """Six simulated drives of ``plat`` at ``node_ids`` on ``network``, the platform at rest at ``pose0``."""

    def __init__(self, plat, network, node_ids: tuple[int, ...] = (1, 2, 3, 4, 5, 6), pose0: np.ndarray | None = None):
        if len(node_ids) != 6 or len(set(node_ids)) != 6 or not all(1 <= n <= 127 for n in node_ids):
            raise ValueError(f"node ids {node_ids!r}; allowed: six different ids 1 .. 127")
        self.world = RigWorld(plat, plat.home if pose0 is None else np.asarray(pose0, float))
        self.rows = COMMAND_ROWS[plat.params.control.drive_mode]
        units = rig_units(plat)
        self.drives = [SimulatedDrive(node, units, lambda j=j: self.world.sample(j))
                       for j, node in enumerate(node_ids, 1)]
        for drive in self.drives:
            drive.connect(network)
        network.subscribe(SYNC_COB_ID, self._on_sync)  # after the drives': they sample the instant first
        self.cycles = 0  # bus cycles the world has run

    def _on_sync(self, can_id: int, data: bytes, timestamp: float) -> None:
        if not all(drive.operational and drive.device.powered for drive in self.drives):
            return
        command = np.array([[drive.commands.get(index, 0.0) if index else 0.0 for drive in self.drives]
                            for index in self.rows])
        self.world.step(command)
        self.cycles += 1
