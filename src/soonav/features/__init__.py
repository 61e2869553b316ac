"""View features: one interface ``features(scan, viewpoint) -> float32 [36, dim]``, several providers."""

from __future__ import annotations

import os
from collections.abc import Sequence

from soonav.errors import DataError
from soonav.features.base import CachedFeatures, ViewFeatures, ZeroFeatures, check_view_array, scan_array

__all__ = ["CachedFeatures", "ViewFeatures", "ZeroFeatures", "check_view_array", "make_features", "scan_array"]

FEATURE_KINDS = ("objects", "tsv", "hdf5", "zero")


def make_features(
    kind: str,
    path: str | os.PathLike | None = None,
    *,
    train_scans: Sequence[str] | None = None,
    mapping: str | os.PathLike | None = None,
    min_count: int = 5,
    dim: int | None = None,
) -> ViewFeatures:
    """Build a provider by name.

    ``objects``: ``path`` is a ``BBox/`` folder, vocabularies from ``train_scans`` (every scan
    of the folder when None), ``mapping`` an optional ``category_mapping.tsv`` (to mpcat40);
    ``tsv``/``hdf5``: ``path`` is the feature file (``dim`` 2048 for TSV by default);
    ``zero``: ``dim`` zeros.
    """
    if kind == "zero":
        return ZeroFeatures(dim or 1)
    if path is None:
        raise DataError(f"feature kind '{kind}' needs a path", field="features")
    if kind == "objects":
        from soonav.features.objects import ObjectSemanticFeatures, load_category_mapping
        from soonav.scenes.objects import ObjectStore

        store = ObjectStore(path)
        table = load_category_mapping(mapping) if mapping is not None else None
        scans = list(train_scans) if train_scans is not None else store.scans()
        return ObjectSemanticFeatures.from_scans(store, scans, table, min_count)
    if kind == "tsv":
        from soonav.features.tsv import TsvFeatures

        return TsvFeatures(path, dim or 2048)
    if kind == "hdf5":
        from soonav.features.hdf5 import Hdf5Features

        return Hdf5Features(path, dim)
    raise DataError(f"unknown feature kind '{kind}' (choose from {', '.join(FEATURE_KINDS)})", field="features")
