"""The R2R/SOON image-feature TSV: ``scanId, viewpointId, image_w, image_h, vfov, features``.

``features`` is base64 of float32 ``[36, dim]`` (ResNet-152: dim 2048). The file is indexed
once (byte offset per ``<scan>_<viewpoint>``) and rows are decoded on demand and cached.
"""

from __future__ import annotations

import base64
import binascii
import os
from pathlib import Path

import numpy as np

from soonav.errors import DataError
from soonav.features.base import CachedFeatures, feature_key
from soonav.io import atomic_path
from soonav.scenes.geometry import NUM_VIEWS

TSV_FIELDS = ("scanId", "viewpointId", "image_w", "image_h", "vfov", "features")


class TsvFeatures(CachedFeatures):
    """Features from a TSV file in the R2R layout."""

    def __init__(self, path: str | os.PathLike, dim: int = 2048, cache: bool = True):
        super().__init__(cache)
        self.path = Path(path)
        self.source = str(self.path)
        self.dim = int(dim)
        if not self.path.is_file():
            raise DataError("feature TSV not found", file=self.source)
        self._offsets: dict[str, int] | None = None

    def _index(self) -> dict[str, int]:
        if self._offsets is None:
            offsets: dict[str, int] = {}
            with self.path.open("rb") as fh:
                pos = 0
                for line_no, line in enumerate(fh, 1):
                    parts = line.split(b"\t", 2)
                    if len(parts) < 3:
                        if line.strip():
                            raise DataError(
                                f"expected {len(TSV_FIELDS)} tab-separated fields",
                                file=self.source,
                                item=f"line {line_no}",
                            )
                    elif parts[0] != b"scanId":  # a header row is allowed
                        offsets[feature_key(parts[0].decode(), parts[1].decode())] = pos
                    pos += len(line)
            self._offsets = offsets
        return self._offsets

    def keys(self) -> list[str]:
        """Every ``<scan>_<viewpoint>`` in the file."""
        return list(self._index())

    def _load(self, scan: str, viewpoint: str) -> np.ndarray:
        key = feature_key(scan, viewpoint)
        pos = self._index().get(key)
        if pos is None:
            raise DataError("no features for this viewpoint", file=self.source, item=key)
        with self.path.open("rb") as fh:
            fh.seek(pos)
            fields = fh.readline().rstrip(b"\r\n").split(b"\t")
        if len(fields) != len(TSV_FIELDS):
            raise DataError(f"expected {len(TSV_FIELDS)} fields, got {len(fields)}", file=self.source, item=key)
        try:
            raw = base64.b64decode(fields[5], validate=True)
        except (binascii.Error, ValueError):
            raise DataError("features are not valid base64", file=self.source, item=key, field="features") from None
        if len(raw) != NUM_VIEWS * self.dim * 4:
            raise DataError(
                f"expected {NUM_VIEWS}x{self.dim} float32 ({NUM_VIEWS * self.dim * 4} bytes), got {len(raw)} bytes",
                file=self.source,
                item=key,
                field="features",
            )
        return np.frombuffer(raw, dtype=np.float32).reshape(NUM_VIEWS, self.dim).copy()


def write_tsv(
    path: str | os.PathLike,
    rows: dict[tuple[str, str], np.ndarray],
    image_w: int = 640,
    image_h: int = 480,
    vfov: int = 60,
) -> None:
    """Write ``{(scan, viewpoint): [36, dim]}`` atomically in the TSV layout (no header row)."""
    with atomic_path(path) as tmp, tmp.open("w", encoding="ascii") as fh:
        for (scan, vp), array in rows.items():
            data = base64.b64encode(np.ascontiguousarray(array, dtype=np.float32).tobytes()).decode("ascii")
            fh.write(f"{scan}\t{vp}\t{image_w}\t{image_h}\t{vfov}\t{data}\n")
