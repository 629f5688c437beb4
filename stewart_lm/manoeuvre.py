"""Wind-tunnel manoeuvres: pose trajectories about home, loaded from ``config/manoeuvres/*.yaml``.

A manoeuvre file is a ROS 2 parameter file (``/**: ros__parameters: manoeuvre: {...}``) so that the
``manoeuvre`` node and the core read the same thing. Kinds:

- ``sine``: pose = home + offset + w(t) A sin(2 pi f t + phase), per DOF (forced oscillation, plunge,
  combined pitch-plunge with a phase between DOFs, the paper's Fig. 6 inputs);
- ``multisine``: the sum over ``frequencies`` of A / n sin(2 pi f_i t + phi_i) with Schroeder phases
  phi_i = -pi i (i - 1) / n (low crest factor);
- ``chirp``: A sin(phi(t)), frequency swept logarithmically from ``frequency`` to ``f_end``.

w(t) is a raised-cosine fade-in over ``fade`` seconds from home and fade-out back to home at the end. With a
``trim_time`` the offset (a trim: the mean incidence of a wind-tunnel test) is faded in and out so, and the
oscillation ``trim_time`` later and earlier: held at the trim before and after (w_trim(t) offset + w(t) signal).
``centre`` (platform frame, default the origin) is the point the rotations turn about: a forced oscillation of
a wind-tunnel model turns about its moment reference (``aero.moment_reference``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from .geometry import about_point
from .params import config_dir, config_file
from .reference import DOF_NAMES

KINDS = ("sine", "multisine", "chirp")


class ManoeuvreError(ValueError):
    """A manoeuvre file or field is invalid; the message names the file, the field and what is allowed."""


@dataclass(frozen=True)
class Manoeuvre:
    name: str
    kind: str
    amplitude: np.ndarray  # (6,) m, rad
    frequency: float  # Hz (start frequency of a chirp)
    duration: float  # s, fades included
    fade: float = 1.0  # s
    offset: np.ndarray = field(default_factory=lambda: np.zeros(6))
    phase: np.ndarray = field(default_factory=lambda: np.zeros(6))  # rad, per DOF
    frequencies: tuple[float, ...] = ()  # multisine components [Hz]
    f_end: float = 0.0  # chirp end frequency [Hz]
    description: str = ""
    centre: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m] platform frame: rotations about it
    trim_time: float = 0.0  # [s] from the offset's start to the oscillation's (and from its end to the offset's)

    def envelope(self, t: np.ndarray, trim: bool = False) -> np.ndarray:
        """Raised-cosine fade-in and fade-out of the oscillation, 0 outside [trim_time, duration - trim_time]
        (``trim``: of the offset, over [0, duration])."""
        t = np.asarray(t, float) - (0.0 if trim else self.trim_time)
        span = self.duration - (0.0 if trim else 2.0 * self.trim_time)
        w = np.ones_like(t)
        if self.fade > 0:
            w = np.where(t < self.fade, 0.5 - 0.5 * np.cos(np.pi * np.clip(t, 0, None) / self.fade), w)
            tail = span - t
            w = np.where(tail < self.fade, 0.5 - 0.5 * np.cos(np.pi * np.clip(tail, 0, None) / self.fade), w)
        return np.where((t >= 0) & (t <= span), w, 0.0)

    def signal(self, t: np.ndarray) -> np.ndarray:
        """(len(t), 6) unfaded excursion about home + offset."""
        t = np.asarray(t, float)[..., None]
        if self.kind == "sine":
            return self.amplitude * np.sin(2 * np.pi * self.frequency * t + self.phase)
        if self.kind == "multisine":
            n = len(self.frequencies)
            total = 0.0
            for i, f in enumerate(self.frequencies, start=1):
                total = total + np.sin(2 * np.pi * f * t + self.phase - np.pi * i * (i - 1) / n)
            return self.amplitude / n * total
        lead = self.fade + self.trim_time  # the sweep between the fades
        f0, f1, T = self.frequency, self.f_end, max(self.duration - 2 * lead, 1e-9)
        k = math.log(f1 / f0) / T
        tt = np.clip(t - lead, 0.0, None)
        phi = 2 * np.pi * f0 * (np.exp(k * tt) - 1.0) / k
        return self.amplitude * np.sin(phi + self.phase)

    def instantaneous_frequency(self, t: np.ndarray) -> np.ndarray:
        """Frequency [Hz] at time t (the sweep for a chirp, else the fundamental)."""
        t = np.asarray(t, float)
        if self.kind != "chirp":
            return np.full_like(t, self.frequency)
        lead = self.fade + self.trim_time
        T = max(self.duration - 2 * lead, 1e-9)
        return self.frequency * (self.f_end / self.frequency) ** (np.clip(t - lead, 0, T) / T)

    def poses(self, home: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Pose reference (len(t), 6) at times t [s]: home + offset + w(t) signal(t), the rotations about
        ``centre`` (a point of the platform frame, e.g. the model's moment reference, that then moves only with
        the translations): position p = p_raw + c - R(angles) c, with R = Rz Ry Rx at home level."""
        t = np.asarray(t, float)
        poses = (np.asarray(home, float) + self.envelope(t, trim=True)[..., None] * self.offset
                 + self.envelope(t)[..., None] * self.signal(t))
        return about_point(poses, self.centre) if np.any(self.centre) else poses

    def reference(self, home: np.ndarray):
        """Callable t -> pose for ``Platform.simulate``."""
        return lambda t: self.poses(home, t)


def _vector(source: str, data: dict, key: str, default=None) -> np.ndarray:
    value = data.get(key, default)
    try:
        arr = np.asarray(value, float)
    except (TypeError, ValueError):
        raise ManoeuvreError(f"{source}: '{key}' = {value!r} must be 6 numbers ({', '.join(DOF_NAMES)})") from None
    if arr.shape != (6,) or not np.all(np.isfinite(arr)):
        raise ManoeuvreError(f"{source}: '{key}' = {value!r} must be 6 finite numbers ({', '.join(DOF_NAMES)}), "
                             f"in m and rad")
    return arr


def number_field(source: str, data: dict, key: str, low: float, high: float, default=None, open_low=True) -> float:
    value = data.get(key, default)
    if value is None:
        raise ManoeuvreError(f"{source}: '{key}' is missing")
    try:
        if isinstance(value, bool):
            raise TypeError
        x = float(value)
    except (TypeError, ValueError):
        raise ManoeuvreError(f"{source}: '{key}' = {value!r} is not a number") from None
    if not (math.isfinite(x) and (x > low if open_low else x >= low) and x <= high):
        raise ManoeuvreError(f"{source}: '{key}' = {x} is out of range; allowed {'(' if open_low else '['}{low}, "
                             f"{high}]")
    return x


ALLOWED = {"name", "description", "kind", "amplitude", "frequency", "frequencies", "f_end", "duration", "fade",
           "offset", "phase", "centre", "trim_time"}


def check_fields(data, source: str, allowed: set[str], what: str = "manoeuvre") -> None:
    """``data`` is a mapping of ``what`` fields, all of them ``allowed``; else ManoeuvreError says what is not."""
    if not isinstance(data, dict):
        raise ManoeuvreError(f"{source}: expected a mapping of {what} fields, got {type(data).__name__}")
    unknown = set(data) - allowed
    if unknown:
        raise ManoeuvreError(f"{source}: unknown field(s) {sorted(unknown)}; allowed: {', '.join(sorted(allowed))}")


def manoeuvre_from_dict(data: dict, source: str = "manoeuvre") -> Manoeuvre:
    """Build and validate a manoeuvre; ManoeuvreError names what is wrong and what is allowed."""
    check_fields(data, source, ALLOWED)
    kind = data.get("kind", "sine")
    if kind not in KINDS:
        raise ManoeuvreError(f"{source}: 'kind' = {kind!r}; allowed: {', '.join(KINDS)}")
    duration = number_field(source, data, "duration", 0.0, 3600.0)
    fade = number_field(source, data, "fade", 0.0, 600.0, default=1.0, open_low=False)
    if 2 * fade >= duration:
        raise ManoeuvreError(f"{source}: 'fade' = {fade} s leaves nothing of 'duration' = {duration} s; "
                             f"allowed fade < duration / 2")
    trim_time = number_field(source, data, "trim_time", 0.0, 3600.0, default=0.0, open_low=False)
    if trim_time and not fade <= trim_time < (duration - 2 * fade) / 2:
        raise ManoeuvreError(f"{source}: 'trim_time' = {trim_time} s; allowed 0, or from 'fade' ({fade} s) to less "
                             f"than ('duration' - 2 'fade') / 2 = {(duration - 2 * fade) / 2:g} s")
    frequencies: tuple[float, ...] = ()
    if kind == "multisine":
        raw = data.get("frequencies")
        if not isinstance(raw, (list, tuple)) or len(raw) < 2:
            raise ManoeuvreError(f"{source}: 'frequencies' must list at least 2 frequencies [Hz] for a multisine")
        frequencies = tuple(number_field(source, {"frequencies": f}, "frequencies", 0.0, 1000.0) for f in raw)
    frequency = number_field(source, data, "frequency", 0.0, 1000.0, default=min(frequencies) if frequencies else None)
    f_end = 0.0
    if kind == "chirp":
        f_end = number_field(source, data, "f_end", frequency, 1000.0)
    amplitude = _vector(source, data, "amplitude")
    if not np.any(amplitude):
        raise ManoeuvreError(f"{source}: 'amplitude' is zero in every DOF; nothing would move")
    return Manoeuvre(
        name=str(data.get("name", Path(source).stem)), kind=kind, amplitude=amplitude, frequency=frequency,
        duration=duration,
        fade=fade, offset=_vector(source, data, "offset", [0.0] * 6), phase=_vector(source, data, "phase", [0.0] * 6),
        frequencies=frequencies, f_end=f_end, description=str(data.get("description", "")),
        centre=centre_field(source, data.get("centre", [0.0, 0.0, 0.0])), trim_time=trim_time)


def centre_field(source: str, value) -> np.ndarray:
    try:
        arr = np.asarray(value, float)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > 10.0):
        raise ManoeuvreError(f"{source}: 'centre' = {value!r} must be 3 numbers [m] (platform frame, |x| <= 10)")
    return arr


def manoeuvre_fields(path: str | Path) -> tuple[dict, str]:
    """The fields of the manoeuvre file ``path`` (a file, or a name from config/manoeuvres/) and the file's name;
    raises ManoeuvreError when there is no such file or it is not a manoeuvre file."""
    p, available = config_file(path, "manoeuvres")
    if not p.is_file():
        raise ManoeuvreError(f"manoeuvre file {path} not found; shipped manoeuvres: {', '.join(available)}")
    try:
        document = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ManoeuvreError(f"{p}: not valid YAML: {exc}") from None
    try:
        data = document["/**"]["ros__parameters"]["manoeuvre"]
    except (KeyError, TypeError):
        raise ManoeuvreError(f"{p}: expected '/**: ros__parameters: manoeuvre: {{...}}'") from None
    return data, str(p)


def shipped_manoeuvres(free_flight: bool = False) -> list[str]:
    """The names in config/manoeuvres/: the pose trajectories, or (``free_flight``) the free flights."""
    return [p.stem for p in sorted((config_dir() / "manoeuvres").glob("*.yaml"))
            if (manoeuvre_fields(p)[0].get("kind") == "free_flight") == free_flight]


def load_manoeuvre(path: str | Path) -> Manoeuvre:
    """Load ``path`` (a file, or a name from config/manoeuvres/); raises ManoeuvreError on any problem (a free
    flight, kind ``free_flight``, is a ``flight_plan.FlightPlan``: no pose trajectory)."""
    data, source = manoeuvre_fields(path)
    if isinstance(data, dict) and data.get("kind") == "free_flight":
        raise ManoeuvreError(f"{source}: a free flight (kind free_flight) has no pose trajectory: the free_flight "
                             "node flies it (stewart-lm run)")
    return manoeuvre_from_dict(data, source)
