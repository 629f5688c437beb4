"""The CiA 402 drive profile (IEC 61800-7-201) as the rig's drives speak it: objects, modes of operation, the
device's state machine as a drive's firmware runs it, and the units of the process data.

State machine (the profile's Fig. "state machine"; the numbers are its transitions): power on -> not ready to
switch on (0) -> switch on disabled (1, automatic); the controlword (0x6040) commands shutdown (2, 6, 8), switch
on (3), enable operation (4, 16), disable operation (5), disable voltage (7, 9, 10, 12) and quick stop (7, 10,
11); a fault from any state -> fault reaction active (13) -> fault (14, automatic once the reaction is done);
fault reset, a rising edge of controlword bit 7 -> switch on disabled (15). Quick stop active -> switch on
disabled (12) once the axis is at rest (quick stop option code 2 of 0x605A: stop on the quick-stop ramp, then
disable). The statusword (0x6041) shows the state in bits 0-3, 5, 6 (masks and values below).

Units: positions in increments (int32, ``increments_per_metre``), velocities in increments per second (int32),
forces in per mille of the rated force (int16; 0x6076, the "motor rated torque" a linear drive gives in mN).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum, IntEnum

# objects of the profile (index; sub-index 0) the rig's process data and set-up use
CONTROLWORD, STATUSWORD = 0x6040, 0x6041
MODES_OF_OPERATION, MODES_OF_OPERATION_DISPLAY = 0x6060, 0x6061
ERROR_CODE = 0x603F
QUICK_STOP_OPTION_CODE = 0x605A
POSITION_ACTUAL, VELOCITY_ACTUAL, TORQUE_ACTUAL = 0x6064, 0x606C, 0x6077
TARGET_POSITION, TARGET_VELOCITY, TARGET_TORQUE = 0x607A, 0x60FF, 0x6071
VELOCITY_OFFSET, TORQUE_OFFSET = 0x60B1, 0x60B2
LOAD_MASS = 0x2110  # manufacturer-specific: the mass the drive's speed loop is scheduled with (scheduling.py)
RATED_TORQUE = 0x6076
HOME_OFFSET, HOMING_METHOD = 0x607C, 0x6098
INTERPOLATION_SUB_MODE = 0x60C0  # csp between bus cycles: 0 linear (the profile's), -1 quadratic through the
INTERPOLATION = {"linear": 0, "quadratic": -1}  # three newest (manufacturer-specific: the core's drive_modes)


class Mode(IntEnum):
    """Modes of operation (0x6060 / 0x6061) the rig uses."""

    HOMING = 6
    CSP = 8  # cyclic synchronous position
    CSV = 9  # cyclic synchronous velocity
    CST = 10  # cyclic synchronous torque (force, for a linear motor)


DRIVE_MODE = {"csp": Mode.CSP, "csv": Mode.CSV, "cst": Mode.CST}  # control.drive_mode -> its mode of operation


class State(Enum):
    """Device states, each with (mask, value) of its statusword bits."""

    NOT_READY_TO_SWITCH_ON = (0x4F, 0x00)
    SWITCH_ON_DISABLED = (0x4F, 0x40)
    READY_TO_SWITCH_ON = (0x6F, 0x21)
    SWITCHED_ON = (0x6F, 0x23)
    OPERATION_ENABLED = (0x6F, 0x27)
    QUICK_STOP_ACTIVE = (0x6F, 0x07)
    FAULT_REACTION_ACTIVE = (0x4F, 0x0F)
    FAULT = (0x4F, 0x08)

    @property
    def label(self) -> str:
        return self.name.replace("_", " ").lower()


def state_of(statusword: int) -> State:
    """The device state a statusword shows; ValueError for a pattern of none (bits 0-3, 5, 6)."""
    for state in State:
        mask, value = state.value
        if statusword & mask == value:
            return state
    raise ValueError(f"statusword 0x{statusword:04X} shows no CiA 402 state (bits 0-3, 5, 6)")


# controlword commands as a master sends them (bits 0-3 and 7: switch on, enable voltage, quick stop (active
# low), enable operation, fault reset)
SHUTDOWN, SWITCH_ON, ENABLE_OPERATION, DISABLE_OPERATION = 0x06, 0x07, 0x0F, 0x07
DISABLE_VOLTAGE, QUICK_STOP, FAULT_RESET = 0x00, 0x02, 0x80

# statusword flags besides the state
VOLTAGE_ENABLED, WARNING, REMOTE, TARGET_REACHED, INTERNAL_LIMIT = 1 << 4, 1 << 7, 1 << 9, 1 << 10, 1 << 11
FOLLOWING = 1 << 12  # cyclic modes: the drive follows the command value
FOLLOWING_ERROR = 1 << 13  # csp: the following error is beyond its window (0x6065)


def command_of(controlword: int) -> str | None:
    """The command a controlword carries (bit 7 aside: the fault reset is its edge, ``Device.control``), by the
    profile's table: disable voltage xxxx xx0x, quick stop xxxx x01x, shutdown xxxx x110, switch on / disable
    operation xxxx 0111, enable operation xxxx 1111."""
    if not controlword & 0x02:
        return "disable voltage"
    if not controlword & 0x04:
        return "quick stop"
    if not controlword & 0x01:
        return "shutdown"
    return "enable operation" if controlword & 0x08 else "switch on"


# the profile's transitions by command: (from, command) -> (to, transition number)
TRANSITIONS = {
    (State.SWITCH_ON_DISABLED, "shutdown"): (State.READY_TO_SWITCH_ON, 2),
    (State.READY_TO_SWITCH_ON, "switch on"): (State.SWITCHED_ON, 3),
    (State.SWITCHED_ON, "enable operation"): (State.OPERATION_ENABLED, 4),
    (State.OPERATION_ENABLED, "switch on"): (State.SWITCHED_ON, 5),  # disable operation
    (State.SWITCHED_ON, "shutdown"): (State.READY_TO_SWITCH_ON, 6),
    (State.READY_TO_SWITCH_ON, "disable voltage"): (State.SWITCH_ON_DISABLED, 7),
    (State.READY_TO_SWITCH_ON, "quick stop"): (State.SWITCH_ON_DISABLED, 7),
    (State.OPERATION_ENABLED, "shutdown"): (State.READY_TO_SWITCH_ON, 8),
    (State.OPERATION_ENABLED, "disable voltage"): (State.SWITCH_ON_DISABLED, 9),
    (State.SWITCHED_ON, "disable voltage"): (State.SWITCH_ON_DISABLED, 10),
    (State.SWITCHED_ON, "quick stop"): (State.SWITCH_ON_DISABLED, 10),
    (State.OPERATION_ENABLED, "quick stop"): (State.QUICK_STOP_ACTIVE, 11),
    (State.QUICK_STOP_ACTIVE, "disable voltage"): (State.SWITCH_ON_DISABLED, 12),
}

# the master's way to operation enabled, one command a step (quick stop active goes through switch on disabled)
TOWARD_OPERATION = {
    State.SWITCH_ON_DISABLED: SHUTDOWN,
    State.READY_TO_SWITCH_ON: SWITCH_ON,
    State.SWITCHED_ON: ENABLE_OPERATION,
    State.OPERATION_ENABLED: ENABLE_OPERATION,
    State.QUICK_STOP_ACTIVE: DISABLE_VOLTAGE,
    State.FAULT: FAULT_RESET,
}


@dataclass
class Device:
    """A drive's state machine as its firmware runs it. ``control`` takes each controlword the master writes;
    ``fault``, ``reaction_done`` and ``at_rest`` are the firmware's own events. ``powered``: the power stage on
    (the motor under current control); ``enabled``: it follows the command values."""

    state: State = State.NOT_READY_TO_SWITCH_ON
    controlword: int = 0
    error_code: int = 0  # 0x603F of the latest fault (0: none)

    def boot(self) -> None:
        """Power on, the self-test passed: transitions 0 and 1."""
        self.state, self.controlword, self.error_code = State.SWITCH_ON_DISABLED, 0, 0

    def control(self, controlword: int) -> int | None:
        """Apply a controlword; returns the transition it made, or None (no transition from this state)."""
        edge = controlword & FAULT_RESET and not self.controlword & FAULT_RESET
        self.controlword = controlword
        if self.state == State.FAULT:
            if not edge:
                return None
            self.state, self.error_code = State.SWITCH_ON_DISABLED, 0
            return 15
        if self.state in (State.NOT_READY_TO_SWITCH_ON, State.FAULT_REACTION_ACTIVE):
            return None
        to = TRANSITIONS.get((self.state, command_of(controlword)))
        if to is None:
            return None
        self.state = to[0]
        return to[1]

    def fault(self, error_code: int) -> None:
        """A fault (EMCY ``error_code``, e.g. 0x2310 over-current): transition 13, from any state but fault."""
        if self.state not in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            self.state, self.error_code = State.FAULT_REACTION_ACTIVE, error_code

    def reaction_done(self) -> None:
        """The fault reaction ended (the axis stopped, the power stage off): transition 14."""
        if self.state == State.FAULT_REACTION_ACTIVE:
            self.state = State.FAULT

    def quick_stop(self) -> bool:
        """The drive's own quick stop (a lost master: 0x6007 option 3): operation enabled -> quick stop active (11),
        switched on and ready to switch on -> switch on disabled (10, 7); whether it made a transition."""
        if self.state == State.OPERATION_ENABLED:
            self.state = State.QUICK_STOP_ACTIVE
        elif self.state in (State.SWITCHED_ON, State.READY_TO_SWITCH_ON):
            self.state = State.SWITCH_ON_DISABLED
        else:
            return False
        return True

    def at_rest(self) -> None:
        """A quick stop has brought the axis to rest: transition 12 (quick stop option code 2)."""
        if self.state == State.QUICK_STOP_ACTIVE:
            self.state = State.SWITCH_ON_DISABLED

    @property
    def powered(self) -> bool:
        return self.state in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE)

    @property
    def enabled(self) -> bool:
        return self.state == State.OPERATION_ENABLED

    def statusword(self, flags: int = 0) -> int:
        """The statusword of the state, with ``flags`` (the bits above) and remote (the master has control, once
        the drive is ready for it); voltage enabled in switched on and while the power stage is on."""
        word = self.state.value[1] | flags
        if self.state != State.NOT_READY_TO_SWITCH_ON:
            word |= REMOTE
        if self.powered or self.state == State.SWITCHED_ON:
            word |= VOLTAGE_ENABLED
        return word


def controlword_toward_operation(state: State, previous: int) -> int:
    """The master's next controlword on the way to operation enabled from ``state`` (``previous``: the one it
    wrote last; a fault reset is an edge of bit 7, so from fault it alternates 0 and the reset)."""
    if state in (State.NOT_READY_TO_SWITCH_ON, State.FAULT_REACTION_ACTIVE):
        return DISABLE_VOLTAGE  # nothing to command: the drive moves on by itself
    if state == State.FAULT and previous & FAULT_RESET:
        return DISABLE_VOLTAGE
    return TOWARD_OPERATION[state]


ERROR_CODES = {  # 0x603F / EMCY codes of CiA 402 and CiA 301 the rig's drives report
    0x0000: "no error",
    0x2310: "continuous over-current",
    0x3210: "DC link over-voltage",
    0x3220: "DC link under-voltage",
    0x4310: "drive over-temperature",
    0x7305: "incremental sensor 1 fault",
    0x8130: "heartbeat or life guard error",
    0x8611: "following error",
    0xFF00: "manufacturer-specific",
}


def error_meaning(code: int) -> str:
    """0x603F / EMCY error code -> what it means (the class of the code when it is not listed)."""
    if code in ERROR_CODES:
        return ERROR_CODES[code]
    classes = {0x1: "generic", 0x2: "current", 0x3: "voltage", 0x4: "temperature", 0x5: "device hardware",
               0x6: "device software", 0x7: "additional modules", 0x8: "monitoring", 0x9: "external",
               0xF: "additional functions"}
    return f"{classes.get(code >> 12, 'unknown')} error 0x{code:04X}"


INT32, INT16, UINT16 = (-(2**31), 2**31 - 1), (-(2**15), 2**15 - 1), (1, 2**16 - 1)
MASS_UNIT = 0.1  # [kg] of 0x2110
QUANTITY = {TARGET_POSITION: "position", POSITION_ACTUAL: "position", TARGET_VELOCITY: "velocity",
            VELOCITY_OFFSET: "velocity", VELOCITY_ACTUAL: "velocity", TARGET_TORQUE: "force",
            TORQUE_OFFSET: "force", TORQUE_ACTUAL: "force", LOAD_MASS: "mass"}  # process-data object -> what it
# carries


@dataclass(frozen=True)
class DriveUnits:
    """SI <-> the drive's process-data units, from the rig's configuration: ``increments_per_metre`` (the
    encoder's resolution: 1e7 for 0.1 um), ``rated_force`` [N] (0x6076)."""

    increments_per_metre: float
    rated_force: float

    def __post_init__(self):
        for name in ("increments_per_metre", "rated_force"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"drive units: {name} = {value!r}; allowed: a finite number > 0")

    def _fit(self, value: float, scale: float, limits: tuple[int, int], what: str) -> int:
        count = round(value * scale) if math.isfinite(value) else value
        if not limits[0] <= count <= limits[1]:
            raise ValueError(f"{what} {value!r} is {count} in the drive's units; allowed {limits[0]} .. {limits[1]}")
        return count

    def position(self, x: float) -> int:
        """[m] -> increments (0x607A, 0x6064)."""
        return self._fit(x, self.increments_per_metre, INT32, "position [m]")

    def velocity(self, v: float) -> int:
        """[m/s] -> increments per second (0x60FF, 0x60B1, 0x606C)."""
        return self._fit(v, self.increments_per_metre, INT32, "velocity [m/s]")

    def force(self, F: float) -> int:
        """[N] -> per mille of the rated force (0x6071, 0x60B2, 0x6077)."""
        return self._fit(F, 1000.0 / self.rated_force, INT16, "force [N]")

    def mass(self, m: float) -> int:
        """[kg] -> tenths of a kilogram (0x2110; 0.1 .. 6553.5 kg)."""
        return self._fit(m, 1.0 / MASS_UNIT, UINT16, "mass [kg]")

    def metres(self, increments: int) -> float:
        return increments / self.increments_per_metre

    def metres_per_second(self, counts: int) -> float:
        return counts / self.increments_per_metre

    def newtons(self, per_mille: int) -> float:
        return per_mille * self.rated_force / 1000.0

    def kilograms(self, tenths: int) -> float:
        return tenths * MASS_UNIT

    def to_drive(self, index: int, value: float) -> int:
        """An SI value of process-data object ``index`` (``QUANTITY``) in the drive's units."""
        return getattr(self, QUANTITY[index])(value)

    def to_si(self, index: int, raw: int) -> float:
        """Process-data object ``index``'s raw value in SI."""
        return {"position": self.metres, "velocity": self.metres_per_second, "force": self.newtons,
                "mass": self.kilograms}[QUANTITY[index]](raw)
