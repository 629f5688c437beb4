"""``stewart-lm``: command-line entry point (``stewart-lm --help``)."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from .analysis import gain_and_lag
from .platform import Platform
from .reference import DOF_NAMES, FIG6_AMPLITUDES, sine_reference

UNITS = ("m", "m", "m", "rad", "rad", "rad")


def fig6_summary(result, frequency: float, settle: float) -> dict:
    """Tracking figures per DOF after ``settle`` seconds: RMS and max error, gain and phase lag."""
    keep = result.t >= settle
    t = result.t[keep]
    summary = {}
    for k, name in enumerate(DOF_NAMES):
        ref, true = result.pose_ref[keep, k], result.pose[keep, k]
        err = true - ref
        entry = {"unit": UNITS[k], "rms_error": float(np.sqrt(np.mean(err**2))),
                 "max_error": float(np.max(np.abs(err)))}
        if np.ptp(ref) > 0:
            gain, lag = gain_and_lag(t, ref, true, frequency)
            entry.update(gain=gain, phase_lag_deg=float(np.degrees(lag)))
        summary[name] = entry
    summary["peak_force_N"] = float(np.max(np.abs(result.F)))
    summary["peak_current_A"] = float(np.max(np.abs(result.i_q)))
    summary["peak_voltage_V"] = float(np.max(np.hypot(result.u_d, result.u_q)))
    return summary


def plot_demo(result, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    for k, ax in enumerate(axes.T.flat):
        scale, unit = (1e3, "mm") if k < 3 else (np.degrees(1.0), "deg")
        ax.plot(result.t, result.pose_ref[:, k] * scale, "k--", lw=1, label="reference")
        ax.plot(result.t, result.pose[:, k] * scale, lw=1, label="platform")
        ax2 = ax.twinx()
        ax2.plot(result.t, (result.pose[:, k] - result.pose_ref[:, k]) * scale * 1e3, "r", lw=0.6, alpha=0.6)
        ax2.set_ylabel(f"error [{'um' if k < 3 else 'mdeg'}]", color="r")
        ax.set_ylabel(f"{DOF_NAMES[k]} [{unit}]")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle("Fig. 6 sinusoidal manoeuvre: pose tracking (in-process closed loop)")
    fig.tight_layout()
    paths.append(out / "pose_tracking.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    tc = result.t[:-1]
    for j in range(6):
        axes[0].plot(result.t, result.dV[:, j] * 1e3, lw=1, label=f"actuator {j + 1}")
        axes[1].plot(tc, result.F[:, j], lw=1)
        axes[2].plot(tc, result.u_q[:, j], lw=1)
    axes[0].set_ylabel("dV [mm]")
    axes[1].set_ylabel("force F [N]")
    axes[2].set_ylabel("u_q [V]")
    axes[2].set_xlabel("t [s]")
    axes[0].legend(ncol=6, fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    paths.append(out / "actuators.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def cmd_demo(args: argparse.Namespace) -> int:
    plat = Platform.from_yaml(args.config) if args.config else Platform.default()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    reference = sine_reference(plat.home, FIG6_AMPLITUDES * args.scale, args.frequency)
    print(f"stewart-lm demo: Fig. 6 sine, all six DOF at {args.frequency} Hz for {args.duration} s "
          f"(current loop {plat.params.control.current_rate:.0f} Hz, servo {plat.params.control.servo_rate:.0f} Hz)")
    print("  [1/3] compiling and simulating ...", flush=True)
    t0 = time.perf_counter()
    result = plat.simulate(reference, args.duration)
    wall = time.perf_counter() - t0
    print(f"  [2/3] simulated {args.duration} s in {wall:.2f} s wall-clock (includes first-run compilation)")
    summary = fig6_summary(result, args.frequency, settle=min(1.0 / args.frequency, args.duration / 2))
    (out / "metrics.json").write_text(json.dumps(summary, indent=2))
    print("  [3/3] plotting ...", flush=True)
    paths = plot_demo(result, out)
    for name in DOF_NAMES:
        e = summary[name]
        scale, unit = (1e6, "um") if e["unit"] == "m" else (np.degrees(1.0) * 1e3, "mdeg")
        print(f"    {name:>5}: rms error {e['rms_error'] * scale:8.3f} {unit}, "
              f"max {e['max_error'] * scale:8.3f} {unit}, gain {e['gain']:.5f}, lag {e['phase_lag_deg']:.3f} deg")
    print(f"    peak force {summary['peak_force_N']:.0f} N, peak i_q {summary['peak_current_A']:.2f} A, "
          f"peak |u_dq| {summary['peak_voltage_V']:.0f} V")
    print("  wrote " + ", ".join(str(p) for p in [*paths, out / "metrics.json"]))
    return 0


def cmd_sim(args: argparse.Namespace) -> int:
    from .ros import graph

    files = graph.param_files(args.params_file)
    overrides = {"real_time_factor": args.real_time_factor, "duration": args.duration}
    env = graph.ros_environment()
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    how = "composed in one process" if args.composed else "as ten processes"
    print(f"stewart-lm sim: platform graph {how}, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} (localhost only), "
          f"real-time factor {args.real_time_factor}, duration {args.duration or 'until Ctrl-C'} s")
    print("  publish geometry_msgs/PoseStamped on /platform/pose_setpoint (frame 'world') to move it")
    if args.composed:
        return graph.run_composed(files, overrides)
    procs = graph.ProcessGraph(files, overrides, env, Path(args.log_dir) if args.log_dir else None)
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    try:
        while not stop["now"] and procs.poll()["platform_sim"] is None:
            dead = [n for n, rc in procs.poll().items() if rc is not None]
            if dead:
                print(f"  node(s) ended early: {dead}; see --log-dir", file=sys.stderr)
                break
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    codes = procs.stop()
    print(f"  stopped: {codes}")
    return 0 if codes.get("platform_sim") in (0, -signal.SIGINT, None) else 1


def cmd_sizing(args: argparse.Namespace) -> int:
    from .manoeuvre import load_manoeuvre
    from .sizing import manoeuvre_requirements

    plat = Platform.from_yaml(args.config) if args.config else Platform.default()
    report = manoeuvre_requirements(plat, load_manoeuvre(args.manoeuvre))
    print(report.format())
    return 1 if report.violations else 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="stewart-lm", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="in-process closed-loop run of the paper's Fig. 6 sine, with plots",
                          description="Simulates the platform (IK -> cascaded PI -> six linear-motor drives -> "
                                      "closed-chain mechanism) following sinusoids in all six DOF, writes plots "
                                      "and metrics.json to --out.")
    demo.add_argument("--frequency", type=float, default=1.0, help="sine frequency [Hz] (default 1)")
    demo.add_argument("--duration", type=float, default=3.0, help="simulated time [s] (default 3)")
    demo.add_argument("--scale", type=float, default=1.0,
                      help="multiplies the Fig. 6 amplitudes (20 mm, 3 deg) (default 1)")
    demo.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    demo.add_argument("--config", help="platform parameter file (default: the shipped config/platform.yaml)")
    demo.set_defaults(func=cmd_demo)

    sim = sub.add_parser("sim", help="start the simulated platform: ROS 2 nodes over DDS, simulated time",
                         description="Starts platform_sim, inverse_kinematics, controller, forward_kinematics and "
                                     "six linear_motor drives with the shipped parameters (config/platform.yaml, "
                                     "config/graph.yaml) on a private ROS_DOMAIN_ID with localhost-only "
                                     "discovery; stops them on Ctrl-C or SIGTERM.")
    sim.add_argument("--composed", action="store_true", help="all nodes in one process (faster)")
    sim.add_argument("--duration", type=float, default=0.0, help="simulated seconds to run; 0 = until stopped")
    sim.add_argument("--real-time-factor", type=float, default=1.0,
                     help="pace simulated time to X times wall time; 0 = as fast as possible (default 1)")
    sim.add_argument("--params-file", action="append", help="extra ROS parameter file (repeatable)")
    sim.add_argument("--log-dir", help="write each node's output to DIR/<node>.log")
    sim.set_defaults(func=cmd_sim)

    sizing = sub.add_parser("sizing", help="actuator requirements of a manoeuvre against the configured motor",
                            description="Peak and RMS force, velocity, acceleration, current, voltage, power and "
                                        "stroke each actuator needs for a manoeuvre (ideal tracking, from the "
                                        "inverse dynamics), the margin left to each limit, and every limit it "
                                        "would break with the actuator and the time. Exit code 1 if any.")
    sizing.add_argument("manoeuvre", help="a manoeuvre YAML file or a shipped name, e.g. pitch_oscillation")
    sizing.add_argument("--config", help="platform parameter file (default: the shipped config/platform.yaml)")
    sizing.set_defaults(func=cmd_sizing)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError) as exc:
        print(f"stewart-lm {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
