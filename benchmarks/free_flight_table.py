"""The README's free-flight tables and plot: the shipped free flights (config/manoeuvres/free_flight_*.yaml) flown
through the node graph (``stewart-lm run``, lockstep, composed), recorded, and reduced as ``stewart-lm analyze``
reduces them (``flight_reduction.reduce_free_flight``), against the linear model of the aero file's derivatives.

    python benchmarks/free_flight_table.py [--results] [--jobs N]   # ~4 min here: seven flights, two at a time

Rows: pitch with the latency compensation and without it, roll, yaw, plunge (the pitch held); and the wind-off
free flight of pitch with the shipped balance and with the ideal one (config/aero/ideal_balance.yaml), its drift
over the 5 s of free flight beside the closed form of what the balance's noise alone gives (``noise_drift``). The
plot (docs/free_flight_pitch.png) is the compensated pitch flight. `test/test_free_flight_graph.py` flies the same
flights and holds the README's tables to this output.
"""

from __future__ import annotations

import argparse
import math
import os
import queue
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import yaml

from stewart_lm.flight_reduction import reduce_free_flight
from stewart_lm.params import config_dir
from stewart_lm.recording import read_recording
from stewart_lm.report import FIGURES

AERO = str(config_dir() / "aero" / "generic_transport.yaml")
IDEAL = str(config_dir() / "aero" / "ideal_balance.yaml")
# row -> (shipped plan, latency compensation, more `stewart-lm run` arguments)
FLIGHTS = {"pitch": ("free_flight_pitch", True, ()), "pitch, no compensation": ("free_flight_pitch", False, ()),
           "roll": ("free_flight_roll", True, ()), "yaw": ("free_flight_yaw", True, ()),
           "plunge": ("free_flight_plunge", True, ()),
           "wind off": ("free_flight_pitch", True, ("--wind-off",)),
           "wind off, ideal balance": ("free_flight_pitch", True, ("--wind-off", "--params-file", IDEAL))}
WIND_ON = ("pitch", "pitch, no compensation", "roll", "yaw", "plunge")
PLOT = Path(__file__).resolve().parent.parent / "docs" / "free_flight_pitch.png"


def plan_file(name: str, compensation: bool, folder: Path) -> str:
    """The shipped plan ``name``, or a copy of it without the latency compensation (in ``folder``)."""
    if compensation:
        return name
    path = config_dir() / "manoeuvres" / f"{name}.yaml"
    document = yaml.safe_load(path.read_text())
    fields = document["/**"]["ros__parameters"]["manoeuvre"]
    fields.update(compensation=False, name=f"{name}_uncompensated")
    out = folder / f"{name}_uncompensated.yaml"
    out.write_text(yaml.safe_dump(document))
    return str(out)


def fly_all(out: Path, domains: list[int], rows=tuple(FLIGHTS)) -> dict[str, Path]:
    """Fly ``rows`` (each a `stewart-lm run` in its own process, on a domain of ``domains``, as many at a time as
    there are domains); row -> its bag. Raises RuntimeError naming a flight that failed."""
    free: queue.Queue = queue.Queue()
    for domain in domains:
        free.put(domain)

    def one(row: str) -> Path:
        name, compensation, extra = FLIGHTS[row]
        folder = out / row.replace(",", "").replace(" ", "_")
        folder.mkdir(parents=True, exist_ok=True)
        args = ["run", plan_file(name, compensation, folder), "--aero", AERO, "--out", str(folder), "--no-analyze",
                *extra]
        domain = free.get()
        try:
            done = subprocess.run([sys.executable, "-m", "stewart_lm.cli", *args], capture_output=True, text=True,
                                  timeout=900, env=dict(os.environ, ROS_DOMAIN_ID=str(domain)))
        finally:
            free.put(domain)
        bags = sorted(folder.glob("*/bag"))
        if done.returncode != 0 or len(bags) != 1:
            raise RuntimeError(f"flight '{row}' failed (exit {done.returncode}):\n{done.stdout[-3000:]}\n"
                               f"{done.stderr[-3000:]}")
        return bags[0]

    with ThreadPoolExecutor(max_workers=len(domains)) as pool:
        futures = {row: pool.submit(one, row) for row in rows}
        return {row: future.result() for row, future in futures.items()}


def noise_drift(rec) -> float:
    """[deg] the standard deviation of a wind-off free flight's drift at its end from the balance's moment noise
    sigma (rms per sample, dt apart) alone: the trim averaged over N samples is off by sigma / sqrt(N), a constant
    moment that drifts the coordinate by (sigma / sqrt(N)) T^2 / (2 I); each sample's own noise, integrated twice,
    adds sigma / I sqrt(dt T^3 / 3) (independent: the root of the sum of squares)."""
    aero, plan = rec.params.aero, rec.plan
    sigma, inertia = aero.balance_moment_noise, plan.inertia_scale * aero.model_inertia[1]
    dt = float(rec.free_flight.t[1] - rec.free_flight.t[0])
    T, n = plan.duration, plan.trim / dt
    bias = sigma / math.sqrt(n) * T * T / (2 * inertia)
    walk = sigma / inertia * math.sqrt(dt * T ** 3 / 3)
    return math.degrees(math.hypot(bias, walk))


HEADERS = {"on": ["| flight | figure | linear model | emulated | error | measured motion | error | measured lag [ms] |",
                   "| --- | --- | --- | --- | --- | --- | --- | --- |"],
           "off": ["| balance | drift after 5 s of free flight [deg] | from the balance's noise alone, 1 sigma [deg] |",
                   "| --- | --- | --- |"]}
WIND_OFF = {"wind off": "shipped (0.02 N m rms per sample)", "wind off, ideal balance": "ideal"}


def rows(row: str, bag: Path) -> list[str]:
    """The README rows of one flight: per figure of a wind-on flight, one of a wind-off flight."""
    rec = read_recording(bag)
    if row in WIND_OFF:
        x = rec.free_flight["x"]
        return [f"| {WIND_OFF[row]} | {math.degrees(x[-1] - x[0]):+.4f} | {noise_drift(rec):.4f} |"]
    r = reduce_free_flight(rec)
    return [f"| {row} | {FIGURES[key][0]} | {want:.4f} | {r['emulated'][key]:.4f} | "
            f"{r['emulated_error_pct'][key]:+.2f} % | {r['measured'][key]:.4f} | "
            f"{r['measured_error_pct'][key]:+.2f} % | {r['measured_lag_ms']:.2f} |"
            for key, want in r["predicted"].items()]


def tables(bags: dict[str, Path]) -> list[str]:
    """The wind-on table, a blank line, the wind-off table (README form)."""
    return [*HEADERS["on"], *(line for row in WIND_ON for line in rows(row, bags[row])), "",
            *HEADERS["off"], *(line for row in WIND_OFF for line in rows(row, bags[row]))]


def plot(bag: Path, path: Path = PLOT) -> Path:
    from stewart_lm import plots

    rec = read_recording(bag)
    return plots.free_response(rec, reduce_free_flight(rec), path)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", action="store_true", help="write benchmarks/results/free_flight_table.md and "
                                                               "the plot")
    parser.add_argument("--jobs", type=int, default=2, help="flights at a time (default 2)")
    parser.add_argument("--domain", type=int, default=150, help="the first ROS domain used (default 150)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        bags = fly_all(Path(folder), list(range(args.domain, args.domain + args.jobs)))
        lines = tables(bags)
        print("\n".join(lines))
        if args.results:
            sys.path.insert(0, str(Path(__file__).resolve().parent))
            from results import write

            print(write("free_flight_table", lines))
            print(plot(bags["pitch"]))
