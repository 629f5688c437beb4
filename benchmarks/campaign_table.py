"""The README's campaign tables: the shipped example campaign (config/campaigns/pitch_incidence_sweep.yaml) flown
through the node graph (``stewart-lm campaign run``) and reduced (``campaign reduce``) with one local process,
two, and a local Dask cluster of two workers: the derivatives against the aero file's tables, Cm_q and
Cm_alpha_dot apart, and the reduction's throughput.

    python benchmarks/campaign_table.py [--results] [--jobs 2] [--out DIR]   # ~6 min here: 26 flights

The three reductions must give the same tables (the script fails if they do not). `test/test_campaign_graph.py`
flies a part of the campaign (the same points: the same flights, names and seeds) and holds the README's rows
of those points to what it gives; the throughput is measured here only.
"""

from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import results

from stewart_lm.campaign_flights import read_index
from stewart_lm.campaign_reduce import reduce_campaign

CAMPAIGN = "pitch_incidence_sweep"
PRETTY = {"Cm_alpha - k^2 Cm_q_dot": "Cm_α − k² Cm_q̇", "Cm_q + Cm_alpha_dot": "Cm_q + Cm_α̇",
          "Cm_alpha": "Cm_α", "Cm_alpha_dot": "Cm_α̇"}
POINTS = ["| point | incidence | k | in-phase ± s.e. | aero file | error | out-of-phase ± s.e. | aero file | error |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
SEPARATED = ["| incidence | k | Cm_q ± s.e. | aero file | error | Cm_α̇ ± s.e. (plunge) | aero file | error |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
THROUGHPUT = ["| reduction | points | wall [s] | points/min | bags read [MB] | MB/s |",
              "| --- | --- | --- | --- | --- | --- |"]


def minus(text: str) -> str:
    return text.replace("-", "−")


def what(row: dict) -> str:
    """A point's motion in words: its axis, kind and amplitude."""
    if row["axis"] == "plunge":
        return f"plunge {row['amplitude'] * 1e3:.0f} mm"
    if row["kind"] == "multisine":
        return f"multisine: its {row['frequency_Hz']:g} Hz, {row['amplitude_measured_deg']:.0f}°"
    return f"{row['axis']} {math.degrees(row['amplitude']):.0f}°"


def point_row(row: dict) -> str:
    """A row of the points table (the README's, as printed)."""
    return minus(f"| {what(row)} | {row['incidence_deg']:.0f}° | {row['reduced_frequency']:.4f} | "
                 f"{PRETTY[row['in_phase_is']]} = {row['in_phase']:.4f} ± {row['in_phase_se']:.4f} | "
                 f"{row['expected_in_phase']:.4f} | {row['in_phase_error_pct']:+.2f} % | "
                 f"{PRETTY[row['out_of_phase_is']]} = {row['out_of_phase']:.3f} ± {row['out_of_phase_se']:.3f} | "
                 f"{row['expected_out_of_phase']:.3f} | {row['out_of_phase_error_pct']:+.2f} % |")


def separated_row(row: dict) -> str:
    return minus(f"| {row['incidence_deg']:.0f}° | {row['reduced_frequency']:.4f} | {row['Cm_q']:.3f} ± "
                 f"{row['Cm_q_se']:.3f} | {row['expected_Cm_q']:.3f} | {row['Cm_q_error_pct']:+.2f} % | "
                 f"{row['Cm_alpha_dot']:.3f} ± {row['Cm_alpha_dot_se']:.3f} | {row['expected_Cm_alpha_dot']:.3f} | "
                 f"{row['Cm_alpha_dot_error_pct']:+.2f} % |")


def tables(reduced: dict) -> list[str]:
    """The points and the separated tables of a reduction (``campaign_reduce.reduce_campaign``)."""
    return [*POINTS, *map(point_row, reduced["rows"]), "", *SEPARATED, *map(separated_row, reduced["separated"])]


def throughput_row(name: str, t: dict) -> str:
    return (f"| {name} | {t['points']} | {t['seconds']:.1f} | {t['points_per_minute']:.0f} | {t['megabytes']:.0f} | "
            f"{t['megabytes_per_second']:.1f} |")


def dask_reduction(folder: Path, workers: int) -> dict:
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True) as cluster, Client(cluster) as client:
        return reduce_campaign(folder, executor=client.get_executor(), say=lambda line: None)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", action="store_true", help="write benchmarks/results/campaign_table.md")
    parser.add_argument("--jobs", type=int, default=2, help="flights at a time (default 2)")
    parser.add_argument("--out", help="the campaign's folder (default: a temporary one); flown again only where "
                                      "a flight is missing (resumable)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="stewart_lm_campaign_") as tmp:
        folder = Path(args.out or tmp)
        started = time.monotonic()
        subprocess.run([sys.executable, "-m", "stewart_lm.cli", "campaign", "run", CAMPAIGN, "--out", str(folder),
                        "--jobs", str(args.jobs)], check=True)
        flown = time.monotonic() - started
        walls = [f["wall_s"] for f in read_index(folder)["flights"].values()]
        reductions = {f"local, --jobs {jobs}": reduce_campaign(folder, jobs, say=lambda line: None) for jobs in (1, 2)}
        reductions["Dask, local cluster of 2 workers"] = dask_reduction(folder, 2)
        first, *others = (tables(r) for r in reductions.values())
        if any(other != first for other in others):
            raise SystemExit("the reductions differ: " + "; ".join(reductions))
        lines = [*first, "", *THROUGHPUT, *(throughput_row(n, r["throughput"]) for n, r in reductions.items())]
    print("\n".join(lines))
    print(f"\nflown: {len(walls)} flights in {flown:.0f} s of wall time, {args.jobs} at a time (a flight "
          f"{statistics.median(walls):.0f} s median, {min(walls):.0f}-{max(walls):.0f} s)")
    if args.results:
        print(f"written: {results.write('campaign_table', lines)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
