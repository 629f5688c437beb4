"""A test campaign: a grid of forced oscillations (axis x mean incidence x amplitude x frequency x repeats), each
point flown wind on with its wind-off tare, from a campaign file ``config/campaigns/*.yaml``:

    campaign:
      name: ...                  description: ...
      aero: aero/high_alpha_transport.yaml   # under config/, or a path: the model and the air of the wind-on runs
      tares: per_point           # one tare flight per point, or shared: one per distinct motion
      cycles: 6                  # whole periods at full amplitude (a multi-sine's: of its base period)
      fade: 0.5                  # [s] in and out (the trim with it)
      sets:                      # each a grid: every combination of its lists
        - axis: pitch            # pitch, roll, yaw (rotations about the moment reference) or plunge (heave)
          incidence: [0.0, 0.1047]        # [rad] the mean angle of attack: the platform's trim pitch
          amplitude: [0.0349]             # [rad] ([m] for plunge)
          reduced_frequency: [0.0157]     # k = w c / 2V (b for roll and yaw), or frequency: [Hz]
          frequencies: [1.0, 2.0, 3.0]    # instead: a multi-sine (Schroeder phases) of these [Hz]
          repeats: 1
          cycles: 12                      # this set's, else the campaign's

A point is one manoeuvre (``manoeuvre.Manoeuvre``: the trim ``offset`` and the oscillation about the model's
moment reference, faded in and out together) flown wind on; a flight is one run of the node graph, wind on or
a tare. Every flight has a name that says what it is and its own balance seed (from the name), so a point's
result does not depend on which others the campaign holds or in which order they fly.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from .analysis import base_period
from .manoeuvre import ManoeuvreError, check_fields, manoeuvre_from_dict, number_field
from .params import AeroParams, config_dir, config_file, load_params

AXES = ("pitch", "roll", "yaw", "plunge")
TARES = ("per_point", "shared")
DOF = {"roll": 3, "pitch": 4, "yaw": 5, "plunge": 2}  # the oscillated pose coordinate
TRIM_HOLD = 0.25  # [s] at the trim, after its fade and before the oscillation's (and after it, before the fade)
CAMPAIGN_FIELDS = {"name", "description", "aero", "tares", "cycles", "fade", "sets"}
SET_FIELDS = {"axis", "incidence", "amplitude", "frequency", "reduced_frequency", "frequencies", "repeats", "cycles"}


class CampaignError(ValueError):
    """A campaign file is invalid; the message names the file, the field and what is allowed."""


@dataclass(frozen=True)
class Point:
    """One grid point: a manoeuvre flown wind on (``repeat`` counts from 1)."""
    axis: str
    incidence: float  # [rad]
    amplitude: float  # [rad], [m] for plunge
    frequencies: tuple[float, ...]  # [Hz]: one for a sine
    repeat: int = 1
    cycles: int = 6  # whole periods at full amplitude

    @property
    def kind(self) -> str:
        return "multisine" if len(self.frequencies) > 1 else "sine"

    @property
    def name(self) -> str:
        """What the point is, as a file name: axis, incidence [deg], amplitude, frequencies [Hz], repeat."""
        amplitude = (f"{self.amplitude * 1e3:.3g}mm" if self.axis == "plunge" else
                     f"{math.degrees(self.amplitude):.3g}deg")
        freqs = "+".join(f"{f:.4g}" for f in self.frequencies)
        return (f"{self.axis}{'_multisine' if self.kind == 'multisine' else ''}_a{math.degrees(self.incidence):+.1f}"
                f"_{amplitude}_{freqs}Hz_r{self.repeat}")


@dataclass(frozen=True)
class Campaign:
    name: str
    description: str
    aero: Path
    tares: str
    fade: float
    points: tuple[Point, ...]
    source: str = ""
    params: AeroParams = field(default_factory=AeroParams)

    def manoeuvre(self, point: Point) -> dict:
        """The manoeuvre fields of ``point``: the trim (pitch offset, nose up: the platform's theta negative),
        faded in and held ``TRIM_HOLD``, then the oscillation about the moment reference, ``cycles`` whole periods at
        full amplitude between its fades, then back (``Manoeuvre.trim_time``)."""
        amplitude, offset = [0.0] * 6, [0.0] * 6
        amplitude[DOF[point.axis]] = point.amplitude
        offset[4] = -point.incidence  # body pitch theta_b = -theta (aero.py)
        period, trim = base_period(point.frequencies), self.fade + TRIM_HOLD
        fields = {"name": point.name, "kind": point.kind, "amplitude": amplitude, "offset": offset,
                  "duration": round(point.cycles * period + 2.0 * (self.fade + trim), 9), "fade": self.fade,
                  "trim_time": trim,
                  "centre": list(self.params.moment_reference),
                  "description": f"campaign {self.name}: {point.axis} at {math.degrees(point.incidence):.3g} deg"}
        if point.kind == "multisine":
            fields["frequencies"] = list(point.frequencies)
        else:
            fields["frequency"] = point.frequencies[0]
        return fields

    def tare_of(self, point: Point) -> str:
        """The name of the point's tare flight: its own, or (``shared``) its motion's."""
        if self.tares == "per_point":
            return f"{point.name}_off"
        motion = {k: v for k, v in self.manoeuvre(point).items() if k not in ("name", "description")}
        digest = hashlib.sha1(json.dumps(motion, sort_keys=True).encode()).hexdigest()[:10]
        return f"tare_{point.axis}_{digest}_off"

    def flights(self) -> dict[str, dict]:
        """Every flight of the campaign by name: wind on (``<point>_on``) and the tares, in grid order; each with
        its manoeuvre fields, whether wind off, its balance seed and the points it serves."""
        out: dict[str, dict] = {}
        for point in self.points:
            for name, wind_off in ((f"{point.name}_on", False), (self.tare_of(point), True)):
                entry = out.setdefault(name, {"manoeuvre": self.manoeuvre(point), "wind_off": wind_off,
                                              "seed": seed_of(name), "points": []})
                entry["points"].append(point.name)
        return out


def seed_of(name: str) -> int:
    """A flight's balance seed: from its name (the same flight, the same noise, in any campaign and order)."""
    return int(hashlib.sha1(name.encode()).hexdigest()[:7], 16)  # < 2**28: a ROS integer parameter


def frequency_of(k: float, axis: str, aero: AeroParams) -> float:
    """The frequency [Hz] of the reduced frequency k = w l / 2V (l = c, or b for roll and yaw)."""
    length = aero.reference_span if axis in ("roll", "yaw") else aero.reference_chord
    return k * 2.0 * aero.airspeed / (2.0 * math.pi * length)


def numbers(source: str, data: dict, key: str, low: float, high: float) -> list[float]:
    value = data.get(key)
    values = value if isinstance(value, list) else [value]
    if not values:
        raise CampaignError(f"{source}: '{key}' is an empty list; give at least one value")
    try:
        return [number_field(source, {key: v}, key, low, high, open_low=False) for v in values]
    except ManoeuvreError as exc:
        raise CampaignError(str(exc)) from None


def grid(source: str, i: int, data, aero: AeroParams, cycles: int) -> list[Point]:
    """The points of the set ``data`` (the ``i``-th of ``source``)."""
    where = f"{source}: sets[{i}]"
    try:
        check_fields(data, where, SET_FIELDS, "campaign set")
    except ManoeuvreError as exc:
        raise CampaignError(str(exc)) from None
    axis = data.get("axis")
    if axis not in AXES:
        raise CampaignError(f"{where}: 'axis' = {axis!r}; allowed: {', '.join(AXES)}")
    given = [key for key in ("frequency", "reduced_frequency", "frequencies") if key in data]
    if len(given) != 1:
        raise CampaignError(f"{where}: give one of 'frequency' [Hz], 'reduced_frequency' or 'frequencies' (a "
                            f"multi-sine), not {given or 'none'}")
    if given == ["frequencies"]:
        freqs = [tuple(numbers(where, data, "frequencies", 0.0, 50.0))]
        if len(freqs[0]) < 2:
            raise CampaignError(f"{where}: 'frequencies' must list at least 2 frequencies [Hz] for a multi-sine")
    elif given == ["frequency"]:
        freqs = [(f,) for f in numbers(where, data, "frequency", 0.0, 50.0)]
    else:
        freqs = [(frequency_of(k, axis, aero),) for k in numbers(where, data, "reduced_frequency", 0.0, 1.0)]
    if any(f <= 0.0 for fs in freqs for f in fs):
        raise CampaignError(f"{where}: frequencies must be > 0")
    top = 0.05 if axis == "plunge" else 0.2
    repeats = int(numbers(where, {"repeats": data.get("repeats", 1)}, "repeats", 1, 100)[0])
    cycles = int(numbers(where, {"cycles": data.get("cycles", cycles)}, "cycles", 2, 1000)[0])
    return [Point(axis, a, amp, fs, r, cycles) for a, amp, fs, r in itertools.product(
        numbers(where, data, "incidence", -0.35, 0.35), numbers(where, data, "amplitude", 1e-6, top), freqs,
        range(1, repeats + 1))]


def load_campaign(path: str | Path) -> Campaign:
    """Load and check ``path`` (a file, or a name from config/campaigns/); CampaignError names what is wrong."""
    p, shipped = config_file(path, "campaigns")
    if not p.is_file():
        raise CampaignError(f"campaign file {path} not found; shipped campaigns: {', '.join(shipped)}")
    source = str(p)
    try:
        data = (yaml.safe_load(p.read_text()) or {})["campaign"]
        check_fields(data, source, CAMPAIGN_FIELDS, "campaign")
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise CampaignError(f"{source}: expected 'campaign: {{name, aero, sets, ...}}' ({exc})") from None
    except ManoeuvreError as exc:
        raise CampaignError(str(exc)) from None
    aero_path = Path(str(data.get("aero", "")))
    aero_path = aero_path if aero_path.is_absolute() or aero_path.is_file() else config_dir() / aero_path
    if not aero_path.is_file():
        raise CampaignError(f"{source}: 'aero' = {data.get('aero')!r}: no such file (a path, or under config/)")
    aero = load_params(config_dir() / "platform.yaml", aero_path).aero
    if aero.airspeed <= 0.0:
        raise CampaignError(f"{source}: the aero file {aero_path} has no wind (airspeed 0): nothing to measure")
    tares = data.get("tares", "per_point")
    if tares not in TARES:
        raise CampaignError(f"{source}: 'tares' = {tares!r}; allowed: {', '.join(TARES)}")
    sets = data.get("sets")
    if not isinstance(sets, list) or not sets:
        raise CampaignError(f"{source}: 'sets' must list at least one set of points")
    cycles = int(numbers(source, {"cycles": data.get("cycles", 6)}, "cycles", 2, 1000)[0])
    points = tuple(point for i, s in enumerate(sets) for point in grid(source, i, s, aero, cycles))
    names = [point.name for point in points]
    if len(set(names)) != len(names):
        raise CampaignError(f"{source}: a point is given twice: {sorted({n for n in names if names.count(n) > 1})}")
    campaign = Campaign(str(data.get("name", p.stem)), str(data.get("description", "")), aero_path, tares,
                        numbers(source, {"fade": data.get("fade", 0.5)}, "fade", 0.05, 60.0)[0], points, source, aero)
    for point in points:  # every manoeuvre valid (the limits are checked when it flies)
        try:
            manoeuvre_from_dict(campaign.manoeuvre(point), f"{source}: {point.name}")
        except ManoeuvreError as exc:
            raise CampaignError(str(exc)) from None
    return campaign


def expected(aero: AeroParams, axis: str, incidence: float, amplitude: float) -> tuple[float, float]:
    """(in-phase, out-of-phase) of the aero file at ``incidence`` [rad] (``derivatives.AXES``' combinations;
    pitch and plunge over the swing, ``AeroParams.swing_mean``; no rate-derivative-of-rate terms in the model)."""
    if axis == "pitch":
        return (aero.swing_mean("Cm_alpha", incidence, amplitude),
                aero.swing_mean("Cm_q", incidence, amplitude) + aero.swing_mean("Cm_alpha_dot", incidence, amplitude))
    if axis == "plunge":
        return aero.coefficient("Cm_alpha", incidence), aero.coefficient("Cm_alpha_dot", incidence)
    if axis == "roll":
        return aero.coefficient("Cl_beta", incidence) * math.sin(incidence), aero.coefficient("Cl_p", incidence)
    return -aero.coefficient("Cn_beta", incidence) * math.cos(incidence), aero.coefficient("Cn_r", incidence)


def write_manoeuvre(fields: dict, path: Path) -> Path:
    """A point's manoeuvre as a manoeuvre file (``config/manoeuvres/`` format) that ``stewart-lm run`` flies."""
    path.parent.mkdir(parents=True, exist_ok=True)
    plain = {k: (np.asarray(v).tolist() if isinstance(v, (list, tuple, np.ndarray)) else v) for k, v in fields.items()}
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"manoeuvre": plain}}}, sort_keys=False))
    return path
