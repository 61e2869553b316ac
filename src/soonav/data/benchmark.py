"""``Benchmark``: how every command and library user gets data (splits, graphs, features, an env, scores).

A benchmark folder holds ``connectivity/`` (MP3D graphs), ``BBox/`` (objects per viewpoint)
and ``FAO/<split>.json``. ``fao-synth`` is the generated benchmark, ``fao-reverie`` the FAO
protocol on the real houses and ``r2r`` the R2R splits as FAO items (each generated or built
into the cache on first use, rebuilt when its builder's version changes). Annotation files
outside a benchmark folder (the real ``SOON/test.json``) open over the real data root's
graphs and objects (:meth:`Benchmark.for_annotations`).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from soonav.config import FeatureConfig
from soonav.datasets.episode import Episode, FaoItem
from soonav.datasets.fao import fao_episodes, read_fao, validate_items
from soonav.datasets.manifest import read_manifest
from soonav.env import EnvConfig, SoonEnv
from soonav.errors import DataError
from soonav.evaluation.metrics import aggregate, soon_score
from soonav.evaluation.trajectory import Trajectory
from soonav.features import ViewFeatures, make_features
from soonav.features.objects import ObjectVocabularies
from soonav.features.provider import build_vocabularies, object_features
from soonav.paths import connectivity_dir, objects_dir
from soonav.paths import data_root as paths_data_root  # the parameters are named data_root
from soonav.scenes.mp3d import GraphStore
from soonav.scenes.object_layer import ObjectLayerStore
from soonav.scenes.objects import ObjectStore
from soonav.scenes.sightings import Sighting, SightingStore, sightings

#: Preferred split order (others follow alphabetically).
SPLIT_ORDER = ("train", "val_seen_instrs", "val_seen_house", "val_unseen_house", "test")
#: Benchmarks by name (anything else is a folder).
NAMED = ("fao-synth", "fao-reverie", "r2r")
#: The split every run selects its model on (never test).
SELECTION_SPLIT = "val_unseen_house"


def split_sort_key(name: str) -> tuple[int, str]:
    """Known splits in :data:`SPLIT_ORDER`, then the rest alphabetically."""
    return (SPLIT_ORDER.index(name) if name in SPLIT_ORDER else len(SPLIT_ORDER), name)


def resolve_benchmark(
    spec: str | os.PathLike, data_root_: str | os.PathLike | None = None, preset: str = "default", seed: int = 0
) -> Path:
    """The folder of a named benchmark (generated or built on first use) or of a benchmark path."""
    spec = str(spec)
    if spec == "fao-synth":
        from soonav.synth import ensure_benchmark

        return Path(ensure_benchmark(preset=preset, seed=seed))
    if spec == "fao-reverie":
        from soonav.datasets.build import ensure_fao_reverie

        return Path(ensure_fao_reverie(paths_data_root(data_root_), seed=seed))
    if spec == "r2r":
        from soonav.datasets.build import ensure_r2r

        return Path(ensure_r2r(paths_data_root(data_root_)))
    path = Path(spec)
    if not (path / "FAO").is_dir():
        raise DataError(f"not a benchmark name ({', '.join(NAMED)}) nor a folder with FAO/<split>.json", file=spec)
    return path


@dataclass
class Benchmark:
    """A benchmark: its split files, graphs and per-viewpoint objects (items are read on first use)."""

    root: Path
    split_files: dict[str, Path]
    connectivity: Path
    objects: Path
    manifest: dict = field(default_factory=dict)
    name: str = ""
    _items: dict[str, list[FaoItem]] = field(default_factory=dict, repr=False)
    _episodes: dict[str, list[Episode]] = field(default_factory=dict, repr=False)
    _features: dict[tuple[str, str], ViewFeatures] = field(default_factory=dict, repr=False)
    _graphs: GraphStore | None = field(default=None, repr=False)
    _objects: ObjectStore | None = field(default=None, repr=False)
    _layers: ObjectLayerStore | None = field(default=None, repr=False)
    _sightings: dict[float, SightingStore] = field(default_factory=dict, repr=False)

    # --- opening --------------------------------------------------------------------------
    @classmethod
    def open(
        cls,
        spec: str | os.PathLike,
        *,
        data_root: str | os.PathLike | None = None,
        preset: str = "default",
        seed: int = 0,
    ) -> Benchmark:
        """``fao-synth`` (``preset``, ``seed``), ``fao-reverie``, ``r2r`` (real data from ``data_root``,
        else ``$SOONAV_DATA``, else ``../shared/data``) or a benchmark folder."""
        folder = resolve_benchmark(spec, data_root, preset, seed)
        files = sorted((folder / "FAO").glob("*.json"), key=lambda p: split_sort_key(p.stem))
        if not files:
            raise DataError("no FAO/<split>.json files", file=str(folder / "FAO"))
        manifest = read_manifest(folder) or {}
        name = str(spec) if str(spec) in NAMED else str(manifest.get("name", folder.name))
        return cls(folder, {f.stem: f for f in files}, connectivity_dir(folder), objects_dir(folder), manifest, name)

    @classmethod
    def for_annotations(
        cls,
        files: Sequence[str | os.PathLike],
        *,
        connectivity: str | os.PathLike | None = None,
        data_root: str | os.PathLike | None = None,
    ) -> Benchmark:
        """The benchmark annotation files belong to: the folder above ``FAO/`` when it holds ``connectivity/``,
        else the real data root's graphs and objects (or the folder of an explicit ``connectivity``); each
        file is a split named by its stem."""
        if not files:
            raise DataError("no annotation files given")
        paths = [Path(f) for f in files]
        home = paths[0].resolve().parent.parent
        if not (home / "connectivity").is_dir():
            home = paths_data_root(data_root)
        conn = Path(connectivity) if connectivity is not None else connectivity_dir(home)
        if not conn.is_dir():
            raise DataError(
                "connectivity folder not found: no connectivity/ beside the annotation file's FAO/ folder nor real "
                "data here (give --connectivity, --data-root or set SOONAV_DATA)",
                file=str(conn),
            )
        objs = objects_dir(home)
        if not objs.is_dir() and (conn.parent / "BBox").is_dir():
            objs = conn.parent / "BBox"  # a benchmark folder named by its connectivity/
        split_files: dict[str, Path] = {}
        for p in paths:
            key = p.stem if p.stem not in split_files else str(p)
            split_files[key] = p
        return cls(home, split_files, conn, objs, read_manifest(home) or {}, home.name)

    # --- contents -------------------------------------------------------------------------
    @property
    def splits(self) -> dict[str, list[FaoItem]]:
        """Every split's FAO items, by name (read on first access)."""
        return {name: self.items(name) for name in self.split_files}

    def items(self, split: str) -> list[FaoItem]:
        """A split's FAO items."""
        if split not in self.split_files:
            raise DataError(f"no split '{split}' (have {', '.join(self.split_files)})", file=str(self.root / "FAO"))
        if split not in self._items:
            file = self.split_files[split]
            items = read_fao(file)
            validate_items(items, self.graphs, str(file))  # every scan, path and target viewpoint is in the graphs
            self._items[split] = items
        return self._items[split]

    def split_file(self, split: str) -> Path:
        """The annotation file of a split."""
        self.items(split)
        return self.split_files[split]

    @property
    def graphs(self) -> GraphStore:
        """Navigation graphs by scan (all-pairs shortest paths computed per scan on first use)."""
        if self._graphs is None:
            self._graphs = GraphStore(self.connectivity)
        return self._graphs

    @property
    def object_store(self) -> ObjectStore:
        """Per-viewpoint objects by scan."""
        if self._objects is None:
            self._objects = ObjectStore(self.objects)
        return self._objects

    def episodes(self, split: str, groups: int | Iterable[int] | None = None) -> list[Episode]:
        """Every (instruction group, start point) episode of a split; ``groups`` keeps only those group indices."""
        if split not in self._episodes:
            self._episodes[split] = fao_episodes(self.items(split))
        episodes = self._episodes[split]
        if groups is None:
            return episodes
        keep = {groups} if isinstance(groups, int) else set(groups)
        return [ep for ep in episodes if ep.group_index in keep]

    def scans(self, split: str) -> list[str]:
        """Scans a split uses (sorted)."""
        return sorted({it.scan for it in self.items(split)}) if split in self.split_files else []

    def vocabulary_scans(self) -> list[str]:
        """The houses the default object vocabulary is built from: the manifest's ``vocabulary_scans`` where it
        names them (a mixed benchmark keeps its primary's, :mod:`soonav.data.mix`), else the train split's."""
        named = self.manifest.get("vocabulary_scans")
        if named is None:
            return self.scans("train")
        if not isinstance(named, list) or not all(isinstance(s, str) for s in named):
            raise DataError(
                "expected a list of scan names", file=str(self.root / "benchmark.json"), field="vocabulary_scans"
            )
        return list(named)

    @property
    def eval_splits(self) -> list[str]:
        """Every split but train that has ground truth (targets)."""
        return [s for s in self.split_files if s != "train" and any(it.targets for it in self.items(s))]

    def has_ground_truth(self, split: str) -> bool:
        """Whether a split can be scored here (targets and reference paths; the real test file has neither)."""
        items = self.items(split)
        return bool(items) and all(it.targets for it in items)

    # --- what agents see and do -----------------------------------------------------------
    def features(self, config: FeatureConfig | None = None, vocab: ObjectVocabularies | None = None) -> ViewFeatures:
        """View features: object semantics with a vocabulary from the train scans by default (``vocab``: a run's
        own), seen through sightings, a detector and rooms as ``config`` says (cached per config)."""
        config = config or FeatureConfig()
        key = (config.kind, config.path, config.sightings, config.sight_range, config.detector, config.detector_seed)
        key += (config.rooms, id(vocab))
        if key not in self._features:
            if config.kind == "objects":
                store = ObjectStore(config.path) if config.path else self.object_store
                vocab = vocab or build_vocabularies(store, self.vocabulary_scans() or None)
                real = self._real_data()
                self._features[key] = object_features(
                    store,
                    self.graphs,
                    vocab,
                    sightings=config.sightings,
                    layer_folder=self.root / "objects",
                    sight_range=config.sight_range,
                    detector=config.detector,
                    detector_seed=config.detector_seed,
                    rooms=config.rooms,
                    rooms_folder=self.root / "rooms",
                    regions=real / "mp3d" / "regions" if real else None,
                    mapping_file=real / "mp3d" / "metadata" / "category_mapping.tsv" if real else None,
                )
            else:
                self._features[key] = make_features(config.kind, config.path or None)
        return self._features[key]

    def _real_data(self) -> Path | None:
        """The real-data root behind this benchmark (built benchmarks name it; annotation files sit on it)."""
        for candidate in (self.manifest.get("data_root"), self.root):
            if candidate and (Path(candidate) / "mp3d" / "regions").is_dir():
                return Path(candidate)
        return None

    @property
    def object_layers(self) -> ObjectLayerStore:
        """Every object's 3-D centre and size by scan (``objects/<scan>.json``, else triangulated and cached)."""
        if self._layers is None:
            self._layers = ObjectLayerStore(self.object_store, self.graphs, self.root / "objects")
        return self._layers

    def env(self, features: ViewFeatures | None = None, **env_options: object) -> SoonEnv:
        """A batched :class:`SoonEnv` over this benchmark's graphs (``env_options`` are EnvConfig fields)."""
        return SoonEnv(self.graphs, features or self.features(), EnvConfig(**env_options))  # type: ignore[arg-type]

    def score(self, split: str, trajectories: Sequence[Trajectory]) -> dict[str, float]:
        """The official metrics of these trajectories on a split (TL, NE, OE in metres; OSR, SR, SPL, SFPL,
        det_SR as fractions; ``count`` episodes). Every trajectory given is scored once; an evaluation subset
        is allowed (use ``soonav eval`` / :func:`soonav.evaluation.evaluate.evaluate_files` to count the
        episodes a submission leaves out)."""
        by_id = {it.instr_id: it for it in self.items(split)}
        scores = []
        for t in trajectories:
            item = by_id.get(t.item_id)
            if item is None:
                raise DataError(f"trajectory of item {t.item_id!r} is not in split '{split}'", field="instr_id")
            scores.append(soon_score(self.graphs.get(item.scan), item, t))
        return aggregate(scores)

    def sightings(self, scan: str, obj_id: str, sight_range: float | None = None) -> dict[str, Sighting]:
        """Where an object is seen from: viewpoint -> its views, boxes and distance (line of sight within
        ``sight_range`` metres, ``features.sight_range`` by default; boxes projected from the object layer)."""
        sight_range = FeatureConfig().sight_range if sight_range is None else float(sight_range)
        store = self._sightings.get(sight_range)
        if store is None:
            store = self._sightings[sight_range] = SightingStore(self.object_layers, self.graphs, sight_range)
        return store.of(scan, str(obj_id))

    def annotated_sightings(self, scan: str, obj_id: str) -> dict[str, Sighting]:
        """The object as the annotation files alone show it (its target viewpoints), for comparison."""
        return sightings(self.object_store.get(scan), self.graphs.get(scan), str(obj_id))


__all__ = ["NAMED", "SELECTION_SPLIT", "SPLIT_ORDER", "Benchmark", "resolve_benchmark", "split_sort_key"]
