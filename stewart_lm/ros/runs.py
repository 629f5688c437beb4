"""One way to run the simulated platform from a command, composed in this process or as processes alike: start
the graph, show its progress, and end it, when the simulation is done or on Ctrl-C (SIGINT / SIGTERM): first the
platform is brought to rest and home through its own interface (platform_sim's ``duration`` set to 0 to run on,
``/platform/home``), and the run ends once the platform says it is home (``platform/state``) and its measured pose
(``platform/pose_estimate``, from the encoders) is where the reference stands; a second Ctrl-C ends at once. Home,
the simulation is ended there (its ``duration``: the simulated time then), so that the nodes end at rest.
``fly_manoeuvre`` is ``stewart-lm run``: a manoeuvre checked, flown and recorded."""

from __future__ import annotations

import datetime
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from std_srvs.srv import Trigger

from .. import topics
from ..flight_plan import is_free_flight, load_flight_plan
from ..manoeuvre import load_manoeuvre
from ..platform import Platform
from ..sizing import manoeuvre_requirements
from . import graph, rig_graph
from .executor import init_stoppable, spin
from .interface import DIAGNOSTICS_QOS, STATE_QOS, pose_from_msg, time_ns
from .player import recorded_setpoints

HOME_TIMEOUT = 120.0  # [s] of wall time the platform may take to come home after Ctrl-C
END_TIMEOUT = 30.0  # [s] of wall time the simulation may take to end once home
END_MARGIN = 0.05  # [s] of simulated time the simulation runs on at home, while the end is asked for
SERVICE_TIMEOUT = 5.0  # [s] for a service to appear, and again for its answer
SERVICE_ATTEMPTS = 3  # a call unanswered within SERVICE_TIMEOUT is made again (both calls are idempotent)
RIG_MARGIN = 4.0  # [s] run --rig canopen: from the six drives enabled to the manoeuvre's start, and after its end
FREE_FLIGHT_WINDOW = 20  # [cycles] platform_sim's recorder_window in a free flight (free_flight's setpoint_delay)
LINGER = 1.5  # [s] spun on after the end: a recorder (at most recorder_window cycles behind) takes what is queued
# (not on the rig: its recorder keeps up with the wall, and the drivers, spun on without the world, would call its
# drives lost)
HOME_TOLERANCE = 1e-5  # [m, rad] the measured pose at home: within this of the reference, on every axis
INTERRUPTED = 130  # the exit code of a run ended by Ctrl-C (128 + SIGINT), however safely


@dataclass
class Outcome:
    """How a run ended: ``finished`` (the simulation ran its course), or interrupted and what was done then."""

    finished: bool
    message: str
    codes: dict[str, int] | None = None  # the processes' exit codes (processes only)
    home: bool = False  # interrupted, and the platform came home

    @property
    def failed(self) -> list[str]:
        """The processes that ended with an error (not 0, nor the SIGINT / SIGTERM the end sent them)."""
        return [name for name, code in (self.codes or {}).items() if code not in (0, -2, -15)]

    @property
    def exit_code(self) -> int:
        """0: finished; 1: a node failed; INTERRUPTED: stopped by Ctrl-C (home or not: ``message`` says)."""
        if self.failed:
            return 1
        return 0 if self.finished else INTERRUPTED

    def __str__(self) -> str:
        return self.message + ("" if self.codes is None else f"; exit codes {self.codes}")


class Supervisor(Node):
    """This process's view of the platform it runs, in the platform's namespace and on its clock: simulated time
    from /clock, the platform's state, and the two calls that bring it home; once home is asked, the reference
    and the measured pose, to tell that the platform (not only its reference) is home."""

    def __init__(self, namespace: str, world: str = "platform_sim"):
        super().__init__("stewart_lm_run", cli_args=["--ros-args", *graph.namespace_args(namespace)])
        self.sim_time = 0.0
        self.state = ""
        clock_qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.create_subscription(Clock, topics.CLOCK, self._on_clock, clock_qos)
        self.latest_qos = clock_qos
        self.watching = False  # home asked: the reference and the estimate are subscribed to
        self.poses: dict[str, np.ndarray] = {}  # their newest poses
        self.create_subscription(String, topics.PLATFORM_STATE, self._on_state, STATE_QOS)
        self.run_on = self.create_client(SetParameters, f"{world}/set_parameters")  # its duration
        self.world_finished = False  # the world said so on /diagnostics (the rig: it runs on a while after)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, lambda m: self._on_diagnostics(m, world),
                                 DIAGNOSTICS_QOS)
        self.home = self.create_client(Trigger, topics.PLATFORM_HOME)
        self.calls: list = []  # (client, request) still to make, in order
        self.pending = None  # (client, request, future, when sent, attempts)
        self.failure = ""

    def _on_clock(self, msg: Clock) -> None:
        self.sim_time = time_ns(msg.clock) * 1e-9

    def _on_state(self, msg: String) -> None:
        self.state = msg.data

    def _on_diagnostics(self, msg: DiagnosticArray, world: str) -> None:
        self.world_finished |= any(s.name.endswith(f"/{world}") and s.message.startswith("finished")
                                   for s in msg.status)

    def _keep(self, role: str) -> Callable[[PoseStamped], None]:
        return lambda msg: self.poses.__setitem__(role, pose_from_msg(msg))

    def at_home(self) -> bool:
        """The platform says it is home, and its measured pose is there (HOME_TOLERANCE)."""
        if self.state != topics.AT_HOME or len(self.poses) < 2:
            return False
        return bool(np.abs(self.poses["estimate"] - self.poses["reference"]).max() <= HOME_TOLERANCE)

    def ask_home(self) -> None:
        """Run the simulation on (duration 0) and call /platform/home, in that order (``calling`` makes them)."""
        if not self.watching:
            self.watching = True
            for role, topic in (("reference", topics.POSE_REFERENCE), ("estimate", topics.POSE_ESTIMATE)):
                self.create_subscription(PoseStamped, topic, self._keep(role), self.latest_qos)
        self.calls = [self._duration(0.0), (self.home, Trigger.Request())]
        self.pending = None

    def ask_end(self) -> None:
        """End the simulation where it is (its duration: the simulated time now, and a little for the request)."""
        self.calls = [self._duration(self.sim_time + END_MARGIN)]
        self.pending = None

    def _duration(self, seconds: float) -> tuple:
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(seconds))
        return self.run_on, SetParameters.Request(parameters=[Parameter(name="duration", value=value)])

    def calling(self) -> bool:
        """Advance the calls asked for; True while some are still to make (``failure`` says why they stopped)."""
        now = time.monotonic()
        if self.pending is not None:
            client, request, future, sent, attempts = self.pending
            if not future.done():
                if now - sent <= SERVICE_TIMEOUT:
                    return True
                if attempts >= SERVICE_ATTEMPTS:  # a lost response (the server had not matched us yet) or no server
                    self.failure, self.calls = f"no answer from {client.srv_name} to {attempts} calls", []
                    return False
                self.pending = (client, request, client.call_async(request), now, attempts + 1)
                return True
            self.pending = None
        if not self.calls:
            return False
        client, request = self.calls[0]
        if client.service_is_ready():
            self.calls.pop(0)
            self.pending = (client, request, client.call_async(request), now, 1)
        elif not hasattr(client, "waiting_since"):
            client.waiting_since = now
        elif now - client.waiting_since > SERVICE_TIMEOUT:
            self.failure, self.calls = f"{client.srv_name} did not answer", []
        return not self.failure


def run_graph(platform: graph.ComposedGraph | graph.ProcessGraph, supervisor: Supervisor, stop,
              progress: Callable[[float], None] | None = None, every: float = 2.0,
              home_on_interrupt: bool = True) -> Outcome:
    """Spin ``platform`` (composed: its nodes here; processes: none here) with ``supervisor`` until the simulation
    ends or ``stop`` (a threading.Event, set by SIGINT / SIGTERM: ``executor.init_stoppable``) is set; then, with
    ``home_on_interrupt``, until the platform is home (HOME_TIMEOUT at most) or ``stop`` is set again. Calls
    ``progress(simulated seconds)`` every ``every`` s of wall time."""
    phase = {"name": "flying", "since": 0.0, "shown": time.monotonic(), "message": ""}
    rig = platform.rig == "canopen"

    def end(message: str) -> bool:
        phase["message"] = message
        return True

    def until() -> bool:
        now = time.monotonic()
        if progress is not None and now - phase["shown"] >= every - 0.01:
            phase["shown"] = now
            progress(supervisor.sim_time)
        if phase["name"] == "flying":
            if not platform.running() or rig and supervisor.world_finished:
                failed = platform.failed()
                return end(f"node(s) {', '.join(failed)} ended early (see their logs)" if failed else "finished")
            if stop.is_set():
                stop.clear()
                if not home_on_interrupt:
                    return end("interrupted: stopped where it stood")
                print("  interrupted: stopping the platform, then home (Ctrl-C again ends at once)", flush=True)
                supervisor.ask_home()
                phase.update(name="homing", since=now)
            return False
        if stop.is_set():
            return end("interrupted twice: ended where it stood")
        if not supervisor.calling() and supervisor.failure:
            return end(f"interrupted: stopped where it stood ({supervisor.failure})")
        if phase["name"] == "homing":
            if supervisor.at_home():  # the simulation ends there: the nodes then end at rest
                supervisor.ask_end()
                phase.update(name="ending", since=now)
            elif not platform.running():
                return end("interrupted: the simulation ended before the platform was home")
            elif now - phase["since"] > HOME_TIMEOUT:
                where = "the reference is home, the measured pose is not" if supervisor.state == topics.AT_HOME \
                    else f"the platform is {supervisor.state or 'silent'}"
                return end(f"interrupted: stopped; not home within {HOME_TIMEOUT:g} s ({where})")
            return False
        if not platform.running():
            return end("interrupted: stopped, returned home; the recorder closed the bag")
        if now - phase["since"] > END_TIMEOUT:
            return end(f"interrupted: stopped, returned home; the simulation did not end within {END_TIMEOUT:g} s")
        return False

    spin([*platform.nodes, supervisor], until=until, linger=0.0 if rig else LINGER)
    finished = phase["message"] == "finished"
    return Outcome(finished, phase["message"], home=supervisor.at_home() and not finished)


def run(files: list[str], overrides: dict, node_overrides: dict | None = None, extra: tuple[str, ...] = (),
        processes: bool = False, namespace: str = "", log_dir: Path | None = None, progress=None,
        every: float = 2.0, home_on_interrupt: bool = True, rig: str = "sim") -> Outcome:
    """Start the platform (``rig``: ``graph.RIGS``; and the ``extra`` node modules) with these parameters, composed
    here or as processes (their output in ``log_dir``), in ``namespace``, and run it to its end (``run_graph``)."""
    env = graph.use_ros_environment()
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}  # given back at the end
    try:
        if processes:
            stop = init_stoppable([])
            platform = graph.ProcessGraph(files, overrides, env, log_dir, node_overrides, extra, namespace, rig)
        else:
            stop = init_stoppable(["stewart_lm_graph", *graph.ros_args(files, {})])
            if rig == "canopen":
                platform = rig_graph.composed_rig(files, overrides, env, log_dir, node_overrides, extra, namespace)
            else:
                platform = graph.composed_nodes(files, overrides, node_overrides, extra, namespace)
        supervisor = Supervisor(namespace, rig_graph.WORLD if rig == "canopen" else "platform_sim")
        try:
            outcome = run_graph(platform, supervisor, stop, progress, every, home_on_interrupt)
        finally:
            supervisor.destroy_node()
            outcome_codes = platform.stop()
    finally:
        rclpy.try_shutdown()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    outcome.codes = outcome_codes
    return outcome


@dataclass
class Flight:
    """A manoeuvre flown and recorded (``fly_manoeuvre``): how it ended and where the bag is."""

    outcome: Outcome | None  # None: refused before anything moved (``refused`` says why)
    bag: Path | None
    refused: str = ""


def fly_manoeuvre(manoeuvre: str, out: str | Path, *, aero: str | None = None, wind_off: bool = False,
                  processes: bool = False, profile: str = "analysis", real_time_factor: float = 0.0,
                  namespace: str = "", params_files: tuple[str, ...] = (), every: float = 10.0,
                  say: Callable[[str], None] = print, rig: str = "sim", balance_seed: int | None = None) -> Flight:
    """`stewart-lm run`: check ``manoeuvre`` against every limit, fly it through the platform's nodes with the
    manoeuvre and recorder nodes (composed, or as processes), record it to ``out/<name>_<stamp>/bag``; a progress
    line every ``every`` s of wall time. ``params_files`` go to every node after config/ and ``aero`` (a later
    file wins); their ``/**`` blocks set the platform that the limits are checked on too. ``rig="canopen"``: on
    the rig over CANopen, on the wall clock: the manoeuvre starts 1 s after the controller is active, the
    simulated CAN rig ends the run ``RIG_MARGIN`` s after the manoeuvre's end (counted from its six drives enabled).
    ``balance_seed``: the balance noise's (default 0 wind on, 1 wind off)."""
    files = graph.param_files([*([aero] if aero else []), *params_files], rig)
    plat = Platform.configured(aero=aero, wind_off=wind_off,  # the rig's /** block is the platform flown
                               node_files=(*graph.rig_files(rig), *params_files))
    free = is_free_flight(manoeuvre)
    if free:  # its motion is the air's: the envelope guard keeps it to the limits (free_flight.EnvelopeGuard)
        if rig == "canopen":
            return Flight(None, None, "a free flight is not flown on the rig over CANopen: its bus cycle "
                                      f"({plat.params.control.exchange_rate:g} Hz) delays the loop far beyond what "
                                      "the prediction compensates (docs/model.md, \"Free flight\")")
        man = load_flight_plan(manoeuvre)
        problems = plat.workspace_violations(man.release_pose(plat.home))
        if problems:
            return Flight(None, None, f"free flight '{man.name}': its release pose breaks " + "; ".join(problems))
    else:
        man = load_manoeuvre(manoeuvre)
        report = manoeuvre_requirements(plat, man)
        if report.violations:
            return Flight(None, None, report.format())
        del report  # its time series (~200 MB per simulated minute at 4 kHz) are not needed while the graph runs
    stamp = datetime.datetime.now().strftime("%Y%m%d_%H%M%S")
    folder = Path(out) / f"{man.name}_{stamp}"
    bag = folder / "bag"
    duration = (man.total if free else man.duration) + 0.25
    overrides: dict = {"real_time_factor": real_time_factor}
    say(f"stewart-lm run: '{man.name}' ({man.description}), "
        + (f"{man.total:g} s, a free flight: the envelope guard keeps it to the limits" if free else
           f"{man.duration} s, checked against every limit"))
    if aero:
        a = plat.params.aero
        overrides["aero.airspeed"] = a.airspeed  # 0 wind off
        say(f"  model {aero}: {a.model_mass} kg on the balance at {list(a.moment_reference)} m, "
            + (f"wind on, {a.airspeed} m/s" if a.airspeed > 0 else "wind off (the tare)"))
    node_overrides = {"platform_sim": {"duration": duration, "start_delay": 1.0, "recorders": 1,
                                       "balance_seed": int(wind_off) if balance_seed is None else balance_seed},
                      "recorder": {"output": str(bag), "manoeuvre": manoeuvre, "profile": profile},
                      "manoeuvre": {"manoeuvre": manoeuvre, "start_delay": 0.05}}
    if free:  # the free flight is waited for like a recorder, within the shortest window (its setpoint_delay)
        node_overrides["platform_sim"].update(recorders=2, recorder_window=FREE_FLIGHT_WINDOW)
        node_overrides["free_flight"] = {"manoeuvre": node_overrides.pop("manoeuvre")["manoeuvre"]}
    if rig == "canopen":
        node_overrides[rig_graph.WORLD] = {"duration": duration + RIG_MARGIN}
        node_overrides["manoeuvre"].update(start_delay=1.0, start_after="controller")
        say(f"  on the rig over CANopen, wall clock: the manoeuvre 1 s after the controller is active, the run "
            f"{duration + RIG_MARGIN:g} s after the six drives are")
    extra = ("recorder", "free_flight" if free else "manoeuvre")
    nodes = graph.PLATFORM_NODES + len(extra)
    if rig == "canopen":
        say(f"  starting {len(graph.RIG_MODULES) + len(extra) + 1} processes ({', '.join(graph.RIG_MODULES)}, "
            "bringup, manoeuvre, recorder)" if processes else
            f"  the simulated CAN rig in its own process, {nodes} nodes (the rig's, manoeuvre, recorder) composed here")
    elif processes:
        say(f"  starting {nodes + 1} processes ({graph.PLATFORM_NODES} platform nodes, bringup, manoeuvre, "
            f"recorder)")
    else:
        say(f"  {nodes} nodes ({graph.PLATFORM_NODES} platform nodes, manoeuvre, recorder) composed in one process")
    t0 = time.monotonic()

    def show(sim_time: float) -> None:
        frac = min(sim_time / duration, 1.0)
        say(f"  [{'#' * int(30 * frac):<30}] simulated {sim_time:6.2f} / {duration:.2f} s, "
            f"wall {time.monotonic() - t0:5.0f} s")

    outcome = run(files, overrides, node_overrides, extra, processes, namespace,
                  folder / "logs" if processes else None, None if rig == "canopen" else show, every, rig=rig)
    return Flight(outcome, bag)


def play(bag: str | Path, rate: float = 1.0, with_sim: bool = False, real_time_factor: float = 0.0,
         say: Callable[[str], None] = print) -> int:
    """`stewart-lm play`: a recording's setpoints published again at their recorded timing (x ``rate``), onto a
    freshly started simulated platform (``with_sim``) or onto the running graph of this ROS_DOMAIN_ID. Returns
    an exit code."""
    times, _ = recorded_setpoints(bag)
    say(f"stewart-lm play: {len(times)} setpoints over {times[-1]:.2f} s from {bag}, at {rate}x")
    player = {"bag": str(Path(bag).resolve()), "rate": rate}
    if with_sim:
        say(f"  with the simulated platform ({graph.PLATFORM_NODES} nodes and the player, composed)")
        sim = {"duration": times[-1] / rate + 1.0, "start_delay": 1.0}
        outcome = run(graph.param_files(), {"real_time_factor": real_time_factor},
                      {"player": player, "platform_sim": sim}, ("player",), home_on_interrupt=False)
        say(f"  done: {outcome}")
        return 1 if outcome.failed else 0
    env = graph.ros_environment()
    say(f"  onto the running graph on ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']} (set it to the graph's)")
    argv = [sys.executable, "-m", "stewart_lm.ros.player", "--ros-args", "-p", f"bag:={player['bag']}",
            "-p", f"rate:={rate}"]
    return subprocess.call(argv, env=env)
