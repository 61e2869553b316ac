"""``soonav data <subcommand>``: each module here registers its own data sub-command."""

from __future__ import annotations

import argparse
import importlib

#: Modules with ``register(data_subparsers)``.
DATA_COMMAND_MODULES = ("soonav.data_check", "soonav.datasets.command", "soonav.synth.command")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``soonav data`` and its sub-commands."""
    parser = sub.add_parser("data", help="check, generate, build and describe datasets")
    data_sub = parser.add_subparsers(dest="data_command", required=True)
    for name in DATA_COMMAND_MODULES:
        importlib.import_module(name).register(data_sub)
