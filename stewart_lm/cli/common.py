"""What several commands share: the platform of the options, and the wind-tunnel model's options."""

from __future__ import annotations

import argparse

from ..platform import Platform


def add_aero_arguments(parser: argparse.ArgumentParser, wind_off: bool = True) -> None:
    parser.add_argument("--aero", metavar="FILE",
                        help="a wind-tunnel model and its air (e.g. config/aero/generic_transport.yaml)")
    if wind_off:
        parser.add_argument("--wind-off", action="store_true",
                            help="with --aero: the model on the balance, no air (the inertial tare run)")


def platform_of(args: argparse.Namespace) -> Platform:
    """The platform of ``--config`` with the model of ``--aero`` (and ``--wind-off``) where a command has them."""
    return Platform.configured(getattr(args, "config", None), getattr(args, "aero", None),
                               getattr(args, "wind_off", False))


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="FILE",
                        help="platform parameter file (default: the shipped config/platform.yaml)")
