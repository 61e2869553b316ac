"""Compiled inner loops of the environment (numba): building observations and graph moves.

Each does in one compiled pass what a chain of small numpy calls (or a Python loop per agent)
did; tests check them against the numpy formulas and networkx on real houses. Compiled on
first use (a few seconds) and cached beside this file.
"""

from __future__ import annotations

import heapq

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def fill_candidates(
    gnode: np.ndarray,
    agent_heading: np.ndarray,
    k: int,
    nbr: np.ndarray,
    view: np.ndarray,
    trig: np.ndarray,
    heading: np.ndarray,
    elevation: np.ndarray,
    distance: np.ndarray,
    dim: int,
    angle_repeat: int,
):
    """The candidate arrays of a batch in one pass.

    Returns ``cand_node``, ``cand_view`` (padding -1), relative heading, elevation and
    distance ``[B, K]`` and the candidate features ``[B, K, D + 4 * repeat]``: ``D`` zeros, for the
    caller to fill with the view's feature row, then ``[sin h, cos h, sin e, cos e]`` tiled (relative
    heading; padding all zero).
    """
    b = gnode.shape[0]
    width = dim + 4 * angle_repeat
    cand_node = np.full((b, k), -1, dtype=np.int64)
    cand_view = np.full((b, k), -1, dtype=np.int64)
    rel = np.zeros((b, k), dtype=np.float32)
    elev = np.zeros((b, k), dtype=np.float32)
    dist = np.zeros((b, k), dtype=np.float32)
    feature = np.zeros((b, k, width), dtype=np.float32)
    two_pi = 2.0 * np.pi
    for i in range(b):
        g = gnode[i]
        sa, ca = np.sin(agent_heading[i]), np.cos(agent_heading[i])
        for j in range(k):
            n = nbr[g, j]
            if n < 0:
                break
            cand_node[i, j] = n
            cand_view[i, j] = view[g, j]
            r = (heading[g, j] - agent_heading[i] + np.pi) % two_pi - np.pi  # wrap_angle
            rel[i, j] = r
            elev[i, j] = elevation[g, j]
            dist[i, j] = distance[g, j]
            out = feature[i, j]
            sh, ch = trig[g, j, 0], trig[g, j, 1]
            s = np.float32(sh * ca - ch * sa)
            c = np.float32(ch * ca + sh * sa)
            se, ce = trig[g, j, 2], trig[g, j, 3]
            for m in range(angle_repeat):
                o = dim + 4 * m
                out[o] = s
                out[o + 1] = c
                out[o + 2] = se
                out[o + 3] = ce
    return cand_node, cand_view, rel, elev, dist, feature


@numba.njit(cache=True, nogil=True)
def explored_path(
    indptr: np.ndarray,
    indices: np.ndarray,
    weights: np.ndarray,
    offset: int,
    size: int,
    visit_hop: np.ndarray,
    unseen: int,
    start: int,
    target: int,
) -> np.ndarray:
    """Shortest path ``start -> target`` (local node indices of one scan, both ends included;
    empty when unreachable) over the edges with a visited end (``visit_hop < unseen``).

    The scan's CSR rows are ``indptr[offset + u]`` (neighbour indices local); ties go the way a
    (distance, node) heap breaks them.
    """
    best = np.full(size, np.inf)
    prev = np.full(size, -1, dtype=np.int64)
    done = np.zeros(size, dtype=np.bool_)
    best[start] = 0.0
    heap = [(0.0, np.int64(start))]
    found = False
    while len(heap) > 0:
        d, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        if u == target:
            found = True
            break
        vu = visit_hop[u] < unseen
        for e in range(indptr[offset + u], indptr[offset + u + 1]):
            v = np.int64(indices[e])
            if vu or visit_hop[v] < unseen:
                nd = d + weights[e]
                if nd < best[v] - 1e-9:
                    best[v] = nd
                    prev[v] = u
                    heapq.heappush(heap, (nd, v))
    if not found:
        return np.zeros(0, dtype=np.int64)
    length = 1
    v = target
    while v != start:
        v = prev[v]
        length += 1
    path = np.empty(length, dtype=np.int64)
    v = target
    for i in range(length - 1, -1, -1):
        path[i] = v
        v = prev[v]
    return path


@numba.njit(cache=True, nogil=True)
def far_moves(
    indptr: np.ndarray,
    indices: np.ndarray,
    weights: np.ndarray,
    offsets: np.ndarray,
    sizes: np.ndarray,
    visit_hop: np.ndarray,
    unseen: int,
    node: np.ndarray,
    actions: np.ndarray,
    agents: np.ndarray,
    hops: np.ndarray,
):
    """The hops of the graph moves of ``agents``: ``rows, dst, hop`` (agent, node, hop number;
    in walking order per agent), each agent's last source node and last hop number, and the
    first agent whose target is unreachable through its explored graph (-1: none; the arrays
    are then empty)."""
    paths = []
    total = 0
    for i in range(agents.shape[0]):
        r = agents[i]
        p = explored_path(indptr, indices, weights, offsets[r], sizes[r], visit_hop[r], unseen, node[r], actions[r])
        if p.shape[0] == 0:
            empty = np.zeros(0, np.int64)
            return empty, empty, empty, empty, empty, r
        paths.append(p)
        total += p.shape[0] - 1
    rows = np.empty(total, dtype=np.int64)
    dst = np.empty(total, dtype=np.int64)
    hop = np.empty(total, dtype=np.int64)
    last_src = np.empty(agents.shape[0], dtype=np.int64)
    last_hop = np.empty(agents.shape[0], dtype=np.int64)
    j = 0
    for i in range(agents.shape[0]):
        p = paths[i]
        r = agents[i]
        for m in range(1, p.shape[0]):
            rows[j] = r
            dst[j] = p[m]
            hop[j] = hops[r] + m
            j += 1
        last_src[i] = p[p.shape[0] - 2]
        last_hop[i] = hops[r] + p.shape[0] - 1
    return rows, dst, hop, last_src, last_hop, -1


@numba.njit(cache=True, nogil=True)
def sparse_panoramas(table: np.ndarray, rows: np.ndarray):
    """The nonzeros of panoramas ``table[rows]`` (``table [N, V, D]``), row-major over ``[len(rows) * V, D]``:
    ``(row, channel, value)`` as ``np.nonzero`` orders them, without gathering the dense panoramas."""
    n, views, dim = rows.shape[0], table.shape[1], table.shape[2]
    count = 0
    for i in range(n):
        for v in range(views):
            for d in range(dim):
                if table[rows[i], v, d] != 0.0:
                    count += 1
    row = np.empty(count, dtype=np.int64)
    col = np.empty(count, dtype=np.int64)
    val = np.empty(count, dtype=np.float32)
    k = 0
    for i in range(n):
        for v in range(views):
            for d in range(dim):
                x = table[rows[i], v, d]
                if x != 0.0:
                    row[k], col[k], val[k] = i * views + v, d, x
                    k += 1
    return row, col, val


@numba.njit(cache=True, nogil=True)
def csr_panoramas(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, rows: np.ndarray, views: int, dim: int):
    """The dense panoramas ``[len(rows), views, dim]`` of CSR view rows (panorama ``p``'s view ``v`` is row
    ``views p + v``)."""
    out = np.zeros((rows.shape[0], views, dim), dtype=np.float32)
    for i in range(rows.shape[0]):
        for v in range(views):
            r = rows[i] * views + v
            for k in range(indptr[r], indptr[r + 1]):
                out[i, v, indices[k]] = data[k]
    return out


@numba.njit(cache=True, nogil=True)
def csr_view_rows(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, rows: np.ndarray, dim: int):
    """The dense view rows ``[len(rows), dim]`` of CSR rows (a row past the last: zeros)."""
    out = np.zeros((rows.shape[0], dim), dtype=np.float32)
    last = indptr.shape[0] - 1
    for i in range(rows.shape[0]):
        r = rows[i]
        if r < 0 or r >= last:
            continue
        for k in range(indptr[r], indptr[r + 1]):
            out[i, indices[k]] = data[k]
    return out


@numba.njit(cache=True, nogil=True)
def csr_panorama_nonzeros(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, rows: np.ndarray, views: int):
    """The nonzeros of CSR panoramas ``rows`` as :func:`sparse_panoramas` gives them: ``(row, channel, value)``,
    row ``views i + v`` for the ``i``-th panorama's view ``v``, row-major."""
    count = 0
    for i in range(rows.shape[0]):
        count += indptr[(rows[i] + 1) * views] - indptr[rows[i] * views]
    row = np.empty(count, dtype=np.int64)
    col = np.empty(count, dtype=np.int64)
    val = np.empty(count, dtype=np.float32)
    j = 0
    for i in range(rows.shape[0]):
        for v in range(views):
            r = rows[i] * views + v
            for k in range(indptr[r], indptr[r + 1]):
                row[j], col[j], val[j] = i * views + v, indices[k], data[k]
                j += 1
    return row, col, val
