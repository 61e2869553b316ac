"""What the route teacher labels on a run's own sampled training rollouts (``shortest_route``: the graph transformer's
DAgger labels, GBE's with ``agent.ge_teacher=shortest_route``).

Rolls a run's model out as training samples it (its ``last`` checkpoint, dropout on, no gradients) over episodes
spread across the train split, and counts over the acting steps: the labels the agent cannot take (IGNORE: a node
that is no action of its, e.g. one beyond a node a graph move walked through), the labels whose nearest target is
one the agent already walked on (it can never stop there again: visited nodes are no actions), and the labels that
``env.route_unvisited_targets`` changes. The rollouts themselves follow the run's own setting.

    .venv/bin/python benchmarks/route_labels.py RUN_DIR [--episodes 128] [--out labels.json]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import torch

from soonav.agents.base import IGNORE
from soonav.env import SoonEnv
from soonav.env.env import UNSEEN
from soonav.env.teachers import shortest_route_teacher
from soonav.io import write_json
from soonav.training.run import Run
from soonav.training.trainer import spread


def route_labels(run_dir: Path, episodes: int, batch: int = 32) -> dict[str, int]:
    """The counts above for ``episodes`` train episodes of the run at ``run_dir``."""
    run = Run.open(run_dir)
    bench = run.benchmark()
    features = run.features(bench)
    agent = run.agent("last", features)
    agent.train()
    env = SoonEnv(bench.graphs, features, run.config.env)
    counts = {"episodes": 0, "labels": 0, "ignored": 0, "aimed_at_a_walked_target": 0, "changed_by_the_option": 0}
    own = run.config.env.route_unvisited_targets
    other = dataclasses.replace(run.config.env, route_unvisited_targets=not own)

    def teacher(e: SoonEnv) -> np.ndarray:
        labels = shortest_route_teacher(e)
        rows, node, acting = np.arange(e.batch_size), e._node, ~e.done
        goal = e._nearest[rows, node]
        walked = acting & ~e._is_target[rows, node] & (e._visit_hop[rows, goal] < UNSEEN)
        e.config, kept = other, e.config
        try:
            changed = acting & (shortest_route_teacher(e) != labels)
        finally:
            e.config = kept
        counts["aimed_at_a_walked_target"] += int(walked.sum())
        counts["changed_by_the_option"] += int(changed.sum())
        return labels

    chosen = spread(bench.episodes("train"), episodes)
    torch.manual_seed(0)
    with torch.no_grad():
        for i in range(0, len(chosen), batch):
            rec = agent.rollout(env, chosen[i : i + batch], "sample", teacher)
            for target, mask in zip(rec.targets, rec.masks):
                counts["labels"] += int(mask.sum())
                counts["ignored"] += int((mask & (target == IGNORE)).sum())
    counts["episodes"] = len(chosen)
    return counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--episodes", type=int, default=128)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    counts = route_labels(args.run, args.episodes)
    n = max(counts["labels"], 1)
    print(
        f"{args.run}: {counts['labels']} labels over {counts['episodes']} episodes; IGNORE {counts['ignored']} "
        f"({100 * counts['ignored'] / n:.1f}%), aimed at a target walked on {counts['aimed_at_a_walked_target']} "
        f"({100 * counts['aimed_at_a_walked_target'] / n:.1f}%), changed by env.route_unvisited_targets "
        f"{counts['changed_by_the_option']} ({100 * counts['changed_by_the_option'] / n:.1f}%)"
    )
    if args.out:
        write_json(args.out, {"run": str(args.run), **counts})
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
