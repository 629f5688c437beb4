"""The commands: the demo (in-process and through the graph), a run interrupted, sizing, bode, analyze, sim."""

import json
import re

import numpy as np
import pytest

from stewart_lm.cli import main

PITCH_MAX_ERROR = 7.751727e-6  # [rad] true against reference, the 0.4 s pitch sine below (measured, lockstep)


def test_demo_writes_plots_and_metrics(tmp_path, capsys):
    assert main(["demo", "--in-process", "--duration", "1.0", "--frequency", "2.0", "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for name in ("x", "y", "z"):
        assert metrics[name]["max_error"] < 5e-6  # m
        assert abs(metrics[name]["gain"] - 1.0) < 1e-3
    for name in ("phi", "theta", "psi"):
        assert metrics[name]["max_error"] < 1e-4  # rad
    assert 0 < metrics["peak_current_A"] < 15.0
    assert (tmp_path / "pose_tracking.png").stat().st_size > 10_000
    assert (tmp_path / "actuators.png").stat().st_size > 10_000
    assert "peak force" in capsys.readouterr().out


def test_the_in_process_demo_and_sizing_take_parameter_files(tmp_path, capsys):
    """`--params-file` after the shipped files: the drives closing every loop (csp) at a 1 kHz bus in the demo's
    Fig. 6 run, tracking as the shipped cst does (the demo test's bounds); a 3 A motor in sizing, refused."""
    csp = tmp_path / "csp.yaml"
    csp.write_text("/**:\n  ros__parameters:\n    control:\n      drive_mode: csp\n      exchange_rate: 1000.0\n")
    assert main(["demo", "--in-process", "--duration", "1.0", "--frequency", "2.0", "--out", str(tmp_path),
                 "--params-file", str(csp)]) == 0
    assert "drives in csp at a 1000 Hz bus cycle" in capsys.readouterr().out
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert all(metrics[name]["max_error"] < 5e-6 and abs(metrics[name]["gain"] - 1.0) < 1e-3 for name in "xyz")
    weak = tmp_path / "weak.yaml"
    weak.write_text("/**:\n  ros__parameters:\n    motor:\n      i_peak: 3.0\n      i_continuous: 2.5\n")
    assert main(["sizing", "pitch_oscillation", "--params-file", str(weak)]) == 1  # needs 3.1 A
    assert "current" in capsys.readouterr().out


def test_bad_config_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    motor:\n      K_F: -1.0\n")
    assert main(["demo", "--in-process", "--config", str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "motor.K_F" in err and "allowed" in err


SHORT_PITCH = ("/**:\n  ros__parameters:\n    manoeuvre:\n      name: short_pitch\n      description: test\n"
               "      kind: sine\n      amplitude: [0.0, 0.0, 0.0, 0.0, 0.02, 0.0]\n      frequency: 5.0\n"
               "      duration: 0.4\n      fade: 0.1\n")  # 20 mrad at 5 Hz, 0.4 s


def check_flight(run_folder, stdout: str) -> None:
    """What `stewart-lm run` of SHORT_PITCH leaves: progress lines 10 s apart into a pipe, every lockstep cycle on
    /clock in the bag, and the pitch tracked to the lockstep graph's own figure (the same as processes:
    test_ros_graph.py::test_composed_equals_multiprocess)."""
    walls = [float(w) for w in re.findall(r"simulated .* wall +([0-9.]+) s", stdout)]
    assert np.all(np.diff(walls) >= 9.0), walls  # into a pipe: one line per 10 s (printed to the second)
    metrics = json.loads((run_folder / "report" / "metrics.json").read_text())
    c = metrics["completeness"]
    ticks = round((0.4 + 0.25) * 1000) + 1  # the manoeuvre, 0.25 s after it, cycle 0: on /clock (1 kHz)
    assert (c["cycles_recorded"], c["cycles_missing"], c["cycle_s"]) == (ticks, 0, 1e-3)
    assert metrics["true_vs_reference"]["theta"]["max_error"] == pytest.approx(PITCH_MAX_ERROR, rel=1e-6)


def test_a_run_checks_its_limits_on_the_platform_of_its_parameter_files(tmp_path, capsys):
    """`stewart-lm run --params-file`: the file's ``/**`` block sets the platform the manoeuvre is checked on (a
    peak current of 3 A refuses the shipped pitch oscillation, which needs 3.1 A, before anything moves); a file
    that is not there is an error naming it."""
    pytest.importorskip("rclpy")  # the run's module; nothing starts
    weak = tmp_path / "weak.yaml"
    weak.write_text("/**:\n  ros__parameters:\n    motor:\n      i_peak: 3.0\n      i_continuous: 2.5\n"
                    "/**/controller:\n  ros__parameters:\n    feedback_timeout: 30.0\n")
    assert main(["run", "pitch_oscillation", "--out", str(tmp_path), "--params-file", str(weak)]) == 1
    err = capsys.readouterr().err
    assert "peak current" in err and "refused before anything moved" in err, err
    missing = str(tmp_path / "missing.yaml")
    assert main(["run", "pitch_oscillation", "--out", str(tmp_path), "--params-file", missing]) == 2
    assert missing in capsys.readouterr().err
    assert not list(tmp_path.glob("pitch_oscillation_*"))  # nothing flown, nothing recorded


@pytest.mark.slow
@pytest.mark.parametrize("mode", [[], ["--processes"]], ids=["composed", "processes"])
def test_ctrl_c_during_a_run_stops_the_platform_and_returns_it_home(tmp_path, mode):
    """SIGINT while an 8 s manoeuvre runs: the platform brakes to rest, goes home at the motion limits (the
    simulation runs on for that), the bag is closed and analysed; its last true pose is home; the exit code says
    the run was interrupted (130). As processes: every node in its own process (bringup too), each ending with
    exit code 0. The watchdogs are kept out of the way (--params-file): on a cold clone with a core busy, one of
    the thirteen processes stayed silent for more than a drive_timeout of config/graph.yaml."""
    import ast
    import os
    import signal
    import subprocess
    import sys
    import threading
    import time

    import numpy as np

    pytest.importorskip("rclpy")
    from ros_support import PATIENT_GRAPH, node_params

    from stewart_lm import Platform
    from stewart_lm.recording import read_recording
    from stewart_lm.ros.graph import PLATFORM_NODES
    from stewart_lm.ros.runs import INTERRUPTED

    man = tmp_path / "long_heave.yaml"
    man.write_text("/**:\n  ros__parameters:\n    manoeuvre:\n      name: long_heave\n      kind: sine\n"
                   "      amplitude: [0.0, 0.0, 0.01, 0.0, 0.0, 0.0]\n      frequency: 1.0\n"
                   "      duration: 8.0\n      fade: 0.2\n")
    patient = node_params(tmp_path / "patient.yaml", PATIENT_GRAPH)
    proc = subprocess.Popen([sys.executable, "-m", "stewart_lm.cli", "run", str(man), "--out", str(tmp_path / "r"),
                             "--progress", "0.5", "--params-file", patient, *mode],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    deadline = time.monotonic() + 180

    def simulated() -> float:  # the newest progress line ("simulated  t / T s")
        done = [float(m.group(1)) for line in list(lines) if (m := re.search(r"simulated +([0-9.]+) /", line))]
        return done[-1] if done else 0.0

    while time.monotonic() < deadline and simulated() < 0.5:
        time.sleep(0.2)  # the platform is moving
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=240)
    finally:
        if proc.poll() is None:  # never leave a graph running in this session's domain
            proc.kill()
            proc.wait(timeout=30)
    reader.join(timeout=10)
    out = "".join(lines)
    assert proc.returncode == INTERRUPTED, out
    assert "interrupted: stopped, returned home" in out, out
    if mode:
        processes = PLATFORM_NODES + 3  # bringup, manoeuvre, recorder
        assert f"starting {processes} processes" in out
        ended = ast.literal_eval(re.search(r"; exit codes (\{.*\})", out).group(1))
        assert len(ended) == processes and set(ended.values()) == {0}, ended
    (bag,) = (tmp_path / "r").glob("*/bag")
    true = read_recording(bag, ("poses",)).true
    assert true.t[-1] < 8.0  # stopped early
    assert np.abs(true.values[-1] - Platform.default().home).max() < 1e-5, true.values[-1]  # back home
    assert (bag.parent / "report" / "metrics.json").is_file()


def test_sizing_of_a_shipped_manoeuvre_and_of_one_beyond_the_limits(tmp_path, capsys):
    """`stewart-lm sizing`: exit 0 and the peak current the core computes; exit 1 naming the limit broken."""
    from stewart_lm.manoeuvre import load_manoeuvre
    from stewart_lm.platform import Platform
    from stewart_lm.sizing import manoeuvre_requirements

    assert main(["sizing", "pitch_oscillation"]) == 0
    out = capsys.readouterr().out
    report = manoeuvre_requirements(Platform.default(), load_manoeuvre("pitch_oscillation"))
    line = next(row for row in out.splitlines() if row.startswith("peak current i_q"))
    assert float(line.split()[4]) == pytest.approx(np.abs(report.i_q[:, 0]).max(), rel=5e-4)  # act 1, 4 digits
    assert "all limits kept" in out
    fast = tmp_path / "fast.yaml"
    fast.write_text("/**:\n  ros__parameters:\n    manoeuvre:\n      kind: sine\n"
                    "      amplitude: [0, 0, 0.02, 0, 0, 0]\n      frequency: 8.0\n      duration: 1.0\n"
                    "      fade: 0.1\n")
    assert main(["sizing", str(fast)]) == 1  # 20 mm at 8 Hz needs ~2.6x i_peak
    assert "current" in capsys.readouterr().out


def test_bode_writes_its_summary_and_the_hydraulic_ratio(tmp_path, capsys):
    """`stewart-lm bode`: bode.png and bode.json; the heave bandwidth equals the core's on the same curve; the
    bandwidths of the other drive modes and bus cycles beside it."""
    from stewart_lm.frequency import bandwidth, linear_response
    from stewart_lm.platform import Platform

    assert main(["bode", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "bode.json").read_text())
    f = np.logspace(-1, np.log10(500.0), 300)
    heave = bandwidth(f, linear_response(Platform.default(), f, "none")[:, 2])
    assert summary["dof"]["z"]["bandwidth_feedback_Hz"] == pytest.approx(heave, rel=1e-12)
    hydraulic = summary["reference_actuators"]
    first = next(iter(hydraulic.values()))["bandwidth_Hz"]
    assert summary["dof"]["z"]["ratio_to_hydraulic"] == pytest.approx(heave / first, rel=1e-12)
    assert summary["dof"]["z"]["ratio_to_hydraulic"] > 1.0  # faster than the hydraulic reference
    # the price of the bus: the shipped split is the curve above; at a 1 kHz bus, the drives closing their loops
    # (csp) keep more than three times the heave bandwidth of the controller closing them across the bus (cst)
    buses = summary["buses"]
    assert buses["cst 4000 Hz"][2] == pytest.approx(heave, rel=1e-12)
    assert buses["csp 1000 Hz"][2] > 3.0 * buses["cst 1000 Hz"][2]
    assert (tmp_path / "bode.png").stat().st_size > 10_000
    out = capsys.readouterr().out
    assert "x hydraulic" in out and "the price of the bus" in out


def test_analyze_a_recording(tmp_path, capsys):
    """`stewart-lm analyze` on a small synthetic recording: exit 0, the report and metrics written, and the
    tracking error it reports is the one built into the recording."""
    from test_report import LAG, RATIO, A, synthetic_bag

    bag = synthetic_bag(tmp_path)[0]
    assert main(["analyze", str(bag), "--out", str(tmp_path / "report")]) == 0
    metrics = json.loads((tmp_path / "report" / "metrics.json").read_text())
    assert "report:" in capsys.readouterr().out
    built = A * abs(RATIO * np.exp(-1j * LAG) - 1)  # the pitch error's amplitude put into the recording
    assert metrics["true_vs_setpoint"]["theta"]["max_error"] == pytest.approx(built, rel=1e-3)
    assert (tmp_path / "report" / "report.md").exists()


@pytest.mark.slow
def test_sim_runs_a_short_simulation_in_a_namespace(capfd):
    """`stewart-lm sim --composed --namespace rig_c --duration 0.05`: exit 0, says where its topics are."""
    pytest.importorskip("rclpy")
    assert main(["sim", "--composed", "--namespace", "rig_c", "--duration", "0.05", "--real-time-factor", "0"]) == 0
    out = capfd.readouterr().out  # rclpy's logging needs real file descriptors
    assert "in namespace /rig_c" in out and "/rig_c/platform/pose_setpoint" in out


@pytest.mark.slow
def test_the_graph_demo_flies_records_analyses_and_animates(tmp_path, capfd):
    """`stewart-lm demo` (the README's first command) on a short manoeuvre: the run composed (the platform's nodes,
    the manoeuvre and the recorder in one process), exit 0, the bag, the report and the GIF written, and the
    flight as `check_flight` has it."""
    pytest.importorskip("rclpy")
    short = tmp_path / "short.yaml"
    short.write_text(SHORT_PITCH)
    assert main(["demo", "--manoeuvre", str(short), "--out", str(tmp_path / "out")]) == 0
    out = capfd.readouterr().out
    assert "composed in one process" in out and "nodes ended: finished" in out
    gif = next((tmp_path / "out").glob("short_pitch_*/report/platform.gif"))  # named by the manoeuvre, under --out
    assert gif.stat().st_size > 10_000 and f"animation: {gif}" in out
    check_flight(gif.parent.parent, out)
