"""``stewart-lm campaign reduce``: every point of a flown campaign (``campaign_flights``) reduced with its tare
(``derivatives.reduce``) in parallel, into one table, the separated pitch derivatives and plots.

- ``derivatives.csv`` / ``.parquet``: a row per point and frequency (a multi-sine has one per frequency): the
  point, the in-phase and out-of-phase results with their standard errors, what the aero file gives there
  (``campaign.expected``) and the error against it, the tare's flags.
- ``separated.csv`` / ``.parquet``: Cm_q and Cm_alpha_dot apart at each pitch point (sine) that has a plunge
  point at its incidence: Cm_alpha_dot the plunge's out-of-phase result (that of the nearest reduced frequency,
  so a model whose derivatives vary with k is paired as closely as the grid allows), Cm_q the pitch's less it;
  their standard errors combined in quadrature.
- ``derivatives_vs_k.png``, ``derivatives_vs_incidence.png``: each result with its error bar (two standard
  errors), the aero file's curve beside it; flagged points are left out of the plots, kept in the tables.

The points are reduced on an executor (``concurrent.futures``): local processes, or a Dask cluster's
(``distributed.Client.get_executor``): the same pure function of the same files, so the same results.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor
from pathlib import Path

import numpy as np

from . import plots
from .campaign import expected
from .campaign_flights import is_complete, read_index
from .derivatives import load_run, reduce
from .params import AeroParams, config_dir, load_params

INCIDENCE_MATCH = math.radians(0.05)  # [rad] a plunge point pairs with the pitch points at its incidence


def bag_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in Path(path).glob("*") if f.is_file())


def reduce_point(task: tuple[str, str, dict, dict | None, dict | None, AeroParams]) -> dict:
    """One point (``task``: the campaign folder, the point's name, its index entry, the states of its wind-on
    flight and its tare, the aero file's parameters): its rows, the bytes of bag read and the seconds it took; a
    point that cannot be reduced gives one row saying why."""
    folder, name, point, on, tare, aero = task
    out = Path(folder)
    started = time.perf_counter()
    base = {"point": name, "axis": point["axis"], "kind": "multisine" if len(point["frequencies"]) > 1 else "sine",
            "repeat": point["repeat"], "incidence_deg": math.degrees(point["incidence"]),
            "amplitude": point["amplitude"]}
    if not (is_complete(out, on) and is_complete(out, tare)):
        missing = [f for f, e in ((point["on"], on), (point["tare"], tare)) if not is_complete(out, e)]
        return {"rows": [{**base, "flags": f"not flown: {', '.join(missing)}"}], "bytes": 0, "seconds": 0.0}
    result = reduce(load_run(out / on["bag"]), load_run(out / tare["bag"]), aero)
    (axis, r), = result.items()
    rows = []
    for c in r["components"]:
        e_in, e_out = expected(aero, point["axis"], point["incidence"], math.radians(c["amplitude_deg"]))
        rows.append({**base, "frequency_Hz": c["frequency_Hz"], "reduced_frequency": c["reduced_frequency"],
                     "in_phase_is": r["in_phase_is"], "in_phase": c["in_phase"],
                     "in_phase_se": c["standard_error"]["in_phase"], "expected_in_phase": e_in,
                     "in_phase_error_pct": 100.0 * (c["in_phase"] / e_in - 1.0),
                     "out_of_phase_is": r["out_of_phase_is"], "out_of_phase": c["out_of_phase"],
                     "out_of_phase_se": c["standard_error"]["out_of_phase"], "expected_out_of_phase": e_out,
                     "out_of_phase_error_pct": 100.0 * (c["out_of_phase"] / e_out - 1.0),
                     "amplitude_measured_deg": c["amplitude_deg"], "incidence_measured_deg": r["incidence_deg"],
                     "cycles": r["cycles"], "flags": "; ".join(r["flags"]), "wind_on": on["bag"],
                     "tare": tare["bag"]})
    return {"rows": rows, "bytes": bag_bytes(out / on["bag"]) + bag_bytes(out / tare["bag"]),
            "seconds": time.perf_counter() - started}


def separate(rows: list[dict], aero) -> list[dict]:
    """Cm_q and Cm_alpha_dot apart (module docstring) at every pitch sine point with a plunge point beside it."""
    plunges = [r for r in rows if r["axis"] == "plunge" and r.get("out_of_phase") is not None and not r["flags"]]
    out = []
    for pitch in rows:
        if pitch["axis"] != "pitch" or pitch["kind"] != "sine" or pitch.get("out_of_phase") is None or pitch["flags"]:
            continue
        same = [p for p in plunges if abs(math.radians(p["incidence_deg"] - pitch["incidence_deg"])) < INCIDENCE_MATCH]
        if not same:
            continue
        plunge = min(same, key=lambda p: abs(p["reduced_frequency"] - pitch["reduced_frequency"]))
        alpha = math.radians(pitch["incidence_deg"])
        swing = math.radians(pitch["amplitude_measured_deg"])
        cm_q = pitch["out_of_phase"] - plunge["out_of_phase"]
        e_q, e_ad = aero.swing_mean("Cm_q", alpha, swing), aero.coefficient("Cm_alpha_dot", alpha)
        out.append({"point": pitch["point"], "plunge_point": plunge["point"], "incidence_deg": pitch["incidence_deg"],
                    "reduced_frequency": pitch["reduced_frequency"], "Cm_q": cm_q,
                    "Cm_q_se": math.hypot(pitch["out_of_phase_se"], plunge["out_of_phase_se"]),
                    "expected_Cm_q": e_q, "Cm_q_error_pct": 100.0 * (cm_q / e_q - 1.0),
                    "Cm_alpha_dot": plunge["out_of_phase"], "Cm_alpha_dot_se": plunge["out_of_phase_se"],
                    "expected_Cm_alpha_dot": e_ad,
                    "Cm_alpha_dot_error_pct": 100.0 * (plunge["out_of_phase"] / e_ad - 1.0)})
    return out


def write_table(rows: list[dict], stem: Path) -> list[Path]:
    """``stem``.csv, and .parquet where pyarrow is installed (the ``all`` extra)."""
    columns = list(dict.fromkeys(key for row in rows for key in row))
    with open(stem.with_suffix(".csv"), "w", newline="") as stream:
        writer = csv.DictWriter(stream, columns)
        writer.writeheader()
        writer.writerows(rows)
    written = [stem.with_suffix(".csv")]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    pq.write_table(pa.Table.from_pylist([{c: row.get(c) for c in columns} for row in rows]),
                   stem.with_suffix(".parquet"))
    return [*written, stem.with_suffix(".parquet")]


def local_executor(jobs: int) -> Executor:
    return ProcessPoolExecutor(max_workers=jobs)


def reduce_campaign(folder: str | Path, jobs: int = 1, executor: Executor | None = None,
                    say: Callable[[str], None] = print) -> dict:
    """Reduce every point of the campaign in ``folder`` on ``executor`` (default ``jobs`` local processes); write
    the tables and plots there. Returns the rows, the separated rows, the files and the throughput."""
    out = Path(folder)
    index = read_index(out)
    if not index.get("points"):
        raise FileNotFoundError(f"{out}: no campaign index ({out / 'index.json'}); stewart-lm campaign run flies one")
    aero = load_params(config_dir() / "platform.yaml", out / index["aero"]).aero
    tasks = [(str(out), name, point, index["flights"].get(point["on"]), index["flights"].get(point["tare"]), aero)
             for name, point in index["points"].items()]  # the index read once, here
    started = time.perf_counter()
    own = executor is None
    pool = local_executor(jobs) if own else executor
    try:
        results = list(pool.map(reduce_point, tasks))
    finally:
        if own:
            pool.shutdown()
    wall = time.perf_counter() - started
    rows = [row for result in results for row in result["rows"]]
    for (_, name, *_), result in zip(tasks, results, strict=True):
        row = result["rows"][0]
        say(f"  {name}: " + (row["flags"] if "in_phase" not in row else
                              f"{row['in_phase_is']} {row['in_phase']:+.4f} ± {row['in_phase_se']:.4f}, "
                              f"{row['out_of_phase_is']} {row['out_of_phase']:+.4f} ± {row['out_of_phase_se']:.4f}"
                              + (f"  FLAGGED: {row['flags']}" if row["flags"] else "")))
    separated = separate(rows, aero)
    files = write_table(rows, out / "derivatives")
    if separated:
        files += write_table(separated, out / "separated")
    files += plots.campaign(rows, separated, expected_curves(aero, {row["axis"] for row in rows}), out)
    reduced = sum(1 for result in results if result["bytes"])
    megabytes = sum(result["bytes"] for result in results) / 1e6
    throughput = {"points": reduced, "seconds": wall, "points_per_minute": 60.0 * reduced / wall,
                  "megabytes": megabytes, "megabytes_per_second": megabytes / wall}
    say(f"reduced {reduced} of {len(tasks)} points in {wall:.1f} s ({throughput['points_per_minute']:.1f} points/min, "
        f"{megabytes:.1f} MB of bags at {throughput['megabytes_per_second']:.1f} MB/s)")
    return {"rows": rows, "separated": separated, "files": files, "throughput": throughput}


def expected_curves(aero, axes: set[str]) -> dict[str, np.ndarray]:
    """axis -> (n, 3): incidence [deg] over the tables' span and the aero file's in-phase and out-of-phase there
    (small swings), and for the separated pitch derivatives "Cm_q" and "Cm_alpha_dot"."""
    alpha = np.linspace(min(aero.alpha_table[0], -0.1), max(aero.alpha_table[-1], 0.3), 121)
    curves = {axis: np.array([(math.degrees(a), *expected(aero, axis, a, 0.0)) for a in alpha]) for axis in axes}
    curves["separated"] = np.array([(math.degrees(a), aero.coefficient("Cm_q", a), aero.coefficient("Cm_alpha_dot", a))
                                    for a in alpha])
    return curves
