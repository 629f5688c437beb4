"""Free flight's core (``stewart_lm.free_flight``, issue 23): the air taken out of a balance reading, the emulated
aircraft released in the loop with a delay, its latency compensation, and the reduction against the linear model
of the aero file. The loop here is the emulation's own: the model follows the setpoints after a pure delay and
its air loads come from ``aero.air_step`` at the motion it has (no platform in between yet)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stewart_lm.aero import air_from_balance, air_loads, air_record, air_step, balance_loads
from stewart_lm.free_flight import (
    BODY6,
    FREED,
    EnvelopeGuard,
    FreeFlight,
    control_loads,
    doublet,
    free_response,
    freed_inertia,
    linear_modes,
)
from stewart_lm.geometry import about_point, angular_velocity_map, rotation
from stewart_lm.params import config_dir, load_params

AERO = load_params(config_dir() / "platform.yaml", config_dir() / "aero" / "generic_transport.yaml").aero
HOME = np.array([0.0, 0.0, 0.45, 0.0, 0.0, 0.0])
CENTRE = np.asarray(AERO.moment_reference, float)
G = np.array([0.0, 0.0, -9.81])
DT = 1e-3  # [s] the balance's sample period


def fly(freed: str, x0: float, xd0: float, seconds: float, delay: int = 0, lead: float = 0.0, control=None):
    """The emulated aircraft released at x0 [rad] / xd0 [rad/s]; the model follows its setpoints ``delay`` samples
    late; the air at the motion it has; ``control``: t -> added body loads. Returns (t, the model's freed
    coordinate)."""
    air = air_record(AERO)
    flight = FreeFlight(freed, freed_inertia(AERO, freed), [x0], [xd0], trim=air_loads(HOME, np.zeros(6), 0.0, air),
                        lead=lead)
    idx = list(FREED[freed])
    history = [(flight.predicted(), flight.predicted_rates())] * (delay + 1)
    alpha, out = math.nan, []
    for k in range(int(round(seconds / DT))):
        x, xd = history[-1 - delay]
        d, r = np.zeros(6), np.zeros(6)
        d[idx], r[idx] = x, xd
        pose = about_point(HOME + BODY6 * d, CENTRE)
        w = angular_velocity_map(pose[3], pose[4], pose[5]) @ (BODY6 * r)[3:]
        twist = np.concatenate([(BODY6 * r)[:3] - np.cross(w, rotation(pose[3], pose[4], pose[5]) @ CENTRE), w])
        _, loads, alpha = air_step(pose, twist, alpha, DT, air)  # (the rotations about CENTRE)
        out.append(x[0])
        flight.step(loads, DT, None if control is None else control(k * DT))
        history.append((flight.predicted(), flight.predicted_rates()))
    return np.arange(len(out)) * DT, np.array(out)


RELEASES = {"pitch": (math.radians(3.0), 0.0, "oscillation"), "yaw": (math.radians(3.0), 0.0, "oscillation"),
            "roll": (0.0, math.radians(10.0), "subsidence"), "plunge": (0.0, 0.05, "subsidence")}


def test_the_air_is_the_balance_reading_less_the_model_s_weight_and_inertia():
    """``air_from_balance`` inverts ``aero.balance_loads`` on random motions (to 1e-12 of the loads)."""
    rng = np.random.default_rng(3)
    ref, mass, inertia = CENTRE, AERO.model_mass, np.asarray(AERO.model_inertia)
    for _ in range(20):
        pose = HOME + rng.uniform(-0.1, 0.1, 6)
        twist, twist_dot, air = rng.normal(0, 1, 6), rng.normal(0, 20, 6), rng.normal(0, 30, 6)
        reading = balance_loads(pose, twist, twist_dot, air, ref, mass, inertia, G)
        np.testing.assert_allclose(air_from_balance(reading, pose, twist, twist_dot, ref, mass, inertia, G), air,
                                   atol=1e-12 * np.abs(reading).max())


def test_a_wind_off_free_flight_stays_where_it_was_released():
    """Wind off, the model held at 3 deg of pitch: the balance reads its weight (78.5 N) and nothing else; the air
    taken out of it is zero to round-off, and 5 s of free flight leave the pitch where it was released."""
    pose = about_point(HOME + BODY6 * np.array([0, 0, 0, 0, math.radians(3.0), 0]), CENTRE)
    reading = balance_loads(pose, np.zeros(6), np.zeros(6), np.zeros(6), CENTRE, AERO.model_mass,
                            np.asarray(AERO.model_inertia), G)
    assert np.linalg.norm(reading[:3]) == pytest.approx(AERO.model_mass * 9.81, rel=1e-12)
    air = air_from_balance(reading, pose, np.zeros(6), np.zeros(6), CENTRE, AERO.model_mass,
                           np.asarray(AERO.model_inertia), G)
    assert np.abs(air).max() < 1e-12
    flight = FreeFlight("pitch", freed_inertia(AERO, "pitch"), [math.radians(3.0)], [0.0])
    for _ in range(5000):
        flight.step(air, DT)
    assert abs(math.degrees(flight.x[0]) - 3.0) < 1e-9


def test_the_linear_model_of_the_shipped_aircraft():
    """By hand from config/aero/generic_transport.yaml: q S = 0.5 1.225 40^2 0.2 = 196 N; pitch: M_alpha = 196 0.2
    (-0.43), M_q + M_alpha_dot = 196 0.2 (0.2 / 80) (-10.74), I_yy 0.3; roll: L_p = 196 1 (1 / 80) (-0.344), I_xx
    0.5; yaw: N_beta = 196 0.164, N_r = 196 (1 / 80) (-0.193), I_zz 0.8; plunge: Z_w = 196 (-5.16) / 40, m 8."""
    k, c = 196 * 0.2 * 0.43, 196 * 0.2 * 0.0025 * 10.74
    pitch = linear_modes(AERO, "pitch", freed_inertia(AERO, "pitch"))
    assert pitch["frequency_hz"] == pytest.approx(math.sqrt(k / 0.3) / (2 * math.pi), rel=1e-12)
    assert pitch["damping_ratio"] == pytest.approx(c / (2 * math.sqrt(k * 0.3)), rel=1e-12)
    assert linear_modes(AERO, "roll", freed_inertia(AERO, "roll"))["time_constant_s"] == pytest.approx(
        0.5 / (196 * 0.0125 * 0.344), rel=1e-12)
    assert linear_modes(AERO, "plunge", freed_inertia(AERO, "plunge"))["time_constant_s"] == pytest.approx(
        8.0 / (196 * 5.16 / 40), rel=1e-12)
    k, c = 196 * 0.164, 196 * 0.0125 * 0.193
    yaw = linear_modes(AERO, "yaw", freed_inertia(AERO, "yaw"))
    assert yaw["frequency_hz"] == pytest.approx(math.sqrt(k / 0.8) / (2 * math.pi), rel=1e-12)
    assert yaw["damping_ratio"] == pytest.approx(c / (2 * math.sqrt(k * 0.8)), rel=1e-12)


def test_free_response_identifies_a_known_response():
    t = np.arange(0.0, 5.0, DT)
    wn, zeta = 2 * math.pi * 1.3, 0.2
    y = 0.01 + 0.05 * np.exp(-zeta * wn * t) * np.sin(wn * math.sqrt(1 - zeta ** 2) * t + 1.0)
    got = free_response(t, y + 1e-6 * np.random.default_rng(0).standard_normal(t.size))
    assert got["frequency_hz"] == pytest.approx(1.3, rel=1e-4) and got["damping_ratio"] == pytest.approx(0.2, rel=1e-3)
    got = free_response(t, 0.3 - 0.2 * np.exp(-t / 0.6), "subsidence")
    assert got["time_constant_s"] == pytest.approx(0.6, rel=1e-9)


@pytest.mark.parametrize("freed", FREED)
def test_a_release_without_delay_is_the_linear_model(freed):
    """Released (pitch and yaw at 3 deg, roll at 10 deg/s, plunge at 5 cm/s) with the loads held over each 1 ms
    sample, compensated by a lead of half the sample: the identified response is the linear model's within 0.5 %
    (measured <= 0.03 %; without the half-sample lead the yaw's damping came out 3.4 % low, the held stiffness'
    negative damping)."""
    x0, xd0, kind = RELEASES[freed]
    got = free_response(*fly(freed, x0, xd0, 5.0, lead=0.5 * DT), kind)
    want = linear_modes(AERO, freed, freed_inertia(AERO, freed))
    for key in want:
        assert got[key] == pytest.approx(want[key], rel=5e-3), (key, got, want)


@pytest.mark.parametrize("freed, bound", [("pitch", 0.02), ("yaw", 0.03), ("roll", 0.03)])
def test_a_10_ms_loop_delay_and_its_compensation(freed, bound):
    """A loop 10 samples late (10 ms: the balance's averaging, the smoother and the servo): uncompensated the
    delay takes damping (pitch's damping ratio 15.6 % low, yaw's 71 %, roll's time constant 1.7 % short);
    predicted over the delay plus the half sample, the identified response is the linear model's within the
    issue's 2 % (pitch) and 3 % (roll, yaw); measured <= 0.44 %."""
    x0, xd0, kind = RELEASES[freed]
    want = linear_modes(AERO, freed, freed_inertia(AERO, freed))
    late = free_response(*fly(freed, x0, xd0, 5.0, delay=10), kind)
    key = "time_constant_s" if kind == "subsidence" else "damping_ratio"
    assert late[key] / want[key] - 1 < {"pitch": -0.10, "yaw": -0.5, "roll": -0.01}[freed], late
    got = free_response(*fly(freed, x0, xd0, 5.0, delay=10, lead=10.5 * DT), kind)
    for k in want:
        assert got[k] == pytest.approx(want[k], rel=bound), (k, got, want)


def test_an_elevator_doublet_excites_the_short_period():
    """From trim, an elevator doublet (Cm +-0.005, 0.1 s each way, as an added moment q S c Cm): after it the free
    response is the short period of the linear model (frequency within 0.5 %, damping within 2 %; lead half a
    sample); the doublet's peak pitch is of the size its impulse gives (between 0.1 and 1 deg)."""
    t, theta = fly("pitch", 0.0, 0.0, 5.0, lead=0.5 * DT,
                   control=lambda t: control_loads(AERO, "pitch", doublet(t, 0.1, 0.1, 0.005)))
    assert 0.1 < math.degrees(np.abs(theta).max()) < 1.0
    after = t >= 0.3
    got = free_response(t[after], theta[after])
    want = linear_modes(AERO, "pitch", freed_inertia(AERO, "pitch"))
    assert got["frequency_hz"] == pytest.approx(want["frequency_hz"], rel=5e-3)
    assert got["damping_ratio"] == pytest.approx(want["damping_ratio"], rel=0.02)
    assert doublet(0.15, 0.1, 0.1, 0.005) == 0.005 and doublet(0.25, 0.1, 0.1, 0.005) == -0.005
    assert doublet(0.31, 0.1, 0.1, 0.005) == 0.0 and doublet(0.09, 0.1, 0.1, 0.005) == 0.0


def test_a_release_that_would_leave_the_envelope_is_captured_held_and_brought_home():
    """A roll release at 0.9 rad/s would bank the model past what the platform may hold (the subsidence ends near
    0.53 rad): the guard captures it at the first setpoint the workspace check refuses (at 1.389 s, 0.482 rad: a
    motor would need more than i_continuous there), says why, holds the last accepted pose for 0.5 s and brings it
    home in 2 s; every setpoint it passes is inside the workspace and the motion limits, and the last is home."""
    from stewart_lm.platform import Platform

    plat = Platform.default()
    air = air_record(AERO)
    flight = FreeFlight("roll", freed_inertia(AERO, "roll"), [0.0], [0.9], trim=air_loads(HOME, np.zeros(6), 0.0, air))
    guard = EnvelopeGuard(plat, DT)
    alpha, out = math.nan, []
    for k in range(4500):
        t = k * DT
        pose = guard.pose_at(t, flight.setpoint(plat.home, CENTRE))
        out.append(pose)
        if not guard.captured:
            w = np.array([flight.xd[0], 0.0, 0.0])
            twist = np.concatenate([-np.cross(w, rotation(pose[3], pose[4], pose[5]) @ CENTRE), w])
            _, loads, alpha = air_step(pose, twist, alpha, DT, air)
            flight.step(loads, DT)
    assert guard.captured, "never captured"
    assert guard.reason.startswith("free flight captured at t = 1.389 s") and "i_continuous" in guard.reason
    assert guard.reason.endswith("holding 0.5 s, then home")
    k0 = int(round(guard.captured_at / DT))
    out = np.array(out)
    assert 0.3 < out[k0 - 1, 3] < 0.53  # banked as far as the envelope allows
    np.testing.assert_array_equal(out[k0:k0 + 500], np.tile(out[k0 - 1], (500, 1)))  # held
    np.testing.assert_allclose(out[-1], plat.home, atol=1e-12)  # home
    for pose in out[::25]:
        assert not plat.workspace_violations(pose), pose
    speed = np.abs(np.diff(out, axis=0)).max(axis=0) / DT
    assert np.all(speed <= np.array(plat.params.motion.velocity)), speed


def test_freed_sets_and_mass_properties_are_checked():
    with pytest.raises(ValueError, match="freed 'heave'; allowed pitch, roll, yaw, plunge"):
        freed_inertia(AERO, "heave")
    with pytest.raises(ValueError, match="model_inertia"):
        freed_inertia(load_params(config_dir() / "platform.yaml").aero, "pitch")
    assert freed_inertia(AERO, "pitch", scale=2.0)[0] == pytest.approx(0.6)
