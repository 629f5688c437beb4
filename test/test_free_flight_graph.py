"""Free flights through the node graph (``stewart-lm run``: lockstep, composed, the free_flight node waited for like
a recorder): the shipped freed sets flown, recorded and reduced as ``stewart-lm analyze`` reduces them, against the
linear model of the aero file's derivatives; the README's free-flight tables held to the benchmark's output; a
wind-off free flight with an ideal balance stays where it was released; a release that would leave the envelope is
captured, held and brought home."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # runs the node graph
pytest.importorskip("rclpy")

import domains  # noqa: E402
import free_flight_table as fft  # noqa: E402 - benchmarks/ (conftest puts it on the path)
import results  # noqa: E402
import yaml  # noqa: E402
from flights import run_cli  # noqa: E402

from stewart_lm.flight_reduction import reduce_free_flight  # noqa: E402
from stewart_lm.params import config_dir  # noqa: E402
from stewart_lm.recording import read_recording  # noqa: E402

RECORDED = results.table("free_flight_table")


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[str, Path]:
    """The benchmark's seven flights (one at a time under pytest-xdist: the other worker has the other core)."""
    jobs = 1 if os.environ.get("PYTEST_XDIST_WORKER") else 2
    return fft.fly_all(tmp_path_factory.mktemp("free_flights"), domains.spare(jobs))


@pytest.mark.parametrize("row", fft.FLIGHTS)
def test_the_readme_rows_of_each_free_flight_are_what_the_graph_flies(bags, row):
    """Lockstep is deterministic: every row the benchmark recorded (and the README pasted) comes out again."""
    got = fft.rows(row, bags[row])
    want = [line for line in RECORDED if line.startswith(f"| {fft.WIND_OFF.get(row, row)} |")]
    assert got == want


@pytest.mark.parametrize("row, bound", [("pitch", 2.0), ("roll", 3.0), ("yaw", 3.0), ("plunge", 3.0)])
def test_the_emulated_modes_are_the_linear_model_s(bags, row, bound):
    """With the latency compensation: pitch's short period within the issue's 2 % (frequency and damping ratio),
    roll's subsidence, yaw's oscillation and the plunge's subsidence within 3 % (the issue's bound for roll and
    yaw), in the emulated state and in the measured motion alike; the measured motion is where the emulated
    aircraft is to within a sample (the lead, its delay and the half sample of the held loads, leaves the
    rotations 0.5 ms early; the heave, which lags its reference more, 0.3 ms late)."""
    r = reduce_free_flight(read_recording(bags[row]))
    for source in ("emulated", "measured"):
        for key, error in r[f"{source}_error_pct"].items():
            assert abs(error) < bound, (source, key, r)
    assert abs(r["measured_lag_ms"]) < 1.0, r


def test_without_the_compensation_the_delay_takes_pitch_s_damping(bags):
    """Uncompensated, the measured motion lags the emulated aircraft by the loop's delay (12 ms setpoint delay less
    the 2.5 cycles from the balance window's middle to its step's end: 11.375 ms), and the delay takes damping
    (measured: 17 % of the damping ratio)."""
    r = reduce_free_flight(read_recording(bags["pitch, no compensation"]))
    assert r["measured_lag_ms"] == pytest.approx(11.375, abs=0.25)
    assert r["emulated_error_pct"]["damping_ratio"] < -10.0, r


def test_a_wind_off_free_flight_stays_where_it_was_released(bags):
    """Wind off, released at 3 deg: with an ideal balance (no noise, no quantisation) the removal of the model's
    weight and inertia in the measured motion leaves the pitch within 0.05 deg of the release after 5 s (the issue's
    bound; measured < 1e-4 deg); with the shipped balance the drift is that of its noise, within 3 sigma of the closed
    form (``noise_drift``)."""
    ideal, shipped = (read_recording(bags[row]) for row in ("wind off, ideal balance", "wind off"))
    x = ideal.free_flight["x"]
    assert ideal.free_flight.t[-1] - ideal.free_flight.t[0] == pytest.approx(5.0, abs=2e-3)
    assert abs(math.degrees(x[-1] - x[0])) < 0.05 and math.degrees(abs(x[0] - ideal.plan.release[0])) < 1e-9
    x = shipped.free_flight["x"]
    assert abs(math.degrees(x[-1] - x[0])) < 3 * fft.noise_drift(shipped)


def test_a_release_that_would_leave_the_envelope_is_captured_held_and_brought_home(tmp_path):
    """A roll release at 0.9 rad/s would bank the model past what the platform may hold: the envelope guard
    captures it (a line saying why), holds, and brings it home; the flight ends there (exit 0), the bag holds the
    emulated roll up to the capture only, and the platform ends at home."""
    path = config_dir() / "manoeuvres" / "free_flight_roll.yaml"
    document = yaml.safe_load(path.read_text())
    document["/**"]["ros__parameters"]["manoeuvre"].update(name="roll_release_too_fast", release=[0.0, 0.9])
    plan = tmp_path / "roll_release_too_fast.yaml"
    plan.write_text(yaml.safe_dump(document))
    done = run_cli("run", str(plan), "--aero", fft.AERO, "--out", str(tmp_path), "--no-analyze",
                   domain=domains.spare(1)[0])
    assert done.returncode == 0, done.stdout + done.stderr
    said = [line for line in (done.stdout + done.stderr).splitlines() if "free flight captured at t = " in line]
    assert said and "the next setpoint would break the envelope" in said[0], done.stdout + done.stderr
    assert said[0].endswith("holding 0.25 s, then home"), said
    rec = read_recording(next(tmp_path.glob("*/bag")))
    flown = rec.free_flight.t[-1] - rec.free_flight.t[0]
    assert 0.3 < flown < rec.plan.duration - 1.0, flown  # captured well before the flight's end
    assert max(rec.free_flight["x"]) > 0.3  # banked as far as the envelope allows
    last = rec.true.values[-1]
    home = [0.0, 0.0, 0.45, 0.0, 0.0, 0.0]
    assert max(abs(a - b) for a, b in zip(last, home, strict=True)) < 1e-4, last


def test_a_free_flight_on_the_rig_is_refused_before_anything_moves(tmp_path):
    """The rig's 50 Hz bus delays the loop far beyond what the prediction compensates: refused, saying why."""
    from stewart_lm.ros.runs import fly_manoeuvre

    flight = fly_manoeuvre("free_flight_pitch", tmp_path, aero=fft.AERO, rig="canopen", say=lambda _: None)
    assert flight.outcome is None and flight.bag is None
    assert flight.refused.startswith("a free flight is not flown on the rig over CANopen: its bus cycle (50 Hz)")
