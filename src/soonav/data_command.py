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
    register_augment(data_sub)


def register_augment(data_sub: argparse._SubParsersAction) -> None:
    """Add ``data augment`` (Speaker-Follower's speaker-described training items)."""
    aug = data_sub.add_parser(
        "augment",
        help="speaker-described FAO items for sampled start/object pairs in the train houses",
        description="Sample --paths (object, start) pairs in the benchmark's train houses (its annotated objects, "
        "FAO starts), describe each path with the speaker run's last checkpoint, write them as an FAO file; "
        "train a follower on them with agent.augment=FILE.",
    )
    aug.add_argument("--speaker", required=True, help="a run folder of soonav train --agent speaker")
    aug.add_argument("--data", default="fao-synth", help="the benchmark (its train split's houses and objects)")
    aug.add_argument("--data-root", default=None, help="real-data root (fao-reverie)")
    aug.add_argument("--paths", type=int, required=True, help="how many items to write")
    aug.add_argument("--out", required=True, help="FAO JSON file to write")
    aug.add_argument("--seed", type=int, default=0)
    aug.add_argument("--batch-size", type=int, default=64)
    aug.set_defaults(func=run_augment, outputs={"out": False})


def run_augment(args: argparse.Namespace) -> int:
    """Describe sampled pairs with the speaker and write them; print its per-word NLL on the validation splits."""
    from soonav.data import Benchmark
    from soonav.training.augmentation import write_augmentation

    bench = Benchmark.open(args.data, data_root=args.data_root)
    write_augmentation(args.speaker, bench, args.paths, args.out, args.seed, args.batch_size)
    return 0
