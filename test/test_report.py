"""Offline analysis, checked against numbers computed directly from a synthetic recording with a known
tracking error, amplitude ratio and phase lag."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy")  # the synthetic bag is serialized the way DDS delivers it
from rclpy.serialization import serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from stewart_lm import PlatformParams  # noqa: E402
from stewart_lm.bag import BagWriter  # noqa: E402
from stewart_lm.report import analyse, write_report  # noqa: E402
from stewart_lm.ros import interface as ifc  # noqa: E402

HOME = np.array([0.0, 0.0, 0.45, 0.0, 0.0, 0.0])
F, A, RATIO, LAG = 2.0, np.radians(4.0), 0.97, np.radians(6.0)  # pitch sine, response 0.97 x, 6 deg late
RATE = 1000.0
MISSING_CYCLES = {10, 11, 2500}  # /clock messages left out of the synthetic recording


def synthetic_bag(tmp_path):
    t = np.arange(0, 3.0, 1 / RATE)
    manoeuvre = {"name": "synthetic", "kind": "sine", "amplitude": [0, 0, 0, 0, float(A), 0], "frequency": F,
                 "duration": 3.0, "fade": 0.0, "offset": [0.0] * 6, "phase": [0.0] * 6}
    params = {"/**": {"ros__parameters": PlatformParams().as_ros_parameters()}}
    bag = BagWriter(tmp_path / "rec", 0.2, {"parameters": yaml.safe_dump(params),
                                                               "manoeuvre": yaml.safe_dump(manoeuvre)})
    pose, joint = "geometry_msgs/msg/PoseStamped", "sensor_msgs/msg/JointState"
    for topic, cls in ((ifc.join("/", ifc.POSE_SETPOINT), pose), (ifc.join("/", ifc.POSE), pose),
                       (ifc.join("/", ifc.actuator_topic(1, "state")), joint),
                       (ifc.join("/", ifc.actuator_topic(1, "motor")), joint)):
        bag.add_topic(topic, cls)
    bag.add_topic(ifc.CLOCK, "rosgraph_msgs/msg/Clock")
    i_q = 2.0 + 1.5 * np.sin(2 * np.pi * F * t)  # A
    u_q = 50.0 + 20.0 * np.cos(2 * np.pi * F * t)  # V
    x = -0.536 + 0.01 * np.sin(2 * np.pi * F * t)
    for k, tk in enumerate(t):
        ns = int(round(tk * 1e9))
        sp = HOME.copy()
        sp[4] = A * np.sin(2 * np.pi * F * tk)
        true = HOME.copy()
        true[4] = RATIO * A * np.sin(2 * np.pi * F * tk - LAG)
        if k not in MISSING_CYCLES:
            bag.write(ifc.CLOCK, ns, serialize_message(Clock(clock=ifc.time_msg(ns))))
        bag.write(ifc.join("/", ifc.POSE_SETPOINT), ns, serialize_message(ifc.pose_msg(sp, ns)))
        bag.write(ifc.join("/", ifc.POSE), ns, serialize_message(ifc.pose_msg(true, ns)))
        bag.write(ifc.join("/", ifc.actuator_topic(1, "state")), ns, serialize_message(
            ifc.joint_state(ns, ["rail_1"], [x[k]], [0.0], [145.5 * i_q[k]])))
        bag.write(ifc.join("/", ifc.actuator_topic(1, "motor")), ns, serialize_message(
            ifc.joint_state(ns, ifc.MOTOR_FIELDS, effort=[0.0, i_q[k], 0.0, u_q[k], i_q[k], u_q[k], 1.0 + tk])))
    bag.close()
    return tmp_path / "rec", t, i_q, u_q, x


def test_tracking_and_actuator_numbers_match_the_construction(tmp_path):
    folder, t, i_q, u_q, x = synthetic_bag(tmp_path)
    m, _ = analyse(folder)
    theta = m["true_vs_setpoint"]["theta"]
    assert theta["amplitude_ratio"] == pytest.approx(RATIO, rel=1e-6)
    assert theta["phase_lag_deg"] == pytest.approx(np.degrees(LAG), abs=1e-4)
    # the error e = 0.97 A sin(wt - lag) - A sin(wt) is a sine of amplitude |0.97 e^{-j lag} - 1| A
    amp = A * abs(RATIO * np.exp(-1j * LAG) - 1)
    assert theta["rms_error"] == pytest.approx(amp / np.sqrt(2), rel=1e-3)
    assert theta["max_error"] == pytest.approx(amp, rel=1e-3)
    assert m["true_vs_setpoint"]["z"]["max_error"] < 1e-12
    a1 = m["actuators"]["actuator_1"]
    assert a1["peak_i_q_A"] == pytest.approx(3.5, rel=1e-4)
    assert a1["rms_i_q_A"] == pytest.approx(np.sqrt(2.0 ** 2 + 1.5 ** 2 / 2), rel=1e-3)
    assert a1["thermal_use"] == pytest.approx(a1["rms_i_q_A"] / 5.0)
    assert a1["peak_force_N"] == pytest.approx(145.5 * 3.5, rel=1e-4)
    assert a1["stroke_used_m"] == pytest.approx(0.02, rel=1e-3)
    # power 3/2 u_q i_q (eq. 25): mean of 3/2 (2 + 1.5 s)(50 + 20 c) = 150 over whole periods
    assert a1["mean_power_W"] == pytest.approx(150.0, rel=2e-3)
    assert a1["energy_J"] == pytest.approx(np.trapezoid(1.5 * u_q * i_q, t), rel=1e-9)
    assert a1["winding_rise_K"] == {"start": 1.0 + t[0], "end": 1.0 + t[-1], "peak": 1.0 + t[-1]}  # the drive's
    assert a1["limits"]["u_max_V"] == pytest.approx(600 / np.sqrt(3))
    c = m["completeness"]
    assert (c["cycles_recorded"], c["cycles_missing"]) == (len(t) - 3, 3)
    assert c["cycle_s"] == pytest.approx(1 / RATE) and c["last_s"] == pytest.approx(t[-1])


def test_report_files(tmp_path):
    folder, *_ = synthetic_bag(tmp_path)
    report, metrics, plots = write_report(folder, tmp_path / "report")
    assert "| theta |" in report.read_text()
    assert "(1000 us): 2997 recorded from 0.0000 s to 2.9990 s, **3 missing**." in report.read_text()
    assert json.loads(metrics.read_text())["manoeuvre"] == "synthetic"
    assert all(p.stat().st_size > 10_000 for p in plots)


def test_sweep_frequency_response_of_a_known_first_order_lag(tmp_path):
    """A chirp recording whose 'true' pitch is the setpoint through 1 / (1 + s / w_c): the analysis returns
    that gain and phase at each window's frequency."""
    from scipy import signal

    fc = 3.0
    manoeuvre = {"name": "sweep", "kind": "chirp", "amplitude": [0, 0, 0, 0, 0.01, 0], "frequency": 0.5,
                 "f_end": 10.0, "duration": 22.0, "fade": 1.0, "offset": [0.0] * 6, "phase": [0.0] * 6}
    from stewart_lm.manoeuvre import manoeuvre_from_dict

    man = manoeuvre_from_dict(manoeuvre)
    t = np.arange(0, man.duration, 1 / 500.0)
    sp = man.poses(HOME, t)
    lag = signal.lsim(signal.lti([1.0], [1 / (2 * np.pi * fc), 1.0]), sp[:, 4], t)[1]
    bag = BagWriter(tmp_path / "rec", 5.0, {"manoeuvre": yaml.safe_dump(manoeuvre)})
    bag.add_topic(ifc.join("/", ifc.POSE_SETPOINT), "geometry_msgs/msg/PoseStamped")
    bag.add_topic(ifc.join("/", ifc.POSE), "geometry_msgs/msg/PoseStamped")
    for k, tk in enumerate(t):
        ns = int(round(tk * 1e9))
        true = sp[k].copy()
        true[4] = lag[k]
        bag.write(ifc.join("/", ifc.POSE_SETPOINT), ns, serialize_message(ifc.pose_msg(sp[k], ns)))
        bag.write(ifc.join("/", ifc.POSE), ns, serialize_message(ifc.pose_msg(true, ns)))
    bag.close()
    m, _ = analyse(tmp_path / "rec")
    sweep = m["sweep"]["theta"]
    f = np.array(sweep["frequency_Hz"])
    assert len(f) >= 10 and f.min() < 1.5 and f.max() > 8.0  # windows with at least one period
    H = 1 / (1 + 1j * f / fc)
    np.testing.assert_allclose(sweep["gain"], np.abs(H), rtol=0.03)
    np.testing.assert_allclose(sweep["phase_deg"], np.degrees(np.angle(H)), atol=2.0)
