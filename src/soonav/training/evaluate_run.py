"""A finished run's model scored again with evaluation-only options, into a folder of its own.

Options of :data:`soonav.config.EVALUATION_ONLY` (how greedy episodes end, what a greedy choice charges) change
nothing a run learns, so a recipe row that differs from another only in them needs no model of its own: it is the
other row's selected model (``best``), scored as the run's final evaluation scores it (every split with ground truth,
``train.final_eval_max_episodes`` spread over each) with those options set. The folder holds what a run folder holds
for a report: ``config.json`` (the run's config with the options), ``metrics.json``, ``predictions/<split>.json`` and
``DONE``; it records the checkpoint's digest, so a run trained again is scored again.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Sequence
from pathlib import Path

import torch

from soonav.config import EVALUATION_ONLY, ConfigError, apply_overrides, override_key, to_dict
from soonav.env import SoonEnv
from soonav.errors import DataError
from soonav.evaluation.submission import write_submission
from soonav.io import read_json, write_json, write_text
from soonav.training import memory
from soonav.training.run import Run, run_agent
from soonav.training.trainer import spread


def canonical(overrides: Sequence[str]) -> list[str]:
    """The overrides as one evaluation is known by: spaces dropped, sorted."""
    return sorted(o.replace(" ", "") for o in overrides)


def evaluation_dir(run_dir: str | os.PathLike, overrides: Sequence[str]) -> Path:
    """Where ``run_dir``'s model scored with ``overrides`` is kept: ``<run>/evaluations/<8 hex digits of them>``."""
    digest = hashlib.sha1(json.dumps(canonical(overrides)).encode()).hexdigest()[:8]
    return Path(run_dir) / "evaluations" / digest


def file_digest(path: Path) -> str:
    """The sha1 of a file's bytes."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha1").hexdigest()


def finished_evaluation(run_dir: str | os.PathLike, overrides: Sequence[str]) -> dict | None:
    """The metrics of ``run_dir``'s model scored with ``overrides`` when that is done and its checkpoint is still the
    run's ``best.pt`` (else None: it is to be scored, again)."""
    out = evaluation_dir(run_dir, overrides)
    try:
        if not (out / "DONE").exists():
            return None
        metrics = read_json(out / "metrics.json")
        same = canonical(metrics["overrides"]) == canonical(overrides)
        if same and metrics["checkpoint_sha1"] == file_digest(Path(run_dir) / "checkpoints" / "best.pt"):
            return metrics
    except Exception:  # an unreadable earlier evaluation is simply scored again
        return None
    return None


def evaluate_run(
    run_dir: str | os.PathLike, overrides: Sequence[str], progress: bool = False
) -> tuple[dict[str, dict[str, float]], float]:
    """Score a finished run's model (``best``) with evaluation-only ``overrides`` on every split with ground truth,
    as its final evaluation did, into :func:`evaluation_dir`; returns the metrics per split and the seconds taken."""
    started = time.perf_counter()
    run = Run.open(run_dir)
    if not run.done:
        raise DataError("the run has not finished training (no DONE): its model is not selected yet", file=str(run.dir))
    if other := [o for o in overrides if override_key(o) not in EVALUATION_ONLY]:
        raise ConfigError(
            f"{', '.join(other)}: not evaluation-only (change what a run learns; these may: "
            f"{', '.join(sorted(EVALUATION_ONLY))})"
        )
    checkpoint = run.checkpoint("best")
    digest = file_digest(checkpoint)
    apply_overrides(run.config, overrides)
    t = run.config.train
    if t.threads > 0:
        torch.set_num_threads(t.threads)
    if t.hold_freed_memory:
        memory.hold_freed_memory()
    torch.manual_seed(t.seed)  # the same draws each time it is scored (the random agent's)
    bench = run.benchmark()
    features = run.features(bench)
    agent = run.agent("best", features, t.device)
    env = SoonEnv(bench.graphs, features, run.config.env)
    out = evaluation_dir(run.dir, overrides)
    (out / "DONE").unlink(missing_ok=True)  # scored again: not done until every split is
    splits = {}
    for split in bench.eval_splits:
        episodes = spread(bench.episodes(split), t.final_eval_max_episodes)
        trajectories = run_agent(agent, env, episodes, t.eval_batch_size, f"eval {split}" if progress else None)
        splits[split] = bench.score(split, trajectories)
        write_submission(trajectories, out / "predictions" / f"{split}.json")
    seconds = time.perf_counter() - started
    write_json(out / "config.json", to_dict(run.config), indent=1)
    record = {
        "final": {"model": "best", "splits": splits},
        "run": str(run.dir),
        "overrides": list(overrides),
        "checkpoint_sha1": digest,
        "seconds": seconds,
    }
    write_json(out / "metrics.json", record, indent=1)
    write_text(out / "DONE", "evaluated\n")
    return splits, seconds
