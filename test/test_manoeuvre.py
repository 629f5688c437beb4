"""Manoeuvre library: loading and validation errors, shapes of the pose curves, and the limit check."""

import math

import numpy as np
import pytest

from stewart_lm import Platform
from stewart_lm.manoeuvre import ManoeuvreError, load_manoeuvre, manoeuvre_from_dict, shipped_manoeuvres
from stewart_lm.sizing import manoeuvre_requirements

PLAT = Platform.default()
SHIPPED = shipped_manoeuvres()
GOOD = {"kind": "sine", "amplitude": [0, 0, 0.01, 0, 0, 0], "frequency": 2.0, "duration": 3.0, "fade": 0.5}


def test_the_library_has_the_named_manoeuvres():
    for name in ("pitch_oscillation", "roll_oscillation", "yaw_oscillation", "heave_plunge", "pitch_plunge",
                 "multisine", "chirp_sweep", "fig6_sines"):
        assert name in SHIPPED


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_manoeuvres_start_and_end_at_home_and_keep_every_limit(name):
    m = load_manoeuvre(name)
    t = np.linspace(0, m.duration, 20001)
    poses = m.poses(PLAT.home, t)
    np.testing.assert_allclose(poses[0], PLAT.home, atol=1e-12)
    np.testing.assert_allclose(poses[-1], PLAT.home, atol=1e-6)
    # smooth fade: the rate at the ends is zero too
    rate = np.gradient(poses, t, axis=0)
    assert np.abs(rate[[0, -1]]).max() < 1e-3
    report = manoeuvre_requirements(PLAT, m)
    assert report.violations == [], report.format()
    # docs/model.md, "Discrete-time scheme": the back-EMF error of holding v over a servo cycle, psi_M pi / tau
    # |a| T_s, is <= 1.4 V in every shipped manoeuvre (1.33 V in the chirp's 20 Hz end, <= 0.7 V in the others)
    motor = PLAT.params.motor
    T_s = 1.0 / PLAT.params.control.servo_rate
    held_emf = motor.psi_M * math.pi / motor.pole_pitch * np.abs(report.acceleration).max() * T_s
    assert held_emf <= 1.4


def test_sine_has_the_stated_amplitude_frequency_and_phase():
    m = manoeuvre_from_dict({**GOOD, "amplitude": [0, 0, 0.01, 0, 0.05, 0], "phase": [0, 0, 0, 0, 1.0, 0]})
    t = np.linspace(1.0, 2.0, 4001)  # inside the faded part: envelope 1
    dz = m.poses(PLAT.home, t)[:, 2] - PLAT.home[2]
    dth = m.poses(PLAT.home, t)[:, 4]
    np.testing.assert_allclose(dz, 0.01 * np.sin(2 * np.pi * 2.0 * t), atol=1e-15)
    np.testing.assert_allclose(dth, 0.05 * np.sin(2 * np.pi * 2.0 * t + 1.0), atol=1e-15)


def test_chirp_sweeps_from_start_to_end_frequency():
    m = load_manoeuvre("chirp_sweep")
    assert m.instantaneous_frequency(np.array([m.fade]))[0] == pytest.approx(m.frequency)
    assert m.instantaneous_frequency(np.array([m.duration - m.fade]))[0] == pytest.approx(m.f_end)
    # the zero crossings get closer: the local period near the end is about 1 / f_end
    t = np.linspace(m.duration - m.fade - 0.2, m.duration - m.fade, 200001)
    s = m.signal(t)[:, 4]
    crossings = t[1:][np.diff(np.sign(s)) != 0]
    assert 2 * np.median(np.diff(crossings)) == pytest.approx(1 / m.f_end, rel=0.05)


@pytest.mark.parametrize("change, message", [
    ({"kind": "square"}, "'kind' = 'square'; allowed: sine, multisine, chirp"),
    ({"amplitude": [0, 0, 0.01]}, "'amplitude'"),
    ({"amplitude": [0, 0, float("nan"), 0, 0, 0]}, "6 finite numbers"),
    ({"amplitude": [0] * 6}, "zero in every DOF"),
    ({"frequency": -1.0}, "'frequency' = -1.0 is out of range"),
    ({"frequency": "fast"}, "'frequency' = 'fast' is not a number"),
    ({"duration": 0.8}, "leaves nothing of 'duration'"),
    ({"speed": 1}, "unknown field(s) ['speed']"),
    ({"kind": "multisine"}, "'frequencies' must list at least 2"),
    ({"kind": "chirp"}, "'f_end' is missing"),
    ({"kind": "chirp", "f_end": 1.0}, "'f_end' = 1.0 is out of range"),
])
def test_validation_errors_name_the_field(change, message):
    with pytest.raises(ManoeuvreError) as info:
        manoeuvre_from_dict({**GOOD, **change}, "test.yaml")
    assert message in str(info.value) and "test.yaml" in str(info.value)


def test_file_errors(tmp_path):
    with pytest.raises(ManoeuvreError, match="shipped manoeuvres: .*pitch_oscillation"):
        load_manoeuvre(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("manoeuvre: {kind: sine}\n")
    with pytest.raises(ManoeuvreError, match="ros__parameters: manoeuvre"):
        load_manoeuvre(bad)


def test_limit_check_names_the_limit_the_actuator_and_the_time():
    too_fast = manoeuvre_from_dict({**GOOD, "amplitude": [0, 0, 0.03, 0, 0, 0], "frequency": 8.0})
    report = manoeuvre_requirements(PLAT, too_fast)
    limits = {v.limit for v in report.violations}
    assert "force limit" in limits
    force = next(v for v in report.violations if v.limit == "force limit")
    assert force.value > force.allowed == pytest.approx(145.5 * 15.0)
    assert 0.0 < force.time < too_fast.duration and force.actuator in range(1, 7)
    # first-order estimate of the demand (Jacobian frozen at home, 0.839): (m a + m g) / 6 / 0.839 + carriage;
    # the Jacobian changes by ~7 % over +-30 mm of heave, hence the tolerance
    a = 0.03 * (2 * np.pi * 8.0) ** 2
    expected = (150 * (a + 9.81) / 6 + 5 * a * 0.839) / 0.839
    assert np.abs(report.force).max() == pytest.approx(expected, rel=0.1)
    out_of_reach = manoeuvre_from_dict({**GOOD, "amplitude": [0, 0.3, 0, 0, 0, 0]})
    assert any("stroke" in v.limit for v in manoeuvre_requirements(PLAT, out_of_reach).violations)
    print(report.format())
