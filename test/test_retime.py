"""A reference re-timed on the wall clock (stewart_lm/retime.py): the quadratic's closed form, and the bus
master's csp setpoint followed by a drive that interpolates linearly, against the path it should follow."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stewart_lm import Platform
from stewart_lm.retime import along, bus_setpoint, rate_change
from stewart_lm.rig_world import RigWorld


def test_along_is_the_quadratic_and_then_its_tangent_past_the_bend():
    x, v, a = 0.3, -0.2, 1.5
    for tau in (-0.01, 0.0, 0.013, 0.04):
        assert along(x, v, a, tau) == pytest.approx((x + v * tau + a * tau**2 / 2, v + a * tau), abs=1e-15)
    at_bend = along(x, v, a, 0.02)
    later = along(x, v, a, 0.05, bend=0.02)  # 30 ms on along the rate at the bend
    assert later == pytest.approx((at_bend[0] + 0.03 * at_bend[1], at_bend[1]), abs=1e-15)
    h = 0.02  # v the backward difference over the 20 ms before x: the quadratic's rate 10 ms before it
    rate = v + a * h / 2  # at x
    assert along(x, v, a, 0.03, h=h) == pytest.approx((x + rate * 0.03 + a * 0.03**2 / 2, v + a * 0.03), abs=1e-15)


def test_a_rate_change_needs_two_references_a_gap_apart():
    assert rate_change(np.array([1.0, 2.0]), np.array([0.5, 2.5]), 0.02, 0.05) == pytest.approx([25.0, -25.0])
    for h in (0.0, -0.01, 0.06):  # the same stamp, out of order, a stream that paused
        assert np.all(rate_change(np.array([1.0, 2.0]), np.array([0.5, 2.5]), h, 0.05) == 0.0)


def _flown(setpoint, seconds: float = 5.0):
    """A 5 mm, 1 Hz heave on the simulated rig's world at a 50 Hz bus, its drives interpolating linearly, sent
    ``setpoint(path, age, T)`` for each bus cycle (the path's positions, rates (backward differences over T, as
    the inverse kinematics sends them) and rate changes at the command's sample, a bus cycle before the SYNC, as
    the wall-clock master has it); returns the amplitude ratio and phase [deg] of actuator 1 against the path,
    fitted over the last 2.5 s."""
    plat = Platform.default().with_control(drive_mode="csp", exchange_rate=50.0, feedforward="static")
    T = 1.0 / 50.0

    def pose(t):
        p = plat.home.copy()
        p[2] += 0.005 * math.sin(2 * math.pi * t) * min(1.0, t / 1.5) ** 2
        return p

    def path(t, h=1e-4):
        x = [plat.inverse_kinematics(pose(t + d)) for d in (-h, 0.0, h)]
        return x[1], (x[1] - plat.inverse_kinematics(pose(t - T))) / T, (x[2] - 2 * x[1] + x[0]) / h**2

    world, out = RigWorld(plat, plat.home), []
    for k in range(int(seconds / T)):
        x, v = setpoint(path(k * T - T), T, T)
        world.step(np.array([x, v, plat.static_forces(pose(k * T)), np.full(6, plat.gains.tuning_mass)]),
                   np.ones(6, bool))
        out.append((k * T + T, world.encoders[0], path(k * T + T)[0][0]))
    t, got, want = np.array(out)[int(2.5 / T):].T
    A = np.column_stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t), np.ones(t.size)])
    g, w = (np.linalg.lstsq(A, y, rcond=None)[0] for y in (got, want))
    return math.hypot(*g[:2]) / math.hypot(*w[:2]), math.degrees(math.atan2(g[1], g[0]) - math.atan2(w[1], w[0]))


def test_the_chord_the_master_sends_is_the_path_where_the_tangent_overshoots():
    """The master's csp setpoint for a linear drive (``bus_setpoint``): the chord of the command's quadratic over
    the bus cycle, followed with the heave's amplitude within 1e-3 and its phase within 0.3 deg (measured 2.2e-4
    and 0.10 deg: the quadratic's third-order remainder, (omega tau)^3 / 6, two cycles past the sample); the
    position and rate of the command instead, which the linear drive extrapolates over a cycle or two, come out
    4.3 % high (the line's sqrt(1 + (omega tau)^2), and its rate half a cycle late: omega^2 tau h / 2)."""
    def chord(p, age, T):
        return np.array([bus_setpoint(p[0][j], p[1][j], p[2][j], age, T, 1, 0.5, True, 0.06, T)
                         for j in range(6)]).T

    ratio, phase = _flown(chord)
    print(f"chord: amplitude {ratio:.6f}, phase {phase:+.4f} deg")
    assert abs(ratio - 1.0) < 1e-3 and abs(phase) < 0.3, (ratio, phase)
    ratio, phase = _flown(lambda p, age, T: (p[0], p[1]))
    assert 1.03 < ratio < 1.055, ratio
