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
    """The platform of ``--config`` and ``--params-file`` with the model of ``--aero`` (and ``--wind-off``) where a
    command has them."""
    return Platform.configured(getattr(args, "config", None), getattr(args, "aero", None),
                               getattr(args, "wind_off", False), node_files=getattr(args, "params_files", ()))


def params_files_of(args: argparse.Namespace) -> tuple[str, ...]:
    """The parameter files a command gives the node graph after the shipped ones: ``--config`` (a platform file:
    what it leaves out is the shipped default either way), then every ``--params-file``."""
    return (*([args.config] if getattr(args, "config", None) else []), *getattr(args, "params_files", ()))


def add_params_file_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--params-file", action="append", default=[], metavar="FILE", dest="params_files",
                        help="a further ROS 2 parameter file, read after the shipped ones (a later file wins; "
                             "repeatable), e.g. control.drive_mode or a gain changed for this run")


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="FILE",
                        help="platform parameter file (default: the shipped config/platform.yaml)")
    add_params_file_argument(parser)
