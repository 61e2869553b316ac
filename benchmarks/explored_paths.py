"""The graph transformer's explored-graph distances (metres and hops between the explored nodes, kept as edges
are added each step): soonav's one pass a step against the exact update per new edge.

Reference: soonav's own update until stop 51, the exact incremental all-pairs update per new edge (each edge
relaxing the matrix through itself, ``d(x, y) = min(d(x, y), d(x, u) + c + d(v, y), d(x, v) + c + d(u, y))``), in
NumPy, the j-th new edge of every episode of the batch at once. Peers: DUET's ``FloydGraph``
(``map_nav_src/models/graph_utils.py``) makes one pass a step through the current node too, in Python dicts, and
without first shortening the distances to that node through its new edges. Ours
(:meth:`soonav.agents.graph_transformer.ExploredPaths.add`): every new edge of a step ends at the current node, so
one pass a step, exact. Both are timed on the same random explorations (a batch of episodes walking a random house
graph, 2-6 new edges a step) and must agree on every distance.

Usage: python benchmarks/explored_paths.py [--batch 64] [--steps 30] [--nodes 200] [--seeds 3] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from soonav.agents.graph_planner import GraphMemory
from soonav.agents.graph_transformer import ExploredPaths


class PerEdgePaths(ExploredPaths):
    """The reference: one relaxation of each episode's matrix per new edge (the j-th edge of every episode at once)."""

    def add(self, memory: GraphMemory) -> None:
        self._grow(memory.nodes.shape[1])
        if not memory.last:
            return
        _, _, ob, os_, _ = memory.last
        us = memory.current[ob]
        length = np.maximum(np.linalg.norm(memory.position[ob, us] - memory.position[ob, os_], axis=1), 1e-3)
        n = memory.size
        rank = np.arange(len(ob)) - np.searchsorted(ob, ob)
        for j in range(int(rank.max(initial=-1)) + 1):
            at = rank == j
            for name, cost in (("metres", length[at]), ("hops", np.ones(int(at.sum())))):
                full = getattr(self, name)
                b, u, v = ob[at], us[at], os_[at]
                shorter = full[b, u, v] > cost
                b, u, v, c = b[shorter], u[shorter], v[shorter], cost[shorter][:, None, None]
                d = full[b, :n, :n]
                e = np.arange(len(b))
                via_uv = d[e, :, u][:, :, None] + c + d[e, v, :][:, None, :]
                via_vu = d[e, :, v][:, :, None] + c + d[e, u, :][:, None, :]
                full[b, :n, :n] = np.minimum(d, np.minimum(via_uv, via_vu))


def explore(paths: ExploredPaths, seed: int, batch: int, nodes: int, steps: int) -> tuple[float, GraphMemory]:
    """Walk ``batch`` episodes over random houses for ``steps`` steps; the seconds spent in ``paths.add``."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, 30, (batch, nodes, 3))
    mem = GraphMemory(batch, 4)
    here = np.zeros(batch, dtype=np.int64)
    spent = 0.0
    for _ in range(steps):
        cand = np.full((batch, 6), -1, dtype=np.int64)
        for e in range(batch):
            k = rng.integers(2, 7)
            cand[e, :k] = rng.choice([v for v in range(nodes) if v != here[e]], k, replace=False)
        rows = np.arange(batch)[:, None]
        cand_pos = np.where(cand[..., None] >= 0, pos[rows, np.maximum(cand, 0)], 0.0)
        mem.update(np.ones(batch, dtype=bool), here, cand, None, None, pos[np.arange(batch), here], cand_pos)
        start = time.perf_counter()
        paths.add(mem)
        spent += time.perf_counter() - start
        here = np.array([rng.choice(cand[e][cand[e] >= 0]) for e in range(batch)])
    return spent, mem


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--nodes", type=int, default=200)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rows = []
    for seed in range(args.seeds):
        times: dict[str, list[float]] = {"ours": [], "reference": []}
        for _ in range(args.repeats):  # alternating, the fastest of each kept (this machine's speed swings)
            ours, ref = ExploredPaths(args.batch), PerEdgePaths(args.batch)
            ours_s, mem = explore(ours, seed, args.batch, args.nodes, args.steps)
            ref_s, _ = explore(ref, seed, args.batch, args.nodes, args.steps)
            times["ours"].append(ours_s)
            times["reference"].append(ref_s)
        n = mem.size
        (om, oh), (rm, rh) = ours.read(n), ref.read(n)
        finite = np.isfinite(rm)
        same = np.array_equal(np.isfinite(om), finite) and np.array_equal(oh, rh)
        if not (same and np.allclose(om[finite], rm[finite])):
            raise SystemExit(f"seed {seed}: the two updates disagree")
        ours_s, ref_s = min(times["ours"]), min(times["reference"])
        rows.append({"seed": seed, "ours_ms": ours_s * 1e3, "reference_ms": ref_s * 1e3, "ratio": ref_s / ours_s,
                     "max_metres_difference": float(np.abs(om[finite] - rm[finite]).max()), "slots": n})  # fmt: skip
        print(json.dumps(rows[-1]))
    ratios = sorted(r["ratio"] for r in rows)
    print(
        f"ExploredPaths.add: {args.batch} episodes x {args.steps} steps, median ratio {ratios[len(ratios) // 2]:.2f}x"
    )


if __name__ == "__main__":
    main()
