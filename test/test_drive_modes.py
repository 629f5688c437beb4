"""The cascade split between controller and drives (``control.drive_mode``: cst, csv, csp) at an exchange rate apart
from the servo rate, in the core: the drives' extrapolation between bus cycles, the tuning of each loop where it
runs, the speed from the measured period, tracking and frequency response of every mode, the trip."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stewart_lm import Platform
from stewart_lm.analysis import gain_and_lag
from stewart_lm.control import servo_step
from stewart_lm.drive_modes import drive_loops, extrapolate, hold_after, mode_index
from stewart_lm.frequency import SMALL_AMPLITUDES, linear_response, sweep_response
from stewart_lm.jit import fields
from stewart_lm.params import ParameterError, params_from_dict

PLAT = Platform.default()


def configured(mode: str, rate: float, **control) -> Platform:
    return PLAT.with_control(drive_mode=mode, exchange_rate=rate, **control)


@pytest.mark.parametrize("m, delay, late", [(4, 1, 1.0), (4, 0, 1.0), (8, 1, 1.0), (1, 1, 1.0), (4, 1, 1.7)])
def test_the_extrapolation_between_bus_cycles_is_exact_for_a_quadratic_path(m, delay, late):
    """A path x = c0 + c1 t + c2 t^2 sampled every T_b (the newest sample ``late`` times that after the one before,
    as on the wall clock), its velocity offsets the backward differences, a force linear in time: at every servo
    instant of the bus cycle the drive's position is the path's, its velocity feed-forward the path's backward
    difference over T_s, its force the force due ``lead`` later."""
    T_s = 2.5e-4
    T_b = m * T_s
    h1, h2 = late * T_b, T_b
    c0, c1, c2, p0, p1, lead = 0.012, -0.31, 4.7, 180.0, -950.0, 3.1e-4

    def x(t):
        return c0 + c1 * t + c2 * t * t

    t_n = 0.137
    v, v_1 = (x(t_n) - x(t_n - h1)) / h1, (x(t_n - h1) - x(t_n - h1 - h2)) / h2
    F, F_1 = p0 + p1 * t_n, p0 + p1 * (t_n - h1)
    for i in range(m):
        tau = (delay * m + i) * T_s
        x_t, v_t, F_t = extrapolate(x(t_n), x(t_n - h1), x(t_n - h1 - h2), v, v_1, F, F_1, tau, h1, h2, T_s, lead)
        t = t_n + tau
        assert x_t == pytest.approx(x(t), rel=0, abs=1e-15)
        assert v_t == pytest.approx((x(t) - x(t - T_s)) / T_s, rel=1e-12)
        assert F_t == pytest.approx(p0 + p1 * (t + lead), rel=1e-12)


def test_each_mode_tunes_its_loops_where_they_run():
    """The one tuning rule with each loop's own period and delay (``control.loop_periods``): cst at a 1 kHz bus
    closes speed there behind the command delay; csv and csp close speed in the drive at 4 kHz without it; csv's
    position loop sees the bus's hold and delay on top of the speed loop's lag (closed forms)."""
    m0, a, k = PLAT.gains.tuning_mass, 2.0, 2.0  # speed_so_a, position_bandwidth_factor of the shipped config
    T_si, T_s, T_b = PLAT.gains.T_sigma_i, 2.5e-4, 1e-3
    cst, csv, csp = (configured(mode, 1000.0).gains for mode in ("cst", "csv", "csp"))
    assert cst.kp_v == pytest.approx(m0 / (a * (2 * T_si + 2 * T_b)), rel=1e-12)
    assert csv.kp_v == csp.kp_v == pytest.approx(m0 / (a * (2 * T_si + T_s)), rel=1e-12)
    T_ev = a * a * (2 * T_si + T_s)
    assert csp.kp_x == pytest.approx(1 / (k * T_ev), rel=1e-12)
    assert csv.kp_x == pytest.approx(1 / (k * (T_ev + 1.5 * T_b)), rel=1e-12)
    assert cst.kp_x == pytest.approx(1 / (k * a * a * (2 * T_si + 2 * T_b)), rel=1e-12)
    assert configured("cst", 4000.0).gains == PLAT.gains  # the shipped cascade: cst every servo cycle


def test_a_late_cycle_reads_as_the_speed_it_is():
    """The speed from the measured period: a carriage on its reference at 5 mm/s read 2 T_s after the reading
    before (a late cycle) gives no speed error, so the force is the feed-forward; over the nominal T_s it would
    read 10 mm/s and brake with (kp_v + ki_v T_s) x 5 mm/s (~120 N)."""
    g, T_s, v = PLAT.gains, PLAT.gains.T_s, 0.005
    x_prev = PLAT.inverse_kinematics(PLAT.home)
    x = x_prev + v * 2 * T_s
    F_ff = np.full(6, 120.0)
    for dt, braking in ((2 * T_s, 0.0), (T_s, (g.kp_v + g.ki_v * T_s) * v)):
        iq, _ = servo_step(x, x_prev, dt, x, np.full(6, v), F_ff, np.zeros(6), np.zeros(6), PLAT.servo,
                           PLAT.gains.tuning_mass * np.eye(6))
        np.testing.assert_allclose(iq * PLAT.params.motor.K_F, F_ff - braking, rtol=1e-9)


PITCH = np.radians(4.0)  # the shipped pitch oscillation's amplitude, at 2 Hz


def pitch_response(plat: Platform) -> tuple[float, float]:
    def reference(t):
        return PLAT.home + np.outer(np.sin(2 * np.pi * 2.0 * np.atleast_1d(t)), [0, 0, 0, 0, PITCH, 0])

    r = plat.simulate(reference, 1.5)
    keep = r.t >= 0.5
    return gain_and_lag(r.t[keep], r.pose_ref[keep, 4], r.pose[keep, 4], 2.0)


@pytest.mark.parametrize("mode, rate", [("csp", 1000.0), ("csv", 1000.0), ("csp", 500.0), ("cst", 1000.0)])
def test_every_mode_tracks_the_pitch_oscillation_as_cst_every_servo_cycle_does(mode, rate):
    """4 deg at 2 Hz with full feed-forward: gain and phase within 0.1 % and 0.1 deg of the shipped cst at 4 kHz
    (measured: csp at 1 kHz 6e-6 and 0.0004 deg, csv 1.5e-5 and 0.0008 deg, csp at 500 Hz 2.5e-5 and 0.003
    deg; the extrapolation's error grows with (w T_b)^3)."""
    gain_0, lag_0 = pitch_response(PLAT)
    gain, lag = pitch_response(configured(mode, rate))
    assert abs(gain / gain_0 - 1) < 1e-3
    assert abs(np.degrees(lag - lag_0)) < 0.1


@pytest.mark.parametrize("mode, rate", [("csp", 1000.0), ("csv", 1000.0), ("cst", 1000.0), ("csp", 500.0)])
def test_the_linear_model_of_each_mode_matches_its_sweep(mode, rate):
    """The linearised loop of each mode (``frequency.linear_response``, the drives' extrapolation as its mean over
    a bus cycle: ``extrapolation_response``) against small sines of the full model at a hundredth and a 33rd of
    the exchange rate, without and with full feed-forward: within 2 % and 1 deg (measured worst: 1.6 % and 0.8
    deg, csv at 1 kHz without feed-forward at 30 Hz; the linear model takes the discrete current loop as
    1 / (1 + 2 T_sigma s)). Faster, the yaw sine of the sweep (0.5 mrad, a few um of carriage) meets the
    encoder's 0.1 um grid."""
    plat = configured(mode, rate)
    freqs = np.array([10.0, 30.0]) * rate / 1000.0
    for ff in ("none", "full"):
        lin = linear_response(plat, freqs, ff)
        sweep = sweep_response(plat, freqs, SMALL_AMPLITUDES, ff, periods=16.0)
        np.testing.assert_allclose(np.abs(sweep), np.abs(lin), rtol=2e-2)
        np.testing.assert_allclose(np.degrees(np.angle(sweep / lin)), 0.0, atol=1.0)


@pytest.mark.parametrize("mode", ["csp", "csv"])
def test_a_saturated_actuator_trips_and_stops_the_platform_in_every_mode(mode):
    """Drives of 2 A peak asked for a 10 mm, 8 Hz heave, the loops in the drives at a 1 kHz bus: the controller's
    supervision on the drives' states (at the bus rate) trips, and the platform comes to rest within the stroke
    near where it was, and holds."""
    weak = configured(mode, 1000.0)
    motor = dataclasses.replace(weak.params.motor, i_peak=2.0, i_continuous=1.0)
    weak = Platform(dataclasses.replace(weak.params, motor=motor))

    def heave(t):
        return PLAT.home + np.outer(np.sin(2 * np.pi * 8 * np.atleast_1d(t)), [0, 0, 0.01, 0, 0, 0])

    r = weak.simulate(heave, 0.6)
    assert r.trip is not None and abs(r.trip["error_m"]) > weak.params.control.following_error_limit
    k_trip = int(round(r.trip["t"] * weak.params.control.servo_rate))
    assert k_trip % 4 == 0  # found on a bus cycle
    speed = np.abs(np.diff(r.dV, axis=0)) * weak.params.control.servo_rate
    assert speed[-100:].max() < 1e-3 and np.ptp(r.dV[-100:], axis=0).max() < 1e-6  # at rest, holding
    lo, hi = weak.geometry.stroke
    assert np.all((r.dV >= lo) & (r.dV <= hi))
    assert np.abs(r.dV[-1] - r.dV[k_trip]).max() < 0.01


@pytest.mark.parametrize("control, names", [
    ({"exchange_rate": 3000.0}, ["'control.servo_rate' / 'control.exchange_rate' = 1.333", "whole number"]),
    ({"exchange_rate": 8000.0}, ["'control.exchange_rate' = 8000.0", "allowed [10.0, 4000.0]"]),
    ({"drive_mode": "cyclic"}, ["'control.drive_mode' = 'cyclic'", "allowed cst, csv, csp"]),
    ({"drive_mode": "csp", "current_loop": "controller"}, ["'control.current_loop' = 'controller' needs"]),
])
def test_drive_mode_and_exchange_rate_are_checked(control, names):
    with pytest.raises(ParameterError) as info:
        params_from_dict({"control": control})
    for name in names:
        assert name in str(info.value)


@pytest.mark.parametrize("mode", ["csp", "csv", "cst"])
def test_late_or_lost_commands_are_extrapolated_for_one_bus_cycle_then_held(mode):
    """A drive whose newest command (a path at 0.1 m/s, a 1 kHz bus) is late: up to ``hold_after`` (the command
    delay and EXTRAPOLATION_LIMIT = 2 bus cycles after its sample: one lost cycle bridged) its setpoint moves on
    along the extrapolation; from there it is held (csp: the position reached with no velocity offset; csv: speed
    command zero), the same however late; cst holds its force throughout."""
    plat = configured(mode, 1000.0)
    s = fields(plat.servo)
    T_b, T_s = 1e-3, s.T_s
    tau_hold = hold_after(1, T_b)
    assert tau_hold == pytest.approx(3 * T_b)
    t0, speed = 0.02, 0.1
    x0 = plat.inverse_kinematics(plat.home)[0]  # carriage 1 at home
    x = [x0 + speed * (t0 - age * T_b) for age in range(3)]
    row0 = {"csp": x, "csv": [0.05] * 3, "cst": [210.0, 205.0, 200.0]}[mode]
    history = np.zeros((3, 4, 1))
    for age in range(3):
        history[age, :, 0] = (row0[age], speed, 200.0 - age, plat.gains.tuning_mass)
    x_meas = np.array([x[0] + speed * tau_hold])  # where the path has gone by then
    x_prev = x_meas - speed * T_s

    def iq(tau):
        I_x, I_v = np.zeros(1), np.zeros(1)  # the same integrals for every probe
        return drive_loops(mode_index(mode), x_meas, x_prev, T_s, tau, history, T_b, T_b, I_x, I_v, plat.servo,
                           plat.drive_lead, tau_hold)[0][0]

    moving, held, later = iq(tau_hold - T_s), iq(tau_hold + T_s), iq(tau_hold + 20 * T_b)
    assert held == later
    if mode == "cst":
        assert moving == held == pytest.approx(210.0 / s.K_F, rel=1e-15)
        return
    assert abs(moving - held) > 1e-3  # still extrapolating before, held after
    if mode == "csp":  # held: the position and force offset at tau_hold, no velocity offset
        x_t, _, F_t = extrapolate(x[0], x[1], x[2], speed, speed, 200.0, 199.0, tau_hold, T_b, T_b, T_s,
                                  plat.drive_lead)
        want, _ = servo_step(x_meas, x_prev, T_s, np.array([x_t]), np.zeros(1), np.array([F_t]), np.zeros(1),
                             np.zeros(1), plat.servo, np.array([[plat.gains.tuning_mass]]))
        assert held == pytest.approx(want[0], rel=1e-12)
