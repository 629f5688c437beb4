"""The simulated CAN rig (stewart_lm/canopen_rig.py) flown over a python-can ``virtual`` bus by a master that runs
the core's controller (``drive_modes.bus_command``) on the drives' TPDOs and sends its commands in their RPDOs,
SYNC by SYNC: the platform flies what ``run_cascade`` flies, but for the bus's units (1 nm, 0.73 N): a 4 mm heave
at 2 Hz within 0.23 um (csp) and 0.18 um (cst) of the core's, measured; the force's per mille is most of it."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

canopen = pytest.importorskip("canopen")

from test_rig_world import BUS_CYCLES, Flight  # noqa: E402

from stewart_lm import cia402 as c  # noqa: E402
from stewart_lm.canopen_drive import DRIVE_EDS  # noqa: E402
from stewart_lm.canopen_master import configure  # noqa: E402
from stewart_lm.canopen_rig import COMMAND_ROWS, SimulatedRig, rig_units  # noqa: E402
from stewart_lm.cia402 import State  # noqa: E402

WAIT = 10.0  # [s] the longest a cycle's TPDOs may take on a starved machine (each wait ends when they are in)
channels = itertools.count()


class Master:
    """The master's side of the test: six drives set up, and a bus cycle = RPDOs, SYNC, the six TPDOs."""

    def __init__(self, network, plat):
        self.network, self.units = network, rig_units(plat)
        self.rows = COMMAND_ROWS[plat.params.control.drive_mode]
        self.nodes = [canopen.RemoteNode(j, str(DRIVE_EDS)) for j in range(1, 7)]
        self.heard: list[list] = [[] for _ in range(6)]
        for j, node in enumerate(self.nodes):
            node.sdo.RESPONSE_TIMEOUT = WAIT
            network.add_node(node)
            configure(node, plat.params.control.drive_mode, 0.001, 0.0, 0x7F, 0.0)
            node.tpdo[1].add_callback(lambda pdo, j=j: self.heard[j].append(
                (pdo[c.STATUSWORD].raw, pdo[c.POSITION_ACTUAL].raw)))

    def cycle(self, controlword: int, command: np.ndarray) -> tuple[list[State], np.ndarray, np.ndarray]:
        """RPDOs of ``command`` (3, 6) in the drives' units, SYNC; the drives' states, encoders [m] and limit flags
        (statusword bit 11) it brought."""
        before = [len(h) for h in self.heard]
        for j, node in enumerate(self.nodes):
            values = {c.CONTROLWORD: controlword}
            values.update({index: self.units.to_drive(index, command[row, j])
                           for row, index in enumerate(self.rows) if index is not None})
            for pdo in node.rpdo.map.values():
                if pdo.enabled:
                    for var in pdo:
                        var.raw = values[var.index]
                    pdo.transmit()
        self.network.sync.transmit()
        end = time.monotonic() + WAIT
        while any(len(h) == b for h, b in zip(self.heard, before, strict=True)):
            assert time.monotonic() < end, "the six TPDOs did not all answer the SYNC"
            time.sleep(0.0005)
        last = [h[-1] for h in self.heard]
        return ([c.state_of(word) for word, _ in last], np.array([self.units.metres(x) for _, x in last]),
                np.array([bool(word & c.INTERNAL_LIMIT) for word, _ in last]))


@pytest.mark.parametrize("mode", ["csp", "cst"])
def test_the_rig_over_its_bus_flies_what_the_core_flies(mode):
    flight = Flight(mode)
    channel = f"test_canopen_rig_{next(channels)}"
    master_net, rig_net = canopen.Network(), canopen.Network()
    for network in (master_net, rig_net):
        network.NOTIFIER_CYCLE = 0.05
        network.connect(interface="virtual", channel=channel)
    try:
        rig = SimulatedRig(flight.plat, rig_net)
        master = Master(master_net, flight.plat)
        master_net.nmt.state = "OPERATIONAL"  # all nodes
        assert all(_wait(lambda d=d: d.operational) for d in rig.drives)
        states, x, limited = master.cycle(c.DISABLE_VOLTAGE, flight.start)
        written = 0
        while not all(s is State.OPERATION_ENABLED for s in states):  # the walk, the start command held
            assert rig.cycles == 0  # the world stands until all six are powered
            written = c.controlword_toward_operation(states[0], written)
            states, x, limited = master.cycle(written, flight.start)
        poses = [flight.pose0]
        for n in range(BUS_CYCLES):
            # the world ran bus cycle n in the rig's bus thread after its drives answered the SYNC of t_n
            assert _wait(lambda n=n: rig.cycles == n + 1)
            command = flight.command(n, x, limited)
            poses.append(rig.world.pose)  # at t_(n+1)
            states, x, limited = master.cycle(c.ENABLE_OPERATION, command)
    finally:
        master_net.disconnect()
        rig_net.disconnect()
    error = np.abs(np.array(poses) - flight.core_poses())
    print(f"{mode}: the rig over its bus against the core: {error[:, :3].max() * 1e6:.3f} um, "
          f"{np.degrees(error[:, 3:].max()) * 3600:.3f} arcsec at most")
    assert error[:, :3].max() < 0.5e-6 and error[:, 3:].max() < 1e-6  # measured 0.23 um (csp), 0.18 um (cst)
    assert np.ptp(np.array(poses)[:, 2]) > 1.9 * 0.004


def _wait(condition) -> bool:
    end = time.monotonic() + WAIT
    while not condition():
        if time.monotonic() > end:
            return False
        time.sleep(0.001)
    return True
