"""FAO start-point sampling (paper section 5.1) and reference paths."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from soonav.scenes.graph import NavGraph


def nearest_target_distance(graph: NavGraph, targets: Sequence[int]) -> np.ndarray:
    """Shortest-path distance from every node to its nearest target node ``[N]``."""
    return graph.dist[:, list(targets)].min(axis=1)


def sample_start(
    graph: NavGraph,
    targets: Sequence[int],
    rng: np.random.Generator,
    min_distance: float = 18.0,
    decay: float = 0.8,
    tries_per_decay: int = 5,
    max_tries: int = 10_000,
) -> tuple[int, float]:
    """Draw a start at least ``threshold`` metres (shortest path) from the nearest target.

    The threshold starts at ``min_distance`` and is multiplied by ``decay`` after every
    ``tries_per_decay`` failed draws. Returns the start index and the threshold it met.
    """
    to_target = nearest_target_distance(graph, targets)
    threshold = min_distance
    for attempt in range(max_tries):
        start = int(rng.integers(len(graph)))
        d = to_target[start]
        if np.isfinite(d) and d >= threshold and d > 0:
            return start, threshold
        if (attempt + 1) % tries_per_decay == 0:
            threshold *= decay
    raise RuntimeError(f"scan {graph.scan}: no start point reaches a target after {max_tries} draws")


def reference_path(graph: NavGraph, start: int, targets: Sequence[int]) -> list[str]:
    """Shortest path (viewpoint ids) from ``start`` to its nearest target."""
    targets = list(targets)
    goal = targets[int(np.argmin(graph.dist[start, targets]))]
    return [graph.viewpoints[k] for k in graph.path_indices(start, goal)]
