"""Learning curves of training runs: validation SR, SPL and TL per evaluation, a table and a PNG.

Reads each run's ``train.log`` (the trainer's JSON lines) and plots ``split/SR`` and ``split/SPL``
(percent) against iterations with ``soonav.viz.trajectories.plot_curves``, one line per run. The table
also gives SR on the seen houses (``--seen``, val_seen_house by default): a seen SR that keeps rising while
the unseen one falls is overfitting to the training houses.

``--x episodes`` puts runs of other batch sizes or rank counts on one axis, the training episodes so far: what
the trainer logs with each evaluation (``episodes``, every rank's), or for a run logged before it counted them
its iterations times its config's ``train.batch_size`` times its ranks (``--ranks RUN_NAME=N``, 1 by default).

    .venv/bin/python benchmarks/curve.py RUN_DIR... [--split val_unseen_house] [--seen val_seen_house]
        [--x episodes [--ranks RUN_NAME=2 ...]] [--out curve.png] [--markdown curve.md]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from soonav.io import write_text
from soonav.viz.trajectories import plot_curves


def evaluations(run_dir: Path, split: str, seen: str = "val_seen_house", ranks: int = 1) -> list[dict]:
    """``{iteration, episodes, SR, SPL, TL, seen_SR}`` of every evaluation of ``split`` in a run's log, in order (the
    final evaluation of the selected model left out). ``episodes``: the training episodes the log gives, else the
    iteration times the config's batch size times ``ranks`` (a log written before the trainer counted them)."""
    per_iteration = None
    out = []
    for line in (run_dir / "train.log").read_text(encoding="utf-8").splitlines():
        record = json.loads(line)
        if f"{split}/SR" in record and not record.get("final"):
            point = {k: record[f"{split}/{k}"] for k in ("SR", "SPL", "TL")} | {"iteration": record["iteration"]}
            point["seen_SR"] = record.get(f"{seen}/SR", float("nan"))
            if "episodes" in record:
                point["episodes"] = record["episodes"]
            else:  # a log from before the trainer counted them
                if per_iteration is None:
                    config = json.loads((run_dir / "config.json").read_text(encoding="utf-8"))
                    per_iteration = int(config["train"]["batch_size"]) * ranks
                point["episodes"] = record["iteration"] * per_iteration
            out.append(point)
    return out


def parse_ranks(pairs: list[str]) -> dict[str, int]:
    """``RUN_NAME=N`` pairs as ``{RUN_NAME: N}`` (a malformed pair is an error naming it)."""
    out = {}
    for pair in pairs:
        name, _, count = pair.partition("=")
        if not name or not count.isdigit() or int(count) < 1:
            raise SystemExit(f"--ranks {pair!r}: expected RUN_NAME=N with N >= 1")
        out[name] = int(count)
    return out


def table(curves: dict[str, list[dict]], split: str, seen: str, x: str = "iteration") -> str:
    """A markdown table: one row per iteration (or per ``x``), SR / SPL / TL on ``split`` and SR on ``seen`` per run."""
    names = list(curves)
    head = f"| {x} | " + " | ".join(f"{n}: SR / SPL / TL m ({split}); SR ({seen})" for n in names) + " |"
    lines = [head, "|---" * (len(names) + 1) + "|"]
    xs = sorted({p[x] for points in curves.values() for p in points})
    for value in xs:
        cells = []
        for n in names:
            p = next((q for q in curves[n] if q[x] == value), None)
            cells.append(
                "-"
                if p is None
                else f"{100 * p['SR']:.1f} / {100 * p['SPL']:.1f} / {p['TL']:.0f}; {100 * p['seen_SR']:.1f}"
            )
        lines.append(f"| {value} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--split", default="val_unseen_house")
    parser.add_argument("--seen", default="val_seen_house")
    parser.add_argument("--out", type=Path, default=Path("curve.png"))
    parser.add_argument("--markdown", type=Path, default=None, help="also write the table as markdown")
    parser.add_argument("--x", choices=("iteration", "episodes"), default="iteration", help="the curves' axis")
    parser.add_argument(
        "--ranks", nargs="*", default=[], metavar="RUN_NAME=N",
        help="a run's ranks, for --x episodes where its log predates the trainer's episode count",
    )  # fmt: skip
    args = parser.parse_args()
    ranks = parse_ranks(args.ranks)
    if unknown := set(ranks) - {run.name for run in args.runs}:
        raise SystemExit(f"--ranks names no run given: {', '.join(sorted(unknown))}")
    points_by_run, curves = {}, {}
    for run in args.runs:
        points = evaluations(run, args.split, args.seen, ranks.get(run.name, 1))
        points_by_run[run.name] = points
        print(f"{run.name}: {args.x}, SR %, SPL %, TL m ({args.split}); SR % ({args.seen})")
        for p in points:
            print(
                f"  {p[args.x]:6d} {100 * p['SR']:6.1f} {100 * p['SPL']:6.1f} {p['TL']:7.1f} {100 * p['seen_SR']:6.1f}"
            )
        curves[f"{run.name} SR"] = [(p[args.x], 100 * p["SR"]) for p in points]
        curves[f"{run.name} SPL"] = [(p[args.x], 100 * p["SPL"]) for p in points]
    xlabel = "training episodes" if args.x == "episodes" else "iteration"
    plot_curves(curves, args.out, ylabel="%", title=f"{args.split}: SR and SPL", xlabel=xlabel)
    print(f"figure: {args.out}")
    if args.markdown:
        write_text(args.markdown, table(points_by_run, args.split, args.seen, args.x))
        print(f"table: {args.markdown}")


if __name__ == "__main__":
    main()
