"""Top-down pictures of a house graph with an episode's start, targets, reference path and agent path."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from soonav.datasets.episode import Episode  # noqa: E402
from soonav.io import atomic_path  # noqa: E402
from soonav.scenes.graph import NavGraph  # noqa: E402

FLOOR_HEIGHT = 2.5


def floor_levels(graph: NavGraph) -> np.ndarray:
    """Floor index of every viewpoint (camera heights binned by 2.5 m from the lowest)."""
    z = graph.positions[:, 2]
    return np.floor((z - z.min()) / FLOOR_HEIGHT + 0.2).astype(int)


def _draw_path(ax, graph: NavGraph, path: Sequence[str], levels: np.ndarray, level: int, **style) -> None:
    idx = [graph.idx(v) for v in path]
    xy = graph.positions[idx, :2]
    on = levels[idx] == level
    label = style.pop("label", None)
    for k in range(len(idx) - 1):
        if on[k] or on[k + 1]:
            ax.plot(xy[k : k + 2, 0], xy[k : k + 2, 1], **style, label=label)
            label = None


def plot_episode(
    graph: NavGraph,
    episode: Episode,
    agent_path: Sequence[str] | None,
    out: str | os.PathLike,
    title: str = "",
) -> Path:
    """Save one PNG: a panel per floor, edges grey, reference path blue, agent path red."""
    levels = floor_levels(graph)
    used = sorted(set(levels.tolist()))
    fig, axes = plt.subplots(1, len(used), figsize=(5 * len(used), 5), squeeze=False)
    rows, cols = graph.adjacency.nonzero()
    pos = graph.positions
    targets = [graph.idx(v) for v in episode.target_viewpoints if v in graph]
    for ax, level in zip(axes[0], used, strict=True):
        mask = levels == level
        for a, b in zip(rows, cols, strict=True):
            if a < b and (mask[a] or mask[b]):
                ax.plot(pos[[a, b], 0], pos[[a, b], 1], color="0.85", lw=0.8, zorder=1)
        ax.scatter(pos[mask, 0], pos[mask, 1], s=6, color="0.6", zorder=2)
        if len(episode.path) > 1:
            _draw_path(ax, graph, episode.path, levels, level, color="tab:blue", lw=2.5, alpha=0.7, label="reference")
        if agent_path:
            _draw_path(ax, graph, agent_path, levels, level, color="tab:red", lw=1.5, ls="--", label="agent")
            end = graph.idx(agent_path[-1])
            if levels[end] == level:
                ax.scatter(*pos[end, :2], marker="X", s=90, color="tab:red", zorder=5, label="agent stop")
        start = graph.idx(episode.start)
        if levels[start] == level:
            ax.scatter(*pos[start, :2], marker="o", s=90, color="tab:green", zorder=5, label="start")
        tl = [t for t in targets if levels[t] == level]
        if tl:
            ax.scatter(
                pos[tl, 0], pos[tl, 1], marker="*", s=160, color="gold", edgecolor="k", zorder=6, label="targets"
            )
        ax.set_title(f"floor {level}")
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    handles, labels = [], []
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), frameon=False)
    fig.suptitle(title or f"{episode.scan} episode {episode.episode_id}", fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 0.95))
    out = Path(out)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)
    return out


def plot_curves(
    curves: dict[str, list[tuple[int, float]]],
    out: str | os.PathLike,
    ylabel: str = "",
    title: str = "",
    xlabel: str = "iteration",
) -> Path:
    """Save learning curves: one line per name, each a list of (x, value), x the iteration by default."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, points in curves.items():
        if points:
            x, y = zip(*points, strict=True)
            ax.plot(x, y, marker="o", ms=3, label=name)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)
    return out
