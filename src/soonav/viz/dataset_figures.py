"""The paper's Figure 5 for one or more FAO files: word counts, hops, share of words per part."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from soonav.datasets.stats import ANNOTATION_PARTS  # noqa: E402
from soonav.io import atomic_path  # noqa: E402

PART_LABELS = {
    "attributes": "attributes",
    "relations": "relations",
    "region": "region",
    "nearby_region": "nearby region",
}


def _shares(hist: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
    bins = np.array([b for b, _ in hist], dtype=float)
    counts = np.array([n for _, n in hist], dtype=float)
    return bins, counts / counts.sum()


def word_count_panel(ax: plt.Axes, stats_by_name: Mapping[str, dict]) -> None:
    """Distribution of words per (full) instruction, one step line per file."""
    for name, s in stats_by_name.items():
        if s["words_per_instruction"]:
            bins, share = _shares(s["words_per_instruction"]["hist"])
            ax.step(bins, share, where="mid", label=name)
    ax.set_xlabel("words per instruction")
    ax.set_ylabel("share of instructions")
    ax.set_title("(a) instruction length")
    ax.legend(fontsize="small")


def hop_panel(ax: plt.Axes, stats_by_name: Mapping[str, dict]) -> None:
    """Distribution of trajectory hops, bars side by side per file."""
    present = {n: s for n, s in stats_by_name.items() if s["hops"]}
    width = 0.8 / max(len(present), 1)
    for k, (name, s) in enumerate(present.items()):
        bins, share = _shares(s["hops"]["hist"])
        ax.bar(bins + (k - (len(present) - 1) / 2) * width, share, width=width, label=name)
    missing = [n for n in stats_by_name if n not in present]
    if missing:
        note = "no paths:\n" + "\n".join(missing)
        ax.text(0.98, 0.98, note, transform=ax.transAxes, ha="right", va="top", fontsize="x-small")
    ax.set_xlabel("hops (reference path)")
    ax.set_ylabel("share of trajectories")
    ax.set_title("(b) trajectory hops")
    if present:
        ax.legend(fontsize="small", loc="center right")


def part_share_panel(ax: plt.Axes, stats_by_name: Mapping[str, dict]) -> None:
    """Share of words in each annotation part, grouped bars per file."""
    present = {n: s for n, s in stats_by_name.items() if s["part_word_share"]}
    x = np.arange(len(ANNOTATION_PARTS))
    width = 0.8 / max(len(present), 1)
    for k, (name, s) in enumerate(present.items()):
        shares = [s["part_word_share"][p] for p in ANNOTATION_PARTS]
        bars = ax.bar(x + (k - (len(present) - 1) / 2) * width, shares, width=width, label=name)
        ax.bar_label(bars, labels=[f"{v:.0%}" for v in shares], fontsize="x-small")
    missing = [n for n in stats_by_name if n not in present]
    if missing:
        note = "no part annotations:\n" + "\n".join(missing)
        ax.text(0.02, 0.98, note, transform=ax.transAxes, ha="left", va="top", fontsize="x-small")
    if present:
        top = max(max(s["part_word_share"].values()) for s in present.values())
        ax.set_ylim(0, top * (1.3 + 0.1 * len(missing)))
    ax.set_xticks(x, [PART_LABELS[p] for p in ANNOTATION_PARTS])
    ax.set_ylabel("share of words")
    ax.set_title("(c) words per annotation part")
    if present:
        ax.legend(fontsize="small")


def _save(fig: plt.Figure, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_dataset_figures(stats_by_name: Mapping[str, dict], out_dir: str | os.PathLike) -> list[Path]:
    """Write Figure 5 (three panels in one PNG) and each panel as its own PNG; returns the paths."""
    out = Path(out_dir)
    panels = {
        "word_counts": word_count_panel,
        "hops": hop_panel,
        "part_shares": part_share_panel,
    }
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    for ax, draw in zip(axes, panels.values(), strict=True):
        draw(ax, stats_by_name)
    fig.tight_layout()
    paths = [_save(fig, out / "figure5.png")]
    for name, draw in panels.items():
        fig, ax = plt.subplots(figsize=(6, 4.5))
        draw(ax, stats_by_name)
        fig.tight_layout()
        paths.append(_save(fig, out / f"figure5_{name}.png"))
    return paths
