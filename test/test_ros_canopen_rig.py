"""The rig over CANopen on the wall clock, the whole path up: inverse_kinematics, controller, canopen_bus (the bus
master and six CiA 402 drivers), the CAN bus (python-can udp_multicast between processes, a UDP port of the test's
own), the simulated CAN rig (six CiA 402 drives and the mechanism, /platform/pose). Each graph is the shipped
config/rig_canopen.yaml (csp, a 50 Hz bus cycle) as processes, holding home, with the bus drills of the rig
(silent, fault) and of the master (cut). A heave flown through it from an outside node is benchmarks/rig_canopen.py's,
not a test here: it is tracked within 1 % on an idle machine and trips with a core busy (docs/performance.md)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("canopen")

from rig_flights import fly  # noqa: E402

pytestmark = pytest.mark.slow
# The drills are judged by what they do, not how fast: the watchdogs get a second here (the rig file's 0.15-0.5 s
# tripped falsely once on a cold CI run, both cores busy: a starved master heard three live drives late)
PATIENT = {"/**/canopen_master": {"ros__parameters": {"heartbeat_timeout": 1.0, "master_timeout": 1.0}},
           "/**/cia402_drive": {"ros__parameters": {"command_timeout": 1.0}},
           "/**/controller": {"ros__parameters": {"feedback_timeout": 1.0}}}


def test_a_silent_drive_is_named_lost_and_the_others_stop_and_hold(tmp_path):
    flight = fly(tmp_path, 8.0, rig_faults="silent:3@3", move=False, params=PATIENT)
    assert flight.said("actuator_3/cia402_drive", "drive 3 (node 3) lost: no heartbeat", level=2)
    assert flight.said("controller", "no feedback from actuator(s) [3]", level=2)
    for j in (1, 2, 4, 5, 6):
        level, message, _ = flight.last(f"actuator_{j}/cia402_drive")
        assert level == 2 and message.startswith("HOLD"), (j, message)
    states = flight.last("can_rig")[2]["drive_states"].split(", ")
    assert "operation enabled" not in states, states  # all six stopped: quick stop, at rest
    z = np.array([p[2][2] for p in flight.poses if p[0] > flight.poses[-1][0] - 1.5])
    assert np.ptp(z) < 1e-5  # holding, braked: no motion in the last 1.5 s


def test_a_drive_fault_reaches_diagnostics_with_its_meaning_and_a_cut_bus_stops_the_rig(tmp_path):
    flight = fly(tmp_path, 9.0, rig_faults="fault:2@2", master_faults="cut@4", move=False, params=PATIENT)
    assert flight.said("actuator_2/cia402_drive", "EMCY 0x2310 from drive 2 (node 2): continuous over-current",
                       level=2)
    assert flight.said("canopen_master", "the master's bus connection dropped (cut@4)", level=2)
    for j in range(1, 7):
        assert flight.said(f"actuator_{j}/cia402_drive", f"drive {j} (node {j}) lost: no heartbeat", level=2)
    states = flight.last("can_rig")[2]["drive_states"].split(", ")
    assert states[1] == "fault" and "operation enabled" not in states, states

