"""HDF5 view features keyed ``<scan>_<viewpoint>`` holding ``[36, D]`` (the DUET/HAMT layout)."""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np

from soonav.errors import DataError
from soonav.features.base import CachedFeatures, feature_key
from soonav.io import atomic_path


class Hdf5Features(CachedFeatures):
    """Features from an HDF5 file; ``dim`` is read from the first dataset when not given.

    The file is opened lazily (read-only) in the process that first reads it.
    """

    def __init__(self, path: str | os.PathLike, dim: int | None = None, cache: bool = True):
        super().__init__(cache)
        self.path = Path(path)
        self.source = str(self.path)
        if not self.path.is_file():
            raise DataError("feature HDF5 file not found", file=self.source)
        self._file: h5py.File | None = None
        if dim is None:
            first = next(iter(self._h5().keys()), None)
            if first is None:
                raise DataError("the HDF5 file holds no datasets", file=self.source)
            shape = self._h5()[first].shape
            if len(shape) != 2:
                raise DataError(f"expected [36, D] datasets, got shape {list(shape)}", file=self.source, item=first)
            dim = int(shape[1])
        self.dim = int(dim)

    def _h5(self) -> h5py.File:
        if self._file is None:
            try:
                self._file = h5py.File(self.path, "r")
            except OSError as exc:
                raise DataError(f"cannot open as HDF5 ({exc})", file=self.source) from None
        return self._file

    def _load(self, scan: str, viewpoint: str) -> np.ndarray:
        key = feature_key(scan, viewpoint)
        h5 = self._h5()
        if key not in h5:
            raise DataError("no features for this viewpoint", file=self.source, item=key)
        node = h5[key]
        if not isinstance(node, h5py.Dataset):
            raise DataError("expected a dataset, found a group", file=self.source, item=key)
        return node[...]

    def close(self) -> None:
        """Close the file (it reopens on the next read)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def __getstate__(self) -> dict:  # h5py handles do not pickle: reopen in the worker
        state = dict(self.__dict__)
        state["_file"] = None
        return state


def write_hdf5(path: str | os.PathLike, rows: dict[tuple[str, str], np.ndarray]) -> None:
    """Write ``{(scan, viewpoint): [36, D]}`` atomically as float32 datasets."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        for (scan, vp), array in rows.items():
            h5.create_dataset(feature_key(scan, vp), data=np.asarray(array, dtype=np.float32))
