"""The wind-tunnel model's parameters (``AeroParams``, the ``aero`` section of config/aero/*.yaml) and its
coefficient tables over incidence.

A coefficient is a number (the same at every incidence: the linear model) or a list, its values at the
incidences ``alpha_table`` [rad, increasing], interpolated linearly between them and held beyond the ends
(``table_value``). The static curves are the integrals of their slopes (``table_integral``):

    CZ(alpha) = CZ_0 + int_0^alpha CZ_alpha(a) da,     Cm(alpha) = Cm_0 + int_0^alpha Cm_alpha(a) da

so CZ_0 and Cm_0 are numbers (the values at alpha = 0); a table of slopes makes the static curve piecewise
quadratic (smooth). A forced oscillation alpha0 + A sin(wt) about alpha0 then measures, in phase, the swing's
cos^2-weighted mean of the slope, (1/pi) int_0^2pi Cm_alpha(alpha0 + A sin phi) cos^2 phi dphi (integration by
parts of the first harmonic), which is the table's value at alpha0 while the swing stays between two incidences
of the table (``swing_mean``); the out-of-phase results likewise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .jit import njit
from .param_checks import ParameterError, check_range

# The aerodynamic coefficients of a wind-tunnel model (per radian, rate terms with c/2V, b/2V).
AERO_COEFFICIENTS = ("CX_0", "CZ_0", "Cm_0", "CZ_alpha", "Cm_alpha", "Cm_q", "Cm_alpha_dot", "CY_beta", "Cl_beta",
                     "Cn_beta", "Cl_p", "Cl_r", "Cn_p", "Cn_r")
NUMBERS_ONLY = ("CZ_0", "Cm_0")  # the static curves' values at alpha = 0: their slopes carry the tables
TABULATED = tuple(name for name in AERO_COEFFICIENTS if name not in NUMBERS_ONLY)  # a number or a table
TABLE_POINTS = 16  # at most this many incidences in a table
Coefficient = float | tuple[float, ...]


@njit
def table_value(x, nodes, values, n):
    """The piecewise-linear table (``nodes[:n]`` increasing, ``values[:n]``) at ``x``, held beyond its ends."""
    if n == 1 or x <= nodes[0]:
        return values[0]
    for i in range(1, n):
        if x <= nodes[i]:
            s = (x - nodes[i - 1]) / (nodes[i] - nodes[i - 1])
            return values[i - 1] + s * (values[i] - values[i - 1])
    return values[n - 1]


@njit
def table_primitive(x, nodes, values, n):
    """int_{nodes[0]}^x of ``table_value`` (exact: trapezoids of the linear pieces, rectangles beyond the ends)."""
    if n == 1 or x <= nodes[0]:
        return (x - nodes[0]) * values[0]
    total = 0.0
    for i in range(1, n):
        if x <= nodes[i]:
            return total + 0.5 * (x - nodes[i - 1]) * (values[i - 1] + table_value(x, nodes, values, n))
        total += 0.5 * (nodes[i] - nodes[i - 1]) * (values[i - 1] + values[i])
    return total + (x - nodes[n - 1]) * values[n - 1]


@njit
def table_integral(x, nodes, values, n):
    """int_0^x of ``table_value``: a static curve's change from alpha = 0 (module docstring)."""
    return table_primitive(x, nodes, values, n) - table_primitive(0.0, nodes, values, n)


@dataclass(frozen=True)
class AeroParams:
    """The wind-tunnel model on its sting and the air (docs/model.md, "The model in the wind tunnel"): the
    model's mass and inertia ride on the platform, its quasi-steady air loads act on it at the moment reference,
    and a six-component balance there measures both. Defaults: no model, no air (a file in config/aero/ sets
    them; ``airspeed`` 0 is the wind-off tare run). Coefficients per radian, rate terms with c/2V (pitch) and
    b/2V (roll, yaw); body axes x forward into the wind, y right, z down; a coefficient may be a table over
    ``alpha_table`` (module docstring)."""

    airspeed: float = 0.0  # [m/s]
    air_density: float = 1.225  # [kg/m^3]
    reference_area: float = 0.0  # S [m^2]
    reference_chord: float = 0.0  # c [m]
    reference_span: float = 0.0  # b [m]
    moment_reference: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m] platform frame; the model's CG too
    model_mass: float = 0.0  # [kg]
    model_inertia: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [kg m^2] Ixx, Iyy, Izz about the reference, body
    alpha_table: tuple[float, ...] = (0.0,)  # [rad] the incidences of the coefficient tables (one: no table)
    CX_0: Coefficient = 0.0
    CZ_0: float = 0.0
    Cm_0: float = 0.0
    CZ_alpha: Coefficient = 0.0
    Cm_alpha: Coefficient = 0.0
    Cm_q: Coefficient = 0.0
    Cm_alpha_dot: Coefficient = 0.0
    CY_beta: Coefficient = 0.0
    Cl_beta: Coefficient = 0.0
    Cn_beta: Coefficient = 0.0
    Cl_p: Coefficient = 0.0
    Cl_r: Coefficient = 0.0
    Cn_p: Coefficient = 0.0
    Cn_r: Coefficient = 0.0
    balance_force_noise: float = 0.0  # [N] rms, per component
    balance_moment_noise: float = 0.0  # [N m] rms, per component
    balance_force_resolution: float = 0.0  # [N] quantisation step (0: none)
    balance_moment_resolution: float = 0.0  # [N m]

    def validate(self) -> None:
        check_range("aero.airspeed", self.airspeed, 0.0, 300.0)
        check_range("aero.air_density", self.air_density, 0.0, 20.0)
        for name in ("reference_area", "reference_chord", "reference_span", "model_mass", "balance_force_noise",
                     "balance_moment_noise", "balance_force_resolution", "balance_moment_resolution"):
            check_range(f"aero.{name}", getattr(self, name), 0.0, 1e4)
        if len(self.moment_reference) != 3 or len(self.model_inertia) != 3:
            raise ParameterError("parameters 'aero.moment_reference' and 'aero.model_inertia' need 3 values each")
        for name, low, high in (("moment_reference", -10.0, 10.0), ("model_inertia", 0.0, 1e4)):
            for k, value in enumerate(getattr(self, name)):
                check_range(f"aero.{name}[{k}]", value, low, high)
        nodes = np.asarray(self.alpha_table, float)
        if not (1 <= len(nodes) <= TABLE_POINTS and np.all(np.isfinite(nodes)) and np.all(np.abs(nodes) <= 1.5)
                and np.all(np.diff(nodes) > 0.0)):
            raise ParameterError(f"parameter 'aero.alpha_table' = {list(self.alpha_table)}: allowed 1 to "
                                 f"{TABLE_POINTS} increasing incidences [rad] within +-1.5")
        for name in AERO_COEFFICIENTS:
            value = getattr(self, name)
            if isinstance(value, tuple) and (name in NUMBERS_ONLY or len(value) != len(nodes)):
                raise ParameterError(
                    f"parameter 'aero.{name}' = {list(value)}: allowed " + ("a number (its slope's table makes the "
                    "curve)" if name in NUMBERS_ONLY else f"a number or {len(nodes)} values, one per alpha_table"))
            for k, v in enumerate(np.atleast_1d(value)):
                check_range(f"aero.{name}" + (f"[{k}]" if isinstance(value, tuple) else ""), float(v), -1e3, 1e3)
        if self.airspeed > 0.0 and min(self.reference_area, self.reference_chord, self.reference_span) <= 0.0:
            raise ParameterError("with 'aero.airspeed' > 0, 'aero.reference_area', 'reference_chord' and "
                                 "'reference_span' must be > 0")

    @property
    def dynamic_pressure(self) -> float:
        """q = rho V^2 / 2 [Pa] of the tunnel flow."""
        return 0.5 * self.air_density * self.airspeed ** 2

    def table(self, name: str) -> np.ndarray:
        """The coefficient ``name`` at the incidences ``alpha_table`` (a number repeated)."""
        return np.broadcast_to(np.asarray(getattr(self, name), float), (len(self.alpha_table),)).copy()

    def coefficient(self, name: str, alpha: float) -> float:
        """The coefficient ``name`` at the incidence ``alpha`` [rad]."""
        nodes = np.asarray(self.alpha_table, float)
        return float(table_value(float(alpha), nodes, self.table(name), len(nodes)))

    def at_incidence(self, alpha: float) -> AeroParams:
        """The linear model tangent at ``alpha`` [rad]: every coefficient a number (its value there), CZ_0 and
        Cm_0 such that the static curves have their values at ``alpha`` (what the linear analyses take)."""
        nodes = np.asarray(self.alpha_table, float)
        numbers = {name: self.coefficient(name, alpha) for name in TABULATED}
        for zero, slope in (("CZ_0", "CZ_alpha"), ("Cm_0", "Cm_alpha")):
            curve = getattr(self, zero) + table_integral(float(alpha), nodes, self.table(slope), len(nodes))
            numbers[zero] = float(curve - numbers[slope] * alpha)
        return replace(self, alpha_table=(0.0,), **numbers)

    def swing_mean(self, name: str, alpha0: float, amplitude: float, points: int = 2001) -> float:
        """(1/pi) int_0^2pi c(alpha0 + A sin phi) cos^2 phi dphi of the coefficient ``name``: what a forced
        oscillation of amplitude A about alpha0 measures of it (module docstring; the trapezoid rule, periodic)."""
        phi = np.linspace(0.0, 2.0 * math.pi, points, endpoint=False)
        nodes = np.asarray(self.alpha_table, float)
        table = self.table(name)
        values = np.array([table_value(a, nodes, table, len(nodes)) for a in alpha0 + amplitude * np.sin(phi)])
        return float(2.0 * np.mean(values * np.cos(phi) ** 2))

