"""Frequency characteristics: the bandwidth of known linear systems, and the linearised closed loop against
sine sweeps of the full nonlinear model (two independent methods)."""

import numpy as np
import pytest

from stewart_lm import Platform
from stewart_lm.frequency import bandwidth, flat_band, linear_response, reference_actuators, sweep_response

PLAT = Platform.default()


def test_bandwidth_of_a_first_order_system():
    f = np.logspace(-1, 3, 2000)
    fc = 17.0
    assert bandwidth(f, 1 / (1 + 1j * f / fc)) == pytest.approx(fc, rel=1e-4)


def test_bandwidth_of_a_second_order_system():
    f = np.logspace(-1, 3, 4000)
    fn, zeta = 5.0, 0.7
    H = 1 / (1 - (f / fn) ** 2 + 2j * zeta * f / fn)
    # |H| = 1/sqrt(2): x = (f/fn)^2 solves x^2 + (4 zeta^2 - 2) x + 1 = 2
    b = 4 * zeta ** 2 - 2
    x = (-b + np.sqrt(b * b + 4)) / 2
    assert bandwidth(f, H) == pytest.approx(fn * np.sqrt(x), rel=1e-4)
    assert bandwidth(f, np.ones_like(f)) == np.inf
    refs = reference_actuators()
    assert [round(bandwidth(f, r.response(f)), 2) for r in refs] == [round(r.f_n * np.sqrt(x), 2) for r in refs]


def test_flat_band_of_a_resonant_second_order_system():
    """A lightly damped second-order system leaves the +-3 dB band upwards first: |H|^2 = 2 at
    u = (f/fn)^2 = ((2 - 4 zeta^2) - sqrt((2 - 4 zeta^2)^2 - 2)) / 2."""
    f = np.logspace(-1, 3, 4000)
    fn, zeta = 5.0, 0.2
    H = 1 / (1 - (f / fn) ** 2 + 2j * zeta * f / fn)
    b = 2 - 4 * zeta ** 2
    assert flat_band(f, H) == pytest.approx(fn * np.sqrt((b - np.sqrt(b * b - 2)) / 2), rel=1e-4)
    damped = 1 / (1 - (f / fn) ** 2 + 2j * 0.7 * f / fn)
    assert flat_band(f, damped) == bandwidth(f, damped)  # no peak: the band ends at the -3 dB bandwidth
    assert flat_band(f, np.ones_like(f)) == np.inf


def test_linear_model_matches_the_nonlinear_sweep():
    """Small sines of the full nonlinear model against the linearised loop, for each feed-forward; with 'full' the
    linear model carries the force's linear extrapolation as the servo computes it (the ideal lead e^(s lead T)
    missed the 60 Hz gain by 3.6 %)."""
    freqs = np.array([2.0, 20.0, 60.0])
    small = np.array([1e-4] * 3 + [5e-4] * 3)
    for ff in ("none", "velocity", "full"):
        lin = linear_response(PLAT, freqs, ff)
        sweep = sweep_response(PLAT, freqs, small, ff)
        # within 1 % and 1 deg: the linear model approximates the discrete current loop by 1 / (1 + 2 T_sigma s)
        np.testing.assert_allclose(np.abs(sweep), np.abs(lin), rtol=1e-2)
        np.testing.assert_allclose(np.degrees(np.angle(sweep)), np.degrees(np.angle(lin)), atol=1.0)


def test_feedback_bandwidth_and_the_ratio_to_hydraulics():
    """The speed loop scheduled with M_a: every DOF has the design's bandwidth (40.7 Hz, 8.1x the hydraulic
    reference); with one tuning mass the translations, light modes of M_a, reach 98-107 Hz and the rotations,
    heavy ones, 35-37 Hz (at less phase margin: ``margins``)."""
    f = np.logspace(0, 2.7, 400)
    hydraulic = bandwidth(f, reference_actuators()[0].response(f))
    bw = [bandwidth(f, linear_response(PLAT, f, "none")[:, k]) for k in range(6)]
    np.testing.assert_allclose(bw, bw[0], rtol=1e-3)
    assert 38 < bw[0] < 44 and 7.5 < bw[0] / hydraulic < 8.7
    fixed = linear_response(PLAT.with_control(speed_schedule="fixed"), f, "none")
    one = [bandwidth(f, fixed[:, k]) for k in range(6)]
    assert one[0] == pytest.approx(one[1]) and 90 < one[0] < 110 and 95 < one[2] < 120  # translations [Hz]
    assert all(30 < b < 45 for b in one[3:])  # rotations: the heavier modes of M_a
    # with full feed-forward the small-signal response stays within 3 dB beyond the feedback bandwidth, then
    # rises above it (the extrapolated force over-amplifies): the README's table holds the band edges
    Hf = linear_response(PLAT, f, "full")
    band = [flat_band(f, Hf[:, k]) for k in range(6)]
    assert all(b > 1.3 * bw_k for b, bw_k in zip(band, bw, strict=True))
    assert all(20 * np.log10(np.abs(Hf[np.searchsorted(f, b) + 1, k])) > 3.0 for k, b in enumerate(band))
