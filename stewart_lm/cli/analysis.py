"""``stewart-lm analyze`` and ``derivatives``: the report of a recording, and a forced oscillation's derivatives."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub) -> None:
    analyze = sub.add_parser("analyze", help="report and metrics.json of a recorded bag (no ROS needed)",
                             description="Reads a recording (rosbags) and writes metrics.json, report.md and PNG "
                                         "plots: pose tracking per DOF (RMS, max, amplitude ratio, phase lag), "
                                         "actuator forces, currents, voltages, power, energy, stroke, and for a "
                                         "sweep the measured frequency response.")
    analyze.add_argument("bag", help="a rosbag2 bag (folder, or one .mcap / .db3 file): ours, or a rig's "
                                     "`ros2 bag record` with any subset of the platform's topics")
    analyze.add_argument("--out", help="output folder (default: <bag>/../report)")
    analyze.add_argument("--frequency", type=float,
                         help="excitation frequency [Hz] (default: the manoeuvre's, else found in the data)")
    analyze.set_defaults(func=cmd_analyze)

    der = sub.add_parser("derivatives", help="dynamic derivatives from a wind-on and a wind-off recording",
                         description="Reduces a forced-oscillation test: aligns the wind-off (tare) recording to the "
                                     "wind-on one by the motion, subtracts its balance loads, keeps whole cycles and "
                                     "projects the air moment onto the in-phase and out-of-phase parts of the "
                                     "measured motion; prints the derivatives and writes derivatives.json, a report "
                                     "and the hysteresis loop. Needs only /platform/pose and /balance/wrench.")
    der.add_argument("wind_on", help="the wind-on recording (a rosbag2 bag)")
    der.add_argument("wind_off", nargs="?", help="the wind-off recording of the same manoeuvre (the tare)")
    der.add_argument("--out", help="output folder (default: <wind_on>/../derivatives)")
    der.add_argument("--aero", help="airspeed and reference values (default: the recording's own parameters)")
    der.add_argument("--no-tare", action="store_true", help="no wind-off subtraction (to see what the tare does)")
    der.add_argument("--frequency", type=float, nargs="+", help="the oscillation's frequency [Hz], a multi-sine's "
                                                                "several (default: the manoeuvre's in the metadata, "
                                                                "else found in the motion)")
    der.set_defaults(func=cmd_derivatives)


def cmd_analyze(args: argparse.Namespace) -> int:
    from ..report import write_report

    out = Path(args.out) if args.out else Path(args.bag).parent / "report"
    report_md, metrics, figures = write_report(args.bag, out, args.frequency)
    for note in json.loads(metrics.read_text())["notes"]:
        print(f"note: {note}")
    print(f"report: {report_md}\nmetrics: {metrics}\nplots: {', '.join(str(p) for p in figures)}")
    return 0


def cmd_derivatives(args: argparse.Namespace) -> int:
    from ..derivatives import hysteresis, load_run, reduce, tracking_beside
    from ..params import config_dir, load_params

    if args.wind_off is None and not args.no_tare:
        raise ValueError("give the wind-off recording of the same manoeuvre (the tare), or --no-tare")
    on = load_run(args.wind_on)
    off = None if args.no_tare else load_run(args.wind_off)
    aero = load_params(config_dir() / "platform.yaml", args.aero).aero if args.aero else None
    result = reduce(on, off, aero, tuple(args.frequency) if args.frequency else None)
    tracking = tracking_beside(args.wind_on, None if args.no_tare else args.wind_off)
    for r in result.values():
        r["tracking_rms_error"] = tracking
    out = Path(args.out) if args.out else Path(args.wind_on).parent / "derivatives"
    out.mkdir(parents=True, exist_ok=True)
    (out / "derivatives.json").write_text(json.dumps(result, indent=2))
    plot = hysteresis(on, off, result, out, aero)
    lines = []
    for axis, r in result.items():
        lines += [f"{axis} oscillation at {r['incidence_deg']:.3f} deg incidence: {r['cycles']} whole periods, V = "
                  f"{r['airspeed_m_s']} m/s, " + (f"tare {r['tare']}" if r["tare"] else
                                                  "NO TARE (inertial and gravity loads included)")]
        for c in r["components"]:
            se, spread = c["standard_error"], c["spread"]
            lines += [f"  {c['amplitude_deg']:.3f} deg at {c['frequency_Hz']:.4g} Hz, k = {c['reduced_frequency']:.5f}",
                      f"    in-phase     {r['in_phase_is']:<40} {c['in_phase']:+.5f} ± {se['in_phase']:.5f}  "
                      f"(spread {spread['in_phase']:.5f})",
                      f"    out-of-phase {r['out_of_phase_is']:<40} {c['out_of_phase']:+.5f} ± "
                      f"{se['out_of_phase']:.5f}  (spread {spread['out_of_phase']:.5f})"]
        lines += [f"  FLAGGED: {flag}" for flag in r["flags"]]
        lines.append("  tracking (rms, true against reference; m, rad):")
        for run, errors in tracking.items():
            lines.append(f"    {run:<9}" + "  ".join(f"{dof} {e:.2e}" for dof, e in errors.items()))
    (out / "report.md").write_text("# Dynamic derivatives\n\n```\n" + "\n".join(lines) + "\n```\n\n"
                                   f"![hysteresis]({plot.name})\n")
    print("\n".join(lines))
    print(f"derivatives: {out / 'derivatives.json'}\nreport: {out / 'report.md'}\nplot: {plot}")
    return 0
