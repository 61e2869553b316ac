"""Benchmarks by name or folder: splits, graphs and view features (shared by train, predict, demo, benchmarks).

A benchmark folder holds ``connectivity/`` (MP3D graphs), ``BBox/`` (objects per viewpoint)
and ``FAO/<split>.json``. ``fao-synth`` is the generated benchmark, ``fao-reverie`` the FAO
protocol on the real houses (both built on first use into the cache).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from soonav.config import FeatureConfig
from soonav.datasets.episode import Episode, FaoItem
from soonav.datasets.fao import fao_episodes, read_fao
from soonav.errors import DataError
from soonav.features import ViewFeatures, make_features
from soonav.paths import connectivity_dir, data_root, objects_dir
from soonav.scenes.mp3d import GraphStore

#: Preferred split order (others follow alphabetically).
SPLIT_ORDER = ("train", "val_seen_instrs", "val_seen_house", "val_unseen_house", "test")
NAMED = ("fao-synth", "fao-reverie", "r2r")


def resolve_benchmark(spec: str, root: str | os.PathLike | None = None, synth_preset: str = "default") -> Path:
    """The folder of a named benchmark (generated or built on first use) or of a benchmark path."""
    if spec == "fao-synth":
        from soonav.synth import ensure_benchmark

        return Path(ensure_benchmark(preset=synth_preset))
    if spec == "fao-reverie":
        from soonav.datasets.build import ensure_fao_reverie

        return Path(ensure_fao_reverie(data_root(root)))
    if spec == "r2r":
        from soonav.datasets.build import ensure_r2r

        return Path(ensure_r2r(data_root(root)))
    path = Path(spec)
    if not (path / "FAO").is_dir():
        raise DataError(f"not a benchmark name ({', '.join(NAMED)}) nor a folder with FAO/<split>.json", file=spec)
    return path


def split_sort_key(name: str) -> tuple[int, str]:
    """Known splits in :data:`SPLIT_ORDER`, then the rest alphabetically."""
    return (SPLIT_ORDER.index(name) if name in SPLIT_ORDER else len(SPLIT_ORDER), name)


@dataclass
class Benchmark:
    """A loaded benchmark: its folder, graph store and FAO items per split."""

    root: Path
    graphs: GraphStore
    splits: dict[str, list[FaoItem]]
    _episodes: dict[str, list[Episode]] = field(default_factory=dict, repr=False)

    def episodes(self, split: str) -> list[Episode]:
        """Every (instruction, start point) episode of a split."""
        if split not in self.splits:
            raise DataError(f"no split '{split}' (have {', '.join(self.splits)})", file=str(self.root / "FAO"))
        if split not in self._episodes:
            self._episodes[split] = fao_episodes(self.splits[split])
        return self._episodes[split]

    def scans(self, split: str) -> list[str]:
        """Scans a split uses (sorted)."""
        return sorted({it.scan for it in self.splits.get(split, [])})

    @property
    def eval_splits(self) -> list[str]:
        """Every split but train that has ground truth (targets)."""
        return [s for s in self.splits if s != "train" and any(it.targets for it in self.splits[s])]


def load_benchmark(spec: str, root: str | os.PathLike | None = None) -> Benchmark:
    """Resolve and read a benchmark (every ``FAO/*.json`` is a split)."""
    folder = resolve_benchmark(spec, root)
    files = sorted((folder / "FAO").glob("*.json"), key=lambda p: split_sort_key(p.stem))
    if not files:
        raise DataError("no FAO/<split>.json files", file=str(folder / "FAO"))
    splits = {f.stem: read_fao(f) for f in files}
    return Benchmark(folder, GraphStore(connectivity_dir(folder)), splits)


def benchmark_features(bench: Benchmark, config: FeatureConfig) -> ViewFeatures:
    """The view features of a run: object semantics with a vocabulary from the train scans by default."""
    if config.kind == "objects":
        path = Path(config.path) if config.path else objects_dir(bench.root)
        train = bench.scans("train") or None
        return make_features("objects", path, train_scans=train)
    return make_features(config.kind, config.path or None)


def annotation_graphs(annotations: str | os.PathLike, connectivity: str | None, root: str | None) -> GraphStore:
    """Graphs for an annotation file: an explicit folder, the benchmark's own, or the real MP3D ones."""
    from soonav.evaluation.evaluate import default_connectivity

    folder = Path(connectivity) if connectivity else default_connectivity(annotations, data_root(root))
    return GraphStore(folder)
