"""``stewart-lm demo``: the main demo, through the node graph or (``--in-process``) the core alone."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ..analysis import tracking_summary
from ..reference import DOF_NAMES, FIG6_AMPLITUDES, sine_reference
from .common import add_config_argument, params_files_of, platform_of
from .fly import fly


def register(sub) -> None:
    demo = sub.add_parser("demo", help="the main demo: a wind-tunnel manoeuvre through the ROS graph, recorded, "
                                       "analysed, animated",
                          description="Flies config/manoeuvres/pitch_oscillation.yaml (or --manoeuvre) through the "
                                      "simulated platform (ROS 2 nodes over DDS), records it to a rosbag2 bag, "
                                      "analyses it (report, metrics.json, plots) and renders a 3D animation; prints "
                                      "where everything is. --in-process: the core-only closed-loop run of the "
                                      "paper's Fig. 6 sines instead (seconds, no ROS).")
    demo.add_argument("--manoeuvre", default="pitch_oscillation", help="manoeuvre name or file")
    demo.add_argument("--in-process", action="store_true", help="core-only Fig. 6 run with plots (no ROS)")
    demo.add_argument("--processes", action="store_true", help="every node in its own process (default: composed)")
    demo.add_argument("--frequency", type=float, default=1.0, help="--in-process: sine frequency [Hz] (default 1)")
    demo.add_argument("--duration", type=float, default=3.0, help="--in-process: simulated time [s] (default 3)")
    demo.add_argument("--scale", type=float, default=1.0,
                      help="--in-process: multiplies the Fig. 6 amplitudes (20 mm, 3 deg) (default 1)")
    demo.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    add_config_argument(demo)
    demo.set_defaults(func=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    if args.in_process:
        return in_process(args)
    code, bag = fly(args.manoeuvre, args.out, processes=args.processes, params_files=params_files_of(args))
    if code:
        return code
    from .. import plots
    from ..recording import read_recording

    print("  animating ...", flush=True)
    gif = plots.animation(platform_of(args), read_recording(bag, ("poses",)), bag.parent / "report" / "platform.gif")
    print(f"  animation: {gif}")
    return 0


def in_process(args: argparse.Namespace) -> int:
    """The paper's Fig. 6: all six DOF in sines, the core's closed loop, plots and metrics."""
    plat = platform_of(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    reference = sine_reference(plat.home, FIG6_AMPLITUDES * args.scale, args.frequency)
    ctrl = plat.params.control
    print(f"stewart-lm demo: Fig. 6 sine, all six DOF at {args.frequency} Hz for {args.duration} s "
          f"(current loop {ctrl.current_rate:.0f} Hz, servo {ctrl.servo_rate:.0f} Hz, drives in {ctrl.drive_mode} "
          f"at a {ctrl.exchange_rate:.0f} Hz bus cycle)")
    print("  [1/3] compiling and simulating ...", flush=True)
    t0 = time.perf_counter()
    result = plat.simulate(reference, args.duration)
    wall = time.perf_counter() - t0
    print(f"  [2/3] simulated {args.duration} s in {wall:.2f} s wall-clock (includes first-run compilation)")
    summary = tracking_summary(result, args.frequency, settle=min(1.0 / args.frequency, args.duration / 2))
    (out / "metrics.json").write_text(json.dumps(summary, indent=2))
    print("  [3/3] plotting ...", flush=True)
    from .. import plots

    paths = [plots.demo_tracking(result, out / "pose_tracking.png"),
             plots.demo_actuators(result, out / "actuators.png")]
    for name in DOF_NAMES:
        e = summary[name]
        scale, unit = (1e6, "um") if e["unit"] == "m" else (np.degrees(1.0) * 1e3, "mdeg")
        print(f"    {name:>5}: rms error {e['rms_error'] * scale:8.3f} {unit}, "
              f"max {e['max_error'] * scale:8.3f} {unit}, gain {e['gain']:.5f}, lag {e['phase_lag_deg']:.3f} deg")
    print(f"    peak force {summary['peak_force_N']:.0f} N, peak i_q {summary['peak_current_A']:.2f} A, "
          f"peak |u_dq| {summary['peak_voltage_V']:.0f} V")
    print("  wrote " + ", ".join(str(p) for p in [*paths, out / "metrics.json"]))
    return 0
