"""The results of a recipe as text tables, ``report.md``, ``report.json`` and figures."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

from soonav.agents import learns
from soonav.data import Benchmark
from soonav.datasets.fao import fao_episodes
from soonav.datasets.stats import dataset_stats, format_stats_table
from soonav.evaluation.intervals import bootstrap_ci, house_of, paired_difference_ci_houses, paired_difference_ci_runs
from soonav.evaluation.metrics import soon_score
from soonav.evaluation.stopping import stop_summary
from soonav.evaluation.submission import read_submission, validate_grouped
from soonav.experiments import paper
from soonav.experiments.recipes import Budget, Recipe
from soonav.experiments.runner import RunResult
from soonav.io import read_json, write_json, write_text
from soonav.training.trainer import selection_split
from soonav.viz.dataset_figures import plot_dataset_figures
from soonav.viz.trajectories import plot_curves, plot_episode

SPLIT_TITLES = {
    "val_seen_instrs": "Val seen instruction",
    "val_seen_house": "Val seen house",
    "val_unseen_house": "Val unseen house",
    "test": "Unseen house (test)",
    "val_seen": "Val seen",
    "val_unseen": "Val unseen",
}
PERCENT = {"OSR", "SR", "SPL", "SFPL", "det_SR"}


def cell(stat: dict, metric: str, with_std: bool) -> str:
    """A mean (and ± std over seeds) in the table's units: percent for rates, metres for NE."""
    scale = 100.0 if metric in PERCENT else 1.0
    mean = stat["mean"]
    if not math.isfinite(mean):
        return "-"
    text = f"{scale * mean:.1f}"
    return f"{text}±{scale * stat['std']:.1f}" if with_std else text


def table_rows(rows: Sequence[dict], recipe: Recipe, splits: Sequence[str], with_std: bool) -> list[list[str]]:
    """Label plus one cell per (split, metric)."""
    return [[r["label"], *(cell(r["splits"][s][m], m, with_std) for s in splits for m in recipe.metrics)] for r in rows]


def paper_rows(recipe: Recipe, splits: Sequence[str]) -> list[list[str]]:
    """The published numbers in the same layout ('-' where the paper has none)."""
    out = []
    for variant in recipe.variants:
        cells = []
        for split, name in zip(recipe.splits, splits, strict=True):
            values = variant.paper.get(split) or variant.paper.get(name)
            for k in range(len(recipe.metrics)):
                v = values[k] if values and k < len(values) else None
                cells.append("-" if v is None else f"{v:.1f}")
        out.append([variant.label, *cells])
    return out


def format_text_table(body: list[list[str]], recipe: Recipe, splits: Sequence[str]) -> str:
    """A two-level header (split, then metric) over aligned columns."""
    m = len(recipe.metrics)
    header = ["", *(metric for _ in splits for metric in recipe.metrics)]
    widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]
    widths[0] = max(widths[0], len("agent"))
    groups = []
    for g, split in enumerate(splits):
        span = sum(widths[1 + g * m + k] for k in range(m)) + 2 * (m - 1)
        groups.append(SPLIT_TITLES.get(split, split)[:span].center(span))
    lines = [" " * widths[0] + "  " + " | ".join(groups)]
    lines.append(
        "  ".join(h.rjust(w) if i else "agent".ljust(w) for i, (h, w) in enumerate(zip(header, widths, strict=True)))
    )
    lines.append("-" * len(lines[-1]))
    for r in body:
        lines.append("  ".join(v.rjust(w) if i else v.ljust(w) for i, (v, w) in enumerate(zip(r, widths, strict=True))))
    return "\n".join(lines)


def format_markdown_table(body: list[list[str]], recipe: Recipe, splits: Sequence[str]) -> str:
    """The same table in markdown (split names in the column headers)."""
    header = ["agent", *(f"{SPLIT_TITLES.get(s, s)} {m}" for s in splits for m in recipe.metrics)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines)


def learning_curves(results: Sequence[RunResult], out: Path, split: str) -> list[Path]:
    """SR and SPL on ``split`` against iteration (seed 0 of each variant), and the training loss."""
    paths = []
    for metric in ("SR", "SPL"):
        curves = {}
        for r in results:
            if r.seed == 0 and r.history:
                curves[r.variant.label] = [
                    (h["iteration"], 100.0 * h["splits"][split][metric]) for h in r.history if split in h["splits"]
                ]
        if curves:
            paths.append(
                plot_curves(
                    curves, out / f"curve_{metric}.png", f"{metric} (%) on {split}", f"{metric} during training"
                )
            )
    losses = {}
    for r in results:
        log = r.run_dir / "train.log"
        if r.seed == 0 and log.exists():
            points = []
            for line in log.read_text().splitlines():
                rec = json.loads(line)
                if "loss" in rec:
                    points.append((rec["iteration"], rec["loss"]))
            if len(points) > 1:
                window = max(1, len(points) // 30)
                smooth = [
                    (
                        points[i][0],
                        sum(p[1] for p in points[max(0, i - window + 1) : i + 1])
                        / len(points[max(0, i - window + 1) : i + 1]),
                    )
                    for i in range(len(points))
                ]
                losses[r.variant.label] = smooth
    if losses:
        paths.append(plot_curves(losses, out / "curve_loss.png", "training loss (smoothed)", "training loss"))
    return paths


def run_trajectories(result: RunResult, bench: Benchmark, split: str) -> list:
    """The validated trajectories a run predicted for a split (empty when it wrote none)."""
    pred = result.run_dir / "predictions" / f"{split}.json"
    if not pred.exists():
        return []
    bench = result.bench or bench
    groups = validate_grouped(read_submission(pred), bench.splits[split], bench.graphs, file=str(pred))
    return [t for _, _, checked in groups for trajs in checked.trajectories.values() for t in trajs]


#: Per-episode fields of :class:`~soonav.evaluation.metrics.EpisodeScore` behind each table metric.
EPISODE_FIELDS = {
    "SR": "success",
    "OSR": "oracle_success",
    "SPL": "spl",
    "SFPL": "sfpl",
    "det_SR": "loc_success",
    "NE": "nav_error",
    "OE": "oracle_error",
    "TL": "trajectory_length",
}


def object_key(item: object) -> tuple:
    """The object an FAO item describes (its scan and object id; the item itself when it names none)."""
    obj = item.extra.get("obj_id") or next((t.obj_id for t in item.targets if t.obj_id), None)  # type: ignore[attr-defined]
    return (item.scan, str(obj) if obj else f"item:{item.instr_id}")  # type: ignore[attr-defined]


def run_episode_values(
    results: Sequence[RunResult], bench: Benchmark, split: str, metrics: Sequence[str]
) -> dict[str, list[dict[str, dict[tuple, list[float]]]]]:
    """Per row label, one entry per run in (data seed, seed) order: per metric, object -> the values of its
    episodes (from the run's predictions, scored with the official metrics)."""
    out: dict[str, list[dict[str, dict[tuple, list[float]]]]] = {}
    for r in sorted(results, key=lambda r: (r.data_seed, r.seed)):
        data = r.bench or bench
        items = {it.instr_id: it for it in data.splits[split]}
        per_metric: dict[str, dict[tuple, list[float]]] = {m: {} for m in metrics if m in EPISODE_FIELDS}
        for t in run_trajectories(r, data, split):
            item = items[t.item_id]
            score = soon_score(data.graphs.get(item.scan), item, t)
            key = (r.data_seed, *object_key(item))  # objects of different generated benchmarks are different
            for m in per_metric:
                value = float(getattr(score, EPISODE_FIELDS[m]))
                if math.isfinite(value):
                    per_metric[m].setdefault(key, []).append(value)
        out.setdefault(r.variant.label, []).append(per_metric)
    return out


def pooled_values(
    per_run: dict[str, list[dict[str, dict[tuple, list[float]]]]],
) -> dict[str, dict[str, dict[tuple, list[float]]]]:
    """:func:`run_episode_values` with each row's runs pooled: per label and metric, object -> every run's values."""
    out: dict[str, dict[str, dict[tuple, list[float]]]] = {}
    for label, runs in per_run.items():
        pooled = out.setdefault(label, {m: {} for m in runs[0]})
        for run in runs:
            for m, by_object in run.items():
                for key, vs in by_object.items():
                    pooled[m].setdefault(key, []).extend(vs)
    return out


def episode_values(
    results: Sequence[RunResult], bench: Benchmark, split: str, metrics: Sequence[str]
) -> dict[str, dict[str, dict[tuple, list[float]]]]:
    """Per row label and metric: object -> the values of its episodes, pooled over the row's seeds (from
    each run's predictions, scored with the official metrics)."""
    return pooled_values(run_episode_values(results, bench, split, metrics))


def add_intervals(rows: list[dict], values: dict[str, dict[str, dict]], split: str) -> None:
    """Give every cell of ``split`` its 95% bootstrap interval over objects (``ci95: [lo, hi]``) and the two-stage
    one over houses, then their objects (``ci95_houses``; ``houses`` the count)."""
    nan = [float("nan"), float("nan")]
    for row in rows:
        for metric, cell_stat in row["splits"].get(split, {}).items():
            by_object = values.get(row["label"], {}).get(metric)
            cell_stat["ci95"] = list(bootstrap_ci(by_object)) if by_object else nan
            cell_stat["ci95_houses"] = list(bootstrap_ci(by_object, group_of=house_of)) if by_object else nan
            cell_stat["objects"] = len(by_object or {})
            cell_stat["houses"] = len({house_of(k) for k in by_object or {}})


def finding_rows(
    recipe: Recipe, values: dict[str, dict[str, dict]], split: str, per_run: dict[str, list[dict]] | None = None
) -> list[dict]:
    """For each finding of the paper (row a ahead of row b): the difference in SR and SPL with a paired
    bootstrap interval over objects, and whether it excludes zero; with the rows' runs (``per_run``, from
    :func:`run_episode_values`) and several seeds on both rows, also the interval that resamples the seeds as well
    (``ci95_runs``, ``separated_runs``: :func:`~soonav.evaluation.intervals.paired_difference_ci_runs`, the runs
    paired by seed when both rows have as many: a row of evaluation-only options scores the other row's models);
    and the paired interval that draws houses first (``ci95_houses``, ``separated_houses``), seeds pooled."""
    out = []
    for better, worse in recipe.findings:
        if better not in values or worse not in values:
            continue
        for metric in ("SR", "SPL"):
            if metric in values[better]:
                diff = paired_difference_ci_houses(values[better][metric], values[worse][metric])
                runs_a, runs_b = (per_run or {}).get(better, []), (per_run or {}).get(worse, [])
                if len(runs_a) > 1 and len(runs_b) > 1:  # aligned by (data seed, seed): paired when as many
                    both = paired_difference_ci_runs(
                        [r[metric] for r in runs_a], [r[metric] for r in runs_b], paired_runs=len(runs_a) == len(runs_b)
                    )
                    diff.update(ci95_runs=both["ci95"], separated_runs=both["separated"])
                out.append({"split": split, "better": better, "worse": worse, "metric": metric, **diff})
    return out


def format_findings(findings: Sequence[dict]) -> str:
    """Markdown: each finding's difference (points), its interval and whether the interval excludes zero."""
    seeds = any("ci95_runs" in f for f in findings)
    houses = any("ci95_houses" in f for f in findings)
    head = "| split | finding | metric | difference | 95% interval | separated |"
    head += " 95% interval, seeds and objects | separated |" if seeds else ""
    head += " 95% interval, houses and objects | separated |" if houses else ""
    lines = [head, "|---|---|---|---|---|---|" + "---|---|" * (seeds + houses)]
    for f in findings:
        lo, hi = f["ci95"]
        line = (
            f"| {SPLIT_TITLES.get(f['split'], f['split'])} | {f['better']} ahead of {f['worse']} | {f['metric']} | "
            f"{100 * f['difference']:+.1f} | [{100 * lo:+.1f}, {100 * hi:+.1f}] | {'yes' if f['separated'] else 'no'} |"
        )
        if seeds:
            if "ci95_runs" in f:
                lo, hi = f["ci95_runs"]
                line += f" [{100 * lo:+.1f}, {100 * hi:+.1f}] | {'yes' if f['separated_runs'] else 'no'} |"
            else:
                line += " - | - |"
        if houses:
            lo, hi = f.get("ci95_houses", [float("nan")] * 2)
            line += f" [{100 * lo:+.1f}, {100 * hi:+.1f}] | {'yes' if f.get('separated_houses') else 'no'} |"
        lines.append(line)
    return "\n".join(lines)


def format_interval_table(rows: Sequence[dict], recipe: Recipe, splits: Sequence[str], key: str = "ci95") -> str:
    """Markdown: mean and 95% interval (``key``: ``ci95`` over objects, ``ci95_houses`` over houses and then their
    objects; seeds pooled) per split and metric."""
    header = ["agent", *(f"{SPLIT_TITLES.get(s, s)} {m}" for s in splits for m in recipe.metrics)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = []
        for s in splits:
            for m in recipe.metrics:
                c = row["splits"][s][m]
                scale = 100.0 if m in PERCENT else 1.0
                lo, hi = c.get(key, [float("nan")] * 2)
                cells.append(
                    "-" if not math.isfinite(lo) else f"{scale * c['mean']:.1f} [{scale * lo:.1f}, {scale * hi:.1f}]"
                )
        lines.append(f"| {row['label']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def split_houses(rows: Sequence[dict], split: str) -> int:
    """The most houses any cell of ``split`` was scored on (:func:`add_intervals`' ``houses``)."""
    return max((c.get("houses", 0) for r in rows for c in r["splits"].get(split, {}).values()), default=0)


def stopping_rows(results: Sequence[RunResult], bench: Benchmark, splits: Sequence[str]) -> list[dict]:
    """Per variant and split: how often the agent reached a target viewpoint and stopped on one
    (:func:`soonav.evaluation.stopping.stop_summary`, mean over seeds)."""
    per_variant: dict[str, dict[str, list[dict]]] = {}
    for r in results:
        cells = per_variant.setdefault(r.variant.label, {})
        for split in splits:
            trajs = run_trajectories(r, bench, split)
            if trajs:
                cells.setdefault(split, []).append(stop_summary((r.bench or bench).splits[split], trajs))
    rows = []
    for label, cells in per_variant.items():
        row = {"label": label, "splits": {}}
        for split, runs in cells.items():
            row["splits"][split] = {k: sum(x[k] for x in runs) / len(runs) for k in runs[0]}
        rows.append(row)
    return rows


def format_stopping_table(rows: Sequence[dict], splits: Sequence[str]) -> str:
    """Markdown: reached a target / stopped on one / stopped when reached (%), per split."""
    head = (
        "| agent | "
        + " | ".join(f"{SPLIT_TITLES.get(s, s)}: reached / stopped on / stopped when reached" for s in splits)
        + " |"
    )
    lines = [head, "|" + "---|" * (len(splits) + 1)]
    for row in rows:
        cells = []
        for s in splits:
            c = row["splits"].get(s)
            cells.append(
                "-"
                if c is None
                else f"{100 * c['reached']:.1f} / {100 * c['stopped_on_target']:.1f} / {100 * c['stopped_when_reached']:.0f}"
            )
        lines.append(f"| {row['label']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def episode_pictures(result: RunResult, bench: Benchmark, split: str, out: Path, count: int = 4) -> list[Path]:
    """Top-down pictures of a few episodes of one run: successes and failures."""
    items = bench.splits[split]
    episodes = {(e.item_id, e.group_index, e.start_index): e for e in fao_episodes(items)}
    by_id = {it.instr_id: it for it in items}
    scored = []
    for t in run_trajectories(result, bench, split):
        ep = episodes.get((t.item_id, t.group, t.start_index))
        if ep is not None:
            s = soon_score(bench.graphs.get(ep.scan), by_id[t.item_id], t)
            scored.append((s.success, ep, t, s))
    wins = [x for x in scored if x[0]][: count // 2]
    losses = [x for x in scored if not x[0]][: count - len(wins)]
    paths = []
    for k, (ok, ep, t, s) in enumerate(wins + losses):
        title = f"{result.variant.label} on {split}: episode {ep.episode_id} — {'success' if ok else 'failure'} (NE {s.nav_error:.1f} m, TL {s.trajectory_length:.1f} m)"
        paths.append(plot_episode(bench.graphs.get(ep.scan), ep, t.path, out / f"episode_{k}.png", title))
    return paths


def reused_note(results: Sequence[RunResult]) -> str:
    """What a report's wall time leaves out: `` (this command; N of M runs re-used, their training not
    counted)`` when runs were re-used from earlier commands (a suite resumed across sessions), else nothing."""
    reused = sum(r.reused for r in results)
    return f" (this command; {reused} of {len(results)} runs re-used, their training not counted)" if reused else ""


def training_time_note(results: Sequence[RunResult]) -> str:
    """`` Training time of the runs: X h`` (or min) summed over each run's own record (across resumes and
    sessions), saying how many runs predate the record; nothing when none has one. Rows scored on another row's
    model trained nothing: their scoring time is told apart."""
    trained = [r for r in results if not r.scored_only]
    known = [r.run_seconds for r in trained if r.run_seconds is not None]
    if not known:
        return ""
    total = sum(known)
    text = f" Training time of the runs: {_amount(total)} (each run's own, across resumes"
    unknown = len(trained) - len(known)
    text += f"; {unknown} run(s) predate the record and are not in it)." if unknown else ")."
    scored = [r.run_seconds or 0.0 for r in results if r.scored_only]
    if scored:
        text += f" {len(scored)} of the rows' runs are another row's model scored again: no training, {_amount(sum(scored))}."
    return text


def _amount(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 3600 else f"{seconds / 60:.1f} min"


def partial_note(rows: Sequence[dict], missing: Sequence[str], per_row: int) -> list[str]:
    """Markdown lines saying a report is partial: each row's finished runs and the runs still missing (none
    when nothing is missing)."""
    if not missing:
        return []
    counts = ", ".join(f"{r['label']} {r['seeds']}" for r in rows)
    return [
        f"**Partial: {sum(r['seeds'] for r in rows)} of {len(rows) * per_row} runs finished** "
        f"(of {per_row} a row: {counts}). A row's mean, spread and interval are over its finished runs only, and a "
        f"finding between rows of different runs compares unequal seeds. Not finished: {'; '.join(missing)}.",
        "",
    ]


def trained_length(results: Sequence[RunResult], budget: Budget) -> str:
    """How long the runs trained, from their own configs: the budget's iterations and batch when every run trained
    those, else each length the runs trained (overrides given to the recipe change them; the speaker stages, the
    rows scored on another row's model and the hand-written agents, which train nothing, are not runs here)."""
    lengths = set()
    for r in results:
        path = Path(r.run_dir) / "config.json"
        if not r.scored_only and learns(r.variant.agent) and path.exists():
            t = read_json(path).get("train", {})
            lengths.add(
                (int(t.get("iterations", 0)), int(t.get("batch_size", 0)), str(t.get("lr_schedule", "constant")))
            )
    if not lengths or lengths == {(budget.iterations, budget.batch_size, budget.lr_schedule)}:
        return f"Budget `{budget.name}`: {budget.iterations} iterations of batch {budget.batch_size} per run"
    told = [
        f"{i} iterations of batch {b}" + ("" if s == "constant" else f", {s} learning rate")
        for i, b, s in sorted(lengths)
    ]
    return f"Budget `{budget.name}` changed by the recipe's overrides: {'; '.join(told)} per run"


def write_report(
    recipe: Recipe,
    rows: list[dict],
    results: Sequence[RunResult],
    bench: Benchmark,
    splits: Sequence[str],
    budget: Budget,
    seeds: int,
    out: Path,
    seconds: float,
    data_seeds: int = 1,
    missing: Sequence[str] = (),
) -> tuple[Path, str]:
    """Write ``report.md``, ``report.json`` and the figures; returns the markdown path and the text table.

    ``missing`` names the recipe's runs not finished yet (``soonav benchmark --finished-only``): the report then
    says it is partial, row by row, and gives no wall time."""
    findings = []
    for split in splits:
        per_run = run_episode_values(results, bench, split, recipe.metrics)
        values = pooled_values(per_run)
        add_intervals(rows, values, split)
        findings += finding_rows(recipe, values, split, per_run)
    ours = table_rows(rows, recipe, splits, with_std=seeds > 1)
    text_table = format_text_table(ours, recipe, splits)
    figures = out / "figures"
    monitor = selection_split(bench)
    curves = learning_curves(results, figures, monitor)
    last = [r for r in results if r.variant == recipe.variants[-1] and r.seed == 0]
    pictures = episode_pictures(last[0], bench, splits[-1], figures) if last else []
    stats = {name: dataset_stats(items, bench.graphs) for name, items in bench.splits.items()}
    dataset_figs = plot_dataset_figures(stats, figures / "dataset")
    data_name = bench.root.name
    md = [
        f"# {recipe.title}",
        "",
        f"Data: `{bench.root}` ({', '.join(f'{s}: {len(bench.episodes(s))} episodes' for s in splits)}). "
        f"{trained_length(results, budget)}; "
        f"{seeds} seed(s) x {data_seeds} data seed(s)"
        f"{' (mean ± standard deviation over every run)' if seeds * data_seeds > 1 else ''}. "
        + (
            "Wall time: none (a report of the runs finished so far)."
            if missing
            else f"Wall time {seconds / 60:.1f} min{reused_note(results)}."
        )
        + training_time_note(results),
        "",
        *partial_note(rows, missing, seeds * data_seeds),
        "## soonav",
        "",
        format_markdown_table(ours, recipe, splits),
        "",
        "## 95% intervals",
        "",
        "Mean and 95% interval of a bootstrap over objects (an object's episodes resampled together, "
        "every seed pooled): the choice of objects, not the training's own noise (a run's seed moves SR by "
        "several points; see the findings' seeds-and-objects interval).",
        "",
        format_interval_table(rows, recipe, splits),
        "",
        "Houses first (a two-stage bootstrap: a split's houses drawn with replacement, then each drawn house's "
        "objects): what another draw of houses would give, wider where the houses differ and a split holds few "
        f"({', '.join(f'{SPLIT_TITLES.get(s, s)}: {split_houses(rows, s)}' for s in splits)} houses).",
        "",
        format_interval_table(rows, recipe, splits, key="ci95_houses"),
        "",
        "## The paper's findings",
        "",
        "Each difference is row a minus row b in points, with a paired bootstrap over the objects both "
        "rows were scored on; *separated* means its 95% interval excludes zero. With several seeds a row, the "
        "seeds-and-objects columns resample each row's seeds as well as the objects, so they hold the training's "
        "seed-to-seed noise too (runs that differ in one training label in hundreds end several SR points apart): "
        "a finding is a result where that interval excludes zero, and one that is not separated is not a result. "
        "The houses' columns draw the houses first (seeds pooled): a finding whose interval excludes zero there "
        "holds across houses, not only across these houses' objects.",
        "",
        format_findings(findings) if findings else "(this recipe draws no pairwise finding)",
        "",
        "## Published (SOON paper; FAO with real images: different data, compare trends only)",
        "",
        format_markdown_table(paper_rows(recipe, splits), recipe, splits),
        "",
    ]
    if recipe.name == "table3":
        md += [f"Official challenge splits (SPEC): {json.dumps(paper.CHALLENGE)}", ""]
    stopping = stopping_rows(results, bench, splits)
    md += [
        "## Where the agents stop",
        "",
        "Share of episodes whose path reached a target viewpoint, that stopped on one, and of the "
        "reaching ones how many stopped there (%; mean over seeds). A low last figure means the agent "
        "walks over the object without recognising it.",
        "",
        format_stopping_table(stopping, splits),
        "",
    ]
    md += ["## Figures", ""]
    md += [f"![{p.stem}](figures/{p.relative_to(figures)})" for p in curves + pictures + dataset_figs[:1]]
    md += ["", "## Dataset", "", "```", format_stats_table(stats), "```", ""]
    md_path = out / "report.md"
    write_text(md_path, "\n".join(md))
    write_json(
        out / "report.json",
        {
            "recipe": recipe.name,
            "title": recipe.title,
            "data": str(bench.root),
            "data_name": data_name,
            "budget": budget.name,
            "seeds": seeds,
            "data_seeds": data_seeds,
            "seconds": None if missing else seconds,
            "missing": list(missing),
            "splits": list(splits),
            "metrics": list(recipe.metrics),
            "rows": rows,
            "runs": [
                {
                    "label": r.variant.label,
                    "seed": r.seed,
                    "data_seed": r.data_seed,
                    "run_dir": str(r.run_dir),
                    "seconds": r.seconds,
                    "run_seconds": r.run_seconds,
                    "reused": r.reused,
                    "scored_only": r.scored_only,
                }
                for r in results
            ],
            "paper": {v.label: v.paper for v in recipe.variants},
            "findings": findings,
            "stopping": stopping,
            "figures": [str(p) for p in curves + pictures + dataset_figs],
            "dataset": stats,
        },
        indent=1,
    )
    return md_path, text_table
