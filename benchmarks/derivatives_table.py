"""The README's dynamic-derivatives table: the forced pitch oscillation flown wind off (the tare) and wind on
through the composed node graph, reduced by `stewart-lm derivatives`: the README's three commands.

    python benchmarks/derivatives_table.py        # ~1-2 min

Prints the sentence before the table (amplitude, frequency, k, cycles) and the table as the README shows them;
`test/test_readme_figures.py` (marked slow) holds the README's to the same reduction of the suite's own flights
of the manoeuvre (test/conftest.py, tunnel_bags), at its printed precision. The
lockstep graph and the seeded balance noise make the run reproducible: every figure is the code's, not chance's.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from stewart_lm.params import config_dir, load_params

HEADER = "| axis | in-phase | set in the aero file | out-of-phase | set in the aero file | spread (in, out) |"
MANOEUVRE = "model_pitch_oscillation"
AERO = "aero/generic_transport.yaml"
PRETTY = {"Cm_alpha - k^2 Cm_q_dot": "Cm_α − k² Cm_q̇", "Cm_q + Cm_alpha_dot": "Cm_q + Cm_α̇"}


def minus(text: str) -> str:
    return text.replace("-", "−")


def fly_pair(out: Path) -> tuple[Path, Path]:
    """Fly the manoeuvre wind off and wind on (the README's first two commands); (wind-on bag, wind-off bag)."""
    aero = str(config_dir() / AERO)
    for wind in ("off", "on"):
        subprocess.run([sys.executable, "-m", "stewart_lm.cli", "run", MANOEUVRE, "--aero", aero, "--no-analyze",
                        "--out", str(out / wind), *(["--wind-off"] if wind == "off" else [])],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    (on,), (off,) = (out / "on").glob("*/bag"), (out / "off").glob("*/bag")
    return on, off


def reduce_pair(on: Path, off: Path, out: Path) -> dict:
    """The README's third command on the pair: derivatives.json's pitch entry."""
    subprocess.run([sys.executable, "-m", "stewart_lm.cli", "derivatives", str(on), str(off), "--out",
                    str(out / "derivatives")], check=True, stdout=subprocess.DEVNULL)
    return json.loads((out / "derivatives" / "derivatives.json").read_text())["pitch"]


def sentence(r: dict) -> str:
    return (f"({r['amplitude_deg']:.0f}° at {r['frequency_Hz']:g} Hz, k = {r['reduced_frequency']:.4f}, "
            f"{r['cycles']} cycles)")


def table(r: dict) -> list[str]:
    a = load_params(config_dir() / "platform.yaml", config_dir() / AERO).aero
    in_phase, out_of_phase = minus(f"{r['in_phase']:.4f}"), minus(f"{r['out_of_phase']:.3f}")
    spread = f"{r['spread']['in_phase']:.1g}, {r['spread']['out_of_phase']:.2g}"
    return [HEADER, "| --- | --- | --- | --- | --- | --- |",
            f"| pitch | {PRETTY[r['in_phase_is']]} = {in_phase} | {minus(f'{a.Cm_alpha:g}')} | "
            f"{PRETTY[r['out_of_phase_is']]} = {out_of_phase} | {minus(f'{a.Cm_q + a.Cm_alpha_dot:g}')} | {spread} |"]


def main() -> int:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    with tempfile.TemporaryDirectory(prefix="stewart_lm_derivatives_") as tmp:
        r = reduce_pair(*fly_pair(Path(tmp)), Path(tmp))
    lines = table(r)
    print(sentence(r))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
