"""Precomputed per-scan candidate tables and stacked features, concatenated over scans.

Every node of every loaded scan has a global row; per row: its neighbours (local indices,
-1 padding), the view each neighbour appears in, its absolute heading and elevation, the
edge length, and the node's ``[36, D]`` panorama features (a :class:`ViewTable`). The environment gathers a batch's
observation from these arrays with a handful of vectorised indexing operations.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from soonav.env.views import ViewTable
from soonav.features.base import ViewFeatures, scan_array
from soonav.scenes import geometry
from soonav.scenes.graph import NavGraph


def candidate_table(graph: NavGraph) -> dict[str, np.ndarray]:
    """One scan's padded candidate table: ``nbr, view, heading, elevation, distance [N, K]``, ``deg [N]``."""
    adj = graph.adjacency
    n = len(graph)
    deg = np.diff(adj.indptr).astype(np.int64)
    k = max(int(deg.max(initial=0)), 1)
    nbr = np.full((n, k), -1, dtype=np.int64)
    dist = np.zeros((n, k), dtype=np.float32)
    rows = np.repeat(np.arange(n), deg)
    cols = np.arange(adj.nnz) - np.repeat(adj.indptr[:-1], deg)
    nbr[rows, cols] = adj.indices
    dist[rows, cols] = adj.data
    heading = np.zeros((n, k), dtype=np.float32)
    elevation = np.zeros((n, k), dtype=np.float32)
    view = np.full((n, k), -1, dtype=np.int64)
    if adj.nnz:
        h, e = geometry.heading_elevation(graph.positions[adj.indices] - graph.positions[rows])
        heading[rows, cols], elevation[rows, cols] = h, e
        view[rows, cols] = geometry.view_index(h, e)
    return {"nbr": nbr, "view": view, "heading": heading, "elevation": elevation, "distance": dist, "deg": deg}


class SceneTables:
    """Candidate tables and features of every scan loaded so far, in global rows."""

    def __init__(self, features: ViewFeatures):
        self.features = features
        self.dim = int(features.dim)
        self.offsets: dict[str, int] = {}
        self.graphs: dict[str, NavGraph] = {}
        self.total = 0
        self.width = 1
        self.nbr = np.full((0, 1), -1, dtype=np.int64)
        self.view = np.full((0, 1), -1, dtype=np.int64)
        self.heading = np.zeros((0, 1), dtype=np.float32)
        self.elevation = np.zeros((0, 1), dtype=np.float32)
        self.distance = np.zeros((0, 1), dtype=np.float32)
        self.deg = np.zeros(0, dtype=np.int64)
        self.position = np.zeros((0, 3), dtype=np.float64)
        self.row = np.zeros((0, 1), dtype=np.int64)
        # every loaded scan's edges as one CSR over global rows, neighbour indices local to the scan
        self.csr_indptr = np.zeros(1, dtype=np.int64)
        self.csr_indices = np.zeros(0, dtype=np.int64)
        self.csr_weights = np.zeros(0, dtype=np.float64)
        self.trig = np.zeros((0, 1, 4), dtype=np.float32)
        # view features, a panorama a node (its views are rows node * 36 + view; padded candidates read the
        # row one past the last, zeros)
        self.views = ViewTable(self.dim)

    def __contains__(self, scan: object) -> bool:
        return scan in self.offsets

    def add(self, graphs: Iterable[NavGraph]) -> None:
        """Load scans not yet present (features read once each); one reallocation per call."""
        new = [g for g in graphs if g.scan not in self.offsets]
        new = list({g.scan: g for g in new}.values())
        if not new:
            return
        tables = [candidate_table(g) for g in new]
        width = max([self.width] + [t["nbr"].shape[1] for t in tables])

        def pad(old: np.ndarray, parts: list[np.ndarray], fill: float) -> np.ndarray:
            blocks = [old, *parts]
            out = np.full((sum(b.shape[0] for b in blocks), width), fill, dtype=old.dtype)
            row = 0
            for b in blocks:
                out[row : row + b.shape[0], : b.shape[1]] = b
                row += b.shape[0]
            return out

        self.nbr = pad(self.nbr, [t["nbr"] for t in tables], -1)
        self.view = pad(self.view, [t["view"] for t in tables], -1)
        self.heading = pad(self.heading, [t["heading"] for t in tables], 0.0)
        self.elevation = pad(self.elevation, [t["elevation"] for t in tables], 0.0)
        self.distance = pad(self.distance, [t["distance"] for t in tables], 0.0)
        self.deg = np.concatenate([self.deg, *[t["deg"] for t in tables]])
        self.position = np.concatenate([self.position, *[g.positions for g in new]])
        self.views.extend(scan_array(self.features, g.scan, g.viewpoints) for g in new)  # one scan's stack at a time
        self.width = width
        for g in new:
            self.offsets[g.scan] = self.total
            self.graphs[g.scan] = g
            self.total += len(g)
        ptr, ind, wts = [self.csr_indptr[:-1]], [self.csr_indices], [self.csr_weights]
        nnz = int(self.csr_indptr[-1])
        for g in new:
            adj = g.adjacency
            ptr.append(adj.indptr[:-1].astype(np.int64) + nnz)
            ind.append(adj.indices.astype(np.int64))
            wts.append(adj.data.astype(np.float64))
            nnz += adj.nnz
        self.csr_indptr = np.concatenate([*ptr, [nnz]]).astype(np.int64)
        self.csr_indices, self.csr_weights = np.concatenate(ind), np.concatenate(wts)
        valid = self.nbr >= 0
        # per candidate: its view's row in ``views`` (padding: one past the last, zeros) and the sines and
        # cosines of its absolute heading and elevation (padding: all zero)
        pad_row = self.total * geometry.NUM_VIEWS
        self.row = np.where(valid, np.arange(self.total)[:, None] * geometry.NUM_VIEWS + self.view, pad_row)
        trig = [np.sin(self.heading), np.cos(self.heading), np.sin(self.elevation), np.cos(self.elevation)]
        self.trig = (np.stack(trig, axis=-1) * valid[:, :, None]).astype(np.float32)
