"""Fault drills for the simulated platform: what can go wrong with an actuator, at a simulated time.

``KIND:ACTUATOR@T[=VALUE]`` (``stewart-lm sim --fault``, the nodes' ``faults`` parameter, comma-separated):

- ``jam``: the carriage stops dead at its position at T (a mechanical block: a stiff spring-damper,
  ``JAM_STIFFNESS`` / ``JAM_DAMPING``, on that carriage in platform_sim);
- ``power``: the drive loses its power stage at T (linear_motor: no force from then on, ERROR);
- ``encoder``: the encoder value freezes at T (linear_motor reports, and its own loops use, the frozen value);
- ``overload``: a constant external force VALUE [N] (default 1000 N) on the carriage from T (platform_sim).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

KINDS = ("jam", "power", "encoder", "overload")
IN_PLATFORM = ("jam", "overload")  # simulated by platform_sim; the others by the drive
JAM_STIFFNESS = 1e7  # [N/m]: 0.2 mm under a drive's peak force
JAM_DAMPING = 2e4  # [N s/m]: about 0.7 of critical with the actuator-space mass
OVERLOAD_DEFAULT = 1000.0  # [N]
_PATTERN = re.compile(r"^(\w+):(\d+)@([0-9.eE+-]+)(?:=([0-9.eE+-]+))?$")


class FaultError(ValueError):
    """A fault drill that cannot be read, naming what was given and what is allowed."""


@dataclass(frozen=True)
class Fault:
    kind: str
    actuator: int  # 1..6
    t: float  # [s] simulated time
    value: float = 0.0  # the overload force [N]

    def __str__(self) -> str:
        extra = f" of {self.value:g} N" if self.kind == "overload" else ""
        return f"{self.kind}{extra} on actuator {self.actuator} at {self.t:g} s"


def parse_faults(text: str) -> list[Fault]:
    """``"jam:3@0.2,overload:1@0.5=800"`` -> faults; "" -> none. FaultError names the bad one."""
    faults = []
    for item in (part.strip() for part in text.split(",") if part.strip()):
        m = _PATTERN.match(item)
        if m is None:
            raise FaultError(f"fault {item!r}: expected KIND:ACTUATOR@T[=VALUE], KIND one of {', '.join(KINDS)}, "
                             "ACTUATOR 1-6, T [s] of simulated time, VALUE [N] for an overload")
        kind, actuator, t, value = m.group(1), int(m.group(2)), float(m.group(3)), m.group(4)
        if kind not in KINDS:
            raise FaultError(f"fault {item!r}: kind {kind!r}; allowed: {', '.join(KINDS)}")
        if not 1 <= actuator <= 6:
            raise FaultError(f"fault {item!r}: actuator {actuator}; allowed 1-6")
        if t < 0.0:
            raise FaultError(f"fault {item!r}: time {t} s; allowed >= 0 (simulated time)")
        if value is not None and kind != "overload":
            raise FaultError(f"fault {item!r}: only an overload takes a value (its force in N)")
        faults.append(Fault(kind, actuator, t, float(value) if value is not None else
                            (OVERLOAD_DEFAULT if kind == "overload" else 0.0)))
    return faults


def carriage_fault_forces(faults: list[Fault], t: float, dV, dV_dot, jam_at: dict) -> list[float]:
    """The forces [N] platform_sim adds on the six carriages at time t (jam: pulled back to where it jammed,
    ``jam_at`` remembers that position; overload: its constant force)."""
    forces = [0.0] * 6
    for f in faults:
        if f.kind not in IN_PLATFORM or t < f.t:
            continue
        j = f.actuator - 1
        if f.kind == "overload":
            forces[j] += f.value
        else:
            x0 = jam_at.setdefault(f.actuator, float(dV[j]))
            forces[j] += -JAM_STIFFNESS * (float(dV[j]) - x0) - JAM_DAMPING * float(dV_dot[j])
    return forces
