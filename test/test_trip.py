"""The following-error trip and the controlled stop in the core's closed loop (the controller node runs the
same kernels: supervision.supervise)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stewart_lm import Platform
from stewart_lm.manoeuvre import load_manoeuvre, shipped_manoeuvres
from stewart_lm.supervision import following_error_guard, stop_reference

PLAT = Platform.default()
CTRL = PLAT.params.control


def test_the_guard_counts_consecutive_cycles_and_names_the_worst():
    over = np.zeros(6, np.int64)
    err = np.array([0.0, 6e-4, -7e-4, 1e-4, 0.0, 0.0])
    assert [following_error_guard(err, over, 5e-4, 3) for _ in range(3)] == [-1, -1, 2]  # the largest of two
    assert following_error_guard(np.zeros(6), over, 5e-4, 3) == -1 and not over.any()  # a good cycle resets


def test_the_stop_reference_decelerates_every_actuator_together_to_rest_within_the_stroke():
    x0, v0 = np.full(6, -0.5), np.array([0.2, -0.1, 0.0, 0.05, -0.2, 0.1])
    T = 0.2 / 5.0  # max |v0| / decel
    x_T, v_T = stop_reference(x0, v0, 5.0, T, -0.7, -0.03)
    np.testing.assert_allclose(v_T, 0.0, atol=1e-15)
    np.testing.assert_allclose(x_T, x0 + v0 * T / 2)  # v falls linearly: half of v0 T
    x_h, v_h = stop_reference(x0, v0, 5.0, T / 2, -0.7, -0.03)
    np.testing.assert_allclose(v_h, v0 / 2)  # the same fraction for all: the path is kept
    assert np.all(stop_reference(x0, v0, 5.0, 10.0, -0.7, -0.03)[0] == x_T)  # then holds
    x_clamped, _ = stop_reference(np.full(6, -0.0301), np.full(6, 0.2), 5.0, T, -0.7, -0.03)
    assert np.all(x_clamped <= -0.03)


def test_no_shipped_manoeuvre_trips():
    """The default limit (0.5 mm for 5 ms) is more than 150x the largest following error of the shipped
    manoeuvres, 2.8 um in the chirp sweep (docs/ros_interface.md, "the following-error trip"; measured 2.758 um,
    the others <= 0.1 um), every manoeuvre flown whole."""
    worst = {}
    for name in shipped_manoeuvres():
        man = load_manoeuvre(name)
        result = PLAT.simulate(man.reference(PLAT.home), man.duration)
        assert result.trip is None, (name, result.trip)
        worst[name] = float(np.abs(result.actuator_error).max())
    largest = max(worst, key=worst.get)
    assert largest == "chirp_sweep" and f"{worst[largest] * 1e6:.1f}" == "2.8", worst
    assert CTRL.following_error_limit > 150 * worst[largest]


def test_a_saturated_actuator_trips_stops_the_platform_and_holds():
    """Drives of 2 A peak (a mis-sized or mis-configured motor) asked for a 10 mm, 8 Hz heave: the error grows
    past 0.5 mm, the trip follows 5 ms later, all six actuators decelerate from where they are to rest within
    the stroke, and hold."""
    motor = dataclasses.replace(PLAT.params.motor, i_peak=2.0, i_continuous=1.0)
    weak = Platform(dataclasses.replace(PLAT.params, motor=motor))

    def heave(t):
        return PLAT.home + np.outer(np.sin(2 * np.pi * 8 * np.atleast_1d(t)), [0, 0, 0.01, 0, 0, 0])

    r = weak.simulate(heave, 0.6)
    assert r.trip is not None and r.trip["limit_m"] == CTRL.following_error_limit
    j, k_trip = r.trip["actuator"] - 1, int(round(r.trip["t"] * CTRL.servo_rate))
    err = np.abs(r.dV - r.dV_ref)[:, j]
    first = int(np.argmax(err > CTRL.following_error_limit))
    cycles = int(round(CTRL.following_error_time * CTRL.servo_rate))
    assert k_trip == first + cycles - 1  # over the limit for exactly following_error_time
    assert abs(r.trip["error_m"]) > CTRL.following_error_limit
    speed = np.abs(np.diff(r.dV, axis=0)) * CTRL.servo_rate
    assert speed[-100:].max() < 1e-3  # at rest (m/s), holding
    assert np.ptp(r.dV[-100:], axis=0).max() < 1e-6
    lo, hi = weak.geometry.stroke
    assert np.all((r.dV >= lo) & (r.dV <= hi))
    assert np.abs(r.dV[-1] - r.dV[k_trip]).max() < 0.01  # it stopped near where it was, not at the reference


@pytest.mark.parametrize("bad", [{"following_error_limit": 0.0}, {"stop_deceleration": -1.0},
                                 {"following_error_time": 11.0}])
def test_trip_parameters_are_checked(bad):
    from stewart_lm.params import ParameterError

    with pytest.raises(ParameterError, match="control." + list(bad)[0]):
        dataclasses.replace(CTRL, **bad).validate()
