"""Soak: a long lockstep run through the node graph with a recorder, checking that nothing is lost and that
memory stays flat.

    python benchmarks/soak.py [--minutes M] [--processes]

Flies the shipped pitch multi-sine (config/manoeuvres/multisine.yaml) stretched to M simulated minutes
(default 10) with `stewart-lm run --no-analyze` (composed: the twelve nodes in one process; --processes:
twelve processes), samples the resident memory (VmRSS) of every process of the run every 10 s of wall time,
then reads the bag back. Prints the RSS of each process at the first and the last sample and their growth,
the cycles on /clock recorded and missing, the bag size, the wall time, and a final JSON line.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from stewart_lm.params import config_dir
from stewart_lm.report import analyse


def rss_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def children(pid: int) -> list[int]:
    """The process and all its descendants (the node processes of a --processes run)."""
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout.split()
    return [pid] + [q for c in out for q in children(int(c))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="simulated minutes (default 10)")
    parser.add_argument("--processes", action="store_true", help="twelve processes instead of one")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="stewart_soak_"))
    doc = yaml.safe_load((config_dir() / "manoeuvres" / "multisine.yaml").read_text())
    man = doc["/**"]["ros__parameters"]["manoeuvre"]
    man.update(name="soak_multisine", duration=60.0 * args.minutes, description="multisine, soak")
    path = work / "soak_multisine.yaml"
    path.write_text(yaml.safe_dump(doc))
    command = [sys.executable, "-m", "stewart_lm.cli", "run", str(path), "--no-analyze", "--out", str(work / "runs")]
    if args.processes:
        command.append("--processes")
    t0 = time.monotonic()
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    samples: dict[str, list[tuple[float, int]]] = {}
    while proc.poll() is None:
        time.sleep(10.0)
        for pid in children(proc.pid):
            kib = rss_kib(pid)
            if kib is not None:
                name = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                samples.setdefault(f"{pid} {name[-60:]}", []).append((time.monotonic() - t0, kib))
    wall = time.monotonic() - t0
    output = proc.stdout.read()
    if proc.returncode != 0:
        print(output)
        return 1
    (bag,) = (work / "runs").glob("*/bag")
    metrics, _ = analyse(bag)
    c = metrics["completeness"]
    size = sum(f.stat().st_size for f in bag.iterdir())
    print(f"soak: {args.minutes:g} simulated minutes ({'processes' if args.processes else 'composed'}) in "
          f"{wall:.0f} s wall (RTF {60 * args.minutes / wall:.2f}); bag {size / 1e6:.1f} MB")
    print(f"  /clock cycles recorded {c['cycles_recorded']}, missing {c['cycles_missing']}")
    growth = {}
    for name, rows in samples.items():
        if len(rows) < 3:
            continue
        rows = rows[1:]  # the first sample is taken while the nodes start
        (_, first), (_, last) = rows[0], rows[-1]
        growth[name] = (first, last)
        quarters = " ".join(f"{rows[int(q * (len(rows) - 1))][1] / 1024:.1f}" for q in (0.25, 0.5, 0.75))
        print(f"  RSS {first / 1024:7.1f} MiB -> {last / 1024:7.1f} MiB ({(last - first) / 1024:+.1f} MiB; at 1/4, "
              f"1/2, 3/4 of the run: {quarters})  {name}")
    print(json.dumps({"minutes": args.minutes, "wall_s": wall, "cycles_recorded": c["cycles_recorded"],
                      "cycles_missing": c["cycles_missing"], "bag_bytes": size,
                      "rss_kib": {k: list(v) for k, v in growth.items()}}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
