"""A campaign through the node graph: two points of the shipped example (pitch and plunge at 6 deg, k 0.0471: the
same flights, names and seeds as the shipped campaign's) flown by ``stewart-lm campaign run``, interrupted after
its first flight and run again (no flight flown twice), reduced locally with two processes and on a local Dask
cluster (the same table), and the README's campaign rows of those points are what it gives."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import campaign_table  # benchmarks/ (conftest puts it on the path)
import domains
import pytest
from flights import run_cli
from machine import alone
from readme import readme_table

from stewart_lm.campaign import load_campaign
from stewart_lm.campaign_flights import read_index

pytest.importorskip("rclpy")
pytestmark = pytest.mark.slow

SUBSET = """campaign:
  name: suite_subset
  aero: aero/high_alpha_transport.yaml
  tares: per_point
  cycles: 6
  fade: 0.5
  sets:
    - axis: pitch
      incidence: [0.10472]
      amplitude: [0.034907]
      reduced_frequency: [0.047124]
    - axis: plunge
      incidence: [0.10472]
      amplitude: [0.02]
      reduced_frequency: [0.047124]
      cycles: 12
"""


def states(folder: Path) -> dict[str, str]:
    """Each flight's state as the campaign's folder records it (flights/<flight>.json)."""
    return {name: entry["state"] for name, entry in read_index(folder)["flights"].items()}


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """The subset flown one flight at a time, interrupted (SIGINT) once its first flight is complete, then run
    again; (folder, the first run's exit code and states, the second run's output)."""
    base = tmp_path_factory.mktemp("campaign")
    (base / "subset.yaml").write_text(SUBSET)
    folder = base / "out"
    domain = str(domains.spare(1)[0])
    args = [sys.executable, "-m", "stewart_lm.cli", "campaign", "run", str(base / "subset.yaml"), "--out",
            str(folder), "--jobs", "1", "--domains", domain]
    first = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 600
    while "complete" not in states(folder).values() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    first.send_signal(signal.SIGINT)
    output = first.communicate(timeout=300)[0]
    after_first = states(folder)
    bags = {name: sorted(p.name for p in (folder / "flights" / name).glob("*")) for name in after_first}
    second = subprocess.run(args, capture_output=True, text=True, timeout=1200)
    return folder, first.returncode, output, after_first, bags, second


def test_an_interrupted_campaign_resumes_without_flying_a_flight_twice(flown):
    folder, code, output, after_first, bags, second = flown
    names = list(load_campaign(folder.parent / "subset.yaml").flights())
    assert code == 130, output  # interrupted, safely
    complete = [n for n, s in after_first.items() if s == "complete"]
    assert 1 <= len(complete) < len(names), (after_first, output)
    assert second.returncode == 0, second.stdout + second.stderr
    for name in complete:  # not flown again: said so, and its recording untouched
        assert f"{name}: already recorded" in second.stdout
        assert sorted(p.name for p in (folder / "flights" / name).glob("*")) == bags[name]
    flown_again = [n for n in names if f"{n}: complete in" in second.stdout]
    assert sorted(flown_again + complete) == sorted(names)
    assert set(states(folder).values()) == {"complete"}


def test_the_reduction_is_the_same_on_processes_and_on_dask_and_meets_the_issue_s_bounds(flown):
    """Every derivative within 2 % of the aero table at its incidence, Cm_q and Cm_alpha_dot within 5 %; the
    CSV tables of --jobs 2 and of a local Dask cluster identical, the Parquet one read back the same."""
    folder = flown[0]
    with alone():  # two worker processes, then a cluster of two: not beside a wall-clock run
        local = run_cli("campaign", "reduce", str(folder), "--jobs", "2")
        tables = {name: (folder / f"{name}.csv").read_text() for name in ("derivatives", "separated")}
        on_dask = run_cli("campaign", "reduce", str(folder), "--jobs", "2", "--dask", "local")
    assert local.returncode == 0, local.stdout + local.stderr
    assert on_dask.returncode == 0, on_dask.stdout + on_dask.stderr
    assert {name: (folder / f"{name}.csv").read_text() for name in tables} == tables
    import pyarrow.parquet as pq

    rows = pq.read_table(folder / "derivatives.parquet").to_pylist()
    assert len(rows) == 2 and {r["axis"] for r in rows} == {"pitch", "plunge"}
    for r in rows:
        assert abs(r["in_phase_error_pct"]) < 2 and abs(r["out_of_phase_error_pct"]) < 2 and not r["flags"]
    (separated,) = pq.read_table(folder / "separated.parquet").to_pylist()
    assert abs(separated["Cm_q_error_pct"]) < 5 and abs(separated["Cm_alpha_dot_error_pct"]) < 5
    assert (folder / "derivatives_vs_k.png").stat().st_size > 10_000
    assert "points/min" in local.stdout and "MB/s" in local.stdout


def test_the_readme_campaign_rows_of_these_points_are_what_they_give_now(flown):
    from stewart_lm.campaign_reduce import reduce_campaign

    reduced = reduce_campaign(flown[0], 1, say=lambda line: None)
    points = readme_table(campaign_table.POINTS[0])
    for row in reduced["rows"]:
        assert campaign_table.point_row(row) in points, campaign_table.point_row(row)
    separated = readme_table(campaign_table.SEPARATED[0])
    (row,) = reduced["separated"]
    assert campaign_table.separated_row(row) in separated
