"""``stewart-lm sizing`` and ``bode``: what a manoeuvre asks of the motors, and the closed loop's response."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from .common import add_aero_arguments, add_config_argument, platform_of


def register(sub) -> None:
    sizing = sub.add_parser("sizing", help="actuator requirements of a manoeuvre against the configured motor",
                            description="Peak and RMS force, velocity, acceleration, current, voltage, power and "
                                        "stroke each actuator needs for a manoeuvre (ideal tracking, from the "
                                        "inverse dynamics), the margin left to each limit, and every limit it "
                                        "would break with the actuator and the time. Exit code 1 if any.")
    sizing.add_argument("manoeuvre", help="a manoeuvre YAML file or a shipped name, e.g. pitch_oscillation")
    add_config_argument(sizing)
    add_aero_arguments(sizing)
    sizing.set_defaults(func=cmd_sizing)

    bode = sub.add_parser("bode", help="closed-loop frequency response per DOF, linear model and sine sweeps",
                          description="Closed-loop frequency characteristics of the platform per DOF (the paper's "
                                      "Fig. 5): the linearised model (feedback only, and with full feed-forward), "
                                      "sine sweeps of the full nonlinear model at small amplitude and where the "
                                      "motor limits bind, and parametric hydraulic and ball-screw references; "
                                      "prints the -3 dB bandwidths, the phase lag at 1 Hz and the bandwidth ratio.")
    bode.add_argument("--out", default="out/bode", help="output folder (default out/bode)")
    add_config_argument(bode)
    add_aero_arguments(bode)
    bode.set_defaults(func=cmd_bode)

    bus = sub.add_parser("bus", help="what a CANopen rig's bus carries per drive mode, and how fast it can cycle",
                         description="The process data (PDO mapping) of each drive mode on a CAN bus: frames and "
                                     "bits per bus cycle for six drives on one bus and three on each of two, the "
                                     "bus load at the configured control.exchange_rate, and the fastest bus cycle "
                                     "that keeps the load at 70 % (worst-case bit stuffing).")
    bus.add_argument("--bitrate", type=float, default=1e6, help="[bit/s] the CAN bitrate (default 1000000)")
    bus.add_argument("--eds", metavar="FILE", help="a drive's EDS file: can it carry each mode's process data? "
                                                   "(e.g. config/drives/linear_drive.eds); exit code 1 if not for "
                                                   "the configured mode")
    add_config_argument(bus)
    bus.set_defaults(func=cmd_bus)


def cmd_sizing(args: argparse.Namespace) -> int:
    from ..manoeuvre import load_manoeuvre
    from ..sizing import manoeuvre_requirements

    report = manoeuvre_requirements(platform_of(args), load_manoeuvre(args.manoeuvre))
    print(report.format())
    return 1 if report.violations else 0


def cmd_bode(args: argparse.Namespace) -> int:
    from .. import plots
    from ..frequency import BODE_FREQUENCIES, SWEEP_FREQUENCIES, bode

    plat = platform_of(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"stewart-lm bode: linearised closed loop per DOF, and {len(SWEEP_FREQUENCIES)}-point sine sweeps of the "
          "full model")
    b = bode(plat)
    f = BODE_FREQUENCIES
    print(f"{'DOF':>6} {'-3 dB (feedback) Hz':>20} {'+-3 dB (full FF) Hz':>19} {'lag @ 1 Hz deg':>15} "
          f"{'x hydraulic':>12}")
    for name, c in b.summary["dof"].items():
        bw_ff = c["within_3dB_full_ff_Hz"]
        ff_text = f"> {f[-1]:.0f}" if math.isinf(bw_ff) else f"{bw_ff:.1f}"
        print(f"{name:>6} {c['bandwidth_feedback_Hz']:>20.1f} {ff_text:>19} {c['phase_lag_1Hz_deg']:>15.3f} "
              f"{c['ratio_to_hydraulic']:>12.1f}")
    print("  references: " + ", ".join(f"{n} {r['bandwidth_Hz']:.1f} Hz"
                                       for n, r in b.summary["reference_actuators"].items()))
    print("  the price of the bus (-3 dB feedback bandwidth, heave / pitch): " + ", ".join(
        f"{bus} {bw[2]:.0f} / {bw[4]:.0f} Hz" for bus, bw in b.summary["buses"].items()))
    figure = plots.bode(f, b.curves, SWEEP_FREQUENCIES, b.sweep_small, b.sweep_large, b.references,
                        out / "bode.png")
    (out / "bode.json").write_text(json.dumps(b.summary, indent=2))
    print(f"  wrote {figure}, {out / 'bode.json'}")
    return 0


def cmd_bus(args: argparse.Namespace) -> int:
    from ..canbus import PDO_MAPPING, bus_report, eds_problems

    control = platform_of(args).params.control
    print(bus_report(control.drive_mode, control.exchange_rate, args.bitrate))
    if args.eds is None:
        return 0
    problems = {mode: eds_problems(args.eds, mode) for mode in PDO_MAPPING}
    for mode, found in problems.items():
        print(f"{args.eds}, {mode}: " + ("; ".join(found) if found else "carries its process data"))
    return 1 if problems[control.drive_mode] else 0
