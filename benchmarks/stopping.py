"""Could another end of an episode buy SPL? Stopping rules simulated on one checkpoint's greedy decisions.

The agent runs once with its own STOP (``agent.return_to_best_stop=false``) and every decision is recorded: the
node, the STOP probability and whether the node is a success (the official rule, :meth:`SoonEnv.success`). A
greedy agent's decisions do not depend on how its episode will end until the rule acts, so every rule below
ends the same decisions at some decision ``k`` and then, as DUET's end does (``agents/best_stop.py``), walks to
the visited node with the highest STOP probability along the shortest path through the explored graph (the
edges with a visited end, as the env walks) and stops there. The trajectories are scored with the official
metrics (SR and SPL: the pointing is not simulated); intervals are the reports' bootstrap over objects, differences
paired against DUET's end.

Rules: the agent's own STOP (as recorded); DUET's end (at its own STOP or its last decision; the graph
transformer's default); STOP probability at least ``tau`` (``--thresholds``); a budget of ``k`` decisions
(``--budgets``). And a bound, not an agent (it reads the success set): stop at the first decision on a success
viewpoint, else end as DUET's end does.

    .venv/bin/python benchmarks/stopping.py RUN_DIR CHECKPOINT.pt[@key=value,...] [--split val_unseen_house]
        [--episodes 1000] [--thresholds 0.05 0.1 0.2 0.3] [--budgets 15 20 25] [--out stopping.json]
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
from checkpoints import Decision, StopRecord, fmt, load, summarise
from checkpoints import entry as checkpoint_entry
from scipy.sparse import diags
from scipy.sparse.csgraph import dijkstra

from soonav.evaluation.intervals import paired_difference_ci
from soonav.evaluation.metrics import soon_score
from soonav.evaluation.trajectory import Trajectory
from soonav.experiments.report import object_key
from soonav.io import write_json
from soonav.scenes.graph import NavGraph
from soonav.training.checkpoint import load_checkpoint
from soonav.training.run import Run, run_agent


@dataclasses.dataclass
class Recorded:
    """One episode's greedy trajectory (the agent's own STOP), its decisions, and where each sits in the path."""

    trajectory: Trajectory
    graph: NavGraph
    item: object
    decisions: list[Decision]
    at: list[int]  # the path index of each decision

    def ended_at(self, k: int, back: bool = True) -> Trajectory:
        """The trajectory cut at decision ``k``, then (``back``) walked to the best visited node, as DUET's end."""
        g, path = self.graph, list(self.trajectory.path)
        cut = path[: self.at[k] + 1]
        here = self.decisions[k].node
        best: dict[int, float] = {}
        for d in self.decisions[: k + 1]:
            best[d.node] = d.p_stop  # the latest decision at a node; a dict keeps the first visit's order for ties
        target = max(best, key=best.__getitem__)
        if back and target != here:
            visited = np.zeros(len(g), dtype=float)
            visited[[g.idx(v) for v in cut]] = 1.0
            mark, a = diags(visited), g.adjacency
            explored = mark @ a + a @ mark - mark @ a @ mark  # the edges with a visited end
            _, pred = dijkstra(explored, directed=False, indices=here, return_predecessors=True)
            walk, node = [], target
            while node != here:
                walk.append(g.viewpoints[node])
                node = int(pred[node])
            cut += walk[::-1]
        return dataclasses.replace(self.trajectory, path=tuple(cut))


def record(run: Run, checkpoint: str, split: str, episodes: int) -> list[Recorded]:
    """The checkpoint's greedy episodes with its own STOP, every decision recorded (see the module docstring)."""
    path, run_dir, sets = checkpoint_entry(checkpoint, run.dir)
    loaded = load(run, run_dir, (*sets, "agent.return_to_best_stop=false"), split, episodes)
    loaded.agent.load_state_dict(load_checkpoint(path)["model"])
    stops = StopRecord(loaded.env)
    with stops.watching(loaded.agent):
        trajectories = run_agent(loaded.agent, loaded.env, loaded.episodes, 64)
    out = []
    for ep, t in zip(loaded.episodes, trajectories, strict=True):
        item = loaded.items[t.item_id]
        g = loaded.bench.graphs.get(item.scan)
        decisions, at, i = stops.decisions[ep.episode_id], [], 0
        for d in decisions:  # decisions are made at path nodes, in order
            while g.idx(t.path[i]) != d.node:
                i += 1
            at.append(i)
        out.append(Recorded(t, g, item, decisions, at))
    return out


Rule = Callable[[Recorded], Trajectory]


def arrival_split(recorded: list[Recorded], rule: Rule) -> tuple[int, float, float]:
    """Over the episodes ``rule`` ends in success: their number and their mean metres before the first decision on
    a success node and after it."""
    before, after = [], []
    for ep in recorded:
        t = rule(ep)
        whole = soon_score(ep.graph, ep.item, t)
        if not whole.success:
            continue
        k = next(k for k, d in enumerate(ep.decisions) if d.success)  # a success ends on a decided node
        prefix = dataclasses.replace(t, path=t.path[: ep.at[k] + 1])  # the official TL of the walk until then
        before.append(float(soon_score(ep.graph, ep.item, prefix).trajectory_length))
        after.append(float(whole.trajectory_length) - before[-1])
    return len(before), float(np.mean(before)) if before else 0.0, float(np.mean(after)) if after else 0.0


def rules(thresholds: list[float], budgets: list[int]) -> dict[str, Rule]:
    """The rules to compare, by name (DUET's end first: the reference of the paired differences)."""

    def first(ep: Recorded, hit: Callable[[int, Decision], bool]) -> int:
        return next((k for k, d in enumerate(ep.decisions) if hit(k, d)), len(ep.decisions) - 1)

    out: dict[str, Rule] = {
        "DUET's end (own STOP or last decision, then the best)": lambda ep: ep.ended_at(len(ep.decisions) - 1),
        "own STOP (no return)": lambda ep: ep.trajectory,
    }
    for tau in thresholds:
        out[f"STOP probability >= {tau:g}, then the best"] = lambda ep, t=tau: ep.ended_at(
            first(ep, lambda _, d: d.p_stop >= t)
        )
    for budget in budgets:
        out[f"{budget} decisions at most, then the best"] = lambda ep, n=budget: ep.ended_at(
            first(ep, lambda k, _: k >= n - 1)
        )

    def oracle(ep: Recorded) -> Trajectory:
        k = first(ep, lambda _, d: d.success)
        return ep.ended_at(k, back=not ep.decisions[k].success)

    out["bound (reads the targets): stop at the first success decision"] = oracle
    return out


def simulate(recorded: list[Recorded], named: dict[str, Rule]) -> list[dict]:
    """Per rule: SR and SPL (%) with intervals over objects, TL, and the per-object values."""
    rows = []
    for name, rule in named.items():
        values: dict[str, dict[tuple, list[float]]] = {"SR": {}, "SPL": {}}
        lengths = []
        for ep in recorded:
            s = soon_score(ep.graph, ep.item, rule(ep))
            lengths.append(float(s.trajectory_length))
            for metric, value in (("SR", s.success), ("SPL", s.spl)):
                values[metric].setdefault(object_key(ep.item), []).append(100.0 * float(value))
        rows.append({"rule": name, "episodes": len(recorded), "TL": sum(lengths) / len(lengths), "values": values})
        rows[-1].update(summarise(values))
    return rows


def first_successes(recorded: list[Recorded]) -> dict[str, float]:
    """Of the episodes with a decision on a success node (``reached``, %): in how many the first such node is one of
    the object's target viewpoints (``at_target_viewpoint``, %; the others are within 3 m of the reference goal) and
    the median STOP probability there."""
    first = [next((d for d in ep.decisions if d.success), None) for ep in recorded]
    pairs = [(ep, d) for ep, d in zip(recorded, first, strict=True) if d is not None]
    at_target = [ep.graph.viewpoints[d.node] in {t.viewpoint for t in ep.item.targets} for ep, d in pairs]
    return {
        "reached": 100.0 * len(pairs) / len(recorded),
        "at_target_viewpoint": 100.0 * float(np.mean(at_target)) if pairs else float("nan"),
        "median_p_stop": float(np.median([d.p_stop for _, d in pairs])) if pairs else float("nan"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("checkpoint", help="a checkpoint path, optionally @key=value,...")
    parser.add_argument("--split", default="val_unseen_house")
    parser.add_argument("--episodes", type=int, default=0, help="episodes spread over the split (0: every one)")
    parser.add_argument("--thresholds", type=float, nargs="*", default=[0.05, 0.1, 0.2, 0.3])
    parser.add_argument("--budgets", type=int, nargs="*", default=[15, 20, 25])
    parser.add_argument("--out", type=Path, default=None, help="write the rows and differences as JSON")
    args = parser.parse_args()
    recorded = record(Run.open(args.run), args.checkpoint, args.split, args.episodes)
    decisions = [len(ep.decisions) for ep in recorded]
    own = [ep.graph.idx(ep.trajectory.path[-1]) == ep.decisions[-1].node for ep in recorded]  # STOP does not move
    print(
        f"{len(recorded)} episodes: {np.mean(decisions):.1f} decisions on average, {100 * np.mean(own):.0f}% end by own STOP"
    )
    named = rules(args.thresholds, args.budgets)
    rows = simulate(recorded, named)
    n, before, after = arrival_split(recorded, next(iter(named.values())))
    print(f"{n} successes of DUET's end: {before:.1f} m before their first success decision, {after:.1f} m after it")
    first = first_successes(recorded)
    print(
        f"first success decisions: in {first['reached']:.1f}% of the episodes, {first['at_target_viewpoint']:.0f}% of "
        f"them on a target viewpoint, median STOP probability {first['median_p_stop']:.3f}"
    )
    reference = rows[0]
    for row in rows:
        diff = {m: paired_difference_ci(row["values"][m], reference["values"][m]) for m in ("SR", "SPL")}
        row["minus_reference"] = diff
        print(
            f"{row['rule']:64s} SR {row['SR']['mean']:5.1f} {fmt(row['SR']['ci95'])}  SPL {row['SPL']['mean']:5.1f} "
            f"{fmt(row['SPL']['ci95'])}  TL {row['TL']:5.1f} m"
            + (
                ""
                if row is reference
                else "  minus DUET's end: "
                + "  ".join(f"{m} {d['difference']:+.1f} {fmt(d['ci95'])}" for m, d in diff.items())
            )
        )
    if args.out:
        summary = [{k: v for k, v in r.items() if k != "values"} for r in rows]
        arrival = {"successes": n, "metres_before_first_success_decision": before, "metres_after": after}
        meta = {"run": str(args.run), "checkpoint": args.checkpoint, "split": args.split}
        write_json(args.out, {**meta, "rules": summary, "arrival": arrival, "first_success": first})
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
