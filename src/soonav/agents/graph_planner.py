"""GBE's graph planner: node features V, a growing edge set E, M = GCN(V, E) (SPEC section 6).

Slots are per-episode, assigned in order of first observation. A visited node's feature is
its own panorama encoding; an observed-but-unvisited node's is the mean of every candidate
feature seen for it. The GCN runs over the row-normalised ``A + I``: as a dense batched matmul
(:meth:`GCN.forward`), or at the nodes its read-out depends on only, as sums over those nodes' links
(:meth:`GCN.local_mean`, what the agents use); a replay's node features are rows of one table of
running means and visit encodings (:class:`NodeFeatures`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from soonav.agents.base import stack_padded


def normalised_adjacency(adjacency: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Row-normalised ``A + I`` over the valid nodes (``mask [B, N]``); padding rows stay zero."""
    eye = torch.diag_embed(mask.to(adjacency.dtype))
    a = adjacency * (mask.unsqueeze(1) & mask.unsqueeze(2)).to(adjacency.dtype) + eye
    return a / a.sum(-1, keepdim=True).clamp(min=1.0)


def normalised_adjacency_np(adjacency: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """:func:`normalised_adjacency` of NumPy arrays (float32 ``[B, N, N]``, bool ``[B, N]``): the same values."""
    a = adjacency * (mask[:, None, :] & mask[:, :, None]).astype(np.float32)
    a[:, np.arange(a.shape[1]), np.arange(a.shape[1])] += mask
    return a / np.maximum(a.sum(-1, keepdims=True, dtype=np.float32), np.float32(1.0))


class NodeFeatures:
    """Node features ``V [B, N, H]`` as rows of a table ``[M, H]`` picked by an index ``[B, N]``: a replay's
    every (step, slot) reads a running mean or a visit encoding, and what reads the features (the GCN at the
    nodes its read-out depends on, the scorer at the frontier) gathers those rows without the dense tensor."""

    def __init__(self, table: torch.Tensor, index: torch.Tensor):
        self.table, self.index = table, index

    @classmethod
    def dense(cls, features: torch.Tensor) -> NodeFeatures:
        """The features ``[B, N, H]`` of a dense tensor."""
        b, n, h = features.shape
        return cls(features.reshape(b * n, h), torch.arange(b * n, device=features.device).view(b, n))

    @property
    def shape(self) -> tuple[int, int, int]:
        return (*self.index.shape, self.table.shape[1])  # type: ignore[return-value]

    def __getitem__(self, key: torch.Tensor | tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor | NodeFeatures:
        """``V[rows, cols]`` (a pair of index tensors): those nodes' features ``[E, H]``; ``V[rows]``: those graphs."""
        if isinstance(key, tuple):
            return self.table.index_select(0, self.index[key])
        return NodeFeatures(self.table, self.index[key])

    def at(self, slots: torch.Tensor) -> torch.Tensor:
        """The features ``[B, W, H]`` of the slots ``[B, W]`` of each graph."""
        return self.table.index_select(0, self.index.gather(1, slots).reshape(-1)).view(*slots.shape, -1)

    def full(self) -> torch.Tensor:
        """The dense ``V [B, N, H]``."""
        return self.at(torch.arange(self.index.shape[1], device=self.index.device).expand_as(self.index))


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
        self,
        features: torch.Tensor | NodeFeatures,
        adjacency: torch.Tensor,
        local: torch.Tensor,
        rows: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """``graph_output(forward(V, A), local)`` ``[B, H]``, each layer computed at the nodes the read-out
        depends on only: the last at the ``local`` rows, each earlier one at those and the nodes they read
        (one hop out), the features read at one hop further; as ``A (x W + b) = (A x) W + b`` where the rows
        of ``A`` sum to 1. ``features``: ``V [B, N, H]`` or :class:`NodeFeatures` (read at those nodes only).

        The nodes of every graph are one flat list a layer (no padding to the largest graph), and ``A x`` a
        weighted sum over each node's links (an ``EmbeddingBag``): the work is the needed nodes' and edges'.

        ``rows [B, N]`` (optional): the nodes whose layer outputs may be computed, the valid slots (``A``'s other
        columns are zero: the same output) of the graphs whose output is used (another graph's may be anything)."""
        a = _numpy(adjacency)
        hops = read_out_hops(a, _numpy(local), None if rows is None else _numpy(rows), len(self.layers))
        return self.read_out(features, hops, len(a))

    def read_out(self, features: torch.Tensor | NodeFeatures, hops: ReadOutHops, graphs: int) -> torch.Tensor:
        """:meth:`local_mean` ``[graphs, H]`` from its :class:`ReadOutHops` (made once: a rollout's step records
        them for its replay, which joins every step's with :func:`joined_hops`)."""
        nodes = features if isinstance(features, NodeFeatures) else NodeFeatures.dense(features)
        dev = nodes.table.device

        def tensor(values: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(values).to(dev)

        x = nodes.table.index_select(0, nodes.index[tensor(hops.inputs[0]), tensor(hops.inputs[1])])  # [M, H]
        for layer, (source, weight, offsets, own) in zip(self.layers, hops.layers):
            weights = tensor(weight).to(x.dtype)
            summed = F.embedding_bag(tensor(source), x, tensor(offsets), mode="sum", per_sample_weights=weights)
            x = x.index_select(0, tensor(own)) + torch.relu(layer(summed))  # (A x) W + b at the wanted nodes
        total = x.new_zeros(graphs, x.shape[1]).index_add_(0, tensor(hops.graph), x)
        return total / tensor(np.maximum(np.bincount(hops.graph, minlength=graphs), 1)).to(x.dtype)[:, None]


def _numpy(values: torch.Tensor | np.ndarray) -> np.ndarray:
    return values if isinstance(values, np.ndarray) else values.detach().cpu().numpy()


@dataclass
class ReadOutHops:
    """Where :meth:`GCN.local_mean` computes, as flat lists (graph by graph, slots in order): the first layer's
    input nodes ``inputs (graph, slot)``; per layer, each output node's links into the previous layer's rows
    (``source`` rows, ``weight`` A's entries, ``offsets`` where each node's links start) and its own row there
    (``own``, the residual); ``graph``: the last layer's nodes' graphs (the read-out's mean)."""

    inputs: tuple[np.ndarray, np.ndarray]
    layers: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
    graph: np.ndarray


def read_out_hops(adjacency: np.ndarray, local: np.ndarray, rows: np.ndarray | None, layers: int) -> ReadOutHops:
    """:class:`ReadOutHops` of a normalised ``adjacency [B, N, N]`` (``A + I``: every node links to itself), the
    read-out's ``local [B, N]`` nodes and the allowed ``rows [B, N]`` (or None): the nodes each layer needs, from
    the read-out back to the features, one hop further each."""
    linked = adjacency > 0
    need = [local if rows is None else local & rows]
    for _ in range(layers):
        reads = np.matmul(need[0][:, None, :].astype(np.float32), linked.astype(np.float32))[:, 0] > 0
        need.insert(0, need[0] | (reads if rows is None else reads & rows))
    graph, node = np.nonzero(need[0])
    inputs = (graph, node)
    steps = []
    for wanted in need[1:]:
        position = np.full(need[0].shape, -1, dtype=np.int64)
        position[graph, node] = np.arange(len(graph))  # each input node's row
        graph, node = np.nonzero(wanted)
        edge, col = np.nonzero(linked[graph, node])  # row-major: each output node's links, in order
        weight = adjacency[graph[edge], node[edge], col].astype(np.float32)
        offsets = np.searchsorted(edge, np.arange(len(graph)))
        steps.append((position[graph[edge], col], weight, offsets, position[graph, node]))
    return ReadOutHops(inputs, steps, graph)


def joined_hops(hops: Sequence[ReadOutHops], graph_rows: Sequence[np.ndarray]) -> ReadOutHops:
    """One :class:`ReadOutHops` of several (a rollout's steps), graph ``g`` of part ``i`` renamed
    ``graph_rows[i][g]``: :meth:`GCN.read_out` of the whole is each part's read-out at those rows. The renamed
    graphs must keep the parts' order (ascending over the parts in turn, as the rows of a flat ``T B`` grid)."""
    if not hops:
        empty = np.zeros(0, dtype=np.int64)
        return ReadOutHops((empty, empty), [], empty)

    def cat(values: list[np.ndarray]) -> np.ndarray:
        return np.concatenate(values)

    inputs = (cat([rows[h.inputs[0]] for h, rows in zip(hops, graph_rows)]), cat([h.inputs[1] for h in hops]))
    below = [len(h.inputs[0]) for h in hops]  # each part's rows in the layer below
    layers = []
    for i in range(len(hops[0].layers)):
        parts = [h.layers[i] for h in hops]
        start = np.cumsum([0, *below[:-1]])
        edges = np.cumsum([0, *(len(p[0]) for p in parts[:-1])])
        layers.append((
            cat([p[0] + s for p, s in zip(parts, start)]), cat([p[1] for p in parts]),
            cat([p[2] + e for p, e in zip(parts, edges)]), cat([p[3] + s for p, s in zip(parts, start)]),
        ))  # fmt: skip
        below = [len(p[3]) for p in parts]
    return ReadOutHops(inputs, layers, cat([rows[h.graph] for h, rows in zip(hops, graph_rows)]))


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
        graph = torch.is_grad_enabled()  # autograd keeps every step's tables; without it, write in place
        self.vis_feat = (self.vis_feat.index_put if graph else self.vis_feat.index_put_)((bi, si), pano[bi])
        if ob.size:
            bi, si, ki = (torch.from_numpy(x).to(dev) for x in (ob, os_, k))
            put = self.obs_sum.index_put if graph else self.obs_sum.index_put_
            self.obs_sum = put((bi, si), cands[bi, ki], accumulate=True)

    def features(self, rows: np.ndarray | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """``V [B, N, H]`` and the slot mask ``[B, N]`` (N = slots of the largest episode); with ``rows``, those
        batch rows' only (``[R, N, H]``, ``[R, N]``: the same values as the whole table's rows)."""
        n = self.size
        at = slice(None) if rows is None else rows
        # copies: the numpy state changes in place later, and autograd keeps what it was given
        visited = torch.from_numpy(self.visited[at, :n].copy()).to(self.device).unsqueeze(2)
        count = torch.from_numpy(self.count[at, :n].copy()).to(self.device).clamp(min=1.0).unsqueeze(2)
        vis, obs = self.vis_feat[:, :n], self.obs_sum[:, :n]
        if rows is not None:
            index = torch.from_numpy(rows).to(self.device)
            vis, obs = vis.index_select(0, index), obs.index_select(0, index)
        feats = torch.where(visited, vis, obs / count)
        return feats, torch.from_numpy(self.nodes[at, :n] >= 0).to(self.device)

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


def replayed_features(steps: Sequence[dict], own: torch.Tensor, cands: torch.Tensor) -> torch.Tensor:
    """Every step's node features ``V [T, B, N, H]`` (the dense :func:`replayed_nodes`)."""
    nodes = replayed_nodes(steps, own, cands)
    t_n, b, h = own.shape
    return nodes.full().view(t_n, b, -1, h)


def replayed_nodes(steps: Sequence[dict], own: torch.Tensor, cands: torch.Tensor) -> NodeFeatures:
    """Every step's node features, :class:`NodeFeatures` over the flat ``T B`` grid ``[T B, N]``, from the
    steps' :func:`snapshot` records and encodings (``own [T, B, H]``: the visited node's, ``cands [T, B, K,
    H]``): what :meth:`GraphMemory.features` gave at each step, a visited node's own encoding (from its visit
    on), an observed node's running mean.

    One gather from a table of every running mean and visit encoding: an observation's mean is the previous
    observation's sum of its node plus its own candidate encoding over its rank (a node is seen at most once a
    step, so ranks are built in at most T vectorised steps), and a (step, node) pair reads its node's visit or
    its latest observation up to that step."""
    t_n, b, h = own.shape
    dev = own.device
    visited = stack_padded([s["visited"] for s in steps])  # [T, B, N]
    n = visited.shape[2]
    vt, vb, vs, ot, ob, os_, ok = ([] for _ in range(7))
    for t, s in enumerate(steps):
        if s["last"]:
            acting, s0, b_, slot, k = s["last"]
            vt.append(np.full(len(acting), t)), vb.append(acting), vs.append(s0)
            ot.append(np.full(len(b_), t)), ob.append(b_), os_.append(slot), ok.append(k)
    vt, vb, vs, ot, ob, os_, ok = (
        np.concatenate(x) if x else np.zeros(0, np.int64) for x in (vt, vb, vs, ot, ob, os_, ok)
    )
    # observations grouped by node (b, slot), in step order within a node: rank 1, 2, ... of each node's sightings
    node = ob * n + os_
    order = np.argsort(node, kind="stable")  # events are in step order, and the sort keeps it
    node_sorted = node[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = node_sorted[1:] != node_sorted[:-1]
    start = np.maximum.accumulate(np.where(first, np.arange(len(order)), 0))  # where each event's node begins
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order)) - start  # 0-based rank of each event among its node's sightings
    src = cands[torch.from_numpy(ot).to(dev), torch.from_numpy(ob).to(dev), torch.from_numpy(ok).to(dev)]  # [E, H]
    # table rows: 0 is zero (never seen), then the events' running means rank by rank, then the visits
    by_rank = np.argsort(rank, kind="stable")
    table_row = np.empty(len(rank), dtype=np.int64)
    table_row[by_rank] = 1 + np.arange(len(rank))
    prev_row = np.empty(len(order), dtype=np.int64)  # each event's predecessor in its node (rank - 1)
    prev_row[order[1:]] = order[:-1]
    parts, sums, summed = [own.new_zeros(1, h)], own.new_zeros(0, h), np.zeros(0, dtype=np.int64)
    for r in range(int(rank.max(initial=-1)) + 1):
        at = np.flatnonzero(rank == r)
        x = src.index_select(0, torch.from_numpy(at).to(dev))
        if r:  # plus the sum at each event's predecessor (``summed``: the rank r - 1 events, in order)
            x = sums.index_select(0, torch.from_numpy(np.searchsorted(summed, prev_row[at])).to(dev)) + x
        sums, summed = x, at
        parts.append(x / float(r + 1))
    vis_row = np.zeros((b, n), dtype=np.int64)
    vis_row[vb, vs] = 1 + len(rank) + np.arange(len(vb))  # a node is visited once (moves go to frontier nodes)
    parts.append(own[torch.from_numpy(vt).to(dev), torch.from_numpy(vb).to(dev)])
    table = torch.cat(parts)
    # per (step, episode, slot): its latest observation's row so far (later ranks have larger rows), or its visit
    latest = np.zeros((t_n, b * n), dtype=np.int64)
    latest[ot, node] = table_row
    latest = np.maximum.accumulate(latest, axis=0).reshape(t_n, b, n)
    index = np.where(visited, vis_row[None], latest).reshape(t_n * b, n)
    return NodeFeatures(table, torch.from_numpy(index).to(dev))
