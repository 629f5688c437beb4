"""The one reader of recordings (no ROS needed): a rosbag2 bag of the platform -> typed time series.

Ours or a rig's (``ros2 bag record``, any namespace, any subset of the platform's topics): every topic is found by
its name in ``topics`` under any namespace, and every sample is taken at its header stamp (the time it is of, not
when it was written). The report, the derivatives and the player read recordings through ``read_recording``.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml

from .bag import StorageFile, custom_data, read_messages
from .flight_plan import FlightPlan, flight_plan_from_dict
from .geometry import quaternion_to_angles
from .manoeuvre import Manoeuvre, manoeuvre_from_dict
from .params import PlatformParams, params_from_dict
from .reference import DOF_NAMES
from .topics import (
    ACTUATORS_STATE,
    BALANCE,
    CARRIAGES,
    CLOCK,
    FREE_FLIGHT_STATE,
    MOTOR_FIELDS,
    POSE,
    POSE_ESTIMATE,
    POSE_REFERENCE,
    POSE_SETPOINT,
    actuator_topic,
    matches,
)

STATE_COLUMNS = ("position", "velocity", "effort")  # [m, m/s, N]
WRENCH_COLUMNS = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")  # [N, N m]
POSE_ROLES = {"setpoint": POSE_SETPOINT, "true": POSE, "reference": POSE_REFERENCE, "estimate": POSE_ESTIMATE}
FREE_COLUMNS = ("x", "rate", "load")  # a free flight's freed coordinate [rad], its rate [rad/s], load [N m]
KINDS = ("poses", "states", "motor", "wrench", "cycles", "free_flight")  # what ``read_recording`` can take


@dataclass(frozen=True)
class Series:
    """Samples in stamp order (one per stamp): times ``t`` (n,) [s] and ``values`` (n, k) in named columns."""

    t: np.ndarray
    values: np.ndarray
    columns: tuple[str, ...]

    @classmethod
    def of(cls, rows: list, columns: tuple[str, ...], start_ns: int = 0) -> Series:
        """From rows [stamp [ns], value...] in any order, times from ``start_ns``; a repeated stamp keeps its first
        row. (The stamps are integers until then: a wall-clock stamp, 1.7e18 ns, has no nanoseconds left as a
        float of seconds.)"""
        if not rows:
            return cls(np.zeros(0), np.zeros((0, len(columns))), columns)
        stamps = np.array([row[0] for row in rows], np.int64)
        order = np.argsort(stamps, kind="stable")
        first = order[np.unique(stamps[order], return_index=True)[1]]
        values = np.array([row[1:] for row in rows], float)[first]
        return cls((stamps[first] - start_ns) * 1e-9, values, columns)

    def __len__(self) -> int:
        return self.t.size

    def __getitem__(self, column: str) -> np.ndarray:
        return self.values[:, self.columns.index(column)]

    def at(self, t: np.ndarray) -> np.ndarray:
        """The values interpolated linearly at times ``t``: (len(t), k)."""
        return np.column_stack([np.interp(t, self.t, self.values[:, c]) for c in range(self.values.shape[1])])

    def shifted(self, dt: float) -> Series:
        """The same samples with ``dt`` [s] taken off every time."""
        return replace(self, t=self.t - dt)


@dataclass(frozen=True)
class Recording:
    """What a recording holds of the platform (a series is empty where its topic is not in the bag)."""

    path: Path
    start_ns: int  # the earliest stamp read: every series' times are from it [s]
    poses: dict[str, Series]  # POSE_ROLES -> [x, y, z, phi, theta, psi] (m, rad)
    states: dict[int, Series]  # actuator 1..6 -> STATE_COLUMNS (its own topic, else /actuators/state)
    motor: dict[int, Series]  # actuator 1..6 -> MOTOR_FIELDS (the first four where a drive gives only those)
    wrench: Series  # the balance: WRENCH_COLUMNS, body axes at the moment reference
    cycle_stamps_ns: np.ndarray  # the lockstep cycles recorded (/sim/carriages, else /clock), sorted, unique
    params: PlatformParams | None  # the run's parameters, from the metadata (ours only)
    manoeuvre: Manoeuvre | None  # the manoeuvre flown, from the metadata (ours only)
    free_flight: Series | None = None  # the emulated aircraft's state (FREE_COLUMNS), a free flight's
    plan: FlightPlan | None = None  # the free flight flown, from the metadata (ours only)
    files: list[StorageFile] = field(default_factory=list)  # what each storage file gave (and where it was cut)
    topics: list[str] = field(default_factory=list)  # every topic the files have

    @property
    def setpoint(self) -> Series:
        return self.poses["setpoint"]

    @property
    def true(self) -> Series:
        return self.poses["true"]

    def shifted(self, dt: float) -> Recording:
        """The recording with its times from ``dt`` [s] later (``start_ns`` moved with them)."""
        return replace(self, start_ns=self.start_ns + int(round(dt * 1e9)),
                       poses={r: s.shifted(dt) for r, s in self.poses.items()},
                       states={j: s.shifted(dt) for j, s in self.states.items()},
                       motor={j: s.shifted(dt) for j, s in self.motor.items()}, wrench=self.wrench.shifted(dt))


def _role(topic: str) -> tuple[str, object] | None:
    """What a recorded topic is: ("pose", role), ("state", j), ("motor", j), ("states", None), ("wrench", None),
    ("cycle", "carriages" | "clock"), or None for a topic the reader does not use."""
    for role, name in POSE_ROLES.items():
        if matches(topic, name):
            return "pose", role
    for j in range(1, 7):
        for leaf in ("state", "motor"):
            if matches(topic, actuator_topic(j, leaf)):
                return leaf, j
    for name, kind, arg in ((ACTUATORS_STATE, "states", None), (BALANCE, "wrench", None),
                            (FREE_FLIGHT_STATE, "free", None),
                            (CARRIAGES, "cycle", "carriages"), (CLOCK, "cycle", "clock")):
        if matches(topic, name):
            return kind, arg
    return None


_KIND_OF = {"pose": "poses", "state": "states", "states": "states", "motor": "motor", "wrench": "wrench",
            "cycle": "cycles", "free": "free_flight"}


def _stamp(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def read_recording(path: str | Path, kinds: Collection[str] = KINDS) -> Recording:
    """The series of a recording (``kinds``: which of KINDS to read; the others stay empty). Raises
    ``bag.BagError`` for a path that is not a bag; a cut file is read up to the cut (``files`` says so)."""
    unknown = set(kinds) - set(KINDS)
    if unknown:
        raise ValueError(f"unknown kinds {sorted(unknown)}; allowed: {', '.join(KINDS)}")
    poses: dict[str, list] = {role: [] for role in POSE_ROLES}
    states: dict[int, list] = {j: [] for j in range(1, 7)}
    together: dict[int, list] = {j: [] for j in range(1, 7)}  # from /actuators/state
    motor: dict[int, list] = {j: [] for j in range(1, 7)}
    wrench: list = []
    free: list = []
    cycles: dict[str, list[int]] = {"carriages": [], "clock": []}
    files: list[StorageFile] = []

    def wanted(topic: str) -> bool:
        role = _role(topic)
        return role is not None and _KIND_OF[role[0]] in kinds

    for topic, _, msg in read_messages(path, wanted, files):
        kind, arg = _role(topic)
        if kind == "pose":
            p, o = msg.pose.position, msg.pose.orientation
            poses[arg].append([_stamp(msg), p.x, p.y, p.z, *quaternion_to_angles(o.x, o.y, o.z, o.w)])
        elif kind == "state" and len(msg.position) and len(msg.velocity) and len(msg.effort):
            states[arg].append([_stamp(msg), msg.position[0], msg.velocity[0], msg.effort[0]])
        elif kind == "states" and min(len(msg.position), len(msg.velocity), len(msg.effort)) >= 6:
            for j in range(1, 7):
                together[j].append([_stamp(msg), msg.position[j - 1], msg.velocity[j - 1], msg.effort[j - 1]])
        elif kind == "motor" and len(msg.effort) >= 4:
            motor[arg].append([_stamp(msg), *msg.effort[:len(MOTOR_FIELDS)]])
        elif kind == "wrench":
            f, m = msg.wrench.force, msg.wrench.torque
            wrench.append([_stamp(msg), f.x, f.y, f.z, m.x, m.y, m.z])
        elif kind == "free" and min(len(msg.position), len(msg.velocity), len(msg.effort)) >= 1:
            free.append([_stamp(msg), msg.position[0], msg.velocity[0], msg.effort[0]])
        elif kind == "cycle":
            stamp = msg.clock if arg == "clock" else msg.header.stamp
            cycles[arg].append(int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec))
    meta = custom_data(path)
    params = None
    if "parameters" in meta:
        params = params_from_dict(yaml.safe_load(meta["parameters"])["/**"]["ros__parameters"])
    manoeuvre = None
    if "manoeuvre" in meta:
        stored = yaml.safe_load(meta["manoeuvre"])
        manoeuvre = manoeuvre_from_dict({k: v for k, v in stored.items() if v not in ((), [])}, "recording")
    plan = flight_plan_from_dict({"kind": "free_flight", **yaml.safe_load(meta["free_flight"])}, "recording") \
        if "free_flight" in meta else None
    every = [*poses.values(), *states.values(), *together.values(), *motor.values(), wrench, free]
    start = min((row[0] for rows in every for row in rows), default=0)
    return Recording(
        path=Path(path), start_ns=start,
        poses={role: Series.of(rows, DOF_NAMES, start) for role, rows in poses.items()},
        states={j: Series.of(rows or together[j], STATE_COLUMNS, start) for j, rows in states.items()},
        motor={j: Series.of(rows, MOTOR_FIELDS[:len(rows[0]) - 1] if rows else MOTOR_FIELDS, start)
               for j, rows in motor.items()},
        wrench=Series.of(wrench, WRENCH_COLUMNS, start),
        cycle_stamps_ns=np.unique(np.array(cycles["carriages"] or cycles["clock"], dtype=np.int64)),
        params=params, manoeuvre=manoeuvre, free_flight=Series.of(free, FREE_COLUMNS, start), plan=plan, files=files,
        topics=sorted(set().union(*(f.topics for f in files))))
