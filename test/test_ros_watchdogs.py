"""The watchdogs over real DDS, with node processes killed (docs/ros_interface.md, "Safety"): drives whose commands
stop go to HOLD and the platform stays put; a late command is no silence; a lost drive counts as unpowered, the
others hold and the controller stops commanding and says which; a watchdog does not count its own pause."""

from __future__ import annotations

import re
import signal
import time

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # runs the node graph
pytest.importorskip("rclpy")

from ros_support import (  # noqa: E402
    ERROR,
    MS,
    OK_EXIT,
    PERIOD_NS,
    node_params,
    pose_error,
    run_composed,
    run_processes,
    said,
    setpoint,
)
from stand_ins import CTRL_CMD_1, LateCommand, remap  # noqa: E402

from stewart_lm import Platform  # noqa: E402
from stewart_lm.ros import interface as ifc  # noqa: E402
from stewart_lm.ros.timing import AwakeClock  # noqa: E402

PLAT = Platform.default()
HOME = PLAT.home
# The timeouts are wall seconds and config/graph.yaml's values change; every test that depends on one sets it.
COMMAND_TIMEOUT = 0.5  # [s] linear_motor, where a test waits for HOLD
# The lost-drive run (lost_drive_run says why these): platform_sim's drive_timeout, the drives' command_timeout,
# the controller's feedback_timeout [s], how long the run is watched after the kill at least, and at most while
# what it must say has not all come
LOST_DRIVE_TIMEOUT, LOST_COMMAND_TIMEOUT, LOST_FEEDBACK_TIMEOUT, LOST_WATCH, LOST_WATCH_MAX = 1.0, 1.2, 1.5, 5.0, 60.0
LIVE = (1, 2, 4, 5, 6)
UNPOWERED = rf"^drives \[3\] silent for {LOST_DRIVE_TIMEOUT} s: unpowered$"
LIVE_HOLD = rf"^HOLD: no command within {LOST_COMMAND_TIMEOUT} s \(silent [0-9.]+ s\)$"


def lost_drive_said(diagnostics) -> bool:
    """All that the lost-drive run must say: platform_sim the lost drive, every live drive its HOLD, the
    controller the missing feedback."""
    return (said(diagnostics, "/platform_sim", UNPOWERED) and said(diagnostics, "/controller", "no feedback", ERROR)
            and all(said(diagnostics, f"/actuator_{j}/linear_motor", LIVE_HOLD, ERROR) for j in LIVE))


def slow_cycles(ticks) -> int:
    """The cycles that came a drive_timeout (less 15 %) or more after the one before: the ones platform_sim
    waited for drive 3."""
    return int(np.sum(np.diff([w for _, w in ticks]) >= 0.85 * LOST_DRIVE_TIMEOUT))


def test_drives_hold_when_the_controller_dies(tmp_path):
    """Ten processes; the platform steps up 5 mm; the controller is killed at 80 ms, when it has arrived. The six
    drives go to HOLD (command_timeout 0.5 s wall), the simulation carries on, and the platform stays put."""
    step = HOME + np.array([0.0, 0.0, 0.005, 0.0, 0.0, 0.0])
    kill_ns, timeout = 80 * MS, COMMAND_TIMEOUT
    params = node_params(tmp_path / "timeouts.yaml", {"linear_motor": {"command_timeout": timeout},
                                                      "platform_sim": {"drive_timeout": 10.0}})
    seen = {"hold": {}, "read": 0}

    def during(rec, procs):
        now = time.monotonic()
        if "kill" not in seen and rec.clock_ns is not None and rec.clock_ns >= kill_ns:
            procs.procs["controller"].kill()
            seen["kill"], seen["kill_wall"] = rec.clock_ns, now
        for name, _, message in rec.diagnostics[seen["read"]:]:
            if name.endswith("/linear_motor") and message.startswith("HOLD") and name not in seen["hold"]:
                seen["hold"][name] = now
        seen["read"] = len(rec.diagnostics)

    rec, codes = run_processes(0.2, initial_setpoint=setpoint(step), during=during, log_dir=tmp_path / "logs",
                               extra_params=[params])
    print("return codes:", codes)
    assert codes["controller"] == -signal.SIGKILL
    assert all(codes[n] in OK_EXIT for n in codes if n != "controller"), codes
    assert "kill" in seen
    delays = {n: round(w - seen["kill_wall"], 3) for n, w in seen["hold"].items()}
    print("wall time from the kill to HOLD:", delays)
    assert sorted(delays) == [f"/actuator_{j}/linear_motor" for j in range(1, 7)]
    assert min(delays.values()) > 0.0, delays  # none before the commands stopped
    # Each drive says how long it had been without a command when its watchdog (a 10 ms wall timer) fired: just
    # over command_timeout. Measured 0.501-0.514 s with a second process loading one core, while this test saw
    # the HOLDs 0.6-2.0 s after the kill: the rest lies outside the watchdog (commands still in flight at the kill,
    # /diagnostics reaching this process late under load); so the bound is on the drive's own figure: at most
    # 15 ms over the timeout measured in 40 HOLDs under load, ten watchdog periods allowed.
    silent = {}
    for j in range(1, 7):
        said = [m for m in rec.messages(f"actuator_{j}/linear_motor")
                if re.match(r"HOLD: no command within 0\.5 s", m)]
        assert said, j
        silent[j] = float(re.search(r"silent ([0-9.]+) s", said[0]).group(1))
    print("silence each drive measured when it went to HOLD:", silent)
    # The kill can land between the controller's six commands of a cycle: the drives that got theirs have no cycle
    # pending, start waiting only when the others' HOLD has let the simulation advance, and then count their
    # silence from that last command (measured 1.6-2.0 s once, the others 0.503-0.507 s). So: no watchdog fires
    # early; the drives that were waiting at the kill fire on time; any other went to HOLD after them.
    assert all(s >= timeout for s in silent.values()), silent  # said to 1 ms: 0.500 is over
    on_time = {j for j, s in silent.items() if s <= timeout + 0.1}
    assert on_time, silent
    first = min(delays[f"/actuator_{j}/linear_motor"] for j in on_time)
    assert all(delays[f"/actuator_{j}/linear_motor"] > first for j in set(silent) - on_time), (silent, delays)
    t, pose = rec.pose_series(ifc.POSE)
    assert t[-1] == 200 * MS and t[-1] - seen["kill"] >= 100 * MS  # the simulation went on well past the kill
    at_kill = pose[np.searchsorted(t, seen["kill"])]
    dx, da = pose_error(at_kill[None], step)
    print(f"at the kill: {dx:.2e} m / {da:.2e} rad from the step setpoint")
    assert dx < 1e-5 and da < 1e-4  # it had arrived
    dx, da = pose_error(pose[t >= seen["kill"]], at_kill)
    print(f"after the kill: true pose within {dx:.2e} m / {da:.2e} rad of the pose at the kill")
    assert dx < 5e-4 and da < 1e-3


def test_drive_does_not_hold_on_a_late_first_command():
    """The command for cycle 1 comes 30 ms after drive 1 could have run it: far within command_timeout (0.5 s),
    although the command before it, for cycle 0, came before the start delay (1 s) and so over 1 s earlier."""
    rec, platform = run_composed(0.01, start_delay=1.0, extra_nodes=lambda: [LateCommand(0.03)],
                              ros_args=remap("controller", ifc.actuator_topic(1, "command"), CTRL_CMD_1),
                              node_overrides={"linear_motor": {"command_timeout": COMMAND_TIMEOUT}})
    assert platform.sim.finished
    print("drive 1 diagnostics:", sorted(set(rec.messages("actuator_1/linear_motor"))))
    assert platform.drives[0].state == "ENABLED"


@pytest.fixture(scope="module")
def lost_drive_run(tmp_path_factory):
    """The platform's processes; linear_motor_3 is killed at 20 ms. platform_sim's drive_timeout is 1 s, the
    drives' command_timeout 1.2 s, the controller's feedback_timeout 1.5 s. 5 s of wall time after the kill, or
    later once all it must say has come and three cycles have waited for drive 3 (``lost_drive_said``,
    ``slow_cycles``: on a cold clone with a core busy nothing had come in 5 s once, and a cycle took 5.6 s of
    wall time once, the watchdogs counting awake time, without their own processes' stalls), 60 s at most, the
    diagnostics seen so far are kept and platform_sim is stopped (SIGINT): it would otherwise crawl one cycle per
    second.

    The order that must hold: the live drives' last command is that of the cycle published at P; the next cycle
    comes at P + 1 s (drive 3's timeout) and would time out at P + 2 s, so they must be in HOLD (running on
    their own) before then: command_timeout 1.2 s leaves 0.8 s of wall time for a loaded machine (with 0.3 s /
    0.35 s, 0.25 s, the two workers of the suite and a busy core made a live drive count as unpowered); and the
    live drives answer once per drive_timeout, within the controller's feedback_timeout."""
    tmp = tmp_path_factory.mktemp("lost_drive")
    params = node_params(tmp / "timeouts.yaml", {"platform_sim": {"drive_timeout": LOST_DRIVE_TIMEOUT},
                                                 "controller": {"feedback_timeout": LOST_FEEDBACK_TIMEOUT},
                                                 "linear_motor": {"command_timeout": LOST_COMMAND_TIMEOUT}})
    kill_ns = 20 * MS
    seen = {"ticks": []}

    def during(rec, procs):
        now = time.monotonic()
        if "kill" not in seen and rec.clock_ns is not None and rec.clock_ns >= kill_ns:
            procs.procs["linear_motor_3"].kill()
            seen["kill"], seen["kill_wall"] = rec.clock_ns, now
        if "kill" in seen and (not seen["ticks"] or seen["ticks"][-1][0] != rec.carriages_ns):
            seen["ticks"].append((rec.carriages_ns, now))  # every cycle (/clock comes every 4)
        watched = now - seen.get("kill_wall", now)
        if "kill" in seen and "stop" not in seen and watched > LOST_WATCH and now - seen.get("checked", 0.0) > 0.5:
            seen["checked"] = now
            if (lost_drive_said(rec.diagnostics) and slow_cycles(seen["ticks"]) >= 3) or watched > LOST_WATCH_MAX:
                seen["stop"], seen["stop_wall"], seen["diagnostics"] = rec.carriages_ns, now, list(rec.diagnostics)
                procs.procs["platform_sim"].send_signal(signal.SIGINT)

    rec, codes = run_processes(1.0, during=during, log_dir=tmp / "logs", extra_params=[params],
                               lockstep_topics=(ifc.CARRIAGES, ifc.actuator_topic(3, "state"),
                                                *(ifc.actuator_topic(j, "command") for j in range(1, 7))))
    print("return codes:", codes)
    assert "stop" in seen, "the run ended before the drive was lost"
    return rec, codes, seen


def test_lost_drive_is_unpowered_and_the_controller_stops(lost_drive_run):
    rec, codes, seen = lost_drive_run
    assert codes["linear_motor_3"] == -signal.SIGKILL
    assert all(codes[n] in OK_EXIT for n in codes if n != "linear_motor_3"), codes
    diagnostics = seen["diagnostics"]  # what was said while the simulation still ran
    assert said(diagnostics, "/platform_sim", UNPOWERED)
    # the simulation goes on without drive 3, one cycle per drive_timeout (1 s): in the watch after the kill the
    # recorder sees its backlog (up to the recording gate's window) quickly, then cycles 1 s apart. (Not
    # counted from drive 3's last state as the recorder has it: a SIGKILL can lose the last states in flight
    # to the recorder but not to platform_sim, and a count from there came out 51 once, on a loaded machine.)
    last_state = max(rec.joint[ifc.actuator_topic(3, "state")])  # drive 3's last cycle the recorder has
    ticks = [(ns, w) for ns, w in seen["ticks"] if w <= seen["stop_wall"]]
    slow, watch = slow_cycles(ticks), seen["stop_wall"] - seen["kill_wall"]
    print(f"{slow} cycles {0.85 * LOST_DRIVE_TIMEOUT} s or more apart in the {watch:.1f} s without drive 3; "
          f"longest wait {np.diff([w for _, w in ticks]).max():.3f} s")
    # at least three cycles waited for drive 3, none came sooner than its timeout allows (an upper bound on the
    # wait would be one on the machine's stalls: the watchdog's awake time leaves them out)
    assert 3 <= slow <= watch / LOST_DRIVE_TIMEOUT + 1
    # the controller stops commanding: no command after the one computed from drive 3's last state
    last = max(max(rec.joint[ifc.actuator_topic(j, "command")]) for j in range(1, 7))
    print(f"last state of drive 3 for cycle {last_state // PERIOD_NS}, last command for cycle "
          f"{last // PERIOD_NS}, simulation at cycle {seen['stop'] // PERIOD_NS} when stopped")
    assert last <= last_state + PERIOD_NS and seen["stop"] >= last + 3 * PERIOD_NS


def test_drives_left_without_commands_hold(lost_drive_run):
    """The five live drives get no command after drive 3 is lost: they must go to HOLD (their safe state) while
    the simulation runs, and HOLD is not silence: they go on pushing. Drive 3 is in every silence platform_sim
    reports, and some name it alone (on a starved machine a live drive's process may fall more than the 1 s
    timeout behind, once: seen on a cold run, 'drives [1, 2, 3] silent', then 'drives [3]' again)."""
    _, _, seen = lost_drive_run
    diagnostics = seen["diagnostics"]
    silences = [[int(j) for j in re.match(r"drives \[([\d, ]+)\] silent", m).group(1).split(", ")]
                for n, _, m in diagnostics if n == "/platform_sim" and re.match(r"drives \[[\d, ]+\] silent", m)]
    print("platform_sim while drive 3 was lost:", silences)
    assert silences and all(3 in named for named in silences) and [3] in silences
    for j in LIVE:
        assert said(diagnostics, f"/actuator_{j}/linear_motor", LIVE_HOLD, ERROR), j


def test_controller_reports_the_lost_drive(lost_drive_run):
    """The other five drives still report (once per drive_timeout, 1 s < feedback_timeout, 1.5 s): the
    controller must still report the lost one (ERROR), not stop commanding silently."""
    _, _, seen = lost_drive_run
    controller = [(lvl, m) for n, lvl, m in seen["diagnostics"] if n == "/controller"]
    print("controller diagnostics while the simulation ran:", sorted(set(controller)))
    assert any(lvl == ERROR and "no feedback" in m for lvl, m in controller)


def test_a_watchdog_does_not_count_its_own_pause_as_a_peer_s_silence():
    """AwakeClock (the drives', controller's and sim's watchdog time): a supervision tick more than ``pause``
    late is the node's own process standing still; that time is taken out, on-time ticks change nothing."""
    t = [100.0]
    clock = AwakeClock(0.01, pause=0.1, clock=lambda: t[0])
    for _ in range(50):  # on time, and late by less than the pause
        t[0] += 0.01 + 0.09 * (_ % 2)
        clock.tick()
    assert clock.paused == 0.0 and clock.now() == t[0]
    heard = clock.now()  # a peer's message, then the process stands still for 2 s
    t[0] += 2.0
    assert clock.now() - heard == pytest.approx(2.0)  # before the tick: as it would read in a callback
    clock.tick()
    assert clock.paused == pytest.approx(1.99) and clock.now() - heard == pytest.approx(0.01)


STUCK = """
import ctypes, sys
from stewart_lm.ros.executor import init_stoppable
stop = init_stoppable([], end_on_second=True)
print("ready", flush=True)
libc = ctypes.CDLL(None)
while True:  # never looks at ``stop``: the main thread busy in C (libc sleep), as a node stuck in its teardown
    libc.sleep(60)
"""


def test_a_process_that_does_not_stop_ends_on_the_second_signal():
    """A node's process whose main thread never takes the stop (here it sleeps in C, and ignores the event the
    first signal set) ends on the second signal, by that signal (what ProcessGraph.stop counts as a clean end),
    and says where its threads were."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", STUCK], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    proc.send_signal(signal.SIGINT)
    time.sleep(0.5)
    assert proc.poll() is None  # the first signal only asks
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=10)
    assert proc.returncode == -signal.SIGTERM, err
    assert "signal 15 while still stopping: ending now" in err and "Current thread" in err, err
