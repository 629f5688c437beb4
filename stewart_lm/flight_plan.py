"""Free-flight plans: the manoeuvre files of kind ``free_flight`` (config/manoeuvres/free_flight_*.yaml), flown by
the ``free_flight`` node (``free_flight.Pilot``).

A plan is a trim and release sequence: ``trim`` s at home, where the air loads are averaged (the trim: the loads
the emulated aircraft is in equilibrium under); ``approach`` s on a raised cosine to the release attitude (the
freed coordinate at ``release[0]``); ``settle`` s held there; then released with the rate ``release[1]`` and flown
free for ``duration`` s, with an optional ``doublet`` of a control coefficient (start after the release [s], width
[s], amplitude: an added Cm, Cl or Cn); then the end: held ``hold`` s, home in ``home_time`` s (the envelope guard's
capture, which ends a flight that would leave the envelope the same way).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .free_flight import FREED, body_pose
from .manoeuvre import ManoeuvreError, centre_field, check_fields, manoeuvre_fields, number_field

FIELDS = {"name", "description", "kind", "freed", "release", "trim", "approach", "settle", "duration",
          "inertia_scale", "doublet", "centre", "compensation", "hold", "home_time"}


@dataclass(frozen=True)
class FlightPlan:
    name: str
    freed: str
    release: tuple[float, float]  # the freed coordinate [rad, m] and its rate [rad/s, m/s] at the release
    duration: float  # [s] of free flight
    trim: float = 0.5  # [s]
    approach: float = 1.0  # [s]
    settle: float = 0.25  # [s]
    inertia_scale: float = 1.0  # the emulated aircraft's inertia over the model's
    doublet: tuple[float, float, float] = (0.0, 0.0, 0.0)  # start after the release [s], width [s], amplitude
    centre: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m] platform frame: the moment reference
    compensation: bool = True  # the setpoints predicted over the loop's delay
    hold: float = 0.5  # [s]
    home_time: float = 2.0  # [s]
    description: str = ""

    @property
    def release_time(self) -> float:
        """[s] from the plan's start to the release."""
        return self.trim + self.approach + self.settle

    @property
    def total(self) -> float:
        """[s] from the start to home, the flight not captured."""
        return self.release_time + self.duration + self.hold + self.home_time

    def pose(self, x: float, home: np.ndarray) -> np.ndarray:
        """The platform pose with the freed coordinate at x, rotations about ``centre`` (``body_pose``)."""
        return body_pose(self.freed, x, home, self.centre)

    def release_pose(self, home: np.ndarray) -> np.ndarray:
        """The platform pose at the release."""
        return self.pose(self.release[0], home)

    def before_release(self, t: float) -> float:
        """The freed coordinate at plan time t < release_time: 0 over the trim; over the approach a quintic to where
        the settle starts, arriving at the release rate with no acceleration; over the settle on at the release
        rate (held, for a release at rest), to the release angle at the release."""
        x0, rate = self.release
        u = (t - self.trim) / self.approach if self.approach > 0 else float(t >= self.trim)
        if u <= 0.0:
            return 0.0
        if u < 1.0:  # p(u) = a3 u^3 + a4 u^4 + a5 u^5: p(1) = X, p'(1) = V, p''(1) = 0
            X, V = x0 - rate * self.settle, rate * self.approach
            return u ** 3 * ((10 * X - 4 * V) + u * ((-15 * X + 7 * V) + u * (6 * X - 3 * V)))
        return x0 - rate * (self.release_time - t)


def flight_plan_from_dict(data: dict, source: str = "free flight") -> FlightPlan:
    """Build and validate a plan; ManoeuvreError names what is wrong and what is allowed."""
    check_fields(data, source, FIELDS, "free-flight")
    if data.get("kind") != "free_flight":
        raise ManoeuvreError(f"{source}: 'kind' = {data.get('kind')!r}; a free flight has kind free_flight")
    freed = data.get("freed")
    if freed not in FREED:
        raise ManoeuvreError(f"{source}: 'freed' = {freed!r}; allowed: {', '.join(FREED)}")
    release = data.get("release")
    if (not isinstance(release, (list, tuple)) or len(release) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and abs(v) <= 1.0
                       for v in release)):
        raise ManoeuvreError(f"{source}: 'release' = {release!r} must be [coordinate, rate] (rad and rad/s; plunge: m "
                             "and m/s), each |.| <= 1")
    doublet = data.get("doublet", [0.0, 0.0, 0.0])
    if (not isinstance(doublet, (list, tuple)) or len(doublet) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in doublet)
            or doublet[0] < 0 or doublet[1] < 0 or abs(doublet[2]) > 0.1):
        raise ManoeuvreError(f"{source}: 'doublet' = {doublet!r} must be [start s >= 0, width s >= 0, amplitude "
                             "|.| <= 0.1] (an added moment coefficient)")
    compensation = data.get("compensation", True)
    if not isinstance(compensation, bool):
        raise ManoeuvreError(f"{source}: 'compensation' = {compensation!r} must be true or false")

    def seconds(key: str, default=None, low: float = 0.0, open_low: bool = False) -> float:
        return number_field(source, data, key, low, 600.0, default, open_low)

    return FlightPlan(
        name=str(data.get("name", Path(source).stem)), freed=freed, release=(float(release[0]), float(release[1])),
        duration=seconds("duration", open_low=True), trim=seconds("trim", 0.5, open_low=True),
        approach=seconds("approach", 1.0), settle=seconds("settle", 0.25),
        inertia_scale=number_field(source, data, "inertia_scale", 0.0, 100.0, 1.0),
        doublet=tuple(float(v) for v in doublet), centre=centre_field(source, data.get("centre", [0.0, 0.0, 0.0])),
        compensation=compensation, hold=seconds("hold", 0.5), home_time=seconds("home_time", 2.0, open_low=True),
        description=str(data.get("description", "")))


def is_free_flight(path: str | Path) -> bool:
    """Whether the manoeuvre file ``path`` is a free flight (kind free_flight)."""
    data, _ = manoeuvre_fields(path)
    return isinstance(data, dict) and data.get("kind") == "free_flight"


def load_flight_plan(path: str | Path) -> FlightPlan:
    """Load a free flight (a file, or a name from config/manoeuvres/); raises ManoeuvreError on any problem."""
    data, source = manoeuvre_fields(path)
    return flight_plan_from_dict(data, source)
