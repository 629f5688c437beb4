"""The CANopen layer of the rig, both ends, over a python-can ``virtual`` bus in this process: the master's set-up
(``canopen_master.configure``: PDO mapping by SDO, interpolation period, heartbeats, the mode set and confirmed)
against the simulated drive of the shipped EDS (``canopen_drive.SimulatedDrive``), the CiA 402 state machine
walked by RPDO with the statusword read from the TPDO at each SYNC, the units on the wire, and the drive's
reactions to a lost master (RPDO timeout, heartbeat) and to a fault (EMCY with its 0x603F code)."""

from __future__ import annotations

import itertools
import time

import pytest

canopen = pytest.importorskip("canopen")

from stewart_lm import cia402 as c  # noqa: E402
from stewart_lm.canopen_drive import DRIVE_EDS, HEARTBEAT_CODE, RPDO_TIMEOUT_CODE, SimulatedDrive  # noqa: E402
from stewart_lm.canopen_master import configure, interpolation_period  # noqa: E402
from stewart_lm.cia402 import DriveUnits, State  # noqa: E402

UNITS = DriveUnits(increments_per_metre=1e7, rated_force=727.5)
NODE, MASTER = 3, 0x7F
WAIT = 10.0  # [s] the longest a frame's answer may take on a starved machine (each wait ends at the answer)
channels = itertools.count()


def until(condition, timeout: float = WAIT) -> bool:
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            return False
        time.sleep(0.001)
    return True


@pytest.fixture
def rig():
    """A master and the simulated drive at NODE, each on its own end of one virtual bus; the drive samples
    ``sampled`` (position [m], force [N], limited)."""
    channel = f"test_canopen_{next(channels)}"
    master, bus = canopen.Network(), canopen.Network()
    for network in (master, bus):
        network.NOTIFIER_CYCLE = 0.05  # the bus thread's poll: its shutdown waits for one
        network.connect(interface="virtual", channel=channel)
    sampled = [0.2834567, 123.5, False]
    drive = SimulatedDrive(NODE, UNITS, lambda: tuple(sampled))
    remote = canopen.RemoteNode(NODE, str(DRIVE_EDS))
    remote.sdo.RESPONSE_TIMEOUT = WAIT  # each SDO answer comes from the drive's bus thread: it may be starved
    master.add_node(remote)
    answers = []
    remote.tpdo[1].add_callback(answers.append)
    remote.answers = answers
    drive.connect(bus)
    yield master, remote, drive, sampled
    drive.node.nmt.stop_heartbeat()
    master.disconnect()
    bus.disconnect()


def cycle(master, remote, controlword: int | None = None, targets: dict[int, int] | None = None) -> int:
    """One bus cycle as the master runs it: the RPDOs with ``controlword`` and ``targets`` (object -> raw; none
    when ``controlword`` is None: a lost cycle), SYNC; the statusword of the TPDO that answers it."""
    tpdo, before = remote.tpdo[1], len(remote.answers)
    if controlword is not None:
        values = {c.CONTROLWORD: controlword, **(targets or {})}
        for pdo in remote.rpdo.map.values():
            if pdo.enabled:
                for var in pdo:
                    var.raw = values.get(var.index, 0)
                pdo.transmit()
    master.sync.transmit()
    assert until(lambda: len(remote.answers) > before), "no TPDO answered the SYNC"
    return tpdo[c.STATUSWORD].raw


def test_the_master_sets_the_drive_up_and_walks_it_to_operation_enabled(rig):
    master, remote, drive, sampled = rig
    configure(remote, "csp", bus_cycle=0.002, heartbeat=0.01, master_id=MASTER, master_timeout=0.05)
    assert drive.node.nmt.state == "PRE-OPERATIONAL" and drive.device.state is State.SWITCH_ON_DISABLED
    assert [[var.index for var in pdo] for pdo in remote.rpdo.map.values() if pdo.enabled] == [
        [c.CONTROLWORD, c.TARGET_POSITION, c.TORQUE_OFFSET], [c.VELOCITY_OFFSET, c.LOAD_MASS]]
    assert remote.sdo[0x6061].raw == c.Mode.CSP and (remote.sdo[0x60C2][1].raw, remote.sdo[0x60C2][2].raw) == (2, -3)
    assert until(lambda: remote.nmt.state == "PRE-OPERATIONAL")  # its heartbeat, every 10 ms
    remote.nmt.state = "OPERATIONAL"
    assert until(lambda: drive.operational)
    targets = {c.TARGET_POSITION: UNITS.position(0.2834567), c.VELOCITY_OFFSET: UNITS.velocity(0.01),
               c.TORQUE_OFFSET: UNITS.force(-200.0), c.LOAD_MASS: UNITS.mass(41.27)}
    word, written, steps = cycle(master, remote, c.DISABLE_VOLTAGE), 0, 0
    while c.state_of(word) is not State.OPERATION_ENABLED:
        written = c.controlword_toward_operation(c.state_of(word), written)
        word = cycle(master, remote, written, targets)
        steps += 1
        assert steps < 5, c.state_of(word)
    assert steps == 3 and drive.device.enabled  # shutdown, switch on, enable operation
    assert drive.commands.keys() == {c.TARGET_POSITION, c.VELOCITY_OFFSET, c.TORQUE_OFFSET, c.LOAD_MASS}
    assert drive.commands[c.LOAD_MASS] == pytest.approx(41.3, abs=1e-9)  # the 0.1 kg grid
    assert drive.commands[c.TARGET_POSITION] == pytest.approx(0.2834567, abs=0.5e-7)  # the 0.1 um grid
    assert drive.commands[c.VELOCITY_OFFSET] == pytest.approx(0.01, abs=0.5e-7)
    assert drive.commands[c.TORQUE_OFFSET] == pytest.approx(-200.0, abs=UNITS.rated_force / 2000)  # 0.73 N grid
    assert UNITS.metres(remote.tpdo[1][c.POSITION_ACTUAL].raw) == pytest.approx(0.2834567, abs=1e-7)
    assert UNITS.newtons(remote.tpdo[1][c.TORQUE_ACTUAL].raw) == pytest.approx(123.5, abs=0.37)
    sampled[2] = True  # a limited drive: statusword bit 11
    assert cycle(master, remote, c.ENABLE_OPERATION, targets) & c.INTERNAL_LIMIT


def test_a_mode_the_drive_does_not_support_is_refused_by_name(rig):
    master, remote, drive, _ = rig
    drive.node.data_store.setdefault(0x6502, {})[0] = (1 << 9).to_bytes(4, "little")  # cst only
    with pytest.raises(ValueError, match=r"drive 3 refused its set-up for csp: .*0x06090030"):
        configure(remote, "csp", 0.002, 0.01, MASTER, 0.05)
    configure(remote, "cst", 0.002, 0.01, MASTER, 0.05)
    assert remote.sdo[0x6061].raw == c.Mode.CST


def enabled(master, remote, drive, master_timeout: float = 0.05) -> None:
    """Set up for cst (no heartbeat of the drive), start, and walk to operation enabled."""
    configure(remote, "cst", 0.002, 0.0, MASTER, master_timeout)
    remote.nmt.state = "OPERATIONAL"
    assert until(lambda: drive.operational)
    written, word = 0, cycle(master, remote, c.DISABLE_VOLTAGE)
    while c.state_of(word) is not State.OPERATION_ENABLED:
        written = c.controlword_toward_operation(c.state_of(word), written)
        word = cycle(master, remote, written)


def test_a_drive_whose_rpdos_stop_quick_stops_and_says_so(rig):
    master, remote, drive, _ = rig
    enabled(master, remote, drive)
    states = [c.state_of(cycle(master, remote)) for _ in range(3)]  # three SYNCs, no RPDO
    assert states == [State.OPERATION_ENABLED, State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE]
    assert until(lambda: any(e.code == RPDO_TIMEOUT_CODE for e in remote.emcy.log))


def test_a_drive_that_loses_its_master_s_heartbeat_quick_stops(rig):
    master, remote, drive, _ = rig
    """The master beats every 10 ms, the drive watches for 1 s (generous: the bus's thread of a starved process
    may deliver late); once the beat stops, the first watch past 1 s of silence quick-stops the drive."""
    heartbeat = master.send_periodic(0x700 + MASTER, [5], 0.01)
    enabled(master, remote, drive, master_timeout=1.0)
    assert until(lambda: drive.master_heard is not None)
    drive.watch(time.monotonic())
    assert drive.device.enabled  # the master's heartbeat comes
    heartbeat.stop()
    time.sleep(0.05)  # a beat under way is heard
    last = drive.master_heard

    def stopping() -> bool:
        drive.watch(time.monotonic())
        return drive.device.state is State.QUICK_STOP_ACTIVE

    assert until(stopping)
    assert time.monotonic() - last > 1.0  # not before the consumer time since the last beat it heard
    assert until(lambda: any(e.code == HEARTBEAT_CODE for e in remote.emcy.log))


def test_a_fault_is_sent_with_its_code_and_reset_on_the_edge(rig):
    master, remote, drive, _ = rig
    enabled(master, remote, drive)
    drive.fault(0x2310)
    assert until(lambda: remote.emcy.active and remote.emcy.active[-1].code == 0x2310)
    assert c.error_meaning(remote.sdo[c.ERROR_CODE].raw) == "continuous over-current"
    assert c.state_of(cycle(master, remote, c.ENABLE_OPERATION)) is State.FAULT
    assert c.state_of(cycle(master, remote, c.FAULT_RESET)) is State.SWITCH_ON_DISABLED


def test_the_interpolation_period_is_the_coarsest_exact_one():
    assert interpolation_period(0.002) == (2, -3) and interpolation_period(0.00025) == (25, -5)
    assert interpolation_period(1.0) == (1, 0)
    with pytest.raises(ValueError, match="bus cycle 0.0003333 s is no whole 1-255"):
        interpolation_period(0.0003333)


def test_a_fault_reset_clears_the_error_and_says_so(rig):
    master, remote, drive, _ = rig
    enabled(master, remote, drive)
    drive.fault(0x4310)
    assert until(lambda: remote.emcy.active and remote.emcy.active[-1].code == 0x4310)
    assert remote.sdo[0x1001].raw == 0x09  # generic and temperature
    cycle(master, remote, c.DISABLE_VOLTAGE)
    assert c.state_of(cycle(master, remote, c.FAULT_RESET)) is State.SWITCH_ON_DISABLED
    assert until(lambda: not remote.emcy.active)  # the error reset EMCY (code 0)
    assert remote.sdo[c.ERROR_CODE].raw == 0 and remote.sdo[0x1001].raw == 0


def test_leaving_operational_while_enabled_quick_stops_and_a_reset_boots_again(rig):
    master, remote, drive, _ = rig
    enabled(master, remote, drive)
    remote.nmt.state = "PRE-OPERATIONAL"
    assert until(lambda: drive.device.state is State.QUICK_STOP_ACTIVE)
    assert until(lambda: any(e.code == 0x8140 for e in remote.emcy.log))
    drive.at_rest()
    assert drive.device.state is State.SWITCH_ON_DISABLED
    remote.nmt.state = "RESET"
    remote.nmt.wait_for_bootup(WAIT)
    assert until(lambda: drive.node.nmt.state == "PRE-OPERATIONAL")
    assert remote.sdo[0x1600][0].raw == 0 and remote.sdo[0x6061].raw == 0  # the EDS's again: set up anew


def test_a_tpdo_carries_whatever_the_master_mapped_into_it(rig):
    master, remote, drive, _ = rig
    configure(remote, "cst", 0.002, 0.0, MASTER, 0.05)
    extra = remote.tpdo[2]
    extra.clear()
    extra.add_variable(c.MODES_OF_OPERATION_DISPLAY)
    extra.add_variable(c.ERROR_CODE)
    extra.trans_type, extra.enabled = 1, True
    extra.save()
    heard = []
    extra.add_callback(lambda pdo: heard.append((pdo[c.MODES_OF_OPERATION_DISPLAY].raw, pdo[c.ERROR_CODE].raw)))
    remote.nmt.state = "OPERATIONAL"
    assert until(lambda: drive.operational)
    cycle(master, remote, c.DISABLE_VOLTAGE)
    assert until(lambda: heard) and heard[-1] == (c.Mode.CST, 0)


def test_a_set_up_the_ids_or_times_cannot_hold_is_refused_before_the_bus(rig):
    _, remote, _, _ = rig
    with pytest.raises(ValueError, match=r"drive heartbeat 100.0 s; allowed: 0 \(none\) or 0.001 .. 65.535 s"):
        configure(remote, "cst", 0.002, 100.0, MASTER, 0.05)
    with pytest.raises(ValueError, match="heartbeat watch 0.05 s of node 200"):
        configure(remote, "cst", 0.002, 0.01, 200, 0.05)
    with pytest.raises(ValueError, match="drive mode 'pv' has no PDO mapping"):
        configure(remote, "pv", 0.002, 0.01, MASTER, 0.05)
    with pytest.raises(ValueError, match="bus cycle inf s; allowed: a finite time > 0"):
        configure(remote, "cst", float("inf"), 0.01, MASTER, 0.05)


def test_the_interpolation_sub_mode_is_set_by_the_master_and_a_value_outside_the_profile_refused(rig):
    master, remote, drive, _ = rig
    configure(remote, "csp", 0.001, 0.0, MASTER, 0.0, interpolation="linear")
    assert drive.linear  # 0x60C0 = 0: linear
    configure(remote, "csp", 0.001, 0.0, MASTER, 0.0)
    assert not drive.linear  # -1: the core's quadratic through the three newest
    with pytest.raises(canopen.SdoAbortedError) as refused:
        remote.sdo[c.INTERPOLATION_SUB_MODE].raw = 3
    assert refused.value.code == 0x06090030 and not drive.linear


def test_a_silent_drive_sends_nothing_takes_nothing_and_its_watchdog_quick_stops_it(rig):
    master, remote, drive, _ = rig
    enabled(master, remote, drive)
    heard = len(remote.answers)
    drive.go_silent()
    for _ in range(3):  # its RPDOs go unheard: after three SYNCs (rpdo_timeout) it quick-stops, saying nothing
        for pdo in remote.rpdo.map.values():
            if pdo.enabled:
                pdo.transmit()
        master.sync.transmit()
    assert until(lambda: drive.device.state is State.QUICK_STOP_ACTIVE)
    time.sleep(0.2)
    assert len(remote.answers) == heard and not any(e.code == RPDO_TIMEOUT_CODE for e in remote.emcy.log)
