"""Every loaded panorama's view features ``[N, 36, D]``, held dense or, when they are mostly zeros (object
features: about 1% nonzero on the real houses), as compressed sparse rows: 370 MB dense for fao-reverie's 60
training houses, 10 MB sparse.

The environment reads them three ways, each the same whichever way they are held: whole panoramas
(:meth:`ViewTable.panoramas`), their nonzeros (:meth:`ViewTable.nonzeros`, what the agents' sparse encoders
take) and single views (:meth:`ViewTable.view_rows`, the candidates').
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from soonav.env.kernels import csr_panorama_nonzeros, csr_panoramas, csr_view_rows, sparse_panoramas
from soonav.scenes.geometry import NUM_VIEWS

#: Held sparse when at most this share of the first loaded views' entries is nonzero.
SPARSE_BELOW = 0.2


class ViewTable:
    """The view features of the panoramas loaded so far, in load order (one ``[36, D]`` panorama a row)."""

    def __init__(self, dim: int, sparse: bool | None = None):
        """``sparse``: None decides on the first :meth:`extend` (:data:`SPARSE_BELOW`)."""
        self.dim = int(dim)
        self.sparse = sparse
        self._dense = np.zeros((0, NUM_VIEWS, self.dim), dtype=np.float32)
        self._indptr = np.zeros(1, dtype=np.int64)
        self._indices = np.zeros(0, dtype=np.int32)
        self._data = np.zeros(0, dtype=np.float32)

    def __len__(self) -> int:
        return (len(self._indptr) - 1) // NUM_VIEWS if self.sparse else len(self._dense)

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(N, 36, D)``, as the dense array would have."""
        return len(self), NUM_VIEWS, self.dim

    @property
    def nbytes(self) -> int:
        """Bytes held."""
        return self._dense.nbytes + self._indptr.nbytes + self._indices.nbytes + self._data.nbytes

    def extend(self, stacks: Iterable[np.ndarray]) -> None:
        """Append panoramas ``[n, 36, D]`` float32 (one stack a scan), converting each as it comes."""
        dense, ptr, ind, dat = [self._dense], [self._indptr], [self._indices], [self._data]
        nnz = int(self._indptr[-1])
        for stack in stacks:
            stack = np.asarray(stack, dtype=np.float32).reshape(-1, NUM_VIEWS, self.dim)
            if self.sparse is None and stack.size:
                self.sparse = np.count_nonzero(stack) <= SPARSE_BELOW * stack.size
            if not self.sparse:
                dense.append(stack)
                continue
            flat = stack.reshape(-1, self.dim)
            r, c = np.nonzero(flat)  # row-major, channels ascending within a view
            ptr.append(nnz + np.cumsum(np.bincount(r, minlength=len(flat)), dtype=np.int64))
            ind.append(c.astype(np.int32))
            dat.append(flat[r, c])
            nnz += len(r)
        if len(dense) > 1:
            self._dense = np.concatenate(dense)
        if len(ptr) > 1:
            self._indptr, self._indices, self._data = np.concatenate(ptr), np.concatenate(ind), np.concatenate(dat)

    def panoramas(self, rows: np.ndarray) -> np.ndarray:
        """The panoramas ``[len(rows), 36, D]`` float32 (a new array)."""
        rows = np.asarray(rows, dtype=np.int64)
        if not self.sparse:
            return np.take(self._dense, rows, axis=0)
        return csr_panoramas(self._indptr, self._indices, self._data, rows, NUM_VIEWS, self.dim)

    def nonzeros(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The nonzeros of panoramas ``rows`` over ``[len(rows) * 36, D]``: ``(row, channel, value)`` in
        ``np.nonzero``'s order."""
        rows = np.asarray(rows, dtype=np.int64)
        if not self.sparse:
            return sparse_panoramas(self._dense, rows)
        return csr_panorama_nonzeros(self._indptr, self._indices, self._data, rows, NUM_VIEWS)

    def view_rows(self, rows: np.ndarray) -> np.ndarray:
        """Single views ``[len(rows), D]`` by their row ``36 p + v``; ``36 N`` (one past the last) gives zeros."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        if not self.sparse:
            flat = self._dense.reshape(-1, self.dim)
            out = np.zeros((len(rows), self.dim), dtype=np.float32)
            inside = rows < len(flat)
            out[inside] = flat[rows[inside]]
            return out
        return csr_view_rows(self._indptr, self._indices, self._data, rows, self.dim)
