"""Figures of a generated benchmark, read back through soonav's ordinary loaders."""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import numpy as np

from soonav.datasets.episode import PARTS
from soonav.datasets.fao import read_fao
from soonav.scenes.mp3d import GraphStore
from soonav.scenes.objects import ObjectStore
from soonav.synth.benchmark import SPLITS


def benchmark_stats(root: str | os.PathLike) -> dict:
    """Houses, viewpoints, objects, splits, words per part, trajectory length and hops, name ambiguity."""
    root = Path(root)
    graphs = GraphStore(root / "connectivity").load_all()
    objects = ObjectStore(root / "BBox")
    sizes = [len(g) for g in graphs.values()]
    names: dict[str, Counter] = {}
    n_objects = 0
    per_viewpoint: list[int] = []  # objects visible from each viewpoint (REVERIE: mean 2.7, median 1)
    for scan, graph in graphs.items():
        index = objects.get(scan)
        per_viewpoint += [len(index.objects_at(vp)) for vp in graph.viewpoints]
        by_name = Counter(index.by_viewpoint[vps[0]][o].name for o, vps in index.by_object.items())
        names[scan] = by_name
        n_objects += sum(by_name.values())
    categories = set().union(*[set(c) for c in names.values()]) if names else set()
    out: dict = {
        "houses": len(graphs),
        "viewpoints": {
            "min": int(min(sizes)),
            "median": float(np.median(sizes)),
            "max": int(max(sizes)),
            "total": int(sum(sizes)),
        },
        "edges_mean_m": float(np.mean(np.concatenate([g.adjacency.data for g in graphs.values()]))),
        "degree_mean": float(np.mean([2 * g.num_edges / len(g) for g in graphs.values()])),
        "objects_visible": n_objects,
        "categories": len(categories),
        "objects_per_viewpoint": {"mean": float(np.mean(per_viewpoint)), "median": float(np.median(per_viewpoint))},
        "splits": {},
    }
    words = {p: [] for p in PARTS}
    lengths, hops, starts_18, ambiguous, n_targets, target_vps = [], [], [], 0, 0, []
    for split in SPLITS:
        items = read_fao(root / "FAO" / f"{split}.json")
        episodes = sum(len(it.paths) * len(it.instructions) for it in items)
        out["splits"][split] = {"items": len(items), "episodes": episodes}
        for it in items:
            graph = graphs[it.scan]
            target_idx = [graph.idx(v) for v in it.target_viewpoints]
            for group in it.instructions:
                for part, text in zip(PARTS, group):
                    words[part].append(len(text.split()))
            for path in it.paths:
                lengths.append(graph.path_length(list(path)))
                hops.append(len(path) - 1)
                starts_18.append(graph.dist[graph.idx(path[0]), target_idx].min() >= 18.0)
            n_targets += 1
            target_vps.append(len(it.target_viewpoints))
            ambiguous += names[it.scan][it.targets[0].obj_name] > 1
    out["words"] = {p: float(np.mean(w)) for p, w in words.items()}
    out["trajectory_m"] = float(np.mean(lengths))
    out["hops"] = float(np.mean(hops))
    out["starts_at_least_18m"] = float(np.mean(starts_18))
    out["name_ambiguous_share"] = ambiguous / max(n_targets, 1)
    out["target_viewpoints_median"] = float(np.median(target_vps)) if target_vps else 0.0
    return out


def format_stats(stats: dict) -> str:
    """A short human-readable summary."""
    vp = stats["viewpoints"]
    lines = [
        f"houses {stats['houses']}, viewpoints per house min/median/max {vp['min']}/{vp['median']:.0f}/{vp['max']} "
        f"(total {vp['total']}), mean edge {stats['edges_mean_m']:.2f} m, mean degree {stats['degree_mean']:.2f}",
        f"objects (visible) {stats['objects_visible']}, categories {stats['categories']}, "
        f"targets whose name alone is ambiguous {100 * stats['name_ambiguous_share']:.0f}%",
        f"objects visible per viewpoint mean {stats['objects_per_viewpoint']['mean']:.1f} "
        f"(median {stats['objects_per_viewpoint']['median']:.0f}), "
        f"target viewpoints per object median {stats['target_viewpoints_median']:.0f}",
    ]
    lines += [f"  {s}: {c['items']} items, {c['episodes']} episodes" for s, c in stats["splits"].items()]
    lines.append("words per part: " + ", ".join(f"{p} {w:.1f}" for p, w in stats["words"].items()))
    lines.append(
        f"trajectory {stats['trajectory_m']:.1f} m, {stats['hops']:.1f} hops; starts >= 18 m from the target: "
        f"{100 * stats['starts_at_least_18m']:.0f}%"
    )
    return "\n".join(lines)
