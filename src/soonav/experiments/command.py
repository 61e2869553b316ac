"""``soonav benchmark RECIPE`` (the paper's tables) and ``soonav demo`` (table3 on generated houses)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from soonav.agents import learns
from soonav.data import Benchmark
from soonav.errors import SoonavError
from soonav.experiments.recipes import BUDGETS, RECIPES, get_budget, get_recipe
from soonav.experiments.report import write_report
from soonav.experiments.runner import column_splits, missing_runs, resolve_data, run_recipe, summarise


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``benchmark`` and ``demo``."""
    b = sub.add_parser("benchmark", help="run one of the paper's experiments and write a report")
    b.add_argument("recipe", choices=sorted(RECIPES))
    b.add_argument("--data", default="fao-synth", help="fao-synth (default), fao-reverie or a benchmark folder")
    b.add_argument("--data-root", default=None, help="real-data root (fao-reverie, r2r); default $SOONAV_DATA")
    b.add_argument("--seeds", type=int, default=1, help="seeds per variant (mean and std reported)")
    b.add_argument(
        "--data-seeds",
        type=int,
        default=1,
        help="generated benchmarks (fao-synth seeds 0..K-1) each variant and seed trains on: intervals cover houses too",
    )
    b.add_argument("--budget", default="short", choices=sorted(BUDGETS), help="training length per run")
    b.add_argument("--out", default=None, help="output folder (default runs/<recipe>-<data>)")
    b.add_argument(
        "--jobs", type=int, default=2, help="runs trained at once (processes; default 2 = this machine's cores)"
    )
    b.add_argument("overrides", nargs="*", help="config overrides for every run, e.g. agent.hidden=256")
    b.add_argument(
        "--runs", default=None, help="where runs live (default <out>/runs); share it across recipes to re-use runs"
    )
    b.add_argument(
        "--paper-rows",
        dest="paper_rows_only",
        action="store_true",
        help="leave out the rows beyond the paper (the graph transformer), as soonav demo does",
    )
    b.add_argument(
        "--row",
        dest="rows",
        action="append",
        default=None,
        metavar="LABEL",
        help="train and report this row only (repeat for more; a row's label as the report names it, e.g. "
        "--row GBE --row 'Graph transformer'); the findings between the rows kept stay",
    )
    b.add_argument(
        "--finished-only",
        action="store_true",
        help="train nothing: report the runs already finished under --runs (a suite part way through; the report "
        "lists what is missing)",
    )
    b.set_defaults(func=run_benchmark, outputs={"out": True, "runs": True})

    d = sub.add_parser("demo", help="the main job: GBE and the baselines on generated houses, Table 3")
    d.add_argument("--budget", default="short", choices=sorted(BUDGETS))
    d.add_argument("--out", default="runs/demo")
    d.add_argument("--jobs", type=int, default=2, help="runs trained at once (processes)")
    d.add_argument("--runs", default=None, help="where runs live (default <out>/runs)")
    d.add_argument(
        "--beyond-paper",
        dest="paper_rows_only",
        action="store_false",
        help="also train the rows beyond the paper (the graph transformer: about 10 more minutes)",
    )
    d.add_argument("overrides", nargs="*")
    d.set_defaults(
        func=run_demo, recipe="table3", data="fao-synth", data_root=None, seeds=1, outputs={"out": True, "runs": True}
    )

    w = sub.add_parser(
        "probe-words",
        help="does a trained agent follow the words? SR with its own and with another object's description",
    )
    w.add_argument("runs", nargs="+", help="run folders (soonav train / benchmark outputs)")
    w.add_argument("--split", default="test")
    w.add_argument(
        "--checkpoint",
        default="best",
        choices=("best", "last"),
        help="best = the run's model, the one the tables score",
    )
    w.add_argument("--seed", type=int, default=0, help="which donor each episode gets")
    w.add_argument("--json", help="also write the rows to this JSON file")
    w.set_defaults(func=run_probe_words, outputs={"json": False})


def run_benchmark(args: argparse.Namespace) -> int:
    """Resolve the data, train every variant, print the table and write the report."""
    recipe, budget = get_recipe(args.recipe), get_budget(args.budget)
    if getattr(args, "paper_rows_only", False):
        recipe = recipe.paper_rows_only()
    if getattr(args, "rows", None):
        recipe = recipe.only_rows(args.rows)
    started = time.perf_counter()
    data_seeds = getattr(args, "data_seeds", 1)
    if args.seeds < 1 or data_seeds < 1 or args.jobs < 1:
        raise SoonavError("--seeds, --data-seeds and --jobs must be at least 1")
    bench_dirs = [resolve_data(recipe, args.data, budget, args.data_root, seed=k) for k in range(data_seeds)]
    out = Path(args.out or f"runs/{recipe.name}-{bench_dirs[0].name}")
    benches = [Benchmark.open(d) for d in bench_dirs]
    splits = column_splits(recipe, benches[0])
    runs = Path(args.runs) if args.runs else out / "runs"
    train = not getattr(args, "finished_only", False)
    results = []
    for k, bench_dir in enumerate(bench_dirs):
        if data_seeds > 1:
            print(f"data seed {k}: {bench_dir}", flush=True)
        results += run_recipe(
            recipe, bench_dir, args.seeds, budget, runs, args.overrides, jobs=args.jobs, data_seed=k, train=train
        )
    missing = missing_runs(recipe, results, args.seeds, data_seeds)
    if not results:
        raise SoonavError(f"no finished run of this recipe under {runs} (--finished-only trains nothing)")
    rows = summarise(results, recipe, splits)
    md, table = write_report(
        recipe, rows, results, benches[0], splits, budget, args.seeds, out, time.perf_counter() - started, data_seeds,
        missing=missing,
    )  # fmt: skip
    print()
    print(recipe.title)
    print(table)
    print(f"\nreport: {md}  (wall time {(time.perf_counter() - started) / 60:.1f} min)")
    return 0


def run_demo(args: argparse.Namespace) -> int:
    """Say what will happen and how long it takes, then run the table3 recipe."""
    budget = get_budget(args.budget)
    recipe = get_recipe(args.recipe)
    if args.paper_rows_only:
        recipe = recipe.paper_rows_only()
    trained = [v.label + (" after its speaker" if v.augment else "") for v in recipe.variants if learns(v.agent)]
    untrained = [v.label for v in recipe.variants if not learns(v.agent)]
    print(
        f"soonav demo: generates the fao-synth houses on first use, trains {len(trained)} agents ({', '.join(trained)}; "
        f"{' and '.join(untrained)} need no training) for {budget.iterations} iterations each, evaluates every split "
        f"and prints the paper's Table 3. Expected: about {budget.minutes:.0f} minutes on 2 CPU cores"
        f"{'' if args.paper_rows_only else ' plus about 10 for the rows beyond the paper'}. "
        f"Output: {args.out}/report.md",
        flush=True,
    )
    return run_benchmark(args)


PROBE_COLUMNS = ("run", "episodes", "own", "swapped_own", "swapped_told", "own_told")


def run_probe_words(args: argparse.Namespace) -> int:
    """Print one row per run: success (%) with its own words and with a donor object's."""
    from soonav.evaluation.tables import format_table
    from soonav.experiments.words_probe import probe_run
    from soonav.io import write_json

    rows = []
    for run in args.runs:
        rows.append({"run": Path(run).name, **probe_run(run, args.split, args.seed, args.checkpoint)})
        print(f"probed {run}", flush=True)
    shown = [{k: (int(v) if k == "episodes" else v) for k, v in r.items()} for r in rows]
    print(format_table(shown, PROBE_COLUMNS))
    print(
        "SR in % on the own object (own, swapped_own) and on the object whose description was swapped in "
        "(swapped_told; own_told is how often the agent ends there with its own words)"
    )
    if args.json:
        write_json(args.json, rows, indent=1)
    return 0
