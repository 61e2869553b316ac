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
    register_mix(data_sub)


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


def register_mix(data_sub: argparse._SubParsersAction) -> None:
    """Add ``data mix`` (a benchmark whose train split adds other benchmarks' train houses)."""
    mix = data_sub.add_parser(
        "mix",
        help="a benchmark whose train split adds other benchmarks' train houses (its other splits unchanged)",
        description="Write a benchmark folder: PRIMARY's splits, houses, object layers, rooms and object vocabulary "
        "as they are, its train split joined by the train items of each --extra benchmark (their houses copied in, "
        "their held-out splits left out). Train on it with --data OUT; its validation and test episodes are "
        "PRIMARY's, seen as PRIMARY shows them.",
    )
    mix.add_argument("primary", help="the benchmark whose splits are kept: fao-reverie, fao-synth or a folder")
    mix.add_argument(
        "--extra",
        action="append",
        required=True,
        help="a benchmark (name or folder) whose train houses are added; repeat for more",
    )
    mix.add_argument("--out", required=True, help="output folder (replaced if it holds a mixed benchmark)")
    mix.add_argument("--data-root", default=None, help="real-data root (default $SOONAV_DATA or ../shared/data)")
    mix.set_defaults(func=run_mix, outputs={"out": True})


def run_mix(args: argparse.Namespace) -> int:
    """Build the mix and print what its train split holds."""
    from soonav.data import Benchmark
    from soonav.data.mix import build_mix
    from soonav.datasets.manifest import read_manifest

    primary = Benchmark.open(args.primary, data_root=args.data_root)
    extras = [Benchmark.open(e, data_root=args.data_root) for e in args.extra]
    out = build_mix(primary, extras, args.out)
    manifest = read_manifest(out) or {}
    rows = [("primary", manifest["primary"])] + [("extra", e) for e in manifest["extras"]]
    print(f"{'part':<8}{'houses':>7}{'items':>8}{'episodes':>10}  benchmark")
    for kind, part in rows:
        print(f"{kind:<8}{part['houses']:>7}{part['items']:>8}{part['episodes']:>10}  {part['root']}")
    print(f"train episodes: {sum(p['episodes'] for _, p in rows)}; other splits: {args.primary}'s")
    print(f"built in {manifest['build_seconds']:.1f} s -> {out}")
    return 0
