"""GBE as the paper writes it (section 4), and our additions one at a time (``agent.additions``).

The paper's agent: node features V (a visited node: its panorama encoding; an observed one: the
mean of its candidate features), M = GCN(V, E) with the plain Kipf-Welling layers
``x <- relu(A_hat x W)``, the graph output f_t = mean of M over the current node and its
neighbours, cross-modal attention with the instruction gives f~_t, and the logits are linear:
``z_i = W_nav [f~_t, f_ci]`` over STOP (a learned constant candidate) and the frontier nodes.
Note that in a linear score the f~ half is the same for every candidate and cancels in the
softmax: the words act only through the node features (the views attended with the
instruction's summary and their grounding in its words). Losses: IL + A2C + GE + localisation;
no stop-recognition loss.

``agent.additions`` turns on what our ``gbe`` adds (:data:`soonav.config.GBE_ADDITIONS`):
``cell`` an LSTM cell over [f_t, current panorama] before the attention, ``residual`` GCN
layers ``x <- x + relu(A_hat x W)``, ``mlp_scorer`` ``z_i = w . tanh(W [f~, f_ci])``,
``travel`` the straight-line distance embedding added to each node, ``current_stop`` STOP scored
as the current node plus a learned offset, ``stop_loss`` the class-balanced stop-recognition
loss. All six together are ``gbe`` (same computation).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from soonav.agents.base import StepOutput, Trace, stack_padded
from soonav.agents.encoders import ActionScorer, CandidateEncoder, CrossModalAttention
from soonav.agents.gbe import GBE
from soonav.agents.graph_planner import GCN, GraphMemory, normalised_adjacency, replayed_features
from soonav.env import Observation


class PlainGCN(GCN):
    """``x <- relu(A_hat x W)`` for every layer (no residual connection)."""

    def forward(self, features: torch.Tensor, adjacency: torch.Tensor) -> torch.Tensor:
        x = features
        for layer in self.layers:
            x = torch.relu(torch.bmm(adjacency, layer(x)))
        return x

    def local_mean(
        self, features: torch.Tensor, adjacency: torch.Tensor, local: torch.Tensor, rows: torch.Tensor | None = None
    ) -> torch.Tensor:
        """The mean of :meth:`forward` over the ``local`` rows ``[B, H]`` (the last layer at those rows only;
        every node computed, whatever ``rows`` allows)."""
        x = features
        for layer in self.layers[:-1]:
            x = torch.relu(torch.bmm(adjacency, layer(x)))
        if self.layers:
            x = torch.relu(self.layers[-1](torch.bmm(adjacency, x)))  # A (x W + b) = (A x) W + b: rows of A sum to 1
        weight = local.to(x.dtype)
        return torch.bmm(weight.unsqueeze(1), x).squeeze(1) / weight.sum(1, keepdim=True).clamp(min=1.0)


class LinearScorer(nn.Module):
    """``z_i = W [f~, f_ci]`` over STOP (a learned candidate, plus ``stop`` when given) and the candidates."""

    def __init__(self, hidden: int):
        super().__init__()
        self.stop = nn.Parameter(torch.zeros(hidden))
        self.score = nn.Linear(2 * hidden, 1)

    def forward(
        self, state: torch.Tensor, candidates: torch.Tensor, mask: torch.Tensor, stop: torch.Tensor | None = None
    ) -> torch.Tensor:
        batch, h = state.shape
        stop_cand = self.stop.expand(batch, -1) if stop is None else self.stop + stop
        cands = torch.cat([stop_cand.unsqueeze(1), candidates], dim=1)
        w = self.score.weight[0]
        logits = (state @ w[:h]).unsqueeze(1) + cands @ w[h:] + self.score.bias
        full = torch.cat([torch.ones(batch, 1, dtype=torch.bool, device=mask.device), mask], dim=1)
        return logits.masked_fill(~full, -1e9)


class GBEPaper(GBE):
    """The paper's GBE; ``agent.additions`` adds ours one by one."""

    name = "gbe_paper"
    defaults = {"il": 1.0, "rl": 1.0, "ge": 1.0, "loc": 1.0, "aux": 0.0, "stop": 0.0}

    def has(self, addition: str) -> bool:
        """Whether ``agent.additions`` turns this addition on."""
        return addition in self.config.additions

    def weight(self, name: str) -> float:
        if name == "stop" and self.config.stop_weight is None:
            return 1.0 if self.has("stop_loss") else 0.0
        return super().weight(name)

    def build(self, h: int) -> None:
        self.cands = CandidateEncoder(self.view_dim + self.angle_dim, h, self.config.dropout)
        self.node_proj = nn.Linear(h, h)
        self.gcn = (GCN if self.has("residual") else PlainGCN)(h, self.config.gcn_layers)
        self.cell = nn.LSTMCell(2 * h, h) if self.has("cell") else None
        self.cross = CrossModalAttention(h)
        self.scorer = ActionScorer(h) if self.has("mlp_scorer") else LinearScorer(h)
        self.travel = nn.Linear(2, h) if self.has("travel") else None
        self.value_head = nn.Linear(h, 1)
        self.memory: GraphMemory | None = None

    def step(self, obs: Observation) -> StepOutput:
        views, cands = self.encode(obs)
        own = torch.tanh(self.node_proj(self.drop(self.views(views, self.summary), "pool")))
        plan = self.plan(obs, own, cands)
        if self.cell is not None:
            self.h, self.c = self.cell(torch.cat([plan.graph, own], dim=1), (self.h, self.c))
            query = self.h
        else:
            query = plan.graph
        state = self.cross(query, self.ctx, self.ctx_mask)
        logits = self.score(state, plan.features, plan.travel, plan.frontier, plan.current)
        nodes = np.concatenate([np.full((len(obs), 1), -1, dtype=np.int64), plan.slots], axis=1)
        return StepOutput(logits, nodes, state, views, self.value_head(state).squeeze(1))

    def score(
        self, state: torch.Tensor, features: torch.Tensor, travel: torch.Tensor, frontier: torch.Tensor,
        current: torch.Tensor,
    ) -> torch.Tensor:  # fmt: skip
        nodes_in = features
        if self.travel is not None:
            d = travel.unsqueeze(2)
            nodes_in = features + self.travel(torch.cat([d / 10.0, 1.0 / (1.0 + d)], dim=2))
        here = nodes_in[torch.arange(len(state), device=state.device), current] if self.has("current_stop") else None
        return self.scorer(state, nodes_in, frontier, here)

    def graph_record(self, mem: GraphMemory, local: np.ndarray, active: np.ndarray) -> dict:
        """The explored edges ``[B, N, N]`` (the replay's dense GCN reads them)."""
        n = mem.size
        return {"adjacency": mem.adj[:, :n, :n].copy()}

    def graph_read_out(self, feats: torch.Tensor, mask: torch.Tensor, snap: dict, active: np.ndarray) -> torch.Tensor:
        adjacency = normalised_adjacency(torch.from_numpy(snap["adjacency"]).to(self.device), mask)
        rows = mask & torch.from_numpy(active).to(self.device)[:, None]  # a finished episode's graph is not computed
        return self.gcn.local_mean(feats, adjacency, torch.from_numpy(snap["local"]).to(self.device), rows)

    def replay(self, trace: Trace) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, list[dict]]:
        """All steps at once, as :meth:`GBE.replay`, with the paper's pieces."""
        steps, b, h, dev = trace.steps, len(self.episodes), self.config.hidden, self.device
        t_n = len(steps)
        views, cands = self.encode_replay(trace)
        pooled = self.views(views.view(t_n * b, 36, h), self.summary.repeat(t_n, 1)).view(t_n, b, h)
        own = torch.tanh(self.node_proj(self.replay_drop(pooled, "pool")))
        feats, adjacency, valid, local = self.replay_graph(steps, own, cands)
        graph = self.gcn.local_mean(feats, normalised_adjacency(adjacency, valid), local).view(t_n, b, h)
        if self.cell is not None:
            cell = self.cell
            query = torch.lstm(
                torch.cat([graph, own], dim=2), (self.summary[None], torch.zeros_like(self.summary)[None]),
                [cell.weight_ih, cell.weight_hh, cell.bias_ih, cell.bias_hh], True, 1, 0.0, self.training, False,
                False,
            )[0]  # fmt: skip
        else:
            query = graph
        state = self.cross.over_steps(query, self.ctx, self.ctx_mask).reshape(t_n * b, h)
        n = feats.shape[1]
        travel = torch.from_numpy(stack_padded([s["travel"] for s in steps])).to(dev).view(t_n * b, n)
        frontier = torch.from_numpy(stack_padded([s["frontier"] for s in steps])).to(dev).view(t_n * b, n)
        current = torch.from_numpy(np.stack([s["current"] for s in steps])).to(dev).view(-1)
        logits = self.score(state, feats, travel, frontier, current).view(t_n, b, n + 1)
        values = self.value_head(state).view(t_n, b)
        return logits, values, state.view(t_n, b, h), views, [{} for _ in steps]

    def replay_graph(
        self, steps: list[dict], own: torch.Tensor, cands: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Every step's node features ``[T B, N, H]``, adjacency, slot mask and local rows, from the trace."""
        t_n, b, h = own.shape
        dev = own.device
        feats = replayed_features(steps, own, cands)
        n = feats.shape[2]
        feats = feats.view(t_n * b, n, h)
        slots = stack_padded([s["slots"] for s in steps], -1)
        adjacency = torch.from_numpy(stack_padded([s["adjacency"] for s in steps])).to(dev).view(t_n * b, n, n)
        valid = torch.from_numpy(slots >= 0).to(dev).view(t_n * b, n)
        local = torch.from_numpy(stack_padded([s["local"] for s in steps])).to(dev).view(t_n * b, n)
        return feats, adjacency, valid, local
