"""Objects per viewpoint in the REVERIE ``BBox/<scan>_<viewpoint>.json`` layout.

Each file is ``{viewpoint: {objId: {name, visible_pos: [view indices], bbox2d: [[x, y, w, h]
per visible view]}}}`` (640x480 views, 60 degree VFOV); generated houses add an
``attributes`` dict per object. Objects with empty ``visible_pos``/``bbox2d`` are skipped.
"""

from __future__ import annotations

import math
import os
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from soonav.checks import text
from soonav.errors import DataError
from soonav.io import read_json
from soonav.scenes.geometry import NUM_VIEWS, bbox_to_polar
from soonav.scenes.target import Target

Box = tuple[float, float, float, float]


@dataclass(frozen=True)
class ObjectView:
    """One object as seen from one viewpoint: the views it is in and its box in each."""

    obj_id: str
    name: str
    views: tuple[int, ...]
    boxes: tuple[Box, ...]
    attributes: dict = field(default_factory=dict, compare=False, hash=False)

    def largest(self) -> tuple[int, Box]:
        """The view and box with the largest area."""
        k = max(range(len(self.boxes)), key=lambda i: self.boxes[i][2] * self.boxes[i][3])
        return self.views[k], self.boxes[k]

    def target(self, viewpoint: str) -> Target:
        """The object's polygon and centre at this viewpoint, from its largest box."""
        view, box = self.largest()
        polar = bbox_to_polar(view, box)
        corners = tuple(polar[c] for c in ("left_top", "right_top", "right_bottom", "left_bottom"))
        return Target(viewpoint, self.name, self.obj_id, polar["center"], corners)  # type: ignore[arg-type]


_INF = math.inf
_NUMBER = frozenset((int, float))


def _views(value: object, file: str, where: str) -> tuple[int, ...]:
    if type(value) is not list or not all(type(v) is int for v in value):
        raise DataError("expected a list of view indices (integers)", file=file, item=where, field="visible_pos")
    if not all(0 <= v < NUM_VIEWS for v in value):
        raise DataError("view index outside 0..35", file=file, item=where, field="visible_pos")
    return tuple(value)


def _box(b: object) -> Box | None:
    """``[x, y, w, h]`` as floats, None unless 4 finite numbers with x, y >= 0 and w, h > 0."""
    if type(b) is not list or len(b) != 4:
        return None
    x, y, w, h = b
    if not (type(x) in _NUMBER and type(y) in _NUMBER and type(w) in _NUMBER and type(h) in _NUMBER):
        return None
    if not (0 <= x < _INF and 0 <= y < _INF and 0 < w < _INF and 0 < h < _INF):  # NaN fails every comparison
        return None
    return float(x), float(y), float(w), float(h)


def _boxes(value: object, file: str, where: str) -> tuple[Box, ...]:
    if type(value) is not list:
        raise DataError("expected a list of [x, y, w, h] boxes", file=file, item=where, field="bbox2d")
    boxes = tuple(map(_box, value))
    if None in boxes:
        bad = value[boxes.index(None)]
        raise DataError(
            f"expected [x, y, w, h] numbers with x, y >= 0 and w, h > 0 pixels, not {bad!r}",
            file=file,
            item=where,
            field="bbox2d",
        )
    return boxes  # type: ignore[return-value]


def _or_empty(value: object) -> object:
    return [] if value is None else value


def _attributes(value: object, file: str, where: str) -> dict[str, str]:
    if value is None:
        return {}
    if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
        raise DataError("expected {attribute: value} strings", file=file, item=where, field="attributes")
    return dict(value)


def parse_object_file(data: object, file: str) -> dict[str, dict[str, ObjectView]]:
    """Parse one object file into ``{viewpoint: {obj_id: ObjectView}}``."""
    if not isinstance(data, dict):
        raise DataError("expected {viewpoint: {objId: ...}}", file=file)
    out: dict[str, dict[str, ObjectView]] = {}
    for vp, objects in data.items():
        if not isinstance(objects, dict):
            raise DataError("expected {objId: object}", file=file, item=vp)
        parsed = {}
        for obj_id, obj in objects.items():
            where = f"{vp}/{obj_id}"
            if not isinstance(obj, dict):
                raise DataError("expected an object record", file=file, item=where)
            name = text(obj.get("name", ""), file, where, "name")
            views = _views(_or_empty(obj.get("visible_pos")), file, where)
            boxes = _boxes(_or_empty(obj.get("bbox2d")), file, where)
            attributes = _attributes(obj.get("attributes"), file, where)
            if not views or not boxes:
                continue  # annotated but not visible: skip, as the SPEC says
            if len(views) != len(boxes):
                raise DataError(f"{len(views)} views but {len(boxes)} boxes", file=file, item=where, field="bbox2d")
            parsed[str(obj_id)] = ObjectView(str(obj_id), name, views, boxes, attributes)
        out[str(vp)] = parsed
    return out


@dataclass
class ObjectIndex:
    """The objects of one scan: what each viewpoint sees, and where each object is seen from."""

    scan: str
    by_viewpoint: dict[str, dict[str, ObjectView]]
    by_object: dict[str, list[str]] = field(init=False)

    def __post_init__(self) -> None:
        by_object: dict[str, list[str]] = defaultdict(list)
        for vp in sorted(self.by_viewpoint):
            for obj_id in self.by_viewpoint[vp]:
                by_object[obj_id].append(vp)
        self.by_object = dict(by_object)

    def objects_at(self, viewpoint: str) -> dict[str, ObjectView]:
        """Objects visible from a viewpoint (empty when it has no file)."""
        return self.by_viewpoint.get(viewpoint, {})

    def viewpoints_of(self, obj_id: str) -> list[str]:
        """Every viewpoint the object is annotated from (sorted)."""
        return self.by_object.get(str(obj_id), [])

    def targets(self, obj_id: str) -> tuple[Target, ...]:
        """The object's target at each viewpoint that sees it."""
        obj_id = str(obj_id)
        return tuple(self.by_viewpoint[vp][obj_id].target(vp) for vp in self.viewpoints_of(obj_id))


class ObjectStore:
    """Lazily reads and caches the ObjectIndex of each scan from a ``BBox/`` folder."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        if not self.root.is_dir():
            raise DataError("object folder (BBox/) not found", file=str(self.root))
        self._files: dict[str, list[Path]] | None = None
        self._cache: dict[str, ObjectIndex] = {}

    def _listing(self) -> dict[str, list[Path]]:
        if self._files is None:
            files: dict[str, list[Path]] = defaultdict(list)
            for entry in os.scandir(self.root):
                if entry.name.endswith(".json"):
                    scan, _, _vp = entry.name[:-5].rpartition("_")
                    files[scan].append(Path(entry.path))
            self._files = dict(files)
        return self._files

    def scans(self) -> list[str]:
        """Scans that have object files."""
        return sorted(self._listing())

    def files(self, scan: str) -> list[Path]:
        """A scan's object files (``<scan>_<viewpoint>.json``; none when it has no objects)."""
        return list(self._listing().get(scan, []))

    def get(self, scan: str) -> ObjectIndex:
        """The scan's objects (an empty index when it has no files)."""
        index = self._cache.get(scan)
        if index is None:
            by_vp: dict[str, dict[str, ObjectView]] = {}
            for path in sorted(self._listing().get(scan, [])):
                by_vp.update(parse_object_file(read_json(path), str(path)))
            index = self._cache[scan] = ObjectIndex(scan, by_vp)
        return index

    __getitem__ = get

    def targets(self, scan: str, obj_id: str) -> tuple[Target, ...]:
        """Targets of an object (a ``TargetLookup`` for the REVERIE reader)."""
        return self.get(scan).targets(obj_id)
