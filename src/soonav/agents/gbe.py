"""GBE: graph-based exploration (paper section 4, SPEC section 6).

Each step the graph planner adds the current node (its panorama encoding) and its
neighbours (their candidate encodings, averaged over every sighting) to the node features
V and the edges E; M = GCN(V, E); the graph output is the mean of M over the current node
and its neighbours. An LSTM cell carries it over time (its input also holds the current
panorama encoding, which the neighbour average would otherwise dilute: it is what STOP rests on), cross-modal attention with the
instruction gives f~, and the action logits cover STOP plus every observed-but-unvisited
node: ``z_i = w . tanh(W [f~, f_ci + e(d_i)])``, where ``e(d_i)`` embeds the straight-line
distance from the current node to node ``i`` (known from GPS and the candidates' direction
and distance; without it the planner cannot tell a neighbour from a node across the house,
and every jump counts in the trajectory length). STOP is scored the same way as the current
node (its features, ``d = 0``) plus a learned offset (``agent.stop_scoring=current_node``):
stopping is "the node that matches the description is this one", learned from every
supervised move rather than from the rare STOP labels alone; ``constant`` scores STOP from
``f~`` and a learned vector only, which at short budgets barely tells a target from any
other node (measured: STOP chosen at 4-7% of target viewpoints vs 3% elsewhere).

Training: ``l1 IL + l2 A2C + l3 GE + L_loc`` plus the stop-recognition loss every learned
agent has; GE supervises the agent's own sampled trajectory with the exploration teacher
(``agent.ge_teacher``: the paper's frontier node nearest to a target, or the route-cost
``shortest_route``; STOP at a target).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from soonav.agents.base import (
    ActedRows,
    LearnedAgent,
    LossPool,
    Rollout,
    StepOutput,
    Trace,
    scatter_rows,
    stack_padded,
    trace_active,
)
from soonav.agents.encoders import ActionScorer, CandidateEncoder, CrossModalAttention
from soonav.agents.fast_ops import tanh
from soonav.agents.graph_planner import (
    GCN,
    GraphMemory,
    NodeFeatures,
    joined_hops,
    normalised_adjacency_np,
    read_out_hops,
    replayed_nodes,
    snapshot,
)
from soonav.datasets.episode import Episode
from soonav.env import Observation, SoonEnv


def candidate_positions(obs: Observation) -> np.ndarray:
    """Where each candidate is ``[B, K, 3]``: the agent's position plus the candidate's distance along
    its direction (absolute heading = agent heading + relative heading)."""
    heading = obs.heading[:, None] + obs.cand_heading
    elevation = obs.cand_elevation
    direction = np.stack(
        [np.sin(heading) * np.cos(elevation), np.cos(heading) * np.cos(elevation), np.sin(elevation)], axis=2
    )
    return obs.position[:, None, :] + obs.cand_distance[:, :, None] * direction


@dataclass
class Plan:
    """What the graph planner gives the decision, per agent (N slots, padded)."""

    graph: torch.Tensor  # f_g [B, H]: mean of M over the current node and its neighbours
    features: torch.Tensor  # V [B, N, H]
    frontier: torch.Tensor  # [B, N] bool: observed, unvisited (the move actions)
    travel: torch.Tensor  # [B, N] straight-line metres from the current node
    current: torch.Tensor  # [B] int64: the current node's slot
    slots: np.ndarray  # [B, N] int64: each slot's graph node (-1 padding)


class GBE(LearnedAgent):
    """The graph planner agent with imitation, A2C and graph-based exploration."""

    name = "gbe"
    defaults = {"il": 1.0, "rl": 1.0, "ge": 1.0, "loc": 1.0, "aux": 0.0, "stop": 1.0}

    def build(self, h: int) -> None:
        self.cands = CandidateEncoder(self.view_dim + self.angle_dim, h, self.config.dropout)
        self.node_proj = nn.Linear(h, h)  # panorama encoding -> node feature space
        self.gcn = GCN(h, self.config.gcn_layers)
        self.cell = nn.LSTMCell(2 * h, h)  # input: graph output and the current panorama encoding
        self.cross = CrossModalAttention(h)
        self.scorer = ActionScorer(h)
        self.travel = nn.Linear(2, h)  # frontier distance features -> node feature space
        self.value_head = nn.Linear(h, 1)
        self.memory: GraphMemory | None = None

    def reset(self, episodes: list[Episode]) -> None:
        super().reset(episodes)
        self.memory = GraphMemory(len(episodes), self.config.hidden, self.device)
        self.h = self.summary
        self.c = torch.zeros_like(self.summary)

    def step(self, obs: Observation) -> StepOutput:
        """One decision for the agents still going (a finished episode's row: -1e9 logits, zero outputs)."""
        b = len(obs)
        rows = np.flatnonzero(~obs.done)
        at = torch.from_numpy(rows).to(self.device)
        views, cands = self.encode(obs, rows)  # [R, 36, H], [R, K, H]
        own = tanh(self.node_proj(self.drop(self.views(views, self.summary[at]), "pool", rows)))
        own_all = scatter_rows(own, at, b)
        plan = self.plan(obs, own_all, scatter_rows(cands, at, b))
        self.h, self.c = self.cell(torch.cat([plan.graph, own_all], dim=1), (self.h, self.c))
        state = self.cross(self.h[at], self.ctx[at], self.ctx_mask[at])
        scored = self.score(state, plan.features[at], plan.travel[at], plan.frontier[at], plan.current[at])
        logits = scatter_rows(scored, at, b, -1e9)
        nodes = np.concatenate([np.full((b, 1), -1, dtype=np.int64), plan.slots], axis=1)
        if self.trace is not None:  # a traced rollout only chooses: its replay computes the state, views and value
            return StepOutput(logits, nodes, None, None)
        value = scatter_rows(self.value_head(state).squeeze(1), at, b)
        return StepOutput(logits, nodes, scatter_rows(state, at, b), scatter_rows(views, at, b), value)

    def score(
        self, state: torch.Tensor, features: torch.Tensor | NodeFeatures, travel: torch.Tensor, frontier: torch.Tensor,
        current: torch.Tensor,
    ) -> torch.Tensor:  # fmt: skip
        """Logits ``[B, 1 + N]``: STOP, then every slot (frontier slots only are allowed; the others are not
        computed)."""
        b = len(state)
        rows, cols = frontier.nonzero(as_tuple=True)
        stop_here = self.config.stop_scoring == "current_node"  # "stop here" is scored like "go to" the current node
        if stop_here:  # the current slots first, then the frontier's
            rows, cols = torch.cat([torch.arange(b, device=state.device), rows]), torch.cat([current, cols])
        d = travel[rows, cols].unsqueeze(1)
        nodes_in = features[rows, cols] + self.travel(torch.cat([d / 10.0, 1.0 / (1.0 + d)], dim=1))
        here = None
        if stop_here:
            here, nodes_in, rows, cols = nodes_in[:b], nodes_in[b:], rows[b:], cols[b:]
        return self.scorer.entries(state, nodes_in, rows, cols, frontier.shape[1], here)

    def plan(self, obs: Observation, own: torch.Tensor | None, cands: torch.Tensor | None) -> Plan | None:
        """Update the explored graph with this step (``own [B, H]``, ``cands [B, K, H]``) and read it
        (None without encodings: the graph's bookkeeping only, recorded for the replay)."""
        assert self.memory is not None, "reset() first"
        mem = self.memory
        mem.update(~obs.done, obs.node, obs.cand_node, own, cands, obs.position, candidate_positions(obs))
        snap = {
            **snapshot(mem), "local": mem.local(), "frontier": mem.frontier(),
            "travel": mem.travel().astype(np.float32), "current": mem.current.copy(),
        }  # fmt: skip
        snap.update(self.graph_record(mem, snap["local"], ~obs.done))
        if self.trace is not None:  # what the replay needs to rebuild this step's graph
            self.trace.steps[-1].update(snap)
        if own is None:
            return None
        feats, mask = mem.features()
        dev = self.device
        graph = self.graph_read_out(feats, mask, snap, ~obs.done)
        active = torch.from_numpy(~obs.done).to(dev)[:, None]
        return Plan(
            graph=graph,
            features=feats,
            frontier=torch.from_numpy(snap["frontier"]).to(dev) & active,
            travel=torch.from_numpy(snap["travel"]).to(dev),
            current=torch.from_numpy(snap["current"]).to(dev),
            slots=snap["slots"],
        )

    def graph_record(self, mem: GraphMemory, local: np.ndarray, active: np.ndarray) -> dict:
        """What a step keeps of the explored graph for its read-out and its replay: the GCN's
        :class:`ReadOutHops` over the row-normalised ``A + I`` (``local [B, N]``, the episodes still going
        ``active [B]``: a finished episode's graph is not computed)."""
        n = mem.size
        valid = mem.slot_nodes() >= 0
        adjacency = normalised_adjacency_np(mem.adj[:, :n, :n], valid)
        return {"hops": read_out_hops(adjacency, local, valid & active[:, None], len(self.gcn.layers))}

    def graph_read_out(self, feats: torch.Tensor, mask: torch.Tensor, snap: dict, active: np.ndarray) -> torch.Tensor:
        """The graph output ``f_g [B, H]`` of this step's node features ``feats [B, N, H]`` (slot ``mask [B, N]``)
        and its :meth:`graph_record`."""
        return self.gcn.read_out(feats, snap["hops"], len(feats))

    def lean_step(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        self.record_inputs(obs)
        self.plan(obs, None, None)
        assert self.memory is not None
        mem, b = self.memory, len(obs)
        nodes = np.concatenate([np.full((b, 1), -1, dtype=np.int64), mem.slot_nodes()], axis=1)
        return nodes, np.concatenate([np.ones((b, 1), dtype=bool), mem.frontier()], axis=1)

    def replay(self, trace: Trace) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, ActedRows, list[dict]]:
        """All steps at once: node features rebuilt from every step's encodings (cumulative candidate
        means, own encodings from the visit on), one GCN over the graphs, one LSTM pass. Only the (step,
        episode) pairs that acted are computed (an episode's steps after it ended hold -1e9 logits, value 0)."""
        steps, b, h, dev = trace.steps, len(self.episodes), self.config.hidden, self.device
        t_n = len(steps)
        acted = trace_active(steps)  # [T, B]
        picked = torch.from_numpy(np.flatnonzero(acted)).to(dev)  # R rows of the flat T B grid
        episode = picked % b
        views_r, cands_r = self.encode_replay(trace, acted)  # [R, 36, H], [R, K, H]
        pooled = self.views(views_r, self.summary[episode])
        mask = self.replay_mask("pool", pooled.new_empty(t_n, b, h))
        if mask is not None:
            pooled = pooled * mask.view(t_n * b, h)[picked]
        own_r = tanh(self.node_proj(pooled))
        own = scatter_rows(own_r, picked, t_n * b).view(t_n, b, h)
        cands = scatter_rows(cands_r, picked, t_n * b).view(t_n, b, *cands_r.shape[1:])
        feats = replayed_nodes(steps, own, cands)[picked]  # [R, N] of H: read where the GCN and scorer do
        n = feats.shape[1]
        row = np.cumsum(acted.reshape(-1)).reshape(t_n, b) - 1  # each acting (step, episode)'s row of R
        hops = joined_hops([s["hops"] for s in steps], list(row))
        graph_r = self.gcn.read_out(feats, hops, len(picked))
        graph = scatter_rows(graph_r, picked, t_n * b).view(t_n, b, h)
        cell = self.cell
        hs = torch.lstm(
            torch.cat([graph, own], dim=2), (self.summary[None], torch.zeros_like(self.summary)[None]),
            [cell.weight_ih, cell.weight_hh, cell.bias_ih, cell.bias_hh], True, 1, 0.0, self.training, False, False,
        )[0]  # fmt: skip
        state = self.cross.over_steps(hs, self.ctx, self.ctx_mask).reshape(t_n * b, h)[picked]
        travel = torch.from_numpy(stack_padded([s["travel"] for s in steps])).to(dev).view(t_n * b, n)[picked]
        frontier = torch.from_numpy(stack_padded([s["frontier"] for s in steps])).to(dev).view(t_n * b, n)[picked]
        current = torch.from_numpy(np.stack([s["current"] for s in steps])).to(dev).view(-1)[picked]
        logits_r = self.score(state, feats, travel, frontier, current)
        logits = scatter_rows(logits_r, picked, t_n * b, -1e9).view(t_n, b, n + 1)
        values = scatter_rows(self.value_head(state).squeeze(1), picked, t_n * b).view(t_n, b)
        states = scatter_rows(state, picked, t_n * b).view(t_n, b, h)
        views = ActedRows(views_r, np.flatnonzero(acted), b)  # the localisation loss reads the stops' only
        return logits, values, states, views, [{} for _ in steps]

    def rollout_loss(self, env: SoonEnv, episodes: list[Episode]) -> tuple[torch.Tensor, dict[str, float]]:
        il, sampled = self.training_rollouts(env, episodes, self.rollout)
        return self.losses(*self.loss_roles(il, sampled))

    def training_rollouts(self, env: SoonEnv, episodes: list[Episode], run: Callable) -> tuple[Any, Any]:
        """The teacher-forced rollout (when IL trains) and the sampled one (when A2C or GE does), each ``run(env,
        episodes, mode, teacher)`` (:meth:`rollout`, or :meth:`trace_rollout`), None when not needed."""
        il = run(env, episodes, "teacher", "reference") if self.weight("il") > 0 else None
        explore = self.weight("rl") > 0 or self.weight("ge") > 0
        return il, run(env, episodes, "sample", self.config.ge_teacher) if explore else None

    def loss_roles(self, il: Rollout | None, sampled: Rollout | None) -> tuple:
        """:meth:`losses`'s ``il``, ``rl`` and ``ge`` arguments of the two rollouts."""
        explores = sampled is not None
        return (
            (il,) if il is not None else (),
            sampled if explores and self.weight("rl") > 0 else None,
            sampled if explores and self.weight("ge") > 0 else None,
        )

    def backward(self, env: SoonEnv, episodes: list[Episode]) -> dict[str, float]:
        """:meth:`rollout_loss`'s gradient one rollout's graph at a time: both rollouts run without gradients
        first (the sampled one does not depend on the other), the stop and localisation terms are normalised over
        both (:class:`LossPool`), then each is replayed and its part of the loss back-propagated before the next:
        the same sum, about half the activations held."""
        il, sampled = self.training_rollouts(env, episodes, self.trace_rollout)
        traced = [t for t in (il, sampled) if t is not None]
        pool = LossPool.of([t.rollout for t in traced], self.config.stop_recognition)
        logs: dict[str, float] = {}
        for part in traced:
            rec = self.replay_rollout(part)
            loss, part_logs = self.losses(*self.loss_roles(rec if part is il else None, None if part is il else rec),
                                          pool=pool)  # fmt: skip
            loss.backward()
            for key, value in part_logs.items():  # the loss and its terms sum over the parts
                logs[key] = logs.get(key, 0.0) + value if key.startswith("loss") else value
            part.rollout = Rollout()  # its graph is spent: let the next part's replay have the memory
            del rec, loss
        return logs


class GBENoGE(GBE):
    """GBE without graph-based exploration (GE weight 0)."""

    name = "gbe_no_ge"
    defaults = {"il": 1.0, "rl": 1.0, "ge": 0.0, "loc": 1.0, "aux": 0.0, "stop": 1.0}
