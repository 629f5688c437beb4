"""The README's recording table: the wind-tunnel pitch run of the README (`stewart-lm run model_pitch_oscillation
--aero config/aero/generic_transport.yaml --no-analyze`) once per recorder profile, what its bag holds, printed as
the README shows it.

    python benchmarks/recording_table.py [--profile analysis|all ...] [--results]     # ~1 min per profile

In simulated time: the messages in the bag's metadata.yaml and the bytes of their data (CDR, MB = 10^6 B), both
the same on any machine (the lockstep graph is exact), /diagnostics apart (published on wall-clock timers, their
count follows the machine's speed). On disk: the bag folder's files, /diagnostics included, compressed (zstd
chunks); per simulated second = on disk / the bag's duration in simulated time; wall time = the whole `run`
command without analysis. `test/test_readme_figures.py` holds the README's table to the recorded output in
benchmarks/results/recording_table.md and, marked slow, the simulated-time cell of the `analysis` profile to a
recording made now (the wind-tunnel flights of the suite).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import results  # benchmarks/results.py
import yaml

from stewart_lm.bag import StorageFile, storage_files
from stewart_lm.bag.reader import mcap_records
from stewart_lm.params import config_dir

HEADER = ("| profile | in simulated time | the bag on disk (with /diagnostics) | on disk per simulated second | "
          "`run` wall time (no analysis) |")
MANOEUVRE = "model_pitch_oscillation"
AERO = "aero/generic_transport.yaml"
PROFILES = ("analysis", "all")
DIAGNOSTICS = "/diagnostics"


def record(profile: str, out: Path) -> dict:
    """Fly the run with the recorder's ``profile`` and measure its bag (``measure``), with the run's wall time."""
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "stewart_lm.cli", "run", MANOEUVRE, "--aero", str(config_dir() / AERO),
                    "--no-analyze", "--profile", profile, "--out", str(out)], check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    wall = time.monotonic() - t0
    return {**measure(next(out.glob(f"{MANOEUVRE}_*/bag"))), "profile": profile, "wall": wall}


def measure(bag: Path) -> dict:
    """A bag's messages and their data bytes in simulated time (/diagnostics apart), its size on disk [B], its
    /diagnostics and its duration in simulated time [s]."""
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    diagnostics = counts.pop(DIAGNOSTICS, 0)
    data = sum(len(raw) for file in storage_files(bag)
               for _, _, _, raw in mcap_records(file, lambda topic: topic != DIAGNOSTICS, StorageFile(file)))
    return {"bytes": sum(f.stat().st_size for f in bag.iterdir()), "messages": sum(counts.values()),
            "data": data, "diagnostics": diagnostics, "simulated": info["duration"]["nanoseconds"] * 1e-9}


def simulated_cell(r: dict) -> str:
    """What a bag holds in simulated time, as printed: the same on any machine."""
    count = f"{r['messages']:,}".replace(",", " ")
    return f"{count} messages, {r['data'] / 1e6:.1f} MB of data"


def row(r: dict) -> str:
    mb = r["bytes"] / 1e6
    label = "`analysis` (default)" if r["profile"] == "analysis" else f"`{r['profile']}`"
    return (f"| {label} | {simulated_cell(r)} | {mb:.1f} MB, {r['diagnostics']} on /diagnostics | "
            f"{mb / r['simulated']:.2g} MB/s | {r['wall']:.0f} s |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", action="append", choices=PROFILES, help="default: both")
    parser.add_argument("--results", action="store_true", help="write the table to benchmarks/results/")
    args = parser.parse_args()
    rows = []
    for profile in args.profile or PROFILES:
        with tempfile.TemporaryDirectory(prefix="stewart_lm_recording_") as tmp:
            rows.append(row(record(profile, Path(tmp))))
    lines = [HEADER, "| --- | --- | --- | --- | --- |", *rows]
    print("\n".join(lines))
    if args.results:
        print(f"written to {results.write('recording_table', lines)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
