"""The official FAO/SOON annotation JSON, and DUET's per-start jsonl layout.

An FAO item holds one object description: ``path`` (one ground-truth path per start
point), ``instructions`` (groups of 5 parts: attributes, relations, region, nearby region,
full; the test file has a single flat group) and ``bboxes`` (one per target viewpoint,
with the object's polygon in panorama angles).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

from soonav.datasets.episode import PARTS, Episode, FaoItem, Target
from soonav.errors import DataError
from soonav.io import read_json, write_json

CORNERS = ("left_top", "right_top", "right_bottom", "left_bottom")
DUET_KEYS = {
    "attributes": "attr",
    "relations": "relation",
    "region": "region",
    "nearby_region": "nb_region",
    "full": "full",
}


def _angle(value: object, file: str, item: object, field: str) -> tuple[float, float]:
    try:
        heading, elevation = float(value["heading"]), float(value["elevation"])  # type: ignore[index]
    except (TypeError, KeyError, ValueError):
        raise DataError("expected {heading, elevation} numbers", file=file, item=item, field=field) from None
    if not (math.isfinite(heading) and math.isfinite(elevation)):
        raise DataError("non-finite angle", file=file, item=item, field=field)
    return heading, elevation


def parse_bbox(box: dict, file: str = "<memory>", item: object = None) -> Target:
    """One FAO ``bboxes`` entry as a Target (angles in radians)."""
    if not isinstance(box, dict) or "image_id" not in box:
        raise DataError("bbox needs an image_id", file=file, item=item, field="bboxes")
    target = box.get("target") or {}
    center = polygon = None
    if target:
        center = _angle(target.get("center"), file, item, "bboxes.target.center")
        polygon = tuple(_angle(target.get(c), file, item, f"bboxes.target.{c}") for c in CORNERS)
    return Target(
        viewpoint=str(box["image_id"]),
        obj_name=str(box.get("obj_name", "")),
        obj_id=str(box.get("obj_id", "")),
        center=center,
        polygon=polygon,  # type: ignore[arg-type]
    )


def _instruction_groups(raw: object, file: str, item: object) -> tuple[tuple[str, ...], ...]:
    if isinstance(raw, list) and len(raw) == 5 and all(isinstance(s, str) for s in raw):
        return (tuple(raw),)
    if isinstance(raw, list) and raw and all(isinstance(g, list) and len(g) == 5 for g in raw):
        return tuple(tuple(str(s) for s in g) for g in raw)
    if isinstance(raw, dict):
        return (tuple(str(raw.get(DUET_KEYS[p], "")) for p in PARTS),)
    raise DataError("expected 5 strings or a list of groups of 5 strings", file=file, item=item, field="instructions")


def parse_fao_item(raw: dict, index: int, file: str = "<memory>") -> FaoItem:
    """Parse one item of an FAO JSON list (``index`` names it in errors and as a fallback id)."""
    if not isinstance(raw, dict):
        raise DataError("expected an object", file=file, item=index)
    item = raw.get("instr_id", index)
    paths = raw.get("path")
    if not isinstance(paths, list) or not paths or not all(isinstance(p, list) and p for p in paths):
        raise DataError("expected a non-empty list of non-empty paths", file=file, item=item, field="path")
    bboxes = raw.get("bboxes") or []
    targets = tuple(parse_bbox(b, file, item) for b in bboxes)
    scan = raw.get("scan") or (bboxes[0].get("scan") if bboxes else None)
    if not scan:
        raise DataError("no scan (and no bboxes[0].scan)", file=file, item=item, field="scan")
    extra = {k: v for k, v in raw.items() if k not in ("instr_id", "scan", "path", "instructions", "bboxes")}
    return FaoItem(
        instr_id=item,
        scan=str(scan),
        paths=tuple(tuple(str(v) for v in p) for p in paths),
        instructions=_instruction_groups(raw.get("instructions"), file, item),
        targets=targets,
        extra=extra,
    )


def read_fao(path: str | os.PathLike) -> list[FaoItem]:
    """Read an official FAO/SOON annotation file (train, val or test layout)."""
    data = read_json(path)
    if not isinstance(data, list):
        raise DataError("expected a JSON list of items", file=str(path))
    items = [parse_fao_item(raw, k, str(path)) for k, raw in enumerate(data)]
    seen: set = set()
    for it in items:
        if it.instr_id in seen:
            raise DataError("duplicate instr_id", file=str(path), item=it.instr_id, field="instr_id")
        seen.add(it.instr_id)
    return items


def bbox_to_json(scan: str, target: Target) -> dict:
    """A Target as an FAO ``bboxes`` entry."""
    out: dict = {"scan": scan, "image_id": target.viewpoint, "obj_name": target.obj_name}
    if target.obj_id:
        out["obj_id"] = target.obj_id
    if target.center is not None and target.polygon is not None:
        out["target"] = {"center": {"heading": target.center[0], "elevation": target.center[1]}}
        for name, (h, e) in zip(CORNERS, target.polygon, strict=True):
            out["target"][name] = {"heading": h, "elevation": e}
    return out


def item_to_json(item: FaoItem, flat_instructions: bool = False) -> dict:
    """An FaoItem in the official JSON layout (``flat_instructions``: the test file's single group)."""
    groups = [list(g) for g in item.instructions]
    out: dict = {
        "bboxes": [bbox_to_json(item.scan, t) for t in item.targets],
        "instructions": groups[0] if flat_instructions and len(groups) == 1 else groups,
        "path": [list(p) for p in item.paths],
        "scan": item.scan,
        "instr_id": item.instr_id,
    }
    out.update(item.extra)
    return out


def write_fao(items: Iterable[FaoItem], path: str | os.PathLike, flat_instructions: bool = False) -> None:
    """Write FAO items atomically as an official annotation file."""
    write_json(path, [item_to_json(it, flat_instructions) for it in items])


def item_episodes(item: FaoItem) -> list[Episode]:
    """One episode per (instruction group, start point) of an item."""
    episodes = []
    multi = len(item.instructions) > 1
    for g, parts in enumerate(item.instructions):
        for k, path in enumerate(item.paths):
            episodes.append(
                Episode(
                    episode_id=f"{item.instr_id}_{g}_{k}" if multi else f"{item.instr_id}_{k}",
                    item_id=item.instr_id,
                    scan=item.scan,
                    path=path,
                    instruction=parts[PARTS.index("full")],
                    targets=item.targets,
                    parts=parts,
                    heading=float(item.extra.get("heading", 0.0)),
                    kind="soon",
                    start_index=k,
                    group_index=g,
                )
            )
    return episodes


def fao_episodes(items: Sequence[FaoItem]) -> list[Episode]:
    """Every episode of a list of items."""
    return [ep for it in items for ep in item_episodes(it)]


def load_fao_episodes(path: str | os.PathLike) -> list[Episode]:
    """Read an FAO file (or a DUET ``.jsonl``) straight into episodes."""
    if str(path).endswith(".jsonl"):
        return read_duet_jsonl(path)
    return fao_episodes(read_fao(path))


def read_duet_jsonl(path: str | os.PathLike) -> list[Episode]:
    """Read DUET's ``bert_enc/<split>_enc.jsonl``: one start point per line, ``path_id`` "<instr_id>-<k>"."""
    path = Path(path)
    if not path.exists():
        raise DataError("file not found", file=str(path))
    episodes = []
    with path.open(encoding="utf-8") as fh:
        for line_no, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                raw = json.loads(line)
            except ValueError as exc:
                raise DataError(f"malformed JSON ({exc})", file=str(path), item=f"line {line_no}") from None
            path_id = str(raw.get("path_id", raw.get("instr_id", line_no)))
            instr_id, _, k = path_id.rpartition("-")
            if not instr_id:
                instr_id, k = path_id, "0"
            raw = dict(raw)
            instructions = raw.get("instructions", raw.get("instruction"))
            if isinstance(instructions, list) and instructions and isinstance(instructions[0], dict):
                instructions = instructions[0]
            raw["instructions"] = instructions
            raw["path"] = [raw.get("path")] if raw.get("path") and isinstance(raw["path"][0], str) else raw.get("path")
            item = parse_fao_item({**raw, "instr_id": _as_id(instr_id)}, line_no, str(path))
            parts = item.instructions[0]
            episodes.append(
                Episode(
                    episode_id=f"{instr_id}_{k}",
                    item_id=_as_id(instr_id),
                    scan=item.scan,
                    path=item.paths[0],
                    instruction=parts[-1],
                    targets=item.targets,
                    parts=parts,
                    kind="soon",
                    start_index=int(k) if k.isdigit() else 0,
                )
            )
    return episodes


def _as_id(text: str) -> int | str:
    return int(text) if text.lstrip("-").isdigit() else text
