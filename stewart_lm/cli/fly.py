"""``stewart-lm run`` and ``play``: fly a manoeuvre or a recording's setpoints through the node graph."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .common import add_aero_arguments, add_params_file_argument


def register(sub) -> None:
    run = sub.add_parser("run", help="fly a manoeuvre through the ROS graph and record it (then analyse)",
                         description="Checks a manoeuvre against every limit, starts the simulated platform as "
                                     "nodes with a manoeuvre node and a recorder, records it to a rosbag2 bag "
                                     "(MCAP), analyses it, and prints where the bag, the report and the plots are. "
                                     "Ctrl-C stops the platform and brings it home, then ends the run (exit code "
                                     "130); exit code 1 if a node failed, 0 when the manoeuvre was flown.")
    run.add_argument("manoeuvre", help="a manoeuvre YAML file or a shipped name, e.g. pitch_oscillation")
    run.add_argument("--out", default="out/runs", help="output folder (default out/runs)")
    run.add_argument("--real-time-factor", type=float, default=0.0,
                     help="pace simulated time (default 0 = as fast as possible)")
    run.add_argument("--no-analyze", action="store_true", help="record only")
    add_aero_arguments(run)
    run.add_argument("--profile", choices=("analysis", "all"), default="analysis",
                     help="what is recorded: analysis (default: setpoints, poses, actuator states and motor values "
                          "at the observation rate, /clock, diagnostics, markers) or all (every lockstep topic of "
                          "every cycle too, for debugging the graph)")
    run.add_argument("--namespace", default="", help="the platform's ROS namespace, e.g. rig_a (default: the root)")
    add_params_file_argument(run)
    run.add_argument("--rig", choices=("sim", "canopen"), default="sim",
                     help="sim: the simulated platform in simulated time (default); canopen: the rig over CANopen on "
                          "the wall clock (config/rig_canopen.yaml), the simulated CAN rig behind the bus, as "
                          "stewart-lm sim --rig canopen starts it")
    run.add_argument("--processes", action="store_true",
                     help="every node in its own process (default: all composed in one process, faster here)")
    run.add_argument("--balance-seed", type=int, metavar="N",
                     help="the seed of the balance's noise (default 0 wind on, 1 wind off: a tare's noise its own)")
    run.add_argument("--progress", type=float, metavar="SECONDS",
                     help="wall seconds between progress lines (default 2 on a terminal, 10 into a log)")
    run.set_defaults(func=cmd_run)

    play = sub.add_parser("play", help="play a recording's setpoints back onto the graph",
                          description="Publishes the /platform/pose_setpoint stream of a recording again, at its "
                                      "recorded timing (in simulated time) scaled by --rate, onto the running "
                                      "graph (same ROS_DOMAIN_ID), or with --sim onto a freshly started simulated "
                                      "platform; to fly a recorded manoeuvre against a changed controller.")
    play.add_argument("bag", help="a recording folder written by the recorder")
    play.add_argument("--rate", type=float, default=1.0, help="playback speed (default 1.0)")
    play.add_argument("--sim", action="store_true", help="start the simulated platform too")
    play.add_argument("--real-time-factor", type=float, default=0.0, help="with --sim: pacing (default 0)")
    play.set_defaults(func=cmd_play)


def cmd_run(args: argparse.Namespace) -> int:
    return fly(args.manoeuvre, args.out, aero=args.aero, wind_off=args.wind_off, processes=args.processes,
               profile=args.profile, real_time_factor=args.real_time_factor, namespace=args.namespace,
               params_files=tuple(args.params_files), analyze=not args.no_analyze, progress=args.progress,
               rig=args.rig, balance_seed=args.balance_seed)[0]


def fly(manoeuvre: str, out: str, *, aero: str | None = None, wind_off: bool = False, processes: bool = False,
        profile: str = "analysis", real_time_factor: float = 0.0, namespace: str = "",
        params_files: tuple[str, ...] = (), analyze: bool = True, progress: float | None = None,
        rig: str = "sim", balance_seed: int | None = None) -> tuple[int, Path | None]:
    """Fly, record and (``analyze``) report a manoeuvre, a progress line every ``progress`` s (default 2 on a
    terminal, 10 into a log); (exit code, bag folder)."""
    from ..ros.runs import fly_manoeuvre

    every = progress or (2.0 if sys.stdout.isatty() else 10.0)
    flight = fly_manoeuvre(manoeuvre, out, aero=aero, wind_off=wind_off, processes=processes, profile=profile,
                           real_time_factor=real_time_factor, namespace=namespace, params_files=params_files,
                           every=every, say=lambda line: print(line, flush=True), rig=rig,
                           balance_seed=balance_seed)
    if flight.outcome is None:
        print(flight.refused, file=sys.stderr)
        print(f"stewart-lm run: '{manoeuvre}' refused before anything moved", file=sys.stderr)
        return 1, None
    print(f"  bag: {flight.bag}  (nodes ended: {flight.outcome})")
    if analyze and flight.outcome.exit_code != 1:
        from ..report import write_report

        report_md, metrics, figures = write_report(flight.bag, flight.bag.parent / "report")
        print(f"  report: {report_md}\n  metrics: {metrics}\n  plots: {', '.join(str(p) for p in figures)}")
    return flight.outcome.exit_code, flight.bag


def cmd_play(args: argparse.Namespace) -> int:
    from ..ros.runs import play

    return play(args.bag, args.rate, args.sim, args.real_time_factor)
