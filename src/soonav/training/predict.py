"""Predict an EvalAI submission for any FAO annotation file with a trained run (or the random agent)."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from soonav.data import Benchmark
from soonav.errors import DataError
from soonav.evaluation.submission import write_submission
from soonav.evaluation.trajectory import Trajectory
from soonav.training import memory
from soonav.training.run import Run


def open_run(agent_name: str, run_dir: str | os.PathLike | None) -> Run:
    """A trained run folder, or the untrained random agent."""
    if run_dir is None:
        if agent_name != "random":
            raise DataError(f"agent '{agent_name}' needs --checkpoint RUN_DIR (only random runs without one)")
        return Run.untrained_random()
    run = Run.open(run_dir)
    if run.agent_name != agent_name:
        raise DataError(
            f"the run trained '{run.agent_name}', not '{agent_name}'", file=str(Path(run_dir) / "config.json")
        )
    return run


def predict(
    agent_name: str,
    annotations: str | os.PathLike,
    out: str | os.PathLike,
    checkpoint: str | os.PathLike | None = None,
    connectivity: str | None = None,
    root: str | None = None,
    batch_size: int = 64,
    device: str = "cpu",
    seed: int = 0,
) -> list[Trajectory]:
    """Write a submission: one trajectory per start point of every item, with the run's model (``best``),
    for instruction group 0 (the official files have one group per item). ``seed`` seeds torch's generator
    (the random agent's draws): the same seed writes the same file."""
    bench = Benchmark.for_annotations([annotations], connectivity=connectivity, data_root=root)
    split = next(iter(bench.split_files))
    if not bench.items(split):
        raise DataError("no items to predict (an empty annotation file)", file=str(annotations))
    for it in bench.items(split):
        bench.graphs.get(it.scan)  # a missing scan fails here, named
    run = open_run(agent_name, checkpoint)
    if run.config.train.hold_freed_memory:  # as the run's trainer did (the same numbers, fewer page faults)
        memory.hold_freed_memory()
    torch.manual_seed(seed)
    trajectories = run.predict(bench, split, groups=0, batch_size=batch_size, device=device, progress=True)
    write_submission(trajectories, out)
    return trajectories
