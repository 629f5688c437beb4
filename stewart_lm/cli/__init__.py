"""The ``stewart-lm`` command: one small module per command group, each registering its subcommands. A command
imports what only it needs (plots, recordings, ROS) when it runs, so that ``--help`` is quick and a core-only
install runs the core's commands."""

from __future__ import annotations

import argparse
import sys

from . import analysis, bags, campaign, demo, design, fly, sim

GROUPS = (demo, fly, sim, design, analysis, campaign, bags)

DESCRIPTION = """\
Model, simulate, fly and analyse a six-degree-of-freedom motion platform driven by six permanent-magnet linear
motors (a Stewart-type platform whose fixed-length arms slide on rails), for wind-tunnel tests of aircraft
models: fly a manoeuvre through the ROS 2 nodes and record it, reduce the dynamic derivatives of a forced
oscillation, size the motors for a manoeuvre, or compute the closed loop's frequency response."""

EPILOG = """\
examples:
  stewart-lm demo                                  fly, record, analyse and animate the pitch oscillation
  stewart-lm run model_pitch_oscillation --aero config/aero/generic_transport.yaml
  stewart-lm derivatives WIND_ON_BAG WIND_OFF_BAG  dynamic derivatives of a wind-on / wind-off pair
  stewart-lm sizing chirp_sweep                    what a manoeuvre asks of the motors
  stewart-lm sim                                   the simulated platform, to drive with PoseStamped setpoints

'stewart-lm COMMAND --help' for each command's options; manoeuvres are config/manoeuvres/*.yaml."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="stewart-lm", description=DESCRIPTION, epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in GROUPS:
        group.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, OSError) as exc:  # bad input (a path, a bag, a manoeuvre): one line, no traceback
        print(f"stewart-lm {args.command}: error: {exc}", file=sys.stderr)
        return 2
