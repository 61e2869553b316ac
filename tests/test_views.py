"""The view table: panoramas held dense or as sparse rows read the same (whole, as nonzeros, view by view), and
the feature providers' stacks are not cached twice."""

from __future__ import annotations

import numpy as np
import pytest

from soonav.env.kernels import sparse_panoramas
from soonav.env.views import ViewTable
from soonav.features.base import CachedFeatures
from soonav.scenes.geometry import NUM_VIEWS


def _stacks(rng: np.random.Generator, sizes: list[int], dim: int, density: float) -> list[np.ndarray]:
    out = []
    for n in sizes:
        x = rng.random((n, NUM_VIEWS, dim)).astype(np.float32)
        out.append(np.where(rng.random(x.shape) < density, x, 0.0).astype(np.float32))
    return out


@pytest.mark.parametrize("density", [0.01, 0.5])
def test_view_table_reads_as_the_dense_stack(density):
    rng = np.random.default_rng(0)
    dim = 23
    stacks = _stacks(rng, [5, 0, 9, 3], dim, density)
    table = ViewTable(dim)
    table.extend(stacks[:2])
    table.extend(stacks[2:])  # two loads: the second appends to the first
    dense = np.concatenate(stacks)
    assert table.sparse == (density < 0.2) and table.shape == dense.shape and len(table) == 17
    rows = rng.integers(0, len(dense), 40)
    np.testing.assert_array_equal(table.panoramas(rows), dense[rows])
    for got, want in zip(table.nonzeros(rows), sparse_panoramas(dense, rows)):
        np.testing.assert_array_equal(got, want)
    r, c = np.nonzero(dense[rows].reshape(-1, dim))  # the order the sparse encoders expect
    np.testing.assert_array_equal(table.nonzeros(rows)[0], r)
    np.testing.assert_array_equal(table.nonzeros(rows)[1], c)
    flat = np.concatenate([dense.reshape(-1, dim), np.zeros((1, dim), np.float32)])
    view_rows = np.append(rng.integers(0, len(flat) - 1, 50), len(flat) - 1)  # one past the last: zeros
    np.testing.assert_array_equal(table.view_rows(view_rows), flat[view_rows])


def test_view_table_sparse_is_small_and_forced_modes_agree():
    rng = np.random.default_rng(1)
    stacks = _stacks(rng, [40], 301, 0.01)
    sparse, dense = ViewTable(301), ViewTable(301, sparse=False)
    sparse.extend(stacks)
    dense.extend(stacks)
    assert sparse.sparse and not dense.sparse
    assert sparse.nbytes < dense.nbytes / 10
    rows = np.arange(40)[::-1]
    np.testing.assert_array_equal(sparse.panoramas(rows), dense.panoramas(rows))


class _Counting(CachedFeatures):
    dim = 3

    def __init__(self):
        super().__init__(cache=True)
        self.loads = 0

    def _load(self, scan, viewpoint):
        self.loads += 1
        return np.full((NUM_VIEWS, 3), float(len(viewpoint)), np.float32)


def test_scan_array_reads_cached_views_and_caches_nothing_new():
    f = _Counting()
    f("s", "a")  # a per-viewpoint reader's cached view
    stack = f.scan_array("s", ["a", "bb", "ccc"])
    assert f.loads == 3 and set(f._cache) == {("s", "a")}  # the stack's caller keeps it: no second copy
    np.testing.assert_array_equal(stack[:, 0, 0], [1, 2, 3])
    assert np.array_equal(f("s", "bb"), stack[1]) and f.loads == 4
