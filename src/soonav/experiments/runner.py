"""Run a recipe: train every variant for every seed on one benchmark and collect the final metrics."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from soonav.config import RunConfig, apply_overrides, to_dict
from soonav.experiments.recipes import Budget, Recipe, Variant
from soonav.io import read_json
from soonav.paths import data_root
from soonav.training.data import Benchmark, load_benchmark, resolve_benchmark

#: A column split that a benchmark may lack, and what stands in for it (fao-reverie has no test split).
FALLBACK_SPLITS = {"test": "val_unseen_house"}


@dataclass
class RunResult:
    """One trained (variant, seed): its final metrics per split, history and run directory."""

    variant: Variant
    seed: int
    run_dir: Path
    final: dict[str, dict[str, float]]
    history: list[dict] = field(default_factory=list)
    seconds: float = 0.0
    reused: bool = False


def resolve_data(recipe: Recipe, data: str, budget: Budget, root: str | None = None) -> Path:
    """The benchmark folder a recipe runs on (generated or built on first use)."""
    spec = recipe.data or data
    if spec == "fao-synth":
        from soonav.synth import ensure_benchmark

        return Path(ensure_benchmark(preset=budget.synth_preset))
    if spec == "r2r":
        from soonav.datasets.build import ensure_r2r

        return ensure_r2r(data_root(root))
    return resolve_benchmark(spec, root)


def column_splits(recipe: Recipe, bench: Benchmark) -> list[str]:
    """The recipe's splits as this benchmark names them."""
    have = set(bench.eval_splits)
    out = []
    for split in recipe.splits:
        name = split if split in have else FALLBACK_SPLITS.get(split, split)
        if name not in have:
            raise ValueError(
                f"benchmark {bench.root} has no split '{split}' with targets (has {', '.join(sorted(have))})"
            )
        out.append(name)
    return out


def slug(text: str) -> str:
    """A file-name-safe version of a label."""
    return "".join(c if c.isalnum() else "-" for c in text.lower()).strip("-").replace("--", "-")


def run_config(
    variant: Variant,
    seed: int,
    bench_dir: Path,
    out: Path,
    budget: Budget,
    splits: Sequence[str],
    overrides: Sequence[str],
) -> RunConfig:
    """The training config of one (variant, seed)."""
    config = RunConfig(
        agent_name=variant.agent, data=str(bench_dir), out=str(out / "runs" / f"{slug(variant.label)}-seed{seed}")
    )
    monitor = "val_unseen_house" if "val_unseen_house" in splits else splits[-1]
    items = [
        *budget.overrides(),
        f"train.seed={seed}",
        f"train.eval_splits={','.join(dict.fromkeys([*splits, monitor]))}",
        f"train.best_metric={monitor}/SPL",
        *variant.overrides,
        *overrides,
    ]
    if variant.agent == "random":
        items.append("train.iterations=0")
    return apply_overrides(config, items)


def _finished(run_dir: Path, config: RunConfig) -> dict | None:
    """The metrics of an identical finished run in ``run_dir`` (re-used instead of retraining)."""
    try:
        if (run_dir / "DONE").exists() and read_json(run_dir / "config.json") == to_dict(config):
            return read_json(run_dir / "metrics.json")
    except Exception:  # an unreadable earlier run is simply trained again
        return None
    return None


def run_recipe(
    recipe: Recipe,
    bench_dir: Path,
    seeds: int,
    budget: Budget,
    out: Path,
    overrides: Sequence[str] = (),
    log: Callable[[str], None] = print,
) -> list[RunResult]:
    """Train every variant for seeds 0..seeds-1 (re-using identical finished runs) and return the results."""
    from soonav.training.trainer import Trainer

    bench = load_benchmark(str(bench_dir))
    splits = column_splits(recipe, bench)
    jobs = [(v, s) for v in recipe.variants for s in range(seeds)]
    results: list[RunResult] = []
    started = time.perf_counter()
    for k, (variant, seed) in enumerate(jobs, 1):
        config = run_config(variant, seed, bench_dir, out, budget, splits, overrides)
        run_dir = Path(config.out)
        elapsed = time.perf_counter() - started
        eta = f", ETA {_minutes(elapsed / (k - 1) * (len(jobs) - k + 1))}" if k > 1 else ""
        log(
            f"[{k}/{len(jobs)}] {variant.label} (seed {seed}): {config.train.iterations} iterations  (elapsed {_minutes(elapsed)}{eta})"
        )
        t0 = time.perf_counter()
        done = _finished(run_dir, config)
        if done is not None:
            results.append(
                RunResult(variant, seed, run_dir, done["final"]["splits"], done.get("history", []), 0.0, True)
            )
            log("    re-used the finished run in " + str(run_dir))
            continue
        trainer = Trainer(config, bench=bench)
        final = trainer.fit()
        results.append(RunResult(variant, seed, run_dir, final["splits"], trainer.history, time.perf_counter() - t0))
    return results


def _minutes(seconds: float) -> str:
    return f"{int(seconds // 60)}m{int(seconds % 60):02d}s"


def summarise(results: Sequence[RunResult], recipe: Recipe, splits: Sequence[str]) -> list[dict]:
    """Per variant and split, each metric's mean, standard deviation (over seeds) and values."""
    rows = []
    for variant in recipe.variants:
        runs = [r for r in results if r.variant == variant]
        cells = {}
        for split in splits:
            cells[split] = {}
            for metric in recipe.metrics:
                values = [float(r.final[split][metric]) for r in runs if split in r.final]
                finite = [v for v in values if math.isfinite(v)]
                cells[split][metric] = {
                    "mean": float(np.mean(finite)) if finite else float("nan"),
                    "std": float(np.std(finite, ddof=1)) if len(finite) > 1 else 0.0,
                    "values": values,
                }
        rows.append({"label": variant.label, "agent": variant.agent, "seeds": len(runs), "splits": cells})
    return rows
