"""The aerodynamic coefficients over incidence (aero_params): the tables against closed forms and a second method,
the linear file unchanged, the loads the kernel gives, and the errors a bad table gets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from stewart_lm.aero import air_data, air_loads, air_record
from stewart_lm.aero_params import AeroParams, table_integral, table_value
from stewart_lm.params import ParameterError, config_dir, load_params

HIGH_ALPHA = load_params(config_dir() / "platform.yaml", config_dir() / "aero" / "high_alpha_transport.yaml").aero
LINEAR = load_params(config_dir() / "platform.yaml", config_dir() / "aero" / "generic_transport.yaml").aero


def test_the_table_is_linear_between_its_incidences_and_held_beyond():
    nodes, values = HIGH_ALPHA.alpha_table, HIGH_ALPHA.table("Cm_q")
    for alpha in np.linspace(-0.3, 0.6, 91):
        assert HIGH_ALPHA.coefficient("Cm_q", alpha) == pytest.approx(np.interp(alpha, nodes, values), abs=1e-12)


def test_the_static_curve_is_the_integral_of_its_slope_table():
    """table_integral against scipy's adaptive quadrature of np.interp (breakpoints given), and its derivative
    (central differences) against the slope table."""
    nodes = np.asarray(HIGH_ALPHA.alpha_table)
    values = HIGH_ALPHA.table("Cm_alpha")
    for alpha in (-0.3, -0.07, 0.0, 0.05, 0.1047, 0.2094, 0.5):
        exact, _ = quad(lambda a: np.interp(a, nodes, values), 0.0, alpha, points=list(nodes), limit=200)
        assert table_integral(alpha, nodes, values, len(nodes)) == pytest.approx(exact, abs=1e-12)
        h = 1e-6
        slope = (table_integral(alpha + h, nodes, values, len(nodes))
                 - table_integral(alpha - h, nodes, values, len(nodes))) / (2 * h)
        assert slope == pytest.approx(table_value(alpha, nodes, values, len(nodes)), abs=1e-8)


def test_a_linear_file_gives_the_loads_it_gave():
    """No table: the kernel's loads are the linear formulas of aero.py's docstring, written out here."""
    a = LINEAR
    pose, twist = np.array([0.001, 0.002, 0.45, 0.03, -0.05, 0.02]), np.array([0.1, -0.05, 0.2, 0.3, -0.4, 0.2])
    loads = air_loads(pose, twist, 0.7, air_record(a))
    ub, vb, wb, alpha, beta, p, q, r = air_data(pose, twist, np.asarray(a.moment_reference), a.airspeed)
    qS = 0.5 * a.air_density * (ub * ub + vb * vb + wb * wb) * a.reference_area
    c, b, V = a.reference_chord, a.reference_span, a.airspeed
    kc, kb = c / (2.0 * V), b / (2.0 * V)
    want = np.array([qS * a.CX_0, qS * a.CY_beta * beta, qS * (a.CZ_0 + a.CZ_alpha * alpha),
                     qS * b * (a.Cl_beta * beta + kb * (a.Cl_p * p + a.Cl_r * r)),
                     qS * c * (a.Cm_0 + a.Cm_alpha * alpha + kc * (a.Cm_q * q + a.Cm_alpha_dot * 0.7)),
                     qS * b * (a.Cn_beta * beta + kb * (a.Cn_p * p + a.Cn_r * r))])  # bit for bit: the same sums
    np.testing.assert_array_equal(loads, want)


def test_the_tabulated_pitching_moment_at_rest_is_the_static_curve():
    """At rest at incidence alpha (the platform pitched nose up about the moment reference) the kernel's Cm is
    Cm_0 + int_0^alpha Cm_alpha: the stiffness there (its derivative) is the table's Cm_alpha."""
    a = HIGH_ALPHA
    ref = np.asarray(a.moment_reference)
    qSc = a.dynamic_pressure * a.reference_area * a.reference_chord

    def cm(alpha):
        pose = np.array([0.0, 0.0, 0.45, 0.0, -alpha, 0.0])
        pose[0], pose[2] = ref[2] * math.sin(-alpha), 0.45 + ref[2] * (1 - math.cos(alpha))  # about the reference
        return air_loads(pose, np.zeros(6), 0.0, air_record(a))[4] / qSc

    for alpha in (0.0, 0.1047, 0.2094):
        slope = (cm(alpha + 1e-6) - cm(alpha - 1e-6)) / 2e-6
        assert slope == pytest.approx(a.coefficient("Cm_alpha", alpha), rel=1e-6)


def test_a_swing_inside_one_piece_measures_the_table_at_its_centre_and_across_a_kink_the_weighted_mean():
    a = HIGH_ALPHA
    assert a.swing_mean("Cm_q", 0.1047, math.radians(2.0)) == pytest.approx(a.coefficient("Cm_q", 0.1047), abs=1e-9)
    # across the kink at 9 deg: (1/pi) int c(a0 + A sin) cos^2 by scipy, a second method
    a0, amp, nodes, values = math.radians(9.0), math.radians(2.0), np.asarray(a.alpha_table), a.table("Cm_q")
    exact, _ = quad(lambda phi: np.interp(a0 + amp * math.sin(phi), nodes, values) * math.cos(phi) ** 2, 0,
                    2 * math.pi, limit=200)
    assert a.swing_mean("Cm_q", a0, amp) == pytest.approx(exact / math.pi, rel=1e-6)
    assert abs(exact / math.pi - a.coefficient("Cm_q", a0)) > 0.05  # the kink shows


def test_the_tangent_model_at_an_incidence_has_the_curve_s_value_and_slope_there():
    a, alpha = HIGH_ALPHA, 0.2094
    tangent = a.at_incidence(alpha)
    assert tangent.alpha_table == (0.0,) and isinstance(tangent.Cm_q, float)
    nodes = np.asarray(a.alpha_table)
    static = a.Cm_0 + table_integral(alpha, nodes, a.table("Cm_alpha"), len(nodes))
    assert tangent.Cm_0 + tangent.Cm_alpha * alpha == pytest.approx(static, abs=1e-12)
    assert tangent.Cm_alpha == a.coefficient("Cm_alpha", alpha) and tangent.Cm_q == a.coefficient("Cm_q", alpha)


@pytest.mark.parametrize("change, words", [
    ({"alpha_table": (0.1, 0.0)}, "'aero.alpha_table' = [0.1, 0.0]: allowed 1 to 16 increasing"),
    ({"alpha_table": (0.0, 0.1), "Cm_q": (-7.0, -6.0, -5.0)},
     "'aero.Cm_q' = [-7.0, -6.0, -5.0]: allowed a number or 2"),
    ({"alpha_table": (0.0, 0.1), "Cm_0": (0.0, 0.1)}, "'aero.Cm_0' = [0.0, 0.1]: allowed a number (its slope"),
    ({"alpha_table": (0.0, 0.1), "Cl_p": (-0.3, math.nan)}, "'aero.Cl_p[1]' = nan is out of range"),
])
def test_a_bad_table_is_refused_naming_it(change, words):
    with pytest.raises(ParameterError) as info:
        AeroParams(**change).validate()
    assert words in str(info.value)


def test_a_table_loads_from_a_parameter_file_as_the_nodes_declare_it():
    """The list goes through the one loader (and back to ROS parameters as a list of doubles)."""
    assert HIGH_ALPHA.Cm_q == (-7.04, -7.04, -7.04, -6.0, -3.5, -2.0) and len(HIGH_ALPHA.alpha_table) == 6
    flat = load_params(config_dir() / "platform.yaml", config_dir() / "aero" / "high_alpha_transport.yaml")
    ros = flat.as_ros_parameters()
    assert ros["aero.Cm_q"] == [-7.04, -7.04, -7.04, -6.0, -3.5, -2.0] and ros["aero.Cm_0"] == 0.0
