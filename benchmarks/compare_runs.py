"""Finished runs side by side: each run's saved predictions on one split, paired differences against the first.

Every run folder holds ``predictions/<split>.json`` (its selected model's final evaluation); they are scored with the
official metrics as the reports score them (``experiments.report.episode_values``) and compared with the first run
by the reports' paired bootstrap over objects (``separated``: the 95% interval excludes zero). The runs must be on
the same benchmark (same episodes), e.g. one config with and without an option, or two agents of one recipe.

    .venv/bin/python benchmarks/compare_runs.py RUN_DIR RUN_DIR... [--split val_unseen_house] [--out compare.json]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from checkpoints import fmt, summarise

from soonav.evaluation.intervals import paired_difference_ci
from soonav.experiments.recipes import Variant
from soonav.experiments.report import episode_values
from soonav.experiments.runner import RunResult
from soonav.io import write_json
from soonav.training.run import Run

METRICS = ("SR", "SPL", "OSR", "SFPL")


def compare(run_dirs: list[Path], split: str) -> tuple[list[dict], list[dict]]:
    """Per run: its metrics (%, mean and 95% interval over objects); per later run and metric: its paired difference
    from the first run."""
    bench = Run.open(run_dirs[0]).benchmark()
    labels = [f"{i}: {d}" for i, d in enumerate(run_dirs)]  # one row per argument, the same run twice included
    results = [RunResult(Variant(label, Run.open(d).agent_name), 0, d, {}) for label, d in zip(labels, run_dirs)]
    values = episode_values(results, bench, split, METRICS)
    rows, diffs = [], []
    for label, d in zip(labels, run_dirs, strict=True):
        by_metric = {m: {k: [100.0 * v for v in vs] for k, vs in values[label][m].items()} for m in METRICS}
        if not by_metric["SR"]:
            raise SystemExit(f"{d}: no predictions/{split}.json")
        row: dict = {"run": str(d), "episodes": sum(len(vs) for vs in by_metric["SR"].values())}
        row.update(summarise(by_metric))
        row["values"] = by_metric
        rows.append(row)
    first = rows[0]
    for row in rows[1:]:
        if row["episodes"] != first["episodes"]:
            raise SystemExit(f"{row['run']}: {row['episodes']} episodes, the first run {first['episodes']}")
        for m in METRICS:
            diff = paired_difference_ci(row["values"][m], first["values"][m])
            diffs.append({"run": row["run"], "reference": first["run"], "metric": m, **diff})
    return rows, diffs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+")
    parser.add_argument("--split", default="val_unseen_house")
    parser.add_argument("--out", type=Path, default=None, help="write the rows and differences as JSON")
    args = parser.parse_args()
    rows, diffs = compare(args.runs, args.split)
    for row in rows:
        print(
            f"{row['run']} ({row['episodes']} episodes): "
            + "  ".join(f"{m} {row[m]['mean']:5.1f} {fmt(row[m]['ci95'])}" for m in METRICS)
        )
    for d in diffs:
        print(
            f"{d['metric']} {d['run']} minus {d['reference']}: {d['difference']:+.1f} "
            f"[{d['ci95'][0]:+.1f}, {d['ci95'][1]:+.1f}] ({'separated' if d['separated'] else 'not separated'})"
        )
    if args.out:
        write_json(
            args.out,
            {
                "split": args.split,
                "runs": [{k: v for k, v in r.items() if k != "values"} for r in rows],
                "differences": diffs,
            },
        )
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
