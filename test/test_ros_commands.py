"""Rogue traffic on the lockstep topics over real DDS (docs/ros_interface.md, "The drive contract"): a rogue command
cannot push a drive past its current limit, a late or duplicate one is rejected and reported, a rogue reference
is clamped to the soft limits and the carriage stays within the stroke. The traffic is injected by stand-ins
(test/stand_ins.py) between two nodes, in an order the test decides."""

from __future__ import annotations

import re

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # runs the node graph
pytest.importorskip("rclpy")

from ros_support import PATIENT_DRIVES, PERIOD_NS, run_composed  # noqa: E402
from stand_ins import CTRL_CMD_1, IK_REFERENCE, DuplicateCommand, RogueCommands, RogueReference, remap  # noqa: E402

from stewart_lm import Platform  # noqa: E402
from stewart_lm.ros import interface as ifc  # noqa: E402
from stewart_lm.ros.diagnostics import Diagnostics  # noqa: E402

PLAT = Platform.default()
HOME = PLAT.home
LO, HI = PLAT.stroke
CLEARANCE = PLAT.params.geometry.stroke_clearance
I_PEAK, K_F = PLAT.params.motor.i_peak, PLAT.params.motor.K_F
F0 = PLAT.static_forces(HOME)  # holding force per actuator at home [N]


def test_rogue_force_command_is_clamped_to_the_peak_current():
    """60 cycles (15 ms) of 1e6 N commands to drive 1: its current and force stop at i_peak and K_F i_peak; the
    controller's own commands for those cycles, arriving after the cycles ran, are rejected."""
    rogue = range(40, 100)
    rec, platform = run_composed(0.05, ros_args=remap("controller", ifc.actuator_topic(1, "command"), CTRL_CMD_1),
                                 lockstep_topics=(ifc.actuator_topic(1, "motor"), ifc.force_topic(1)),
                              extra_nodes=lambda: [RogueCommands(rogue)], node_overrides=PATIENT_DRIVES)
    assert platform.sim.finished
    drive = platform.drives[0]
    t_m, motor = rec.series(ifc.actuator_topic(1, "motor"), "effort")  # i_d, i_q, u_d, u_q, i_q_peak, u_peak
    t_f, force = rec.series(ifc.force_topic(1), "effort")
    np.testing.assert_array_equal(t_f, np.arange(len(t_f)) * PERIOD_NS)
    window = (t_m >= rogue[0] * PERIOD_NS) & (t_m <= rogue[-1] * PERIOD_NS)
    i_q, i_q_peak = np.abs(motor[window, 1]).max(), motor[window, 4].max()
    F = force[rogue[0]:rogue[-1] + 1, 0]
    print(f"rogue command: |i_q| <= {i_q:.3f} A, i_q_peak {i_q_peak:.3f} A (i_peak {I_PEAK} A); "
          f"force <= {F.max():.1f} N (K_F i_peak {K_F * I_PEAK:.1f} N)")
    assert np.all(np.abs(force[:rogue[0], 0] - F0[0]) < 20.0)  # before: holding the platform
    assert 0.98 * I_PEAK <= i_q <= 1.002 * I_PEAK  # driven into the limit, and not past it
    assert i_q_peak <= 1.002 * I_PEAK and np.abs(motor[:, 1]).max() <= 1.002 * I_PEAK
    assert 0.98 * K_F * I_PEAK <= F.max() <= 1.002 * K_F * I_PEAK
    assert np.abs(force[:, 0]).max() <= 1.002 * K_F * I_PEAK
    # the late duplicates: each rejected and counted, the first ones of each second named in the log (the rest
    # only counted: no flood); a valid command is not a fault (no HOLD)
    assert drive.diag.counts == {"command": len(rogue)}
    named = [int(m.group(1)) for m in (re.match(r"command for cycle (\d+) rejected: cycle \d+ already ran", s)
                                       for s in rec.logged("actuator_1.linear_motor")) if m]
    limit = Diagnostics.LOG_PER_PERIOD
    assert named[:limit] == list(rogue)[:limit] and set(named) <= set(rogue) and len(named) < len(rogue)
    assert drive.state == "ENABLED"


def test_duplicate_command_for_a_pending_cycle_is_reported():
    """Two commands for one cycle, both before it runs: one is rejected and /diagnostics names the cycle
    (nothing replaced silently, docs/ros_interface.md "Time and the lockstep")."""
    k = 60
    rec, platform = run_composed(0.025, ros_args=remap("controller", ifc.actuator_topic(1, "command"), CTRL_CMD_1),
                              extra_nodes=lambda: [DuplicateCommand(k)], node_overrides=PATIENT_DRIVES,
                              linger=0.25)  # the run is ~0.1 s: the held-back status comes after it
    assert platform.sim.finished and platform.drives[0].last_run > k
    logged = rec.logged("actuator_1.linear_motor")
    print("drive 1 log:", sorted(set(logged)))
    assert any(re.search(rf"\bcycle {k}\b", m) for m in logged), "two commands for one cycle, none reported"
    assert any(m.endswith("rejected in the last 1 s: command 1") for m in rec.messages("actuator_1/linear_motor"))


ROGUE_REFERENCE = LO - 0.1  # [m] 90 mm beyond the physical end of rail 1 (stroke end minus the clearance)
ROGUE_FROM = 40  # cycle: from here on rail 1's reference is replaced by ROGUE_REFERENCE


@pytest.fixture(scope="module")
def rogue_reference_run():
    """The platform starts tilted with carriage 1 at 5 mm from the lower stroke end (the rest at home), so that
    the run is short; the rogue reference asks for 100 mm beyond that end."""
    dV = PLAT.inverse_kinematics(HOME)
    dV[0] = LO + 0.005
    pose0 = [float(v) for v in PLAT.forward_kinematics_solve(dV, HOME).pose]
    start = {"initial_pose": pose0}
    overrides = {**PATIENT_DRIVES, "platform_sim": start, "controller": start,
                 "inverse_kinematics": start, "forward_kinematics": start}
    rec, platform = run_composed(0.12, ros_args=remap("inverse_kinematics", ifc.REFERENCE, IK_REFERENCE),
                                 lockstep_topics=(ifc.CARRIAGES,),
                                 extra_nodes=lambda: [RogueReference(ROGUE_FROM, ROGUE_REFERENCE)],
                                 node_overrides=overrides)
    assert platform.sim.finished and platform.sim.k == 480
    t, carriages = rec.series(ifc.CARRIAGES, "position")
    np.testing.assert_array_equal(t, np.arange(481) * PERIOD_NS)
    np.testing.assert_allclose(carriages[0], dV, rtol=0, atol=1e-9)
    print(f"rogue reference: carriage 1 min {(carriages[:, 0].min() - LO) * 1e3:+.3f} mm from the stroke end, "
          f"final {(carriages[-1, 0] - LO) * 1e3:+.3f} mm")
    return carriages, dV


def test_rogue_reference_target_is_clamped_to_the_stroke(rogue_reference_run):
    """The controller clamps the rogue target to its software limit (control.SOFT_LIMIT_MARGIN inside the stroke
    end): carriage 1 heads there and settles, not 100 mm further where the reference points; the other rails are
    not disturbed."""
    from stewart_lm.control import SOFT_LIMIT_MARGIN

    carriages, dV = rogue_reference_run
    x1 = carriages[:, 0]
    assert x1.min() > LO - CLEARANCE  # never reached the end stop; unclamped it would run on to LO - 0.1
    assert abs(x1[-1] - (LO + SOFT_LIMIT_MARGIN)) < 1e-3  # settling on the clamped target
    assert carriages.max() <= HI
    assert np.abs(carriages[:, 1:] - dV[1:]).max() < 3e-4


def test_rogue_reference_carriage_stays_within_the_stroke(rogue_reference_run):
    """The loop overshoots a clamped target by up to 1.2 mm when it brakes onto it at speed
    (test_closed_loop.py::test_braking_onto_the_soft_limits); the software limit lies SOFT_LIMIT_MARGIN inside the
    stroke, so the carriage never leaves the stroke (it did by 1.8 mm when the target was clamped to the stroke
    end itself)."""
    carriages, _ = rogue_reference_run
    assert carriages.min() >= LO and carriages.max() <= HI
