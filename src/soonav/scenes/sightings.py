"""Sightings: from which viewpoints an object is seen, in which of their 36 views, with which boxes.

With an object layer, an object is seen from every viewpoint that has line of sight to it
within ``sight_range`` metres of its centre, its 3-D box projected into that viewpoint's views
(SPEC geometry), so far objects get small boxes. Line of sight: the layer's ``seen_from``
(generated houses: same room, or through a door, in the 2-D plan), else the connectivity
``visible`` flags to any viewpoint that annotates the object (those are within ~3 m of it).
The targets never come from here: they stay the annotated viewpoints and boxes.
"""

from __future__ import annotations

import os
from collections import OrderedDict, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from soonav.io import read_json
from soonav.scenes.graph import NavGraph
from soonav.scenes.mp3d import GraphStore, connectivity_file
from soonav.scenes.object_layer import ObjectLayer, ObjectLayerStore, PlacedObject
from soonav.scenes.objects import Box, ObjectIndex
from soonav.scenes.projection import box_corners, project_boxes

#: Default sight range (metres); see ``features.sight_range`` in the run config.
SIGHT_RANGE = 8.0


@dataclass(frozen=True)
class Sighting:
    """One object as one viewpoint sees it.

    ``views`` are view indices (0-35), ``boxes`` the ``[x, y, w, h]`` pixel box in each;
    ``distance`` is metres from the viewpoint to the object's centre when the scan's object
    layer places it in 3-D, else None (per-viewpoint annotations carry no depth).
    """

    viewpoint: str
    views: tuple[int, ...]
    boxes: tuple[Box, ...]
    distance: float | None = None


def sightings(objects: ObjectIndex, graph: NavGraph, obj_id: str) -> dict[str, Sighting]:
    """Viewpoint -> :class:`Sighting` of ``obj_id`` for every viewpoint of the graph whose objects list it
    (the annotations alone: no layer, no line of sight beyond them)."""
    out = {}
    for vp in objects.viewpoints_of(obj_id):
        if vp not in graph.index:
            continue  # an object file for a viewpoint the graph excludes
        view = objects.objects_at(vp)[obj_id]
        out[vp] = Sighting(vp, view.views, view.boxes)
    return out


def visible_flags(path: str | os.PathLike, graph: NavGraph) -> np.ndarray:
    """The connectivity file's ``visible`` flags over the graph's (included) viewpoints, ``[N, N]`` bool and
    symmetric; a file without well-formed flags gives each viewpoint only itself."""
    items = read_json(path)
    n = len(items)
    rows = [it.get("visible") if isinstance(it, dict) else None for it in items]
    ids = {it.get("image_id"): k for k, it in enumerate(items) if isinstance(it, dict)}
    keep = np.array([ids[vp] for vp in graph.viewpoints], dtype=np.int64)
    if all(isinstance(r, list) and len(r) == n for r in rows):
        full = np.array(rows, dtype=bool)[np.ix_(keep, keep)]
    else:
        full = np.zeros((len(keep), len(keep)), dtype=bool)
    return full | full.T | np.eye(len(keep), dtype=bool)


def line_of_sight(obj: PlacedObject, annotated: list[int], graph: NavGraph, visible: np.ndarray) -> np.ndarray:
    """Graph indices of the viewpoints with line of sight to ``obj``."""
    if obj.seen_from is not None:
        return np.array(sorted(graph.index[v] for v in obj.seen_from if v in graph.index), dtype=np.int64)
    if not annotated:
        return np.zeros(0, dtype=np.int64)
    return np.flatnonzero(visible[:, annotated].any(axis=1))


@dataclass
class ScanSightings:
    """Every object's sightings in one scan, by object and by viewpoint."""

    scan: str
    by_object: dict[str, dict[str, Sighting]]
    objects: dict[str, PlacedObject]
    by_viewpoint: dict[str, list[tuple[str, Sighting]]] = field(init=False)

    def __post_init__(self) -> None:
        by_vp: dict[str, list[tuple[str, Sighting]]] = defaultdict(list)
        for obj_id in sorted(self.by_object):
            for vp, s in self.by_object[obj_id].items():
                by_vp[vp].append((obj_id, s))
        self.by_viewpoint = dict(by_vp)

    def at(self, viewpoint: str) -> list[tuple[str, Sighting]]:
        """(object id, sighting) of every object seen from a viewpoint."""
        return self.by_viewpoint.get(viewpoint, [])


def scan_sightings(
    layer: ObjectLayer, index: ObjectIndex, graph: NavGraph, visible: np.ndarray, sight_range: float = SIGHT_RANGE
) -> ScanSightings:
    """Project every placed object into the views of each viewpoint that sees it within ``sight_range``."""
    pairs: list[tuple[str, int, float]] = []
    for obj_id, obj in layer.objects.items():
        annotated = [graph.index[v] for v in index.viewpoints_of(obj_id) if v in graph.index]
        cand = line_of_sight(obj, annotated, graph, visible)
        if len(cand) == 0:
            continue
        dist = np.linalg.norm(graph.positions[cand] - np.asarray(obj.center), axis=1)
        for k, d in zip(cand[dist <= sight_range], dist[dist <= sight_range]):
            pairs.append((obj_id, int(k), float(d)))
    by_object: dict[str, dict[str, Sighting]] = defaultdict(dict)
    if pairs:
        corners = np.stack([box_corners(layer.objects[o].center, layer.objects[o].half) for o, _, _ in pairs])
        cameras = graph.positions[[k for _, k, _ in pairs]]
        for (obj_id, k, d), (views, boxes) in zip(pairs, project_boxes(cameras, corners)):
            if views:
                vp = graph.viewpoints[k]
                by_object[obj_id][vp] = Sighting(vp, views, tuple(tuple(map(float, b)) for b in boxes), d)  # type: ignore[misc]
    return ScanSightings(layer.scan, dict(by_object), layer.objects)


class SightingStore:
    """Sightings per scan from an object layer, computed on first use; the ``keep`` scans used last are kept
    (None: every one). The environment reads a scan's features once and keeps them: holding every training
    house's sightings besides (80 MB for fao-reverie's 60) bought nothing."""

    def __init__(
        self, layers: ObjectLayerStore, graphs: GraphStore, sight_range: float = SIGHT_RANGE, keep: int | None = 8
    ):
        self.layers, self.graphs, self.sight_range = layers, graphs, float(sight_range)
        self.keep = keep
        self._scans: OrderedDict[str, ScanSightings] = OrderedDict()

    def get(self, scan: str) -> ScanSightings:
        """The scan's sightings."""
        hit = self._scans.get(scan)
        if hit is not None:
            self._scans.move_to_end(scan)
            return hit
        graph = self.graphs.get(scan)
        visible = visible_flags(connectivity_file(Path(self.graphs.root), scan), graph)
        index = self.layers.objects.get(scan)
        hit = self._scans[scan] = scan_sightings(self.layers.get(scan), index, graph, visible, self.sight_range)
        while self.keep is not None and len(self._scans) > max(self.keep, 1):
            self._scans.popitem(last=False)
        return hit

    __getitem__ = get

    def of(self, scan: str, obj_id: str) -> dict[str, Sighting]:
        """Viewpoint -> sighting of one object."""
        return self.get(scan).by_object.get(str(obj_id), {})
