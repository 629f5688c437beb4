"""``cia402_drive``: the driver of one CiA 402 drive on the master's bus (``bus_master``), a lifecycle node in
``<platform>/actuator_j`` offering linear_motor's drive contract (``state`` out every bus cycle, ``command`` in,
``reset``, /diagnostics), so that nothing above it changes. By lifecycle transition:
- configure: NMT reset of its node and the boot-up awaited; the set-up by SDO (``canopen_master.configure``: the
  drive mode's PDOs, 0x60C2, the heartbeat 0x1017 and the drive's watch on the master's 0x1016, the mode of
  operation confirmed in 0x6061); its rated force read (0x6076); NMT start. INACTIVE: switched on, the brake
  holding, the state published.
- activate: the walk to operation enabled (shutdown, switch on, enable operation), the drive starting on the
  controller's newest command, or where it stands. ENABLED: every bus cycle the newest command goes out in its
  RPDOs, re-timed to the cycle (``send_rpdos``).
- deactivate: disable operation (switched on): INACTIVE.
HOLD, latched until ``reset``, is the drive's quick stop (it stops on its ramp and holds, then disables): entered
on commands missing for ``command_timeout`` s (counted from the first command after it is enabled, and not over
this process's own stalls: ``timing.AwakeClock``), an invalid command, the drive lost (no heartbeat for
``heartbeat_timeout`` s: ERROR naming it), a fault or EMCY (its 0x603F code and meaning on /diagnostics), or a
quick stop of the drive's own. ``reset`` resets a fault and walks to operation enabled again.
State: encoder position [m] (increments over ``increments_per_metre``, plus the actuator's ``home_offsets``
entry: homing by a stored offset, so that it is dV_j), speed over the measured period between two SYNCs, force
(per mille of 0x6076), and in csv / csp the limit flag (statusword bit 11), stamped with the SYNC that sampled it.
"""

from __future__ import annotations

import threading
import time
from collections import deque

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.lifecycle import State as Lifecycle
from rclpy.lifecycle import TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from .. import cia402 as c
from ..canopen_master import configure
from ..canopen_rig import COMMAND_ROWS
from ..cia402 import DriveUnits, State, controlword_toward_operation, error_meaning, state_of
from ..drive_modes import EXTRAPOLATION_LIMIT
from ..retime import bus_setpoint, rate_change
from . import interface as ifc
from .bus_master import BusMaster
from .diagnostics import Diagnostics
from .managed import ManagedNode
from .parameters import declare
from .timing import AwakeClock, wall_timer

ENABLED, HOLD, INACTIVE, UNCONFIGURED = "ENABLED", "HOLD", "INACTIVE", "UNCONFIGURED"
TOWARD_SWITCHED_ON = {State.SWITCH_ON_DISABLED: c.SHUTDOWN, State.READY_TO_SWITCH_ON: c.SWITCH_ON,
                      State.SWITCHED_ON: c.SWITCH_ON, State.OPERATION_ENABLED: c.DISABLE_OPERATION,
                      State.QUICK_STOP_ACTIVE: c.DISABLE_VOLTAGE}  # inactive; from fault only a reset leaves
FAULTED = (State.FAULT, State.FAULT_REACTION_ACTIVE)


class Cia402Drive(ManagedNode):
    """The driver of drive ``j`` (1-6) on ``master``'s bus, in ``<platform>/actuator_<j>``."""

    def __init__(self, master: BusMaster, j: int, **kwargs):
        super().__init__("cia402_drive", **kwargs)
        self.master, self.j, self.node = master, j, master.nodes[j - 1]
        self.timeout = declare(self, "command_timeout", 0.03, "[s] wall time without a command before the drive "
                                                              "goes to HOLD", 0.001, 3600.0)
        mode = master.params.control.drive_mode
        self.drive_mode, self.rows = mode, COMMAND_ROWS[mode]
        self.offset = master.home_offsets[j - 1]
        self.state_cdr, self.command_cdr = ifc.state_cdr(j, mode), ifc.command_cdr(j, mode)
        self.command_fields = ifc.COMMAND_FIELDS[mode]
        self.names = {leaf: ifc.join(self.get_namespace(), leaf) for leaf in ("state", "command", "reset")}
        self.diag = Diagnostics(self, hardware_id=f"can:{master.bus['channel']}:node_{self.node.id}")
        self.lock = threading.Lock()  # the executor's thread, the bus's thread, the SYNC thread
        self.units: DriveUnits | None = None
        self.state = UNCONFIGURED
        self.latched: list[str] = []  # the reasons for HOLD, each once, in order: all named until ``reset``
        self.cia: State | None = None  # the drive's state, from its statusword
        self.wanted = INACTIVE  # where the controlword leads: INACTIVE (switched on), ENABLED, HOLD (quick stop)
        self.written = 0  # the last controlword sent
        self.command: tuple[float, ...] | None = None  # the newest command (SI)
        self.command_ns, self.last_command, self.commanded = -1, 0.0, False  # the watchdog starts with a command
        self.command_rate_change = 0.0  # [m/s^2] csp: of the velocity offset, over a bus cycle of commands or more
        self.rate_base: tuple[float, int] | None = None  # (velocity offset, stamp [ns]) it is taken from
        self.x_prev: tuple[int, float] | None = None  # (stamp [ns], position [m]) of the last state
        self.awake = AwakeClock(0.01, pause=0.03)  # the heartbeat watch's time: this process's own stalls aside
        self.heard: float | None = None  # awake time of the drive's last heartbeat
        self.pending: deque[str] = deque()  # reasons for HOLD from the bus's thread, taken there by the timer
        self.hooked = False  # its TPDO's callback
        self.resetting = False  # ``reset`` asked for: the walk to operation enabled resets a fault
        self.booted = threading.Event()  # its boot-up message came (each one, in the bus's thread: none missed)
        self.interfaces: list = []
        self.node.nmt.add_heartbeat_callback(self._on_heartbeat)
        self.node.emcy.add_callback(self._on_emcy)
        self.node.tpdo.read(from_od=True)
        wall_timer(self, 0.01, self.on_timer)
        master.drivers.append(self)
        self.diag.set(DiagnosticStatus.OK, f"{UNCONFIGURED}: configure to bring drive {j} (node {self.node.id}) up")

    # lifecycle
    def on_configure(self, state: Lifecycle) -> TransitionCallbackReturn:
        m = self.master
        try:
            self.booted.clear()
            self.node.nmt.send_command(0x81)  # reset node: the drive boots from its EDS defaults
            if not self.booted.wait(m.boot_timeout):
                raise TimeoutError(f"no boot-up within {m.boot_timeout} s (boot_timeout)")
            configure(self.node, self.drive_mode, m.T_b, m.heartbeat, m.master_id, m.master_timeout,
                      interpolation=m.interpolation)
            self.units = DriveUnits(m.per_metre, self.node.sdo[c.RATED_TORQUE].raw * 1e-3)
        except Exception as exc:  # noqa: BLE001 - any failure of the set-up refuses the transition, saying why
            message = f"configure refused: drive {self.j} (node {self.node.id}): {type(exc).__name__}: {exc}"
            self.get_logger().error(message)
            self.diag.set(DiagnosticStatus.ERROR, message)
            return TransitionCallbackReturn.FAILURE
        if not self.hooked:
            self.node.tpdo[1].add_callback(self._on_tpdo)
            self.hooked = True
        self.pub_state = self.create_publisher(JointState, self.names["state"], ifc.WALL_STREAM_QOS)
        self.interfaces = [self.pub_state,
                           self.create_subscription(JointState, self.names["command"], self.on_command,
                                                    ifc.WALL_COMMAND_QOS, raw=True),
                           self.create_service(Trigger, self.names["reset"], self.on_reset)]
        with self.lock:
            self.command, self.x_prev, self.latched, self.wanted = None, None, [], INACTIVE
            self.command_rate_change, self.rate_base = 0.0, None
        self.node.nmt.state = "OPERATIONAL"
        self._enter(INACTIVE, "switched on, the brake holding; commands not followed: activate to follow them")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: Lifecycle) -> TransitionCallbackReturn:
        if self.latched:
            self._enter(HOLD, f"{'; '.join(self.latched)} (activated: HOLD stays until reset)")
            return TransitionCallbackReturn.SUCCESS
        if not self._walk(ENABLED):
            self.diag.set(DiagnosticStatus.ERROR, f"activate refused: drive {self.j} stays {self._shows()}")
            return TransitionCallbackReturn.FAILURE
        self._enter(ENABLED, "operation enabled, following commands")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: Lifecycle) -> TransitionCallbackReturn:
        self._walk(INACTIVE)
        self._enter(INACTIVE, "operation disabled: switched on, the brake holding")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: Lifecycle) -> TransitionCallbackReturn:
        self.destroy_entities(self.interfaces)
        self.interfaces = []
        self.node.nmt.state = "PRE-OPERATIONAL"
        self._enter(UNCONFIGURED, "interfaces down; configure to bring the drive up")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: Lifecycle) -> TransitionCallbackReturn:
        return self.on_cleanup(state) if self.interfaces else TransitionCallbackReturn.SUCCESS

    def _walk(self, wanted: str, within: float = 1.0) -> bool:
        """Lead the drive to ``wanted`` (ENABLED: operation enabled; INACTIVE: switched on); whether it got there
        within ``within`` s."""
        goal = State.OPERATION_ENABLED if wanted == ENABLED else State.SWITCHED_ON
        with self.lock:
            self.wanted = wanted  # sent at the next SYNC
        end = time.monotonic() + within
        while self.cia is not goal and time.monotonic() < end:
            time.sleep(0.002)
        return self.cia is goal

    def _shows(self) -> str:
        return "silent" if self.cia is None else self.cia.label

    def _enter(self, state: str, why: str) -> None:
        self.state, self.commanded = state, False
        level = DiagnosticStatus.ERROR if state == HOLD else DiagnosticStatus.OK
        self.diag.set(level, f"{state}: {why}", node_id=self.node.id)

    def to_hold(self, reason: str) -> None:
        """Into HOLD (latched until ``reset``): the drive's quick stop. Its status names every reason since the
        first (two within /diagnostics' 0.1 s would otherwise show only the newer: a lost drive went unnamed)."""
        if reason not in self.latched:
            self.get_logger().error(f"{reason}; {'entering' if not self.latched else 'in'} {HOLD} "
                                    "(quick stop, then holding)")
            self.latched.append(reason)
        with self.lock:
            self.wanted = HOLD
        if self.state in (ENABLED, HOLD):
            self._enter(HOLD, "; ".join(self.latched))
        else:
            self.diag.set(DiagnosticStatus.ERROR, f"{self.state}: {'; '.join(self.latched)}")

    # the bus
    def _controlword(self) -> int:
        if self.wanted == HOLD:
            return c.QUICK_STOP
        if self.wanted == ENABLED:
            if self.cia is None or self.cia in FAULTED and not self.resetting:  # a fault stays until reset
                return c.DISABLE_VOLTAGE
            return controlword_toward_operation(self.cia, self.written)
        return TOWARD_SWITCHED_ON.get(self.cia, c.DISABLE_VOLTAGE)

    def send_rpdos(self, sync_ns: int) -> None:
        """The SYNC thread, before the SYNC of ``sync_ns`` [ns]: the controlword and the newest command re-timed to
        the drive's bus cycle (``retime.bus_setpoint``: csp's path, the newest command's quadratic, followed over
        the cycle from this SYNC to the next by the drive's interpolation, for at most the master's
        ``ride_through`` from the command's sample, held after that; HOLD at ``command_timeout``). So the drive
        gets a command on its bus cycle every cycle, however late the controller's came."""
        if self.units is None or self.node.nmt.state != "OPERATIONAL":
            return
        with self.lock:
            self.written = word = self._controlword()
            command, ns, a = self.command, self.command_ns, self.command_rate_change
        if command is not None and self.drive_mode == "csp":
            m = self.master
            x, v = bus_setpoint(command[0], command[1], a, (sync_ns - ns) * 1e-9, m.T_b, m.delay, m.ride_through,
                                m.interpolation == "linear", (m.delay + EXTRAPOLATION_LIMIT) * m.T_b, m.T_b)
            command = (x, v, *command[2:])
        values = {c.CONTROLWORD: word}
        values.update(self._command_values(command))
        for pdo in self.node.rpdo.map.values():
            if pdo.enabled:
                for var in pdo:
                    var.raw = values[var.index]
                pdo.transmit()

    def _command_values(self, command: tuple[float, ...] | None) -> dict[int, int]:
        """The command in the drive's units; none yet: hold where the drive stands."""
        if command is None:
            x = self.x_prev[1] if self.x_prev else 0.0
            m = self.master.hold_mass
            command = {"csp": (x, 0.0, 0.0, m), "csv": (0.0, 0.0, 0.0, m), "cst": (0.0,)}[self.drive_mode]
        values = {}
        for row, index in enumerate(self.rows):
            if index is not None:
                value = command[row] - (self.offset if index == c.TARGET_POSITION else 0.0)
                values[index] = self.units.to_drive(index, value)
        return values

    def _on_tpdo(self, pdo) -> None:
        """The bus's thread: the drive's state, sampled at the SYNC it answers (the newest before it came)."""
        if not self.master.up or self.units is None:
            return
        word = pdo[c.STATUSWORD].raw
        try:
            cia = state_of(word)
        except ValueError:
            return
        ns, x = self.master.sync_before(pdo.timestamp), self.units.metres(pdo[c.POSITION_ACTUAL].raw) + self.offset
        force = self.units.newtons(pdo[c.TORQUE_ACTUAL].raw)
        v = (x - self.x_prev[1]) / ((ns - self.x_prev[0]) * 1e-9) if self.x_prev and ns > self.x_prev[0] else 0.0
        was, self.cia, self.x_prev = self.cia, cia, (ns, x)
        flag = () if self.drive_mode == "cst" else (float(bool(word & c.INTERNAL_LIMIT)),)
        if self.state != UNCONFIGURED:
            self.pub_state.publish(self.state_cdr.encode(ns, (x, v, force, *flag)))
        self.diag.cycle()
        if was is State.OPERATION_ENABLED and cia is State.QUICK_STOP_ACTIVE and self.wanted != HOLD:
            self.pending.append(f"drive {self.j} (node {self.node.id}) quick-stopped itself")
        elif cia in FAULTED and was not in FAULTED:
            self.pending.append(f"drive {self.j} (node {self.node.id}) in {cia.label}")

    def _on_heartbeat(self, nmt_state: int) -> None:
        if self.master.up:
            self.heard = self.awake.now()
            if nmt_state == 0:
                self.booted.set()

    def _on_emcy(self, entry) -> None:
        if entry.code and self.master.up:  # a cut connection hears nothing
            self.pending.append(f"EMCY 0x{entry.code:04X} from drive {self.j} (node {self.node.id}): "
                                f"{error_meaning(entry.code)}")

    # inputs
    def on_command(self, raw: bytes) -> None:
        got = ifc.read_command(self.command_cdr, raw, self.j, self.command_fields, mass=self.drive_mode != "cst")
        if isinstance(got, str):
            self.to_hold(got)
            return
        ns, values = got
        late = ifc.out_of_order(ns, self.command_ns)
        if late is not None:
            self.diag.reject("command", late)
            return
        try:
            self._command_values(values) if self.units else None
        except ValueError as exc:
            self.to_hold(f"command rejected: {exc}")
            return
        with self.lock:
            if self.drive_mode == "csp":
                self._rate_change(values[1], ns)
            self.command, self.command_ns = values, ns
        self.last_command, self.commanded = self.awake.now(), True

    def _rate_change(self, v: float, ns: int) -> None:
        """csp: the velocity offsets' rate of change from commands a bus cycle apart or more (two stamps close
        together, a late SYNC and the one after it, turn the offsets' noise into a rate that the path's quadratic
        then multiplies: a runaway of 50 mm was seen)."""
        m = self.master
        if self.rate_base is not None and (ns - self.rate_base[1]) * 1e-9 < 0.9 * m.T_b:
            return
        if self.rate_base is not None:
            self.command_rate_change = float(rate_change(v, self.rate_base[0], (ns - self.rate_base[1]) * 1e-9,
                                                         m.ride_through))
        self.rate_base = (v, ns)

    def on_timer(self) -> None:
        self.awake.tick()
        while self.pending:
            self.to_hold(self.pending.popleft())
        if self.state == UNCONFIGURED:
            return
        now = self.awake.now()
        if self.heard is not None and now - self.heard > self.master.heartbeat_timeout:
            self.heard = None
            self.to_hold(f"drive {self.j} (node {self.node.id}) lost: no heartbeat for "
                         f"{self.master.heartbeat_timeout} s")
        if self.state == ENABLED and self.commanded and now - self.last_command > self.timeout:
            self.to_hold(f"no command for {self.timeout} s")

    def on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Clears a HOLD: the fault reset and the walk to operation enabled (active), else inactive."""
        was = self.state
        if self.latched:
            self.latched = []
            goal = ENABLED if self.state == HOLD else INACTIVE
            self.resetting = True
            walked = self._walk(goal)
            self.resetting = False
            if not walked:
                response.success, response.message = False, f"drive {self.j} stays {self._shows()}"
                self.latched = ["reset failed"]
                return response
            self._enter(goal, f"reset from {HOLD}")
        response.success, response.message = True, f"{was} -> {self.state}"
        return response

