"""The ROS 2 graph over real DDS: lockstep numerics equal the in-process simulation, composed equals
multi-process, and setpoints are tracked end to end (nodes as real processes)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")

from ros_support import PERIOD_NS, run_composed, run_processes, setpoint  # noqa: E402

from stewart_lm import Platform  # noqa: E402
from stewart_lm.ros import interface as ifc  # noqa: E402
from stewart_lm.simulation import run_cascade  # noqa: E402

PLAT = Platform.default()
STEP = PLAT.home + np.array([0.004, -0.003, 0.01, 0.01, np.radians(2.0), -0.01])
DURATION = 0.1  # s of simulated time: 400 servo cycles


def lockstep_record(rec):
    """Per-cycle arrays from a recorded run: carriage positions, references and their stamps."""
    t_car, dV = rec.series(ifc.CARRIAGES, "position")
    t_ref, x_ref = rec.series(ifc.REFERENCE, "position")
    _, v_ref = rec.series(ifc.REFERENCE, "velocity")
    _, F_ff = rec.series(ifc.REFERENCE, "effort")
    return t_car, dV, t_ref, x_ref, v_ref, F_ff


def check_complete(t, n):
    """Every cycle 0..n-1 present once, in order, on the servo grid."""
    np.testing.assert_array_equal(t, np.arange(n) * PERIOD_NS)


@pytest.fixture(scope="module")
def multiprocess_run(tmp_path_factory):
    rec, codes = run_processes(DURATION, initial_setpoint=setpoint(STEP), log_dir=tmp_path_factory.mktemp("logs"))
    assert codes["platform_sim"] == 0, codes
    return rec


def in_process(x_ref, v_ref, F_ff):
    """The same cascade in-process on the graph's own references (the sim starts at rest at home)."""
    return run_cascade(PLAT, x_ref, v_ref, F_ff, PLAT.home, np.zeros(6), PLAT.static_forces(PLAT.home))


def test_multiprocess_lockstep_equals_in_process_simulation(multiprocess_run):
    n = int(round(DURATION * 1e9 / PERIOD_NS)) + 1
    t_car, dV, t_ref, x_ref, v_ref, F_ff = lockstep_record(multiprocess_run)
    check_complete(t_car, n)  # no cycle lost, duplicated or reordered
    assert t_ref[0] == 0 and len(t_ref) >= n - 1
    m = n - 1  # the reference of the last cycle is not needed to reach it
    result = in_process(x_ref[:m], v_ref[:m], F_ff[:m])
    assert np.abs(x_ref[-1] - x_ref[0]).max() > 1e-3  # the platform really moved
    np.testing.assert_allclose(dV[:m], result.dV, rtol=0, atol=1e-12)
    # the drives' forces are the in-process forces too
    for j in range(1, 7):  # the drives' mean forces are the in-process ones, cycle by cycle
        t_f, F = multiprocess_run.series(ifc.force_topic(j), "effort")
        check_complete(t_f, n)
        np.testing.assert_allclose(F[:m - 1, 0], result.F[:, j - 1], rtol=0, atol=1e-9)


def test_composed_equals_multiprocess(multiprocess_run):
    rec, nodes = run_composed(DURATION, initial_setpoint=setpoint(STEP))
    assert nodes[0].finished
    t1, dV1, _, x1, _, _ = lockstep_record(multiprocess_run)
    t2, dV2, _, x2, _, _ = lockstep_record(rec)
    np.testing.assert_array_equal(t1, t2)
    np.testing.assert_array_equal(x1[:len(x2)], x2[:len(x1)])
    np.testing.assert_array_equal(dV1, dV2)


def test_end_to_end_sine_setpoints_tracked(tmp_path):
    """Setpoints streamed from the test at 1 kHz of simulated time: a 4 Hz sine in heave and a 2 Hz sine in
    pitch. The true pose follows the smoothed reference within what the core reaches, and the reference
    follows the setpoints."""
    amp_z, amp_theta = 0.005, np.radians(1.0)

    def target(t):
        return PLAT.home + np.array([0, 0, amp_z * np.sin(2 * np.pi * 4 * t), 0, amp_theta * np.sin(2 * np.pi * 2 * t),
                                     0])

    def setpoints(ns):
        return [setpoint(target(ns * 1e-9), ns)] if ns % 1_000_000 == 0 else []

    rec, codes = run_processes(0.5, setpoint_at=setpoints, log_dir=tmp_path, lockstep_topics=False)
    assert codes["platform_sim"] == 0, codes
    t_true, true = rec.pose_series(ifc.POSE)
    t_ref, ref = rec.pose_series(ifc.POSE_REFERENCE)
    common = np.intersect1d(t_true, t_ref)
    assert len(common) > 400
    true = true[np.searchsorted(t_true, common)]
    ref = ref[np.searchsorted(t_ref, common)]
    late = common > 0.1e9
    err = np.abs(true - ref)[late]
    print("max |true - reference| per DOF:", err.max(axis=0))
    assert err[:, 2].max() < 3e-5, err.max(axis=0)  # m, of 5 mm
    assert err[:, 4].max() < 1.5e-4, err.max(axis=0)  # rad, of 17 mrad
    assert err[:, [0, 1, 3, 5]].max() < 1e-5, err.max(axis=0)
    # the smoothed reference follows the setpoints: a few ms of lag from the jerk limiter (T_j / 2 = 2 ms) and
    # from the setpoints' own latency (the test publishes them when it hears /clock, cycles late)
    lag_err = np.abs(ref[late] - np.array([target(t * 1e-9) for t in common[late]]))
    assert lag_err[:, 2].max() < 0.3 * amp_z and lag_err[:, 4].max() < 0.3 * amp_theta, lag_err.max(axis=0)
    assert np.ptp(true[late, 2]) > 1.8 * amp_z and np.ptp(true[late, 4]) > 1.8 * amp_theta
