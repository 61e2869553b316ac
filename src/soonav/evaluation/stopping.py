"""Where agents stop: how often a trajectory reaches a target viewpoint and stops on one.

The official metrics say whether an episode succeeded; this says why one did not: an agent
that never reaches a target explores badly, one that walks over a target and goes on does
not recognise it. Computed from trajectories alone (no per-step scores needed).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from soonav.datasets.episode import FaoItem
from soonav.evaluation.trajectory import Trajectory


def stop_summary(items: Iterable[FaoItem], trajectories: Iterable[Trajectory]) -> dict[str, float]:
    """Shares (0-1) over the trajectories of items with targets.

    ``reached``: the path visits a target viewpoint; ``stopped_on_target``: it ends on one;
    ``stopped_when_reached``: ``stopped_on_target / reached``; ``walked_past``: reached one
    and ended elsewhere. ``episodes`` counts the trajectories scored.
    """
    targets = {it.instr_id: it.target_viewpoints for it in items if it.targets}
    reached, stopped = [], []
    for t in trajectories:
        goal = targets.get(t.item_id)
        if goal is None:
            continue
        reached.append(any(vp in goal for vp in t.path))
        stopped.append(t.final in goal)
    r, s = np.array(reached, dtype=bool), np.array(stopped, dtype=bool)
    n = len(r)
    return {
        "episodes": float(n),
        "reached": float(r.mean()) if n else 0.0,
        "stopped_on_target": float(s.mean()) if n else 0.0,
        "stopped_when_reached": float(s.sum() / r.sum()) if r.any() else 0.0,
        "walked_past": float((r & ~s).mean()) if n else 0.0,
    }
