"""R2R and REVERIE JSON: ``scan, path, heading, instructions[, objId]``; one episode per instruction."""

from __future__ import annotations

import os
from collections.abc import Callable

from soonav.datasets.episode import Episode, Target
from soonav.errors import DataError
from soonav.io import read_json

#: Maps (scan, objId) to the object's targets (every viewpoint it is annotated from).
TargetLookup = Callable[[str, str], tuple[Target, ...]]


def read_r2r(path: str | os.PathLike, kind: str | None = None, targets: TargetLookup | None = None) -> list[Episode]:
    """Read an R2R or REVERIE file into episodes (``<path_id>_<j>`` / ``<id>_<j>`` per instruction).

    REVERIE items carry ``objId``; with ``targets`` given, their targets are every viewpoint
    the object is annotated from, else the path's end.
    """
    data = read_json(path)
    file = str(path)
    if not isinstance(data, list):
        raise DataError("expected a JSON list of items", file=file)
    episodes = []
    for k, raw in enumerate(data):
        if not isinstance(raw, dict):
            raise DataError("expected an object", file=file, item=k)
        item_id = raw.get("id", raw.get("path_id", k))
        for field in ("scan", "path", "instructions"):
            if field not in raw:
                raise DataError("missing", file=file, item=item_id, field=field)
        path = raw["path"]
        if not isinstance(path, list) or not path:
            raise DataError("expected a non-empty list of viewpoints", file=file, item=item_id, field="path")
        item_kind = kind or ("reverie" if "objId" in raw or "id" in raw else "r2r")
        obj_id = str(raw["objId"]) if "objId" in raw else ""
        if obj_id and targets is not None:
            tgts = targets(raw["scan"], obj_id)
        else:
            tgts = (Target(viewpoint=path[-1], obj_id=obj_id),)
        for j, text in enumerate(raw["instructions"]):
            episodes.append(
                Episode(
                    episode_id=f"{item_id}_{j}",
                    item_id=item_id,
                    scan=str(raw["scan"]),
                    path=tuple(path),
                    instruction=str(text),
                    targets=tgts,
                    heading=float(raw.get("heading", 0.0)),
                    kind=item_kind,
                    group_index=j,
                )
            )
    return episodes
