"""GBE's graph planner: node features V, a growing edge set E, M = GCN(V, E) (SPEC section 6).

Slots are per-episode, assigned in order of first observation. A visited node's feature is
its own panorama encoding; an observed-but-unvisited node's is the mean of every candidate
feature seen for it. The GCN is a dense, padded batched matmul over the row-normalised
``A + I``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from soonav.agents.base import stack_padded


def normalised_adjacency(adjacency: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Row-normalised ``A + I`` over the valid nodes (``mask [B, N]``); padding rows stay zero."""
    eye = torch.diag_embed(mask.to(adjacency.dtype))
    a = adjacency * (mask.unsqueeze(1) & mask.unsqueeze(2)).to(adjacency.dtype) + eye
    return a / a.sum(-1, keepdim=True).clamp(min=1.0)


class GCN(nn.Module):
    """``x <- relu(A_hat x W)`` for ``layers`` layers (Kipf & Welling) with a residual connection."""

    def __init__(self, hidden: int, layers: int = 2):
        super().__init__()
        self.layers = nn.ModuleList(nn.Linear(hidden, hidden) for _ in range(layers))

    def forward(self, features: torch.Tensor, adjacency: torch.Tensor) -> torch.Tensor:
        """``M [B, N, H]`` from ``V [B, N, H]`` and a normalised adjacency ``[B, N, N]``."""
        x = features
        for layer in self.layers:
            x = x + torch.relu(torch.bmm(adjacency, layer(x)))
        return x

    def local_mean(
        self, features: torch.Tensor, adjacency: torch.Tensor, local: torch.Tensor, rows: torch.Tensor | None = None
    ) -> torch.Tensor:
        """``graph_output(forward(V, A), local)`` ``[B, H]`` with the last layer computed at the ``local``
        rows only: ``A (x W + b) = (A x) W + b`` as the valid rows of ``A`` sum to 1.

        ``rows [B, N]`` (optional): the nodes whose layer outputs are computed, the valid slots (``A``'s other
        columns are zero: the same output) of the graphs whose output is used (another graph's may be anything)."""
        x = features
        picked = None if rows is None else rows.reshape(-1).nonzero().squeeze(1)
        for layer in self.layers[:-1]:
            if picked is None:
                y = layer(x)
            else:
                flat = x.reshape(-1, x.shape[2])
                y = flat.new_zeros(flat.shape).index_copy(0, picked, layer(flat[picked])).view(x.shape)
            x = x + torch.relu(torch.bmm(adjacency, y))
        width = max(int(local.sum(1).max()), 1)
        order = torch.sort(local.to(torch.int8), dim=1, descending=True, stable=True).indices[:, :width]
        weight = local.gather(1, order).to(x.dtype)  # [B, L]: 1 on the local rows, 0 on padding
        rows = x.gather(1, order[..., None].expand(-1, -1, x.shape[2]))
        mixed = torch.bmm(adjacency.gather(1, order[..., None].expand(-1, -1, adjacency.shape[2])), x)
        out = rows + torch.relu(self.layers[-1](mixed))
        return (out * weight[..., None]).sum(1) / weight.sum(1, keepdim=True).clamp(min=1.0)


class GraphMemory:
    """The explored graph of a batch of episodes: slots, visited flags, counts, edges, features."""

    def __init__(self, batch: int, hidden: int, device: torch.device | str = "cpu"):
        self.batch, self.hidden, self.device = batch, hidden, torch.device(device)
        self.slot_table = np.full((batch, 0), -1, dtype=np.int64)  # [B, graph nodes] -> slot (-1: none)
        self.sizes = np.zeros(batch, dtype=np.int64)  # slots in use per episode
        self.nodes = np.full((batch, 0), -1, dtype=np.int64)
        self.visited = np.zeros((batch, 0), dtype=bool)
        self.count = np.zeros((batch, 0), dtype=np.float32)
        self.adj = np.zeros((batch, 0, 0), dtype=np.float32)
        self.obs_sum = torch.zeros(batch, 0, hidden, device=self.device)
        self.vis_feat = torch.zeros(batch, 0, hidden, device=self.device)
        self.current = np.zeros(batch, dtype=np.int64)
        self.neighbours = np.zeros((batch, 0), dtype=bool)
        self.position = np.zeros((batch, 0, 3), dtype=np.float64)  # where each slot's node is (when known)
        #: The last update's writes: visits ``(b, slot)`` and observations ``(b, slot, k)``.
        self.last: tuple[np.ndarray, ...] = ()

    @property
    def size(self) -> int:
        """Slots in use by the largest episode."""
        return int(self.sizes.max(initial=0))

    def _grow(self, n: int) -> None:
        old = self.nodes.shape[1]
        if n <= old:
            return
        cap = max(n, 2 * old, 8)
        extra = cap - old
        self.nodes = np.concatenate([self.nodes, np.full((self.batch, extra), -1, dtype=np.int64)], 1)
        self.visited = np.concatenate([self.visited, np.zeros((self.batch, extra), dtype=bool)], 1)
        self.count = np.concatenate([self.count, np.zeros((self.batch, extra), dtype=np.float32)], 1)
        self.neighbours = np.concatenate([self.neighbours, np.zeros((self.batch, extra), dtype=bool)], 1)
        self.position = np.concatenate([self.position, np.zeros((self.batch, extra, 3))], 1)
        adj = np.zeros((self.batch, cap, cap), dtype=np.float32)
        adj[:, :old, :old] = self.adj
        self.adj = adj
        pad = torch.zeros(self.batch, extra, self.hidden, device=self.device)
        self.obs_sum = torch.cat([self.obs_sum, pad], 1)
        self.vis_feat = torch.cat([self.vis_feat, pad], 1)

    def _slots(self, rows: np.ndarray, seq: np.ndarray) -> np.ndarray:
        """Slots of graph nodes ``seq [A, M]`` (-1 padding, -1 out) of episodes ``rows``; new nodes get the
        next free slots in order."""
        valid = seq >= 0
        width = int(seq.max(initial=-1)) + 1
        if width > self.slot_table.shape[1]:
            grown = np.full((self.batch, max(width, 2 * self.slot_table.shape[1])), -1, dtype=np.int64)
            grown[:, : self.slot_table.shape[1]] = self.slot_table
            self.slot_table = grown
        existing = np.where(valid, self.slot_table[rows[:, None], np.maximum(seq, 0)], -1)
        new = valid & (existing < 0)
        slots = np.where(new, self.sizes[rows, None] + np.cumsum(new, 1) - 1, existing)
        self.sizes[rows] += new.sum(1)
        self._grow(self.size)
        rb = np.broadcast_to(rows[:, None], seq.shape)[new]
        self.slot_table[rb, seq[new]] = slots[new]
        self.nodes[rb, slots[new]] = seq[new]
        return slots

    def update(
        self,
        active: np.ndarray,
        node: np.ndarray,
        cand_node: np.ndarray,
        pano: torch.Tensor | None,
        cands: torch.Tensor | None,
        position: np.ndarray | None = None,
        cand_position: np.ndarray | None = None,
    ) -> None:
        """Add the current nodes (visited, feature ``pano [B, H]``) and their candidates (``cands [B, K, H]``).

        ``position [B, 3]`` and ``cand_position [B, K, 3]`` (optional) record where the nodes are.
        """
        self.neighbours[:] = False
        rows = np.flatnonzero(active)
        if not rows.size:
            self.last = ()
            return
        slots = self._slots(rows, np.concatenate([node[rows, None], cand_node[rows]], axis=1))
        s0 = slots[:, 0]
        self.current[rows] = s0
        self.visited[rows, s0] = True
        if position is not None:
            self.position[rows, s0] = position[rows]
        r, k = np.nonzero(cand_node[rows] >= 0)  # row-major: per agent, candidates in order
        ob, os_ = rows[r], slots[r, k + 1]
        self.adj[ob, s0[r], os_] = self.adj[ob, os_, s0[r]] = 1.0
        self.count[ob, os_] += 1.0  # an agent's candidates are distinct nodes
        self.neighbours[ob, os_] = True
        if cand_position is not None:
            self.position[ob, os_] = cand_position[ob, k]
        self.last = (rows, s0, ob, os_, k)
        if pano is None or cands is None:  # bookkeeping only (a replayed rollout computes features later)
            return
        dev = self.device
        bi, si = torch.from_numpy(rows).to(dev), torch.from_numpy(s0).to(dev)
        self.vis_feat = self.vis_feat.index_put((bi, si), pano[bi])
        if ob.size:
            bi, si, ki = (torch.from_numpy(x).to(dev) for x in (ob, os_, k))
            self.obs_sum = self.obs_sum.index_put((bi, si), cands[bi, ki], accumulate=True)

    def features(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``V [B, N, H]`` and the slot mask ``[B, N]`` (N = slots of the largest episode)."""
        n = self.size
        # copies: the numpy state changes in place later, and autograd keeps what it was given
        visited = torch.from_numpy(self.visited[:, :n].copy()).to(self.device).unsqueeze(2)
        count = torch.from_numpy(self.count[:, :n].copy()).to(self.device).clamp(min=1.0).unsqueeze(2)
        feats = torch.where(visited, self.vis_feat[:, :n], self.obs_sum[:, :n] / count)
        return feats, torch.from_numpy(self.nodes[:, :n] >= 0).to(self.device)

    def adjacency(self) -> torch.Tensor:
        """The explored edges as a float ``[B, N, N]`` 0/1 matrix."""
        n = self.size
        return torch.from_numpy(self.adj[:, :n, :n].copy()).to(self.device)

    def frontier(self) -> np.ndarray:
        """Observed-but-unvisited slots ``[B, N]`` (the GBE action candidates besides STOP)."""
        n = self.size
        return (self.nodes[:, :n] >= 0) & ~self.visited[:, :n]

    def local(self) -> np.ndarray:
        """The current slot and its neighbours ``[B, N]`` (what the graph output averages)."""
        n = self.size
        mask = self.neighbours[:, :n].copy()
        mask[np.arange(self.batch), self.current] = True
        return mask

    def travel(self) -> np.ndarray:
        """Straight-line distance (m) from the current node to every slot ``[B, N]``."""
        n = self.size
        here = self.position[np.arange(self.batch), self.current][:, None, :]
        return np.linalg.norm(self.position[:, :n] - here, axis=2)

    def slot_nodes(self) -> np.ndarray:
        """Graph node index of every slot ``[B, N]`` (-1 for padding)."""
        return self.nodes[:, : self.size]


def graph_output(memory: torch.Tensor, local: torch.Tensor) -> torch.Tensor:
    """``f_g = mean of M over the current node and its neighbours`` ``[B, H]``."""
    weights = local.to(memory.dtype)
    return torch.bmm(weights.unsqueeze(1), memory).squeeze(1) / weights.sum(1, keepdim=True).clamp(min=1.0)


def snapshot(memory: GraphMemory) -> dict:
    """What a replay needs of the memory after one update to rebuild that step's node features."""
    n = memory.size
    return {
        "last": memory.last, "visited": memory.visited[:, :n].copy(), "count": memory.count[:, :n].copy(),
        "slots": memory.slot_nodes().copy(),
    }  # fmt: skip


def replayed_features(
    steps: Sequence[dict], own: torch.Tensor, cands: torch.Tensor, rows: torch.Tensor | None = None
) -> torch.Tensor:
    """Every step's node features ``V [T, B, N, H]`` from the steps' :func:`snapshot` records and encodings
    (``own [T, B, H]``: the visited node's, ``cands [T, B, K, H]``): what :meth:`GraphMemory.features` gave
    at each step, a visited node's own encoding (from its visit on), an observed node's running mean.
    ``rows`` (optional, into the flat ``T B`` grid): those (step, episode) pairs only, ``[R, N, H]``."""
    t_n, b, h = own.shape
    dev = own.device
    visited = torch.from_numpy(stack_padded([s["visited"] for s in steps])).to(dev)  # [T, B, N]
    n = visited.shape[2]
    vt, vb, vs, ot, ob, os_, ok = ([] for _ in range(7))
    for t, s in enumerate(steps):
        if s["last"]:
            acting, s0, b_, slot, k = s["last"]
            vt.append(np.full(len(acting), t)), vb.append(acting), vs.append(s0)
            ot.append(np.full(len(b_), t)), ob.append(b_), os_.append(slot), ok.append(k)
    vt, vb, vs, ot, ob, os_, ok = (torch.from_numpy(np.concatenate(x)).to(dev) for x in (vt, vb, vs, ot, ob, os_, ok))
    vis = own.new_zeros(b, n, h).index_put((vb, vs), own[vt, vb])  # a node is visited once (moves go to frontier nodes)
    seen = own.new_zeros(t_n, b, n, h).index_put((ot, ob, os_), cands[ot, ob, ok], accumulate=True)
    seen = (own.new_ones(t_n, t_n).tril() @ seen.view(t_n, -1)).view(t_n, b, n, h)  # running sums, not cumsum
    count = torch.from_numpy(stack_padded([s["count"] for s in steps])).to(dev).clamp(min=1.0).unsqueeze(3)
    if rows is None:
        return torch.where(visited.unsqueeze(3), vis.unsqueeze(0), seen / count)
    visited, count, seen = (x.reshape(t_n * b, *x.shape[2:])[rows] for x in (visited, count, seen))
    return torch.where(visited.unsqueeze(2), vis[rows % b], seen / count)
