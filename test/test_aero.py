"""The wind-tunnel model (stewart_lm/aero.py) against closed forms: air data of plunge and rotation, the
loads, the balance at rest, the linearised stiffness and damping, and the air wrench in the mechanism."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from stewart_lm import Platform
from stewart_lm.aero import air_data, air_loads, air_record, balance_loads, linearised_wrench, platform_wrench
from stewart_lm.params import config_dir, load_params

PARAMS = load_params(config_dir() / "platform.yaml", config_dir() / "aero" / "generic_transport.yaml")
A = PARAMS.aero
REF, AIR = np.asarray(A.moment_reference, float), air_record(A)
HOME = np.array([0.0, 0.0, 0.45, 0.0, 0.0, 0.0])
qS = A.dynamic_pressure * A.reference_area


def test_plunge_and_pitch_give_the_angle_of_attack_of_the_aircraft_convention():
    up = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # the model rises at 1 m/s: the air comes from above
    u, v, w, alpha, beta, p, q, r = air_data(HOME, up, REF, A.airspeed)
    assert (u, v, w) == pytest.approx((A.airspeed, 0.0, -1.0)) and alpha == pytest.approx(-math.atan(1 / 40))
    nose_up = HOME.copy()
    nose_up[4] = -0.05  # platform pitch < 0 turns the nose (+x) up
    assert air_data(nose_up, np.zeros(6), REF, A.airspeed)[3] == pytest.approx(0.05)
    yaw_rate = np.array([0, 0, 0, 0, 0, 0.3])  # about +z (up): the nose goes left, r (z down) < 0
    assert air_data(HOME, yaw_rate, REF, A.airspeed)[7] == pytest.approx(-0.3)
    loads = air_loads(HOME, up, 0.0, AIR)
    q_rel = 0.5 * A.air_density * (A.airspeed ** 2 + 1.0) * A.reference_area
    assert loads[2] == pytest.approx(q_rel * (A.CZ_0 + A.CZ_alpha * alpha))
    assert loads[4] == pytest.approx(q_rel * A.reference_chord * A.Cm_alpha * alpha)


def test_the_balance_at_rest_reads_the_weight_and_the_air():
    weight = balance_loads(HOME, np.zeros(6), np.zeros(6), np.zeros(6), REF, A.model_mass,
                           np.asarray(A.model_inertia), np.array([0.0, 0.0, -9.81]))
    assert weight == pytest.approx([0, 0, A.model_mass * 9.81, 0, 0, 0])  # body z is down
    air = air_loads(HOME, np.zeros(6), 0.0, AIR)
    wrench = platform_wrench(HOME, air, REF)
    assert wrench[:3] == pytest.approx([qS * A.CX_0, 0.0, -qS * A.CZ_0])  # body x forward, z down
    assert wrench[4] == pytest.approx(-air[4] + REF[2] * wrench[0])  # -M (y_body = -y) + r x f


def test_the_linearised_stiffness_and_damping_are_the_closed_forms():
    """About the platform origin, the reference r_z above it: m_y = -M + r_z X and alpha = q_b = -theta, so
    dm_y/dtheta = q S c Cm_alpha and dm_y/dtheta' = q S c (c/2V) (Cm_q + Cm_alpha_dot) + r_z^2 rho S V CX_0 (the
    reference surges at r_z theta', which changes q). With the reference at the origin, roll and yaw damping:
    q S b (b/2V) Cl_p and q S b (b/2V) Cn_r (r = -psi' and m_z = -N)."""
    K, C = linearised_wrench(A, HOME)
    c, b, V, rz = A.reference_chord, A.reference_span, A.airspeed, A.moment_reference[2]
    assert K[4, 4] == pytest.approx(qS * c * A.Cm_alpha, rel=1e-6)
    surge = rz * rz * A.air_density * A.reference_area * V * A.CX_0
    assert C[4, 4] == pytest.approx(qS * c * c / (2 * V) * (A.Cm_q + A.Cm_alpha_dot) + surge, rel=1e-6)
    _, C0 = linearised_wrench(dataclasses.replace(A, moment_reference=(0.0, 0.0, 0.0)), HOME)
    assert C0[4, 4] == pytest.approx(qS * c * c / (2 * V) * (A.Cm_q + A.Cm_alpha_dot), rel=1e-6)
    assert C0[3, 3] == pytest.approx(qS * b * b / (2 * V) * A.Cl_p, rel=1e-6)
    assert C0[5, 5] == pytest.approx(qS * b * b / (2 * V) * A.Cn_r, rel=1e-6)


def test_the_air_wrench_is_carried_by_the_motor_forces():
    """At rest the motors carry gravity and the air: J_t^T (F_air - F_still) = -wext (virtual work)."""
    plat = Platform(PARAMS)
    wext = platform_wrench(HOME, air_loads(HOME, np.zeros(6), 0.0, AIR), REF)
    still = plat.mechanism.inverse_dynamics(HOME)
    windy = plat.mechanism.inverse_dynamics(HOME, wext=wext)
    assert plat.jacobian(HOME).T @ (windy - still) == pytest.approx(-wext, abs=1e-9)
    _, twist_dot = plat.mechanism.derivative(HOME, np.zeros(6), windy, wext)
    assert np.abs(twist_dot).max() < 1e-9  # held still with the wind on


def test_the_in_process_cascade_holds_the_model_against_the_wind():
    """Held at home with the wind on, the simulated platform ends where it started (the integrators take the
    air load) and its motors carry gravity and the air: the mean force of the last cycles equals the inverse
    dynamics with the air wrench; the same run without wind needs the still-air forces."""
    plat = Platform(PARAMS)
    still_air = Platform(dataclasses.replace(PARAMS, aero=dataclasses.replace(A, airspeed=0.0)))
    wext = platform_wrench(HOME, air_loads(HOME, np.zeros(6), 0.0, AIR), REF)
    for p, wrench in ((plat, wext), (still_air, np.zeros(6))):
        result = p.simulate(lambda t: np.tile(HOME, (np.size(t), 1)) if np.ndim(t) else HOME, 1.0)
        assert np.abs(result.pose[-1] - HOME).max() < 1e-6
        held = result.F[-400:].mean(axis=0)
        # [N]: the encoder's dither averaged over the last 400 cycles, measured <= 0.053 N
        assert held == pytest.approx(p.mechanism.inverse_dynamics(HOME, wext=wrench), abs=0.1)
    assert np.abs(plat.mechanism.inverse_dynamics(HOME, wext=wext) - still_air.mechanism.inverse_dynamics(HOME)
                  ).max() > 10.0  # the lift (55 N at 40 m/s, alpha = 0) is not small
