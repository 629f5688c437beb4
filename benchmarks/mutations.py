"""Does the suite catch a wrong physics or control line? Each mutation below is applied to a copy of the
repository and the tests most likely to see it are run there (stopping at the first failure); a mutation no
test fails on "survived" and is a hole in the suite.

    python benchmarks/mutations.py [NAME ...] [--results]     # ~1-2 min per mutation (a cold numba cache in each copy)

Prints one line per mutation: caught or survived, by which test, in how long; then the README's table.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import results  # benchmarks/results.py

HEADER = "| mutation | caught by |"
RECORDED_OUTPUT_TEST = "test/test_readme_figures.py::test_a_measured_table_is_the_recorded_output_of_its_script"
ROOT = Path(__file__).resolve().parents[1]
NON_ROS = ["test/test_kinematics.py", "test/test_mechanism.py", "test/test_mechanism_lagrange.py", "test/test_motor.py",
           "test/test_readme_figures.py", "test/test_closed_loop.py", "test/test_trip.py", "test/test_trajectory.py"]

# name: (file, the line as it is, the mutated line, the tests to run)
MUTATIONS = {
    "feed-forward lead without the current-loop lag": (
        "stewart_lm/platform.py", "command_delay + 0.5 + 2.0 * g.T_sigma_i / T_b", "command_delay + 0.5",
        NON_ROS),
    "a sign in the Jacobian (pitch column)": (
        "stewart_lm/kinematics.py", "J[j, 4] = (r[j, 2] * d[j, 0] - r[j, 0] * d[j, 2]) * s",
        "J[j, 4] = (r[j, 0] * d[j, 2] - r[j, 2] * d[j, 0]) * s", NON_ROS),
    "eq. 13 as printed (y instead of y²)": (
        "stewart_lm/kinematics.py", "rad = L * L - y_a * y_a", "rad = L * L - y_a", NON_ROS),
    "current-loop gain halved": (
        "stewart_lm/control.py", "kp = motor.L_s / (2.0 * T_sigma)", "kp = motor.L_s / (4.0 * T_sigma)", NON_ROS),
    "command delay ignored by the simulation": (
        "stewart_lm/simulation.py", "newest = command if delay == 0 else", "newest = command if delay <= 1 else",
        NON_ROS),
    "stroke clearance left out at the upper end": (
        "stewart_lm/params.py", "dv_max = (p.f0 - c - clr) / 2.0", "dv_max = (p.f0 - c) / 2.0", NON_ROS),
    "the recorder's last file never finished": (
        "stewart_lm/bag/writer.py", "        self._mcap.finish()\n", "        pass\n",
        ["test/test_recorder.py", "test/test_bag_analysis.py"]),
    "the encoder's quantisation left out of the loop": (
        "stewart_lm/simulation.py", "x_meas = quantize(dV, resolution)", "x_meas = dV.copy()",
        ["test/test_closed_loop.py::test_the_encoder_reads_on_its_grid_and_sets_the_hold_noise_floor"]),
}


def copy_repository(to: Path) -> None:
    shutil.copytree(ROOT, to, ignore=shutil.ignore_patterns(".venv", ".git", "out", "__pycache__", "*.egg-info"))


def run(name: str, file: str, old: str, new: str, tests: list[str]) -> tuple[str, str, float]:
    with tempfile.TemporaryDirectory(prefix="stewart_lm_mutant_") as tmp:
        copy = Path(tmp) / "repo"
        copy_repository(copy)
        path = copy / file
        text = path.read_text()
        if text.count(old) != 1:
            return "not applied", f"{file}: the line to mutate is there {text.count(old)} times", 0.0
        path.write_text(text.replace(old, new))
        env = {**os.environ, "PYTHONPATH": str(copy), "NUMBA_CACHE_DIR": str(Path(tmp) / "numba")}
        t0 = time.monotonic()
        # the recorded-output test compares files, not the code; the slow recording test is a ROS graph run
        proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-m", "not slow",
                               "--deselect", RECORDED_OUTPUT_TEST, *tests],
                              cwd=copy, env=env, capture_output=True, text=True)
        seconds = time.monotonic() - t0
    failed = re.findall(r"^(?:FAILED|ERROR) (.+?)(?: - .*)?$", proc.stdout, re.M)  # a test id may hold spaces
    if proc.returncode == 0:
        return "SURVIVED", "every test passed", seconds
    return "caught", failed[0] if failed else proc.stdout.strip().splitlines()[-1], seconds


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="mutations to run (default: all)")
    parser.add_argument("--without", action="append", default=[], metavar="TEST_FILE",
                        help="leave this test file out (to see what else catches a mutation)")
    parser.add_argument("--results", action="store_true",
                        help="write the table to benchmarks/results/ (a run of every mutation, no --without)")
    args = parser.parse_args()
    names = args.names or list(MUTATIONS)
    survived = 0
    lines = [HEADER, "| --- | --- |"]
    for name in names:
        file, old, new, tests = MUTATIONS[name]
        outcome, by, seconds = run(name, file, old, new, [t for t in tests if t not in args.without])
        survived += outcome != "caught"
        print(f"{name:50s} {outcome:8s} {by}  ({seconds:.0f} s)", flush=True)
        lines.append(f"| {name} | `{by.removeprefix('test/')}` |" if outcome == "caught" else f"| {name} | {outcome} |")
    print("\n".join(lines))
    if args.results and not args.names and not args.without:
        print(f"written to {results.write('mutations', lines)}")
    return 1 if survived else 0


if __name__ == "__main__":
    raise SystemExit(main())
