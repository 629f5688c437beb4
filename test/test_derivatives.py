"""The forced-oscillation reduction on synthetic signals: exact (test_tunnel.py flies it through the node graph)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stewart_lm.derivatives import Run, reduce
from stewart_lm.params import AeroParams

AERO = AeroParams(airspeed=40.0, reference_area=0.2, reference_chord=0.2, reference_span=1.0)
F, A = 1.7, math.radians(3.0)


def synthetic_run(axis_index: int, sign: float, m_index: int, delay: float, loads_of) -> Run:
    """A motion faded in and out (the rig's start and stop) and balance loads from ``loads_of(t, angle)``."""
    t = np.arange(0.0, 6.0, 1e-3)
    env = np.clip(np.minimum(t - delay, 5.0 - (t - delay)) / 0.5, 0.0, 1.0)
    w = 2 * math.pi * F
    angle = A * env * np.sin(w * (t - delay))
    rate = A * (np.gradient(env, t) * np.sin(w * (t - delay)) + env * w * np.cos(w * (t - delay)))  # exact
    angles = np.zeros((t.size, 3))  # where env is 1 (env is piecewise linear)
    angles[:, axis_index] = angle
    loads = np.zeros((t.size, 6))
    loads[:, m_index] = loads_of(angle, rate)
    return Run("synthetic", t, angles, t, loads)


@pytest.mark.parametrize("axis, index, length", [("roll", 0, 1.0), ("pitch", 1, 0.2), ("yaw", 2, 1.0)])
def test_the_reduction_returns_known_in_and_out_of_phase_parts(axis, index, length):
    """Air moment C_s a + C_c k a' / w plus an inertial load -I a'' in both runs; the tare run starts 0.375 s
    later (another time on the rig's clock): the reduction returns C_s and C_c to 1e-6."""
    C_s, C_c, inertia = -0.43, -10.74, 0.3
    w = 2 * math.pi * F
    k = w * length / (2 * AERO.airspeed)
    qSl = AERO.dynamic_pressure * AERO.reference_area * length

    def inertial(angle, rate):
        return inertia * w ** 2 * angle  # -I a'' of a sine, the tare

    def wind_on(angle, rate):
        return inertial(angle, rate) + qSl * (C_s * angle + C_c * k * rate / w)

    on = synthetic_run(index, 1.0, 3 + index, 0.0, wind_on)
    off = synthetic_run(index, 1.0, 3 + index, 0.375, inertial)
    (name, r), = reduce(on, off, AERO).items()
    assert name == axis and r["cycles"] == 6  # 4 s at full amplitude: 6.8 periods; the whole ones on the grid
    assert r["tare_shift_s"] == pytest.approx(0.375, abs=1e-9)
    assert r["frequency_Hz"] == pytest.approx(F, abs=1e-9)
    assert r["in_phase"] == pytest.approx(C_s, abs=1e-6)
    assert r["out_of_phase"] == pytest.approx(C_c, abs=1e-6 / k)
    assert r["reduced_frequency"] == pytest.approx(k)
