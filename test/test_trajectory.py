"""Setpoint smoother and quaternion conversion (ROS-free parts behind the inverse_kinematics node)."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from stewart_lm.geometry import angles_to_quaternion, quaternion_to_angles, rotation, twist_from_rates
from stewart_lm.trajectory import MotionLimits, SetpointSmoother

DT = 1 / 4000
LIMITS = MotionLimits(velocity=[0.5] * 3 + [1.0] * 3, acceleration=[10.0] * 3 + [20.0] * 3,
                      jerk=[5000.0] * 3 + [10000.0] * 3)


def run(smoother, targets, steps):
    """targets: {step: (pose, velocity or None)}; returns (pose, rate, rate_dot) arrays."""
    out = []
    for k in range(steps):
        if k in targets:
            smoother.set_target(*targets[k])
        out.append(smoother.step())
    return [np.array(a) for a in zip(*out, strict=True)]


def test_jumping_setpoints_stay_within_limits_and_do_not_overshoot():
    rng = np.random.default_rng(3)
    s = SetpointSmoother(np.zeros(6), LIMITS, DT)
    targets = {k: (rng.uniform(-0.05, 0.05, 6), None) for k in range(0, 16000, 1600)}
    x, v, a = run(s, targets, 16000)
    jerk = np.diff(a, axis=0) / DT
    assert np.all(np.abs(v) <= LIMITS.velocity * (1 + 1e-9))
    assert np.all(np.abs(a) <= LIMITS.acceleration * (1 + 1e-9))
    assert np.all(np.abs(jerk) <= LIMITS.jerk * (1 + 1e-6))
    # each target comes after the last was reached (0.4 s apart): the move stays between the two; the discrete
    # braking curve's rounding leaves at most ~10 nm of overshoot, a tenth of an encoder count
    tol = 2e-8
    previous = np.zeros(6)
    for k0 in sorted(targets):
        target = targets[k0][0]
        np.testing.assert_allclose(x[k0 + 1599], target, atol=1e-12)  # reached before the next one
        lo, hi = np.minimum(previous, target) - tol, np.maximum(previous, target) + tol
        assert np.all((x[k0:k0 + 1600] >= lo) & (x[k0:k0 + 1600] <= hi))
        previous = target


def test_reaches_a_step_target_exactly_and_is_consistent():
    s = SetpointSmoother(np.zeros(6), LIMITS, DT)
    goal = np.array([0.1, -0.02, 0.03, 0.2, -0.1, 0.05])
    x, v, a = run(s, {0: (goal, None)}, 4000)
    np.testing.assert_allclose(x[-1], goal, atol=1e-12)
    np.testing.assert_allclose(v[-1], 0.0, atol=1e-12)
    # rates are those of the positions: x_k - x_k-1 = v_k dt, v_k - v_k-1 = mean of a over the period
    np.testing.assert_allclose(np.diff(x, axis=0), v[1:] * DT, atol=1e-15)
    # the 0.1 m move is velocity limited: it takes about d / v_max + v_max / a_max
    t_reach = np.argmax(np.abs(x[:, 0] - goal[0]) < 1e-9) * DT
    assert 0.2 + 0.05 <= t_reach <= 0.2 + 0.05 + 0.01


def test_a_feasible_stream_is_followed_with_its_velocity():
    s = SetpointSmoother(np.zeros(6), LIMITS, DT)
    f, amp = 4.0, 0.005
    targets = {}
    for k in range(0, 8000, 4):  # 1 kHz stream of a 4 Hz sine, velocity from successive setpoints
        t = k * DT
        p = np.array([0, 0, amp * np.sin(2 * np.pi * f * t), 0, 0, 0])
        p_prev = np.array([0, 0, amp * np.sin(2 * np.pi * f * (t - 4 * DT)), 0, 0, 0])
        targets[k] = (p, (p - p_prev) / (4 * DT) if k else None)
    x, _, _ = run(s, targets, 8000)
    t = np.arange(8000) * DT
    err = x[4000:, 2] - amp * np.sin(2 * np.pi * f * t[4000:])
    # the moving average (T_j/2 = a/j = 2 ms) and the 1 kHz sample-and-hold delay it slightly: |err| ~ A w tau
    assert np.abs(err).max() < amp * 2 * np.pi * f * 4e-3
    without = SetpointSmoother(np.zeros(6), LIMITS, DT)
    x0, _, _ = run(without, {k: (p, None) for k, (p, _) in targets.items()}, 8000)
    assert np.abs(x0[4000:, 2] - amp * np.sin(2 * np.pi * f * t[4000:])).max() > 2 * np.abs(err).max()


def test_limits_are_validated():
    with pytest.raises(ValueError, match="jerk"):
        MotionLimits(velocity=1.0, acceleration=1.0, jerk=[1.0, 1.0, 1.0, 1.0, 0.0, 1.0])


@pytest.mark.parametrize("seed", range(5))
def test_quaternion_round_trip_against_scipy(seed):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        angles = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi])
        q = angles_to_quaternion(*angles)
        ref = Rotation.from_euler("ZYX", angles[::-1]).as_quat()  # scipy: (x, y, z, w)
        assert min(np.abs(q - ref).max(), np.abs(q + ref).max()) < 1e-12
        np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), rotation(*angles), atol=1e-12)
        np.testing.assert_allclose(quaternion_to_angles(*q), angles, atol=1e-9)
        np.testing.assert_allclose(quaternion_to_angles(*(3.0 * q)), angles, atol=1e-9)  # normalised


def test_twist_from_rates_matches_finite_differences():
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = np.concatenate([rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.5, 0.5, 3)])
        r, rd = rng.normal(size=6), rng.normal(size=6)
        twist, twist_dot = twist_from_rates(q, r, rd)

        def omega(h, q=q, r=r, rd=rd):
            return twist_from_rates(q + r * h + 0.5 * rd * h * h, r + rd * h, rd)[0][3:]

        h = 1e-6
        np.testing.assert_allclose(twist_dot[3:], (omega(h) - omega(-h)) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(twist[:3], r[:3])


def _previewed(pose_of, lead: float, rate: float = 250.0, seconds: float = 3.0, dt: float = DT):
    """The smoother at period ``dt`` fed by ``SetpointPreview`` with setpoints at ``rate`` Hz published ``lead`` s
    early."""
    from stewart_lm.trajectory import SetpointPreview

    smoother = SetpointSmoother(np.zeros(6), LIMITS, dt)
    preview = SetpointPreview(smoother.path_lead)
    t = np.arange(0.0, seconds, dt)
    out, due = np.empty((t.size, 3, 6)), 0.0
    for k, tk in enumerate(t):
        while due <= tk + lead:
            preview.add(due, pose_of(due))
            due += 1.0 / rate
        ahead = preview.target(tk)
        if ahead is not None:
            smoother.follow(*ahead)
        out[k] = smoother.step()
    return t, out


def test_a_previewed_manoeuvre_comes_out_on_its_own_time_and_amplitude():
    """A 4 deg, 2 Hz pitch sampled at 250 Hz and sent 20 ms early: the reference has the manoeuvre's amplitude
    within 0.015 % and its phase within 1e-4 deg (docs/ros_interface.md, "Preview"; measured -0.0105 % and
    3e-14 deg: the moving average's sinc over T_j = 4 ms, 1 - (omega T_j / 2)^2 / 6 = -0.0105 %)."""
    from stewart_lm.analysis import gain_and_lag

    A, f = math.radians(4.0), 2.0

    def pose_of(t):
        p = np.zeros(6)
        p[4] = A * math.sin(2 * math.pi * f * t)
        return p

    t, out = _previewed(pose_of, 0.02)
    steady = t > 0.5
    want = A * np.sin(2 * math.pi * f * t[steady])
    gain, lag = gain_and_lag(t[steady], want, out[steady, 0, 4], f)
    assert abs(gain - 1.0) < 1.5e-4 and abs(math.degrees(lag)) < 1e-4, (gain, math.degrees(lag))
    rate = 2 * math.pi * f * A * np.cos(2 * math.pi * f * t[steady])
    assert np.abs(out[steady, 1, 4] - rate).max() < 3e-3 * 2 * math.pi * f * A  # the rate too (0.16 % here)


def test_a_previewed_heave_on_a_coarse_bus_cycle_keeps_its_amplitude():
    """A 5 mm, 1 Hz heave sent 50 ms early at 50 Hz, the reference on a 20 ms bus cycle (the rig's): amplitude
    within 1e-4 and phase within 1e-3 deg (measured 2e-15 and 6e-15 deg: the path is read where stage 1 lands;
    read at the smoother's delay and extrapolated, it came out 1 + 2 (omega dt)^2 = 1.0304 of the heave)."""
    from stewart_lm.analysis import gain_and_lag

    def pose_of(t):
        p = np.zeros(6)
        p[2] = 0.005 * math.sin(2 * math.pi * t)
        return p

    t, out = _previewed(pose_of, 0.05, rate=50.0, seconds=5.0, dt=0.02)
    steady = t > 1.0
    gain, lag = gain_and_lag(t[steady], 0.005 * np.sin(2 * math.pi * t[steady]), out[steady, 0, 2], 1.0)
    assert abs(gain - 1.0) < 1e-4 and abs(math.degrees(lag)) < 1e-3, (gain, math.degrees(lag))


def test_a_previewed_step_still_keeps_the_limits():
    """The preview feeds the smoother a target; the smoother's velocity, acceleration and jerk limits stand."""
    def step_of(t):
        p = np.zeros(6)
        p[2] = 0.05 if t >= 0.5 else 0.0  # 50 mm at once
        return p

    t, out = _previewed(step_of, 0.02, seconds=1.5)
    assert np.abs(out[:, 1, 2]).max() <= LIMITS.velocity[2] * (1 + 1e-9)
    assert np.abs(out[:, 2, 2]).max() <= LIMITS.acceleration[2] * (1 + 1e-9)
    jerk = np.diff(out[:, 2, 2]) / DT
    assert np.abs(jerk).max() <= LIMITS.jerk[2] * (1 + 1e-6)
    assert out[-1, 0, 2] == pytest.approx(0.05, abs=1e-9) and out[:, 0, 2].max() <= 0.05 + 1e-9


def test_braking_comes_to_rest_without_turning_back_within_the_limits():
    """Moving at speed towards a far target, brake(): the reference decelerates at most at a_max with the jerk
    limit, never reverses, and rests within a period's travel of the braking point v^2 / (2 a) ahead."""
    smoother = SetpointSmoother(np.zeros(6), LIMITS, DT)
    far = np.array([0.2, -0.2, 0.1, 0.5, -0.5, 0.3])
    pose, rate, acc = run(smoother, {0: (far, None)}, 300)  # 75 ms: up to speed
    x0, v0 = smoother._x.copy(), smoother._v.copy()
    stop = smoother.brake()
    np.testing.assert_allclose(stop, x0 + v0 * np.abs(v0) / (2 * LIMITS.acceleration), atol=np.abs(v0).max() * DT)
    pose, rate, acc = run(smoother, {}, 4000)
    direction = np.sign(v0)
    assert np.all(rate * direction >= -1e-12)  # never turns back
    assert np.all(np.abs(acc) <= LIMITS.acceleration * (1 + 1e-9))
    assert np.all(np.abs(np.diff(acc, axis=0)) / DT <= LIMITS.jerk * (1 + 1e-6))
    np.testing.assert_allclose(rate[-1], 0.0, atol=1e-12)
    assert np.all(np.abs(pose[-1] - stop) <= np.abs(v0) * DT + 1e-12)
