"""Learning curves of training runs: validation SR, SPL and TL per evaluation, a table and a PNG.

Reads each run's ``train.log`` (the trainer's JSON lines) and plots ``split/SR`` and ``split/SPL``
(percent) against iterations with ``soonav.viz.trajectories.plot_curves``, one line per run. The table
also gives SR on the seen houses (``--seen``, val_seen_house by default): a seen SR that keeps rising while
the unseen one falls is overfitting to the training houses.

    .venv/bin/python benchmarks/curve.py RUN_DIR... [--split val_unseen_house] [--seen val_seen_house]
        [--out curve.png] [--markdown curve.md]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from soonav.io import write_text
from soonav.viz.trajectories import plot_curves


def evaluations(run_dir: Path, split: str, seen: str = "val_seen_house") -> list[dict]:
    """``{iteration, SR, SPL, TL, seen_SR}`` of every evaluation of ``split`` in a run's log, in order (the final
    evaluation of the selected model left out)."""
    out = []
    for line in (run_dir / "train.log").read_text(encoding="utf-8").splitlines():
        record = json.loads(line)
        if f"{split}/SR" in record and not record.get("final"):
            point = {k: record[f"{split}/{k}"] for k in ("SR", "SPL", "TL")} | {"iteration": record["iteration"]}
            point["seen_SR"] = record.get(f"{seen}/SR", float("nan"))
            out.append(point)
    return out


def table(curves: dict[str, list[dict]], split: str, seen: str) -> str:
    """A markdown table: one row per iteration, SR / SPL / TL on ``split`` and SR on ``seen`` per run."""
    names = list(curves)
    head = "| iteration | " + " | ".join(f"{n}: SR / SPL / TL m ({split}); SR ({seen})" for n in names) + " |"
    lines = [head, "|---" * (len(names) + 1) + "|"]
    iterations = sorted({p["iteration"] for points in curves.values() for p in points})
    for it in iterations:
        cells = []
        for n in names:
            p = next((q for q in curves[n] if q["iteration"] == it), None)
            cells.append(
                "-"
                if p is None
                else f"{100 * p['SR']:.1f} / {100 * p['SPL']:.1f} / {p['TL']:.0f}; {100 * p['seen_SR']:.1f}"
            )
        lines.append(f"| {it} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--split", default="val_unseen_house")
    parser.add_argument("--seen", default="val_seen_house")
    parser.add_argument("--out", type=Path, default=Path("curve.png"))
    parser.add_argument("--markdown", type=Path, default=None, help="also write the table as markdown")
    args = parser.parse_args()
    points_by_run, curves = {}, {}
    for run in args.runs:
        points = evaluations(run, args.split, args.seen)
        points_by_run[run.name] = points
        print(f"{run.name}: iteration, SR %, SPL %, TL m ({args.split}); SR % ({args.seen})")
        for p in points:
            print(
                f"  {p['iteration']:6d} {100 * p['SR']:6.1f} {100 * p['SPL']:6.1f} {p['TL']:7.1f} {100 * p['seen_SR']:6.1f}"
            )
        curves[f"{run.name} SR"] = [(p["iteration"], 100 * p["SR"]) for p in points]
        curves[f"{run.name} SPL"] = [(p["iteration"], 100 * p["SPL"]) for p in points]
    plot_curves(curves, args.out, ylabel="%", title=f"{args.split}: SR and SPL")
    print(f"figure: {args.out}")
    if args.markdown:
        write_text(args.markdown, table(points_by_run, args.split, args.seen))
        print(f"table: {args.markdown}")


if __name__ == "__main__":
    main()
