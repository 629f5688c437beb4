"""Free-flight plans (``flight_plan``: the files of kind free_flight, their trim and release sequence) and the loop's
per-sample pilot (``free_flight.Pilot``, ``window_motion``: the measured motion a balance sample was taken in)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stewart_lm.aero import balance_loads
from stewart_lm.flight_plan import flight_plan_from_dict, load_flight_plan
from stewart_lm.free_flight import BODY6, Pilot, window_motion
from stewart_lm.geometry import about_point, twist_from_rates
from stewart_lm.manoeuvre import ManoeuvreError, load_manoeuvre, shipped_manoeuvres
from stewart_lm.params import config_dir
from stewart_lm.platform import Platform

PLAT = Platform.configured(aero=config_dir() / "aero" / "generic_transport.yaml", wind_off=True)
CYCLE, N = 0.25e-3, 4  # [s] the servo cycle, and the cycles a balance sample averages (1 kHz)
GOOD = {"kind": "free_flight", "freed": "pitch", "release": [0.05, 0.0], "duration": 2.0}


def test_the_shipped_free_flights_release_inside_the_workspace():
    assert shipped_manoeuvres(free_flight=True) == ["free_flight_pitch", "free_flight_plunge", "free_flight_roll",
                                                    "free_flight_yaw"]
    for name in shipped_manoeuvres(free_flight=True):
        plan = load_flight_plan(name)
        assert not PLAT.workspace_violations(plan.release_pose(PLAT.home)), name
        np.testing.assert_array_equal(plan.centre, PLAT.params.aero.moment_reference)


@pytest.mark.parametrize("change, message", [
    ({"speed": 1}, r"unknown field\(s\) \['speed'\]"),
    ({"freed": "heave"}, "'freed' = 'heave'; allowed: pitch, roll, yaw, plunge"),
    ({"release": [0.05]}, "'release' = \\[0.05\\] must be \\[coordinate, rate\\]"),
    ({"compensation": "yes"}, "'compensation' = 'yes' must be true or false"),
    ({"doublet": [0.1, 0.1, 0.5]}, "'doublet' = \\[0.1, 0.1, 0.5\\] must be"),
    ({"duration": 0}, "'duration' = 0.0 is out of range"), ({"kind": "sine"}, "a free flight has kind free_flight")])
def test_a_bad_free_flight_field_is_named_with_what_is_allowed(change, message):
    with pytest.raises(ManoeuvreError, match=message):
        flight_plan_from_dict({**GOOD, **change}, "plan.yaml")
    assert flight_plan_from_dict(GOOD).release_time == 1.75


def test_a_free_flight_is_no_pose_trajectory():
    with pytest.raises(ManoeuvreError, match="a free flight \\(kind free_flight\\) has no pose trajectory"):
        load_manoeuvre("free_flight_pitch")


def test_the_approach_arrives_at_the_release_rate_without_acceleration():
    """Roll's plan (released level at 10 deg/s): 0 over the trim; the quintic leaves at rest and arrives where the
    settle starts at the release rate with no acceleration (differences of h = 1 us); the settle goes on at that
    rate to the release angle at the release."""
    plan, h = load_flight_plan("free_flight_roll"), 1e-6
    x0, rate = plan.release
    end = plan.trim + plan.approach
    assert plan.before_release(0.2) == 0.0 and plan.before_release(plan.trim + h) == pytest.approx(0.0, abs=1e-15)
    assert plan.before_release(end) == pytest.approx(x0 - rate * plan.settle, abs=1e-12)
    for t in (end - 2 * h, end + 2 * h):
        assert (plan.before_release(t + h) - plan.before_release(t - h)) / (2 * h) == pytest.approx(rate, rel=1e-6)
    accel = (plan.before_release(end - h) - 2 * plan.before_release(end - 2 * h) + plan.before_release(end - 3 * h))
    assert abs(accel / h ** 2) < 1e-3  # rad/s^2 (the quintic's peak: ~0.4)
    assert plan.before_release(plan.release_time) == pytest.approx(x0, abs=1e-15)


def pitching(t: np.ndarray, amplitude: float = 0.05, f: float = 1.2, ripple: float = 0.0):
    """(pose, twist) of a pitch oscillation about the moment reference at times t, plus a 1.5 kHz ripple of
    ``ripple`` rad (motion faster than the poses' 1 kHz)."""
    centre = np.asarray(PLAT.params.aero.moment_reference, float)
    out = []
    for tk in np.atleast_1d(t):
        w1, w2 = 2 * math.pi * f, 2 * math.pi * 1500.0
        theta = -(amplitude * math.sin(w1 * tk) + ripple * math.sin(w2 * tk))
        rate = -(amplitude * w1 * math.cos(w1 * tk) + ripple * w2 * math.cos(w2 * tk))
        pose = about_point(PLAT.home + np.array([0, 0, 0, 0, theta, 0]), centre)
        # the rates of about_point's position: d/dt (c - R(theta) c) by a central difference of 1 ns
        d = 1e-9
        p_plus = about_point(PLAT.home + np.array([0, 0, 0, 0, theta + rate * d, 0]), centre)
        p_minus = about_point(PLAT.home + np.array([0, 0, 0, 0, theta - rate * d, 0]), centre)
        rates = np.concatenate([(p_plus[:3] - p_minus[:3]) / (2 * d), [0.0, rate, 0.0]])
        out.append((pose, twist_from_rates(pose, rates, np.zeros(6))[0]))
    return out


def test_window_motion_is_the_mean_motion_of_the_balance_s_window():
    """The balance averages 4 cycles; the mean of their accelerations is the twists' difference over the window:
    taken from the measured twists it is exact (to round-off), with a 1.5 kHz ripple of 1 urad too (faster than the
    poses: they alias it); from the poses alone (cubic) it is within 0.1 % of the motion without the ripple, and
    off by 40 % of the mean acceleration with it."""
    t_end = 0.4321
    times = t_end - np.array([12, 8, 4, 0]) * CYCLE
    for ripple in (0.0, 1e-6):
        motion = pitching(times, ripple=ripple)
        poses, twists = np.array([m[0] for m in motion]), np.array([m[1] for m in motion])
        pose, twist, twist_dot = window_motion(times, poses, N, CYCLE, twists)
        want = (twists[-1] - twists[-2]) / (N * CYCLE)
        np.testing.assert_allclose(twist_dot, want, rtol=1e-12, atol=1e-9)
        middle = pitching([t_end - 1.5 * CYCLE], ripple=ripple)[0]
        np.testing.assert_allclose(pose, middle[0], atol=1e-9 + 2 * ripple)  # the ripple: aliased by the poses
        np.testing.assert_allclose(twist, middle[1], atol=1e-6 + 10 * ripple * 2 * math.pi * 1500)
        cubic = window_motion(times, poses, N, CYCLE)[2]
        scale = np.abs(want).max()  # ~2.8 rad/s^2 at 1.2 Hz and 0.05 rad
        if ripple == 0.0:
            assert np.abs(cubic - want).max() < 1e-3 * scale, (cubic, want)
        else:
            assert np.abs(cubic - want).max() > 0.25 * scale, (cubic, want)  # measured 0.40


def test_the_pilot_trims_releases_flies_and_brings_the_model_home():
    """Wind off, the model measured at home: the air in each reading (its weight there) is zero, so the trim is zero
    and the released pitch stays at 3 deg; the setpoints go from home to the release and back home; the state comes
    at every step in flight, from the release (to within the sample grid) to its end, and the pilot is finished once
    the capture (held 0.25 s, home in 1 s) is over; a twist lost on the way changes nothing. The lead: 12 ms - 2.5
    cycles + half a sample."""
    plan = load_flight_plan("free_flight_pitch")
    pilot = Pilot(PLAT, plan, CYCLE, N, 0.012)
    assert pilot.lead == pytest.approx(0.012 - 2.5 * CYCLE + 0.5e-3, abs=1e-15)
    a = PLAT.params.aero
    reading = balance_loads(PLAT.home, np.zeros(6), np.zeros(6), np.zeros(6), np.asarray(a.moment_reference, float),
                            a.model_mass, np.asarray(a.model_inertia, float), np.array([0.0, 0.0, -9.81]))
    states, setpoints = [], []
    for k in range(1, 20000):
        t = k * N * CYCLE
        pilot.measured(t, PLAT.home, None if k == 3000 else np.zeros(6))  # a twist lost in flight: four samples
        # from the poses alone, then the twists again
        setpoints.append(pilot.sample(t, reading))
        if pilot.state is not None:
            states.append((t, *pilot.state))
        if pilot.finished:
            break
    assert pilot.finished and pilot.guard.reason == "free flight ended after 5 s; holding 0.25 s, then home"
    states = np.array(states)
    release = 1e-3 + plan.release_time  # the first sample (at 1 ms) starts the plan's time
    assert states[0, 0] == pytest.approx(release + 1e-3, abs=1.5e-3)
    assert states[-1, 0] - states[0, 0] == pytest.approx(plan.duration - 1e-3, abs=1.5e-3)
    np.testing.assert_allclose(states[:, 2], plan.release[0], atol=1e-15)  # the angle, unmoved
    assert np.abs(pilot.trim()).max() < 1e-12
    setpoints = np.array(setpoints)
    np.testing.assert_allclose(setpoints[0], PLAT.home, atol=1e-15)
    np.testing.assert_allclose(setpoints[-1], PLAT.home, atol=1e-12)
    assert BODY6[4] * setpoints[:, 4].max() == pytest.approx(0.0, abs=1e-15)
    assert BODY6[4] * setpoints[:, 4].min() == pytest.approx(plan.release[0], abs=1e-12)
    assert len(setpoints) * 1e-3 == pytest.approx(plan.total, abs=4e-3)  # the end: the first sample past it
