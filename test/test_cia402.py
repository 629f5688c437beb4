"""The CiA 402 layer (stewart_lm/cia402.py) against an independent implementation of the profile: the tables of
python-canopen's master (``canopen.profiles.p402.State402``: statusword masks, the transition table, the path
toward operation enabled), and the units against their definition."""

from __future__ import annotations

import pytest

from stewart_lm import cia402
from stewart_lm.cia402 import Device, DriveUnits, State

p402 = pytest.importorskip("canopen.profiles.p402")
CANOPEN = p402.State402
AUTOMATIC = {("START", "NOT READY TO SWITCH ON"), ("NOT READY TO SWITCH ON", "SWITCH ON DISABLED"),
             ("FAULT REACTION ACTIVE", "FAULT")}  # transitions 0, 1, 14: the drive's own, no command
STATES = {state.name.replace("_", " "): state for state in State}


def canopen_state(statusword: int) -> str | None:
    for name, (mask, value) in CANOPEN.SW_MASK.items():
        if statusword & mask == value:
            return name
    return None


def test_every_statusword_shows_the_state_canopen_reads():
    """Every pattern of bits 0-6 (the state's), with the high bits clear and set."""
    for word in (low | high for low in range(1 << 7) for high in (0x0000, 0x0080, 0xFF00, 0xFF80)):
        theirs = canopen_state(word)
        if theirs is None:
            with pytest.raises(ValueError, match=f"0x{word:04X} shows no CiA 402 state"):
                cia402.state_of(word)
        else:
            assert cia402.state_of(word) is STATES[theirs], hex(word)


def test_every_commanded_transition_of_the_profile_is_made_by_the_drive():
    """Each (from, to) of canopen's table, the drive in ``from`` given the master's controlword, ends in ``to``;
    transition 16 (quick stop active -> operation enabled) belongs to quick stop options 5-8, and the rig's drives
    run option 2 (stop, then switch on disabled: ``Device.at_rest``), so there it makes none."""
    made = set()
    for (start, end), controlword in CANOPEN.TRANSITIONTABLE.items():
        if (start, end) in AUTOMATIC:
            continue
        drive = Device(STATES[start], controlword=0)
        transition = drive.control(controlword)
        if (start, end) == ("QUICK STOP ACTIVE", "OPERATION ENABLED"):
            assert transition is None and drive.state is State.QUICK_STOP_ACTIVE
            continue
        assert drive.state is STATES[end], (start, end, hex(controlword))
        made.add(transition)
    assert made == {2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 15}


def test_the_drive_makes_no_transition_the_profile_does_not_have():
    for state in State:
        for controlword in (cia402.SHUTDOWN, cia402.SWITCH_ON, cia402.ENABLE_OPERATION, cia402.DISABLE_VOLTAGE,
                            cia402.QUICK_STOP):
            drive = Device(state, controlword=0)
            to = drive.control(controlword)
            allowed = {pair for pair, cw in CANOPEN.TRANSITIONTABLE.items() if cw == controlword} - AUTOMATIC
            if controlword == cia402.QUICK_STOP:  # 7 and 10 by quick stop too (canopen lists disable voltage)
                allowed |= {("READY TO SWITCH ON", "SWITCH ON DISABLED"), ("SWITCHED ON", "SWITCH ON DISABLED")}
            if to is None:
                assert drive.state is state
            else:
                assert (state.name.replace("_", " "), drive.state.name.replace("_", " ")) in allowed


def test_the_master_s_path_to_operation_enabled_is_canopen_s_and_reaches_it():
    for state in (State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.QUICK_STOP_ACTIVE,
                  State.FAULT):
        name = state.name.replace("_", " ")
        step = CANOPEN.TRANSITIONTABLE[(name, CANOPEN.next_state_indirect(name))]
        assert cia402.controlword_toward_operation(state, 0) == step, name
    drive, written, steps = Device(), 0, 0
    drive.boot()
    drive.fault(0x2310)
    drive.reaction_done()
    while not drive.enabled:
        written = cia402.controlword_toward_operation(drive.state, written)
        drive.control(written)
        steps += 1
        assert steps < 10, drive.state
    assert steps == 4 and drive.error_code == 0  # fault reset, shutdown, switch on, enable operation


def test_a_fault_resets_only_on_the_edge_of_bit_7():
    drive = Device()
    drive.boot()
    for controlword in (cia402.SHUTDOWN, cia402.SWITCH_ON, cia402.ENABLE_OPERATION):
        drive.control(controlword)
    assert drive.enabled and drive.powered
    drive.fault(0x8611)
    assert drive.state is State.FAULT_REACTION_ACTIVE and drive.powered and not drive.enabled
    assert drive.control(cia402.FAULT_RESET) is None  # still reacting: no command moves it
    drive.reaction_done()
    assert drive.control(cia402.FAULT_RESET) is None and drive.state is State.FAULT  # held high: no edge
    assert drive.control(cia402.DISABLE_VOLTAGE) is None
    assert drive.control(cia402.FAULT_RESET) == 15 and drive.state is State.SWITCH_ON_DISABLED
    assert drive.error_code == 0


def test_a_quick_stop_ends_in_switch_on_disabled_once_at_rest():
    drive = Device(State.OPERATION_ENABLED)
    assert drive.control(cia402.QUICK_STOP) == 11 and drive.powered and not drive.enabled
    drive.at_rest()
    assert drive.state is State.SWITCH_ON_DISABLED and not drive.powered


def test_the_drive_s_own_quick_stop_is_the_quick_stop_command_s_transition_from_each_state():
    for state in State:
        own, commanded = Device(state), Device(state)
        made = own.quick_stop()
        commanded.control(cia402.QUICK_STOP)
        assert made == (state in (State.OPERATION_ENABLED, State.SWITCHED_ON, State.READY_TO_SWITCH_ON))
        assert own.state is commanded.state, state


def test_the_statusword_shows_the_state_and_its_flags():
    for state in State:
        word = Device(state).statusword(cia402.FOLLOWING | cia402.TARGET_REACHED)
        assert cia402.state_of(word) is state and canopen_state(word) == state.name.replace("_", " ")
        assert word & cia402.FOLLOWING and word & cia402.TARGET_REACHED
        assert bool(word & cia402.REMOTE) == (state is not State.NOT_READY_TO_SWITCH_ON)
        assert bool(word & cia402.VOLTAGE_ENABLED) == (state in (State.SWITCHED_ON, State.OPERATION_ENABLED,
                                                                  State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE))


def test_the_modes_are_the_profile_s_and_the_drive_modes_map_to_them():
    modes = p402.OperationMode
    assert (cia402.Mode.CSP, cia402.Mode.CSV, cia402.Mode.CST, cia402.Mode.HOMING) == (
        modes.CYCLIC_SYNCHRONOUS_POSITION, modes.CYCLIC_SYNCHRONOUS_VELOCITY, modes.CYCLIC_SYNCHRONOUS_TORQUE,
        modes.HOMING)
    assert {name: mode.value for name, mode in cia402.DRIVE_MODE.items()} == {"csp": 8, "csv": 9, "cst": 10}


def test_units_round_to_the_drive_s_grid_and_refuse_what_does_not_fit():
    units = DriveUnits(increments_per_metre=1e7, rated_force=400.0)  # 0.1 um, 400 N rated
    assert units.position(0.2834567891) == 2834568 and units.metres(2834568) == pytest.approx(0.2834568, abs=1e-15)
    assert units.velocity(-0.25) == -2500000
    assert units.force(123.5) == 309 and units.newtons(309) == pytest.approx(123.6)  # per mille: 0.4 N steps
    with pytest.raises(ValueError, match=r"force \[N\] 20000.0 is 50000 in the drive's units; allowed -32768 .. "):
        units.force(20000.0)
    with pytest.raises(ValueError, match=r"position \[m\] 300.0 .* allowed -2147483648 .. 2147483647"):
        units.position(300.0)
    with pytest.raises(ValueError, match=r"velocity \[m/s\] nan"):
        units.velocity(float("nan"))
    assert units.to_drive(cia402.TARGET_POSITION, 0.2834567891) == units.position(0.2834567891)
    assert units.to_si(cia402.TORQUE_OFFSET, 309) == units.newtons(309)
    assert units.to_si(cia402.VELOCITY_ACTUAL, -2500000) == -0.25
    with pytest.raises(ValueError, match="rated_force = 0; allowed: a finite number > 0"):
        DriveUnits(1e7, 0)


def test_error_codes_read_as_their_meaning():
    assert cia402.error_meaning(0x8611) == "following error"
    assert cia402.error_meaning(0x2311) == "current error 0x2311"
    assert cia402.error_meaning(0xB000) == "unknown error 0xB000"
