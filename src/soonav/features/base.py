"""The view-feature interface: ``features(scan, viewpoint) -> float32 [36, dim]``, with a cache."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from soonav.errors import DataError
from soonav.scenes.geometry import NUM_VIEWS


@runtime_checkable
class ViewFeatures(Protocol):
    """Per-viewpoint panorama features: one ``dim``-vector per view (36 views)."""

    dim: int

    def __call__(self, scan: str, viewpoint: str) -> np.ndarray:
        """The float32 ``[36, dim]`` features of a viewpoint."""
        ...


def feature_key(scan: str, viewpoint: str) -> str:
    """The ``<scan>_<viewpoint>`` key used by the TSV index and the HDF5 layout."""
    return f"{scan}_{viewpoint}"


def check_view_array(array: np.ndarray, dim: int | None, file: str, key: str) -> np.ndarray:
    """Validate a ``[36, dim]`` array (shape, finiteness) and return it as float32."""
    array = np.asarray(array)
    want = f"[{NUM_VIEWS}, {dim if dim is not None else 'D'}]"
    if array.ndim != 2 or array.shape[0] != NUM_VIEWS or (dim is not None and array.shape[1] != dim):
        raise DataError(f"expected shape {want}, got {list(array.shape)}", file=file, item=key)
    array = array.astype(np.float32, copy=False)
    if not np.isfinite(array).all():
        raise DataError("non-finite feature values", file=file, item=key)
    return array


class CachedFeatures:
    """Base class of the providers: validates and caches what ``_load`` returns.

    Subclasses set ``dim`` and ``source`` (the file or folder named in errors) and implement
    ``_load(scan, viewpoint)``. ``cache=False`` keeps nothing (the environment keeps its own
    per-scan stack, see :meth:`scan_array`).
    """

    dim: int
    source: str = "<memory>"

    def __init__(self, cache: bool = True):
        self.cache = cache
        self._cache: dict[tuple[str, str], np.ndarray] = {}

    def _load(self, scan: str, viewpoint: str) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, scan: str, viewpoint: str) -> np.ndarray:
        """The validated float32 ``[36, dim]`` features (cached)."""
        key = (scan, viewpoint)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        array = self._checked(scan, viewpoint)
        if self.cache:
            array.setflags(write=False)
            self._cache[key] = array
        return array

    def _checked(self, scan: str, viewpoint: str) -> np.ndarray:
        """The validated features, loaded (not cached)."""
        return check_view_array(self._load(scan, viewpoint), self.dim, self.source, feature_key(scan, viewpoint))

    def scan_array(self, scan: str, viewpoints: Sequence[str]) -> np.ndarray:
        """Features of many viewpoints of one scan, stacked ``[N, 36, dim]``. The caller keeps the stack: what
        was not cached yet is not cached now (a viewpoint's features held twice cost a real house's training
        a third of a GB)."""
        out = np.empty((len(viewpoints), NUM_VIEWS, self.dim), dtype=np.float32)
        for i, vp in enumerate(viewpoints):
            hit = self._cache.get((scan, vp))
            out[i] = hit if hit is not None else self._checked(scan, vp)
        return out

    def clear(self) -> None:
        """Drop the cache."""
        self._cache.clear()


def scan_array(features: ViewFeatures, scan: str, viewpoints: Sequence[str]) -> np.ndarray:
    """Stack any provider's features for the viewpoints of a scan ``[N, 36, dim]``."""
    if isinstance(features, CachedFeatures):
        return features.scan_array(scan, viewpoints)
    out = np.empty((len(viewpoints), NUM_VIEWS, features.dim), dtype=np.float32)
    for i, vp in enumerate(viewpoints):
        out[i] = check_view_array(features(scan, vp), features.dim, type(features).__name__, feature_key(scan, vp))
    return out


class ZeroFeatures(CachedFeatures):
    """All-zero features (vision ablated, or a model that does not look)."""

    source = "<zero>"

    def __init__(self, dim: int = 1):
        super().__init__(cache=False)
        self.dim = int(dim)
        self._zero = np.zeros((NUM_VIEWS, self.dim), dtype=np.float32)
        self._zero.setflags(write=False)

    def _load(self, scan: str, viewpoint: str) -> np.ndarray:
        return self._zero
