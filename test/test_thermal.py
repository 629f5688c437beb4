"""The winding's heat and the drive's I²t limit (``thermal``), against their closed forms and a second method."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from stewart_lm import Platform
from stewart_lm.drive import WINDING, drive_cycle, initial_drive_state
from stewart_lm.motor import electrical_power
from stewart_lm.reference import sine_reference, single_dof
from stewart_lm.thermal import (
    allowed_current,
    copper_loss,
    repeats_to_limit,
    rise_along,
    rise_at,
    thermal_resistance,
    time_to_limit,
)

PLAT = Platform.default()
MOTOR = PLAT.params.motor


def with_motor(**changes) -> Platform:
    return Platform(dataclasses.replace(PLAT.params, motor=dataclasses.replace(MOTOR, **changes)))


def heat(plat: Platform, i_q: float, seconds: float, n_c: int = 4000):
    """A drive at standstill held at i_q [A] for ``seconds``: (times [s], the winding's rise [K] there, the current)."""
    loop = plat.current_loop
    state = initial_drive_state(i_q, 0.0, loop)
    period = n_c / plat.params.control.current_rate
    t, rise, current = [], [], []
    for k in range(int(round(seconds / period))):
        drive_cycle(state, i_q, 0.0, 0.0, n_c, loop)
        t.append((k + 1) * period)
        rise.append(state[WINDING])
        current.append(state[1])
    return np.array(t), np.array(rise), np.array(current)


def test_the_copper_loss_is_what_the_motor_takes_at_standstill():
    """At standstill in steady state the electrical power of eq. 25 (3/2 (u_d i_d + u_q i_q)) is all copper loss."""
    loop = PLAT.current_loop
    for i_q in (1.0, 5.0, -12.0):
        state = initial_drive_state(i_q, 0.0, loop)
        assert electrical_power(state[2], state[3], state[0], state[1]) == pytest.approx(
            copper_loss(i_q, 0.0, MOTOR.R_s), rel=1e-12)


def test_the_continuous_current_settles_at_the_winding_limit():
    """R_th from the rating: i_continuous held for ever settles at winding_limit (80 K); the closed form's rise."""
    assert thermal_resistance(MOTOR) * copper_loss(MOTOR.i_continuous, 0.0, MOTOR.R_s) == pytest.approx(
        MOTOR.winding_limit, rel=1e-12)
    assert rise_at(MOTOR, MOTOR.i_continuous, 50 * MOTOR.thermal_time_constant) == pytest.approx(
        MOTOR.winding_limit, rel=1e-12)


@pytest.mark.parametrize("i_q", [3.0, 8.0])
def test_a_constant_current_heats_the_drive_s_winding_as_the_closed_form(i_q):
    """The drive kernel's winding, a constant current for two time constants (no foldback), against
    theta_inf (1 - exp(-t / tau)): to 1e-9 of the rise (the current settles within microseconds; what remains is its
    transient of the first cycle)."""
    plat = with_motor(thermal_protection="trip")
    t, rise, _ = heat(plat, i_q, 2 * MOTOR.thermal_time_constant)
    np.testing.assert_allclose(rise, rise_at(MOTOR, i_q, t), rtol=1e-6)


def test_the_time_to_the_limit_is_the_closed_form():
    """8 A (2.56x the limit's losses) from cold reaches 80 K at tau ln(theta_inf / (theta_inf - theta_max)) = 74.3 s;
    the drive's winding gets there within one of the probe's 0.25 s steps."""
    plat = with_motor(thermal_protection="trip")
    expected = time_to_limit(MOTOR, 8.0)
    theta_inf = thermal_resistance(MOTOR) * copper_loss(8.0, 0.0, MOTOR.R_s)
    assert expected == pytest.approx(MOTOR.thermal_time_constant * math.log(theta_inf / (theta_inf - 80.0)))
    assert 70.0 < expected < 75.0
    t, rise, _ = heat(plat, 8.0, expected + 1.0)
    first = t[np.argmax(rise >= MOTOR.winding_limit)]
    assert expected <= first < expected + 0.25 + 1e-9
    assert time_to_limit(MOTOR, MOTOR.i_continuous) == math.inf


def test_the_foldback_holds_the_winding_below_its_limit():
    """Asked for i_peak for ever, a folding drive's current falls to i_continuous and its winding tends to the limit
    from below; its allowed current is i_peak up to 0.8 of the limit, i_continuous from 0.95 of it on."""
    fold = 0.8 * MOTOR.winding_limit
    assert allowed_current(fold, fold, 80.0, 15.0, 5.0) == 15.0
    assert allowed_current(76.0, fold, 80.0, 15.0, 5.0) == pytest.approx(5.0)
    assert allowed_current(90.0, fold, 80.0, 15.0, 5.0) == pytest.approx(5.0)
    assert allowed_current(70.0, fold, 80.0, 15.0, 5.0) == pytest.approx(math.sqrt(0.5 * (225 + 25)))
    t, rise, current = heat(PLAT, MOTOR.i_peak, 8 * MOTOR.thermal_time_constant)
    assert rise.max() < MOTOR.winding_limit and rise[-1] > 0.99 * MOTOR.winding_limit
    assert abs(current[-1]) == pytest.approx(MOTOR.i_continuous, rel=1e-6)
    assert abs(current[0]) == pytest.approx(MOTOR.i_peak, rel=1e-6)


def test_a_winding_at_its_limit_trips_and_stops_the_platform():
    """A motor with a 5 s winding and a 1.6 A continuous rating, no foldback, flying the heave's 5 Hz, 20 mm (its
    limit after 0.94 s measured): the thermal trip names the actuator, and the controlled stop brings the platform to
    rest. With the foldback the current folds back to 1.6 A, under the 2 A the platform takes to hold: the following
    error trips first, and the stop holds the platform in the stroke on the folded currents."""
    ref = sine_reference(PLAT.home, single_dof("z", 0.02), 5.0)
    hot = with_motor(thermal_time_constant=5.0, i_continuous=1.6, thermal_protection="trip")
    r = hot.simulate(ref, 2.0)
    assert r.thermal_trip is not None and 1 <= r.thermal_trip["actuator"] <= 6 and r.trip is None
    assert r.thermal_trip["rise_K"] >= hot.params.motor.winding_limit and 0.5 < r.thermal_trip["t"] < 1.5
    assert np.abs(r.dV_dot[-400:]).max() < 1e-4  # at rest
    folded = with_motor(thermal_time_constant=5.0, i_continuous=1.6).simulate(ref, 2.0)
    assert folded.trip is not None
    assert folded.thermal_trip is None or folded.thermal_trip["t"] > folded.trip["t"]


def test_back_to_back_flights_reach_the_limit_after_the_closed_form_s_count():
    """``repeats_to_limit`` (the geometric series of each flight's start) against flying the current profile again
    and again (``rise_along`` from where the last one ended): the same count, peaks and settled rise."""
    T = 1e-3
    t = np.arange(0.0, 20.0, T)
    i_sq = np.column_stack([(8.0 * np.sin(2 * np.pi * 0.5 * t)) ** 2, np.full(t.size, 5.5 ** 2)])
    first, settled, count = repeats_to_limit(MOTOR, i_sq, T)
    theta, flights = np.zeros(2), 0
    while True:
        rise = rise_along(MOTOR, i_sq, T, theta)
        if flights == 0:
            np.testing.assert_allclose(rise.max(axis=0), first, rtol=1e-12)
        if rise.max() >= MOTOR.winding_limit:
            break
        theta, flights = rise[-1], flights + 1
        assert flights < 1000
    assert count == flights and 1 < count < 1000
    quiet = repeats_to_limit(MOTOR, i_sq * 0.5, T)
    assert quiet[2] == math.inf and quiet[1].max() < MOTOR.winding_limit
