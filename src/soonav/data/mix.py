"""A benchmark whose train split adds other benchmarks' train houses (``soonav data mix``).

The primary benchmark (fao-reverie, say) keeps every split as it is: the same FAO files, houses, object layers,
rooms and object vocabulary, so its validation and test episodes show an agent exactly what they show on the
primary itself. Its ``train`` split gains the train items of the extra benchmarks (generated houses, say), whose
houses come with their graphs, per-viewpoint objects, object layers and rooms; their held-out splits are left
out. The result is an ordinary benchmark folder in the MP3D/FAO formats (``connectivity/``, ``BBox/``,
``objects/``, ``rooms/``, ``FAO/<split>.json``, ``benchmark.json``), read by every command as ``--data FOLDER``.

The object vocabulary stays the primary's (its manifest lists the primary's train scans as
``vocabulary_scans``): a detector's view features depend on the category channels, so a vocabulary widened by
the extra houses would change what the primary's validation houses look like.
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Sequence
from pathlib import Path

from soonav.data.benchmark import Benchmark
from soonav.datasets.fao import item_to_json, read_fao
from soonav.datasets.manifest import MANIFEST, read_manifest
from soonav.errors import DataError
from soonav.io import read_json, staged_dir, write_json
from soonav.scenes.mp3d import connectivity_file

#: The builder name and version a mixed benchmark's ``benchmark.json`` records.
BUILDER, VERSION = "mix", "1"


def _copy(source: Path, target: Path) -> None:
    """A copy (not a link: editing the mix's files in place must not change the benchmarks it was made from)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy2(source, target)


def _check_disjoint(parts: Sequence[tuple[Benchmark, list[str]]]) -> None:
    """No house in two parts (an extra's train house that is also one of the primary's would leak)."""
    owner: dict[str, Path] = {}
    for bench, scans in parts:
        for scan in scans:
            if scan in owner:
                raise DataError(
                    f"house '{scan}' is in two benchmarks of the mix ({owner[scan]} and {bench.root})",
                    file=str(bench.split_files["train"]),
                    item=scan,
                    field="scan",
                )
            owner[scan] = bench.root


def _real_root(parts: Sequence[Benchmark]) -> Path | None:
    """The one real-data root behind the parts (region labels, category mapping), if any."""
    roots = {root.resolve() for b in parts if (root := b._real_data()) is not None}
    if len(roots) > 1:
        raise DataError(f"the benchmarks of a mix sit on different real-data roots: {sorted(map(str, roots))}")
    return roots.pop() if roots else None


def _write_house(bench: Benchmark, scan: str, out: Path) -> None:
    """One house's graph, object files, object layer and (when it has one) rooms file into ``out``."""
    _copy(connectivity_file(bench.connectivity, scan), connectivity_file(out / "connectivity", scan))
    for file in bench.object_store.files(scan):  # the folder listed once per benchmark
        _copy(file, out / "BBox" / file.name)
    bench.object_layers.get(scan).write(out / "objects" / f"{scan}.json")  # what the part's features read
    rooms = bench.root / "rooms" / f"{scan}.json"
    if rooms.is_file():
        _copy(rooms, out / "rooms" / f"{scan}.json")


def _train_summary(bench: Benchmark) -> dict:
    """What a part gives the mix's train split: its folder, name, houses, items and episodes."""
    items = bench.items("train")
    return {
        "root": str(bench.root.resolve()),
        "name": bench.name,
        "houses": len(bench.scans("train")),
        "items": len(items),
        "episodes": sum(len(it.paths) for it in items),
    }


def write_mix(primary: Benchmark, extras: Sequence[Benchmark], out: Path) -> dict:
    """Write the mixed benchmark's files into ``out`` (a fresh folder); returns its manifest."""
    if "train" not in primary.split_files:
        raise DataError("the primary benchmark has no train split", file=str(primary.root / "FAO"))
    for extra in extras:
        if "train" not in extra.split_files:
            raise DataError("an extra benchmark has no train split", file=str(extra.root / "FAO"))
    start = time.perf_counter()
    primary_scans = sorted(
        set(primary.graphs.scans()) | {s for split in primary.split_files for s in primary.scans(split)}
    )
    parts = [(primary, primary_scans)] + [(e, e.scans("train")) for e in extras]
    _check_disjoint(parts)
    real = _real_root([primary, *extras])
    (out / "FAO").mkdir(parents=True)
    for bench, scans in parts:
        for scan in scans:
            _write_house(bench, scan, out)
    for split, file in primary.split_files.items():
        if split != "train":
            _copy(file, out / "FAO" / file.name)
    train = list(read_json(primary.split_files["train"]))  # the primary's items as written
    for k, extra in enumerate(extras, start=1):
        items = [
            item_to_json(it) | {"instr_id": f"mix{k}-{it.instr_id}"} for it in read_fao(extra.split_files["train"])
        ]
        train += items
    write_json(out / "FAO" / "train.json", train)
    return {
        "name": f"mix of {primary.name}",
        "data_root": str(real) if real is not None else None,
        "primary": _train_summary(primary),
        "extras": [_train_summary(e) for e in extras],
        "vocabulary_scans": primary.vocabulary_scans(),
        "build_seconds": round(time.perf_counter() - start, 2),
    }


def build_mix(primary: Benchmark, extras: Sequence[Benchmark], out: str | os.PathLike) -> Path:
    """Write the mixed benchmark to ``out``, staged beside it and swapped in whole (a killed build leaves an earlier
    folder as it was); a folder that is not empty and holds no mixed benchmark is refused."""
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        manifest = read_manifest(out) if out.is_dir() else None
        if not manifest or manifest.get("builder") != BUILDER:
            raise DataError("exists and is not a mixed benchmark: refusing to replace it", file=str(out))
    with staged_dir(out) as stage:
        manifest = write_mix(primary, extras, stage)
        manifest.update(builder=BUILDER, builder_version=VERSION)
        write_json(stage / MANIFEST, manifest, indent=1)
    return out


__all__ = ["BUILDER", "VERSION", "build_mix", "write_mix"]
