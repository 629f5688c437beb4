"""Voltage mode (``control.current_loop: controller``) over real DDS: the controller runs all three loops and sends
each drive [u_d, u_q] every current period; the lockstep runs at the current period and tracks without
saturating, rejects nothing, and starts without a bump."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # runs the node graph
pytest.importorskip("rclpy")

from ros_support import EVERY_CYCLE, MS, PATIENT_DRIVES, run_composed, setpoint  # noqa: E402

from stewart_lm import Platform  # noqa: E402
from stewart_lm.ros import interface as ifc  # noqa: E402

PLAT = Platform.default()
HOME = PLAT.home
I_PEAK = PLAT.params.motor.i_peak
U_MAX = PLAT.params.motor.u_max
F0 = PLAT.static_forces(HOME)  # holding force per actuator at home [N]


def write_params(path, text: str) -> str:
    path.write_text(text)
    return str(path)


VOLTAGE_STEP = HOME + np.array([0.0, 0.0, 0.001, 0.0, 0.0, 0.0])
VOLTAGE_PERIOD_NS = 62_500


@pytest.fixture(scope="module")
def voltage_run(tmp_path_factory):
    """control.current_loop = controller: the lockstep runs at the current period (62.5 us); 30 ms with a 1 mm
    heave step setpoint at 5 ms."""
    params = write_params(tmp_path_factory.mktemp("voltage") / "voltage.yaml",
                          "/**:\n  ros__parameters:\n    control:\n      current_loop: controller\n")

    def step(ns):
        return [setpoint(VOLTAGE_STEP)] if ns == 5 * MS else []

    rec, platform = run_composed(0.03, setpoint_at=step, extra_params=[params], node_overrides=PATIENT_DRIVES,
                                 lockstep_topics=EVERY_CYCLE)
    assert platform.sim.finished
    return rec, platform


def test_voltage_mode_tracks_without_saturating(voltage_run):
    rec, platform = voltage_run
    assert platform.sim.period_ns == VOLTAGE_PERIOD_NS and platform.sim.k == 480
    t_car, _ = rec.series(ifc.CARRIAGES, "position")
    np.testing.assert_array_equal(t_car, np.arange(481) * VOLTAGE_PERIOD_NS)
    assert all(platform.drives[j - 1].state == "ENABLED" for j in range(1, 7))
    t, pose = rec.pose_series(ifc.POSE)
    t_ref, ref = rec.pose_series(ifc.POSE_REFERENCE)
    common = np.intersect1d(t, t_ref)
    err = pose[np.searchsorted(t, common)] - ref[np.searchsorted(t_ref, common)]
    moving = common >= 5 * MS
    print(f"voltage mode: |true - reference| max {np.abs(err[moving]).max():.2e} (m, rad) while moving, "
          f"final {np.abs(err[-1]).max():.2e}; final |true - setpoint| {np.abs(pose[-1] - VOLTAGE_STEP).max():.2e}")
    np.testing.assert_allclose(ref[-1], VOLTAGE_STEP, rtol=0, atol=1e-9)
    assert np.abs(err[moving]).max() < 2e-5
    assert np.abs(pose[-1] - VOLTAGE_STEP).max() < 2e-6
    u_max = U_MAX
    for j in range(1, 7):
        t_m, motor = rec.series(ifc.actuator_topic(j, "motor"), "effort")  # every cycle in voltage mode
        np.testing.assert_array_equal(t_m, t_car)
        _, command = rec.series(ifc.actuator_topic(j, "command"), "effort")
        if j == 1:
            print(f"voltage mode: max |i_q| {np.abs(motor[:, 1]).max():.2f} A, max u_peak {motor[:, 5].max():.1f} V "
                  f"(u_max {u_max:.1f} V)")
        assert command.shape[1] == 2 and np.all(np.hypot(command[:, 0], command[:, 1]) <= u_max * (1 + 1e-9))
        assert motor[:, 5].max() < 0.9 * u_max  # never near the voltage limit
        assert np.abs(motor[:, 1]).max() < 0.5 * I_PEAK


def test_voltage_mode_inputs_are_not_rejected(voltage_run):
    """/clock ticks at the current rate in voltage mode: inverse_kinematics steps on the servo instants and
    rejects nothing; no node rejects any input."""
    _, platform = voltage_run
    counts = {n.get_name(): dict(n.diag.counts) for n in platform.nodes if n.diag.counts}
    print("rejected inputs in voltage mode:", counts)
    assert counts == {}


def test_voltage_mode_start_is_bumpless(voltage_run):
    """The drives start at the current the controller's holding voltage implies: no force dip (the platform
    would sag) and no voltage saturation in the first cycles."""
    rec, _ = voltage_run
    forces = np.array([rec.series(ifc.force_topic(j), "effort")[1][:80, 0] for j in range(1, 7)])
    u_peak = np.array([rec.series(ifc.actuator_topic(j, "motor"), "effort")[1][:16, 5] for j in range(1, 7)])
    t, pose = rec.pose_series(ifc.POSE)
    sag = np.abs(pose[t < 5 * MS, 2] - HOME[2]).max()
    print(f"voltage mode start: force of drive 1 in cycles 0-7 {np.round(forces[0, :8], 1)} N, max in the first "
          f"5 ms {forces.max():.1f} N (holding {F0[0]:.1f} N); u_peak of cycles 0-5 {np.round(u_peak[0, :6], 1)} V; "
          f"sag before the step {sag:.2e} m")
    assert np.abs(forces - F0[:, None]).max() < 0.1 * F0.max()
    assert u_peak.max() < 0.9 * U_MAX
    assert sag < 2e-6
