"""Finished runs side by side: each run's saved predictions on one split, paired differences against the first.

Every run folder holds ``predictions/<split>.json`` (its selected model's final evaluation); they are scored with the
official metrics as the reports score them (``experiments.report.episode_values``) and compared with the first run
by the reports' paired bootstrap over objects (``separated``: the 95% interval excludes zero; beside it the one
that draws the houses first, ``ci95_houses``, ``separated_houses``). The runs must be on
the same benchmark (same episodes), e.g. one config with and without an option, or two agents of one recipe.
``--seeds N``: the runs come in groups of N (one config's seeds, in the same seed order in every group); each
group is one row, its episodes pooled over its seeds per object, as the recipes' reports pool them, and each
difference gets a second interval that resamples the seeds as well as the objects (a single seed's training noise
moves SR by several points, which resampling objects cannot see), the groups' runs paired by their order.

    .venv/bin/python benchmarks/compare_runs.py RUN_DIR RUN_DIR... [--split val_unseen_house] [--seeds N] [--out compare.json]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from checkpoints import difference_text, fmt, summarise

from soonav.evaluation.intervals import paired_difference_ci_houses, paired_difference_ci_runs
from soonav.experiments.recipes import Variant
from soonav.experiments.report import episode_values
from soonav.experiments.runner import RunResult
from soonav.io import write_json
from soonav.training.run import Run

METRICS = ("SR", "SPL", "OSR", "SFPL")


def compare(run_dirs: list[Path], split: str, seeds: int = 1) -> tuple[list[dict], list[dict]]:
    """Per run (per group of ``seeds`` runs, pooled): its metrics (%, mean and 95% interval over objects); per later
    row and metric: its paired difference from the first row, over objects (``ci95``, ``separated``) and, for groups
    of seeds, over the seeds and the objects (``ci95_runs``, ``separated_runs``:
    :func:`~soonav.evaluation.intervals.paired_difference_ci_runs`)."""
    if seeds < 1 or len(run_dirs) % seeds:
        raise SystemExit(f"--seeds {seeds}: {len(run_dirs)} runs are not groups of {seeds}")
    bench = Run.open(run_dirs[0]).benchmark()
    labels = [f"{i}: {d}" for i, d in enumerate(run_dirs)]  # one label per argument, the same run twice included
    results = [RunResult(Variant(label, Run.open(d).agent_name), 0, d, {}) for label, d in zip(labels, run_dirs)]
    per_run = episode_values(results, bench, split, METRICS)
    for label, d in zip(labels, run_dirs, strict=True):
        if not per_run[label]["SR"]:
            raise SystemExit(f"{d}: no predictions/{split}.json")
    rows, groups, diffs = [], [], []
    for i in range(0, len(run_dirs), seeds):
        group = [{m: {k: [100.0 * v for v in vs] for k, vs in per_run[label][m].items()} for m in METRICS}
                 for label in labels[i : i + seeds]]  # fmt: skip
        pooled = {m: {k: [v for run in group for v in run[m][k]] for k in group[0][m]} for m in METRICS}
        row: dict = {"run": " + ".join(str(d) for d in run_dirs[i : i + seeds])}
        row["episodes"] = sum(len(vs) for vs in pooled["SR"].values())
        row.update(summarise(pooled))
        row["values"] = pooled
        rows.append(row)
        groups.append(group)
    first = rows[0]
    for row, group in zip(rows[1:], groups[1:]):
        if row["episodes"] != first["episodes"]:
            raise SystemExit(f"{row['run']}: {row['episodes']} episodes, the first run {first['episodes']}")
        for m in METRICS:
            diff = paired_difference_ci_houses(row["values"][m], first["values"][m])
            if seeds > 1:
                both = paired_difference_ci_runs([r[m] for r in group], [r[m] for r in groups[0]], paired_runs=True)
                diff.update(ci95_runs=both["ci95"], separated_runs=both["separated"])
            diffs.append({"run": row["run"], "reference": first["run"], "metric": m, **diff})
    return rows, diffs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+")
    parser.add_argument("--split", default="val_unseen_house")
    parser.add_argument("--seeds", type=int, default=1, help="runs per row, pooled (one config's seeds)")
    parser.add_argument("--out", type=Path, default=None, help="write the rows and differences as JSON")
    args = parser.parse_args()
    rows, diffs = compare(args.runs, args.split, args.seeds)
    for row in rows:
        print(
            f"{row['run']} ({row['episodes']} episodes): "
            + "  ".join(f"{m} {row[m]['mean']:5.1f} {fmt(row[m]['ci95'])}" for m in METRICS)
        )
    for d in diffs:
        runs = ""
        if "ci95_runs" in d:
            lo, hi = d["ci95_runs"]
            runs = f"; seeds and objects [{lo:+.1f}, {hi:+.1f}] ({'separated' if d['separated_runs'] else 'not separated'})"
        print(f"{d['metric']} {d['run']} minus {d['reference']}: {difference_text(d)}{runs}")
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
