"""Graph transformer (beyond the paper): DUET-style dual-scale planning (Chen et al., CVPR 2022).

* Language: frozen MiniLM token embeddings (cached per instruction) through a small trainable
  adapter (``agent.pretrained_language``; off: the shared LSTM over learned embeddings). MiniLM
  also embeds every feature channel's name (object categories, attributes, rooms): a view's
  name features are its channels times their name embeddings, and a channel's relevance to
  the instruction is its name's best cosine with any instruction word, so "couch" in the
  text grounds a "sofa" in view.
* Nodes: GBE's graph memory (a visited node: its attended panorama; an observed one: the mean
  of its candidate encodings), plus visited and travel embeddings.
* Global branch (``agent.global_branch``): transformer layers over the explored map and a STOP
  token, self-attention biased by the travel distance (metres over explored edges) and the hop
  count between nodes, cross-attending to the instruction; one score per node, STOP included.
* Local branch: a transformer layer over the current panorama (36 views, the candidates, a
  STOP and an "elsewhere" token) cross-attending to the instruction; a candidate's score is its
  node's, other frontier nodes get the "elsewhere" score less a learned cost per metre.
* Target name (``agent.target_name``, ours, off by default): a learned head over the contextual tokens names
  the instruction's target among the category channels (:mod:`soonav.agents.target_name`); its probabilities
  replace the word-match relevance of those channels.
* Fusion: a learned per-step gate between the two branches' scores; the localisation head reads
  the two STOP tokens' state and the views.

Training: teacher-forced episodes (reference path) plus DAgger-style sampled rollouts labelled
at the agent's own positions by the shortest route to the nearest target (``shortest_route``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from soonav.agents.base import LearnedAgent, StepOutput, scatter_rows
from soonav.agents.encoders import CandidateEncoder, WordGrounding, nonzeros_product
from soonav.agents.fast_ops import Dropout, Embedding
from soonav.agents.gbe import candidate_positions
from soonav.agents.graph_planner import GraphMemory
from soonav.agents.language import DIM, PretrainedText
from soonav.agents.target_name import TargetName
from soonav.agents.text import Vocab, instruction_text
from soonav.config import AgentConfig, ConfigError
from soonav.datasets.episode import Episode
from soonav.env import Observation, SoonEnv

#: Hop counts embedded in the attention bias (farther and unreachable share the last buckets).
HOPS = 8
#: Travel metres beyond which the bias no longer grows (and DUET's scale of metres in the position features).
FAR = 30.0
#: DUET's scale of hops in the position features (``MAX_STEP``).
STEPS = 10.0


def node_position_features(
    position: np.ndarray, current: np.ndarray, heading: np.ndarray, metres: np.ndarray, hops: np.ndarray
) -> np.ndarray:
    """DUET's position features ``[R, N, 7]`` of the map slots seen from each agent's node (``gmap_pos_fts``):
    sin and cos of the heading to the slot relative to the agent's ``heading [R]`` and of its elevation, the
    straight-line metres over 30, and the explored route's metres and hops from the agent over 30 and 10.
    ``position [R, N, 3]`` (slot positions), ``current [R]`` (the agent's slot), ``metres``/``hops [R, N]`` (from
    the agent's slot; inf where no explored route: counted as 30 m and 10 hops). The agent's own slot: heading
    and elevation 0."""
    r = np.arange(len(position))
    d = position - position[r, current][:, None, :]
    line = np.linalg.norm(d, axis=2)
    here = line < 1e-6
    rel_heading = np.where(here, 0.0, np.arctan2(d[..., 0], d[..., 1]) - heading[:, None])
    elevation = np.where(here, 0.0, np.arcsin(np.clip(d[..., 2] / np.maximum(line, 1e-8), -1.0, 1.0)))
    route = np.where(np.isfinite(metres), metres, FAR) / FAR
    steps = np.where(np.isfinite(hops), hops, STEPS) / STEPS
    feats = [np.sin(rel_heading), np.cos(rel_heading), np.sin(elevation), np.cos(elevation), line / FAR, route, steps]
    return np.stack(feats, axis=2).astype(np.float32)


class ExploredPaths:
    """Shortest travel metres and hop counts between the slots of the explored graphs, kept exact
    as edges are added (one ``min`` update of each episode's matrix per step)."""

    def __init__(self, batch: int):
        self.batch = batch
        self.metres = np.zeros((batch, 0, 0))
        self.hops = np.zeros((batch, 0, 0))

    def _grow(self, n: int) -> None:
        old = self.metres.shape[1]
        if n <= old:
            return
        cap = max(n, 2 * old, 8)
        for name in ("metres", "hops"):
            grown = np.full((self.batch, cap, cap), np.inf)
            grown[:, np.arange(cap), np.arange(cap)] = 0.0
            grown[:, :old, :old] = getattr(self, name)
            setattr(self, name, grown)

    def add(self, memory: GraphMemory) -> None:
        """Add the edges of the memory's last update: in each episode, from its current node ``u`` to each
        candidate ``v_j`` (length ``c_j``). Every new edge ends at ``u`` and a shortest path visits ``u`` once at
        most, so a shortest path from ``x`` to ``u`` holds a new edge only as its last one: with ``d`` the distances
        before, ``d'(x, u) = min(d(x, u), min_j d(x, v_j) + c_j)``; a path through ``u`` is two such halves, so
        ``d'(x, y) = min(d(x, y), d'(x, u) + d'(u, y))`` (undirected). One pass over the matrix a step, whatever the
        number of new edges (the same distances as adding the edges one by one, to float rounding)."""
        self._grow(memory.nodes.shape[1])
        if not memory.last:
            return
        _, _, ob, os_, _ = memory.last
        if not ob.size:
            return
        us = memory.current[ob]
        length = np.maximum(np.linalg.norm(memory.position[ob, us] - memory.position[ob, os_], axis=1), 1e-3)
        n = memory.size
        episodes, first = np.unique(ob, return_index=True)  # ob is grouped by episode (row-major)
        counts = np.diff(np.append(first, len(ob)))
        row = np.repeat(np.arange(len(episodes)), counts)  # each edge's episode among ``episodes``
        rank = np.arange(len(ob)) - first[row]  # and its rank within it
        u, e = us[first], np.arange(len(episodes))
        for name, cost in (("metres", length), ("hops", np.ones(len(ob)))):
            full = getattr(self, name)
            d = full[episodes, :n, :n]  # [E, n, n]
            via = np.full((len(episodes), int(counts.max()), n), np.inf)
            via[row, rank] = cost[:, None] + d[row, os_]  # c_j + d(v_j, y)
            to_u = np.minimum(d[e, u], via.min(axis=1))  # d'(u, y) [E, n]
            full[episodes, :n, :n] = np.minimum(d, to_u[:, :, None] + to_u[:, None, :])

    def read(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Metres and hops ``[B, n, n]`` between the first ``n`` slots (inf: not connected yet)."""
        return self.metres[:, :n, :n], self.hops[:, :n, :n]


class Packing:
    """The tokens of a padded ``[R, Q]`` layout that exist (``mask``, row-major), as one ``[T, ...]`` block:
    per-token layers (projections, feed-forward, norms) run on the ``T`` tokens only, attention on the padded
    layout (:meth:`pad`; the missing keys are masked, so the tokens' values are the padded computation's)."""

    def __init__(self, mask: np.ndarray, device: torch.device):
        self.shape = mask.shape
        self.index = torch.from_numpy(np.flatnonzero(mask)).to(device)
        counts = mask.sum(1)
        #: Each row's first token in the block (every row has one: its STOP).
        self.first = torch.from_numpy(np.cumsum(counts) - counts).to(device)

    def pack(self, x: torch.Tensor) -> torch.Tensor:
        """``x [R, Q, ...]`` -> the tokens ``[T, ...]``."""
        return x.reshape(self.shape[0] * self.shape[1], *x.shape[2:])[self.index]

    def pad(self, x: torch.Tensor) -> torch.Tensor:
        """The tokens ``x [T, ...]`` -> ``[R, Q, ...]`` (zeros where there is no token)."""
        out = x.new_zeros(self.shape[0] * self.shape[1], *x.shape[1:]).index_copy(0, self.index, x)
        return out.view(*self.shape, *x.shape[1:])


class Attention(nn.Module):
    """Multi-head attention with an additive bias ``[B, heads, Q, K]`` (or a key mask ``[B, K]``)."""

    def __init__(self, hidden: int, heads: int):
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(hidden, hidden)
        self.kv = nn.Linear(hidden, 2 * hidden)
        self.out = nn.Linear(hidden, hidden)

    def keys_values(
        self, memory: torch.Tensor, packing: Packing | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
        """Per-head keys and values ``[B, heads, M, H / heads]`` of ``memory [B, M, H]`` (cacheable), or of the
        tokens ``memory [T, H]`` of ``packing``'s layout (zeros where there is none)."""
        kv = self.kv(memory)
        if packing is not None:
            kv = packing.pad(kv)
        b, _, h2 = kv.shape
        k, v = kv.view(b, -1, self.heads, h2 // self.heads).transpose(1, 2).chunk(2, dim=3)
        return k, v

    def forward(
        self,
        x: torch.Tensor,
        memory: torch.Tensor | tuple[torch.Tensor, torch.Tensor],
        bias: torch.Tensor | None = None,
        keys: torch.Tensor | None = None,
        packing: Packing | None = None,
    ) -> torch.Tensor:
        """Attend from ``x [B, Q, H]`` (or ``packing``'s tokens ``[T, H]``: the output is its tokens' too) over
        ``memory [B, M, H]`` (or its :meth:`keys_values`)."""
        q = self.q(x)
        if packing is not None:
            q = packing.pad(q)
        b, q_len, h = q.shape
        q = q.view(b, q_len, self.heads, h // self.heads).transpose(1, 2)
        k, v = self.keys_values(memory) if isinstance(memory, torch.Tensor) else memory
        if keys is not None:
            mask = torch.zeros(b, 1, 1, k.shape[2], dtype=q.dtype, device=q.device)
            mask = mask.masked_fill(~keys[:, None, None, :], -1e9)
            bias = mask if bias is None else bias + mask
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=bias)  # no attention dropout: 5x slower on CPU
        out = out.transpose(1, 2).reshape(b, q_len, h)
        return self.out(out if packing is None else packing.pack(out))


class CrossLayer(nn.Module):
    """Post-norm transformer layer: biased self-attention, cross-attention to the words, feed-forward
    (dropout on the feed-forward output only: each dropout mask costs as much as the matmul on a CPU)."""

    def __init__(self, hidden: int, heads: int, dropout: float):
        super().__init__()
        self.own = Attention(hidden, heads)
        self.cross = Attention(hidden, heads)
        self.ffn = nn.Sequential(nn.Linear(hidden, 2 * hidden), nn.GELU(), nn.Linear(2 * hidden, hidden))
        self.norms = nn.ModuleList(nn.LayerNorm(hidden) for _ in range(3))
        self.drop = Dropout(dropout)

    def forward(
        self, x: torch.Tensor, bias: torch.Tensor | None, keys: torch.Tensor | None,
        ctx: torch.Tensor | tuple[torch.Tensor, torch.Tensor], ctx_mask: torch.Tensor,
        context: torch.Tensor | tuple[torch.Tensor, torch.Tensor] | None = None, packing: Packing | None = None,
    ) -> torch.Tensor:  # fmt: skip
        """``x [B, Q, H]`` attends over itself (or ``context [B, M, H]`` whose first Q rows are ``x``, or its
        keys and values; ``keys`` masks them, ``bias`` adds to the scores) and over the words ``ctx`` (or their
        cached keys and values). With ``packing``, ``x [T, H]`` is its layout's tokens (so is the output)."""
        if context is None:
            context = x if packing is None else self.own.keys_values(x, packing)
        x = self.norms[0](x + self.own(x, context, bias, keys, packing))
        x = self.norms[1](x + self.cross(x, ctx, keys=ctx_mask, packing=packing))
        return self.norms[2](x + self.drop(self.ffn(x)))


class NameGrounding(WordGrounding):
    """:class:`WordGrounding` whose relevance comes from the name embeddings' match with the words
    (:meth:`PretrainedText.matches`) instead of the learned word embedding: every channel with a
    name takes part, whether or not the training instructions ever use that word."""

    def __init__(self, channels: Sequence[tuple[str, str]]):
        nn.Module.__init__(self)
        names = list(dict.fromkeys(block for block, _ in channels))
        onehot = np.zeros((len(channels), len(names)), dtype=np.float32)
        for i, (block, words) in enumerate(channels):
            if words:
                onehot[i, names.index(block)] = 1.0
        self.register_buffer("blocks", torch.from_numpy(onehot))  # [D, G]
        self.scale = nn.Parameter(torch.tensor(10.0))
        self.shift = nn.Parameter(torch.tensor(0.75))

    def relevance_from(self, match: torch.Tensor) -> torch.Tensor:
        """``[B, D]`` relevance from each channel name's best cosine with the words ``match [B, D]``."""
        return torch.sigmoid(self.scale * (match - self.shift)) * self.blocks.sum(1)


class GraphTransformer(LearnedAgent):
    """Dual-scale graph transformer with frozen pretrained language (see the module docstring)."""

    name = "graph_transformer"
    defaults = {"il": 1.0, "rl": 0.0, "ge": 1.0, "loc": 1.0, "aux": 0.0, "stop": 1.0}
    #: Every step runs with gradients. A batched replay (GBE's: act without gradients, then one pass over all
    #: ``T * B`` decisions) measured 0.84x the per-step rollout's episodes/s and twice its peak memory here
    #: (fao-synth, batch 16, one thread): every step's graph is padded to the last step's size.
    replays = False
    returns_to_best_stop = True  # DUET's end of a greedy episode
    #: Whether a step computes the acting agents' rows only (a finished episode's later steps are half the
    #: rows of a training batch's rollouts); False computes every row, the same values where they act.
    compact = True
    #: Whether the transformers' per-token layers run on the tokens that exist only (:class:`Packing`: the
    #: explored nodes of each graph, the real candidates; on fao-reverie a third of the graph's padded slots
    #: and more than half of the candidates' are padding) and the names read the views' nonzeros; False runs
    #: them on the padded layouts, the same values.
    packed = True

    def __init__(
        self,
        config: AgentConfig,
        vocab: Vocab,
        feature_dim: int,
        angle_dim: int,
        channels: Sequence[tuple[str, str]] | None = None,
    ):
        if config.hidden % config.heads:
            raise ConfigError(f"agent.hidden ({config.hidden}) must be a multiple of agent.heads ({config.heads})")
        self._channels = list(channels) if channels else None
        super().__init__(config, vocab, feature_dim, angle_dim, channels)

    def build(self, h: int) -> None:
        cfg = self.config
        self.cands = CandidateEncoder(self.view_dim + self.angle_dim, h, cfg.dropout)
        self.text: PretrainedText | None = None
        if cfg.pretrained_language:
            self.text = PretrainedText()
            self.language = None  # the frozen encoder replaces the LSTM
            self.adapter = nn.Sequential(nn.Linear(DIM, h), nn.LayerNorm(h))
            self.adapter_ffn = nn.Sequential(nn.Linear(h, 2 * h), nn.GELU(), nn.Linear(2 * h, h))
            self.summarise = nn.Linear(h, h)
            if self._channels is not None:
                names = self.text.phrases([words for _, words in self._channels])
                self.register_buffer("names", torch.from_numpy(names), persistent=False)  # [D, DIM]
                self.name_proj = nn.Linear(DIM, h, bias=False)
                if self.grounding is not None:
                    self.grounding = NameGrounding(self._channels)
        self.target_name: TargetName | None = None
        self.name_logits: torch.Tensor | None = None  # the last reset's, for the head's loss
        if cfg.target_name:
            if self.text is None or self._channels is None or not isinstance(self.grounding, NameGrounding):
                raise ConfigError(
                    "agent.target_name needs agent.pretrained_language=true, agent.object_words=true and object "
                    "features (named channels)"
                )
            self.target_name = TargetName(self._channels, self.names)
        self.visited_emb = Embedding(2, h)
        self.travel_proj = nn.Linear(2, h)
        # agent.node_positions: DUET's gmap_pos_embeddings (a linear map of the 7 features, then a layer norm)
        self.position_proj = nn.Sequential(nn.Linear(7, h), nn.LayerNorm(h)) if cfg.node_positions else None
        self.stop_token = nn.Parameter(torch.zeros(h))
        self.global_layers = nn.ModuleList(CrossLayer(h, cfg.heads, cfg.dropout) for _ in range(cfg.graph_layers))
        self.metre_bias = nn.Parameter(torch.ones(cfg.heads))
        self.hop_bias = Embedding(HOPS + 2, cfg.heads)
        nn.init.zeros_(self.hop_bias.weight)
        self.global_score = nn.Sequential(nn.Linear(h, h), nn.GELU(), nn.Linear(h, 1))
        self.local_tokens = nn.Parameter(torch.randn(2, h) * 0.02)  # STOP, elsewhere
        self.local_kind = nn.Embedding(2, h)  # candidate, view
        self.local_layer = CrossLayer(h, cfg.heads, cfg.dropout)
        self.local_score = nn.Sequential(nn.Linear(h, h), nn.GELU(), nn.Linear(h, 1))
        self.far_cost = nn.Parameter(torch.tensor(0.5))
        self.gate = nn.Linear(2 * h, 1)
        self.fuse_state = nn.Linear(2 * h, h)
        self.memory: GraphMemory | None = None
        self.paths: ExploredPaths | None = None

    # --- language -----------------------------------------------------------------------------
    def reset(self, episodes: list[Episode]) -> None:
        if self.text is None:
            super().reset(episodes)  # the LSTM over learned embeddings, the learned word grounding
        else:
            self.episodes = list(episodes)
            self.draw_channel_mask(len(episodes))
            texts = [instruction_text(ep, self.config.granularity) for ep in episodes]
            tokens = self.text.tokens(texts)
            width = max(len(t) for t in tokens)
            x = torch.zeros(len(texts), width, DIM)
            for b, t in enumerate(tokens):
                x[b, : len(t)] = t
            dev = self.device
            mask = (torch.arange(width)[None, :] < torch.tensor([len(t) for t in tokens])[:, None]).to(dev)
            ctx = self.adapter(x.to(dev))
            ctx = F.dropout(ctx + self.adapter_ffn(ctx), self.config.dropout, self.training)
            weights = mask.to(ctx.dtype)[..., None]
            summary = torch.tanh(self.summarise((ctx * weights).sum(1) / weights.sum(1).clamp(min=1.0)))
            relevance = None
            if isinstance(self.grounding, NameGrounding):
                match = torch.from_numpy(self.text.matches(texts, self.names.cpu().numpy())).to(dev)
                relevance = self.grounding.relevance_from(match)
            self.name_logits = None
            if self.target_name is not None and relevance is not None:
                self.name_logits = self.target_name(x.to(dev), mask)
                relevance = self.target_name.relevance(self.name_logits, relevance)
            if not self.config.use_language:
                ctx, summary = ctx * 0.0, summary * 0.0
                relevance = relevance * 0.0 if relevance is not None else None
            self.ctx, self.ctx_mask, self.summary, self.relevance = ctx, mask, summary, relevance
        self.memory = GraphMemory(len(episodes), self.config.hidden, self.device)
        self.paths = ExploredPaths(len(episodes))
        self.words: list[tuple[torch.Tensor, torch.Tensor]] | None = None
        self.words_at: tuple[bytes, list[tuple[torch.Tensor, torch.Tensor]]] | None = None
        self.table: torch.Tensor | None = None

    def word_keys(self, rows: np.ndarray) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """The instruction's keys and values for every layer's cross-attention (local first) at the batch rows
        ``rows`` (computed once per batch)."""
        if self.words is None:
            layers = [self.local_layer, *(self.global_layers if self.config.global_branch else ())]
            # contiguous once: a gather of the acting rows then copies whole rows (2.5x faster than from the views)
            self.words = [tuple(t.contiguous() for t in layer.cross.keys_values(self.ctx)) for layer in layers]
        if len(rows) == len(self.ctx):
            return self.words
        key = rows.tobytes()  # the acting rows change only when an episode ends: gather once per set
        if self.words_at is None or self.words_at[0] != key:
            at = torch.from_numpy(rows).to(self.device)
            self.words_at = (key, [(k[at], v[at]) for k, v in self.words])
        return self.words_at[1]

    # --- one decision ---------------------------------------------------------------------------
    def perceive(self, obs: Observation, rows: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """View tokens ``[R, 36, H]`` and candidate tokens ``[R, K, H]`` of the batch rows ``rows``: the shared
        encoders plus, with the pretrained language, the name embeddings of what each shows."""
        views, cands = self.encode(obs, rows)
        if hasattr(self, "name_proj") and self.config.use_vision:
            if self.table is None:  # once per batch: the weights change between batches only
                self.table = self.name_proj(self.names)  # [D, H]: each channel's name in the model's space
            table = self.table
            d = self.feature_dim
            if self.packed:  # from the nonzeros the encoder read: a candidate's features are its view's
                assert self.encoded is not None
                (row, col, val), cand_rows = self.encoded
                n, dev = 36 * len(rows), self.device
                index, weights = torch.from_numpy(col).to(dev), torch.from_numpy(val).to(dev)
                offsets = torch.from_numpy(np.searchsorted(row, np.arange(n))).to(dev)
                pre = nonzeros_product(table, row, index, weights, offsets, n)
                named = torch.tanh(torch.cat([pre, pre.new_zeros(1, pre.shape[1])]))  # padding: the zero row
                at = torch.from_numpy(np.where(cand_rows >= 0, cand_rows, n)).to(dev)
                return views + named[:n].view(views.shape), cands + named[at].view(cands.shape)
            if self.training and self.config.input_dropout > 0:
                raise ValueError("agent.input_dropout drops the nonzeros the packed path reads: set packed = True")
            pano = torch.from_numpy(self.masked_features(obs.pano)[rows]).to(self.device)
            feats = self.masked_features(np.ascontiguousarray(obs.cand_feature[:, :, :d]))[rows]
            feats = torch.from_numpy(feats).to(self.device)
            views = views + torch.tanh(pano @ table)
            cands = cands + torch.tanh(feats @ table)
        return views, cands

    def step(self, obs: Observation) -> StepOutput:
        """One decision for the agents still going (``compact``; a finished episode's row: -1e9 logits, zero
        state and views), or for every row (``compact = False``: the same values at the acting rows)."""
        assert self.memory is not None and self.paths is not None, "reset() first"
        b, dev = len(obs), self.device
        rows = np.flatnonzero(~obs.done) if self.compact else np.arange(b)
        r, at = len(rows), torch.from_numpy(rows).to(dev)
        mine = torch.arange(r, device=dev)
        ctx_mask = self.ctx_mask[at]  # the acting rows' word mask, for both branches
        views, cands = self.perceive(obs, rows)  # [R, 36, H], [R, K, H]
        own = self.views(views, self.summary[at])  # the attended panorama: the visited node's feature
        mem = self.memory
        mem.update(
            ~obs.done, obs.node, obs.cand_node, scatter_rows(own, at, b), scatter_rows(cands, at, b),
            obs.position, candidate_positions(obs),
        )  # fmt: skip
        self.paths.add(mem)
        n = mem.size
        feats, valid = mem.features(rows)  # the acting rows' only
        metres, hops = (m[rows] for m in self.paths.read(n))
        cur = mem.current[rows]
        current = torch.from_numpy(cur).to(dev)
        travel = torch.from_numpy(np.minimum(metres[np.arange(r), cur], FAR).astype(np.float32)).to(dev)
        frontier = torch.from_numpy(mem.frontier()[rows]).to(dev)
        visited = torch.from_numpy(mem.visited[rows, :n]).to(dev)
        t = travel[..., None]
        nodes = feats + self.visited_emb(visited.long()) + self.travel_proj(torch.cat([t / 10.0, 1.0 / (1.0 + t)], 2))
        if self.position_proj is not None:
            where = node_position_features(
                mem.position[rows, :n], cur, obs.heading[rows], metres[np.arange(r), cur], hops[np.arange(r), cur]
            )
            nodes = nodes + self.position_proj(torch.from_numpy(where).to(dev)) * valid[..., None]

        words = self.word_keys(rows)
        local, cand_logits = self.local_branch(obs, rows, views, cands, words[0], ctx_mask)
        # local scores in the graph's action space: a candidate's is its node's, the rest "elsewhere"
        cand_node = obs.cand_node[rows]
        cand_slots = np.where(cand_node >= 0, mem.slot_table[rows[:, None], np.maximum(cand_node, 0)], -1)
        far = local[:, 1:2] - F.softplus(self.far_cost) * travel / 10.0  # [R, N]
        cb, ck = (torch.from_numpy(x).to(dev) for x in np.nonzero(cand_slots >= 0))
        node_local = far.index_put((cb, torch.from_numpy(cand_slots).to(dev)[cb, ck]), cand_logits[cb, ck])
        local_logits = torch.cat([local[:, :1], node_local], dim=1)  # [R, 1 + N]
        local_state = self.local_state

        if self.config.global_branch:
            x = torch.cat([(self.stop_token + nodes[mine, current])[:, None], nodes], dim=1)  # [R, 1 + N, H]
            keys = torch.cat([torch.ones(r, 1, dtype=torch.bool, device=dev), valid], dim=1)
            bias = self.graph_bias(metres, hops)
            packing = None
            if self.packed:  # the STOP token and each graph's slots in use (a prefix of the row)
                packing = Packing(np.arange(n + 1)[None, :] <= mem.sizes[rows, None], dev)
                x = packing.pack(x)
            for layer, layer_words in zip(self.global_layers, words[1:]):
                x = layer(x, bias, keys, layer_words, ctx_mask, packing=packing)
            if packing is None:
                global_logits, stop_state = self.global_score(x).squeeze(2), x[:, 0]
            else:
                global_logits, stop_state = packing.pad(self.global_score(x).squeeze(1)), x[packing.first]
            both = torch.cat([stop_state, local_state], dim=1)
            lam = torch.sigmoid(self.gate(both))
            logits = lam * global_logits + (1.0 - lam) * local_logits
            state = torch.tanh(self.fuse_state(both))
        else:
            logits = local_logits
            state = torch.tanh(self.fuse_state(torch.cat([local_state, local_state], dim=1)))
        allowed = torch.cat([torch.ones(r, 1, dtype=torch.bool, device=dev), frontier], dim=1)
        logits = scatter_rows(logits.masked_fill(~allowed, -1e9), at, b, -1e9)
        action_nodes = np.concatenate([np.full((b, 1), -1, dtype=np.int64), mem.slot_nodes()], axis=1)
        return StepOutput(logits, action_nodes, scatter_rows(state, at, b), scatter_rows(views, at, b))

    def local_branch(
        self, obs: Observation, rows: np.ndarray, views: torch.Tensor, cands: torch.Tensor,
        words: tuple[torch.Tensor, torch.Tensor], ctx_mask: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
        """The current panorama's transformer for the batch rows ``rows`` (``views [R, 36, H]``, ``cands
        [R, K, H]``, the instruction's keys and values ``words`` and word mask ``ctx_mask [R, L]``): the STOP
        and "elsewhere" tokens and the candidates attend over themselves and the 36 views; scores of STOP and
        "elsewhere" ``[R, 2]`` and of each candidate ``[R, K]`` (sets ``local_state``, the STOP token's output)."""
        r, dev = len(rows), self.device
        special = self.local_tokens.expand(r, -1, -1)
        x = torch.cat([special, cands + self.local_kind.weight[0]], dim=1)
        seen = views + self.local_kind.weight[1]
        real = np.concatenate([np.ones((r, 2), dtype=bool), obs.cand_mask[rows]], axis=1)  # [R, 2 + K]
        keys = torch.cat([torch.from_numpy(real).to(dev), torch.ones(r, 36, dtype=torch.bool, device=dev)], dim=1)
        layer = self.local_layer
        if not self.packed:
            x = layer(x, None, keys, words, ctx_mask, torch.cat([x, seen], dim=1))
            scores = self.local_score(x).squeeze(2)
            self.local_state = x[:, 0]
        else:  # the real candidates' tokens only; the views are keys and values
            packing = Packing(real, dev)
            x = packing.pack(x)
            k, v = layer.own.keys_values(x, packing)
            seen_k, seen_v = layer.own.keys_values(seen)
            context = (torch.cat([k, seen_k], dim=2), torch.cat([v, seen_v], dim=2))
            x = layer(x, None, keys, words, ctx_mask, context, packing)
            scores = packing.pad(self.local_score(x).squeeze(1))
            self.local_state = x[packing.first]
        return scores[:, :2], scores[:, 2:]

    def graph_bias(self, metres: np.ndarray, hops: np.ndarray) -> torch.Tensor:
        """Self-attention bias ``[B, heads, 1 + N, 1 + N]``: per head, minus a learned rate times the travel
        metres, plus a learned value per hop count; none to and from the STOP token."""
        dev = self.device
        m = torch.from_numpy(np.minimum(metres, FAR).astype(np.float32)).to(dev)
        hop = torch.from_numpy(np.where(np.isfinite(hops), np.minimum(hops, HOPS), HOPS + 1).astype(np.int64)).to(dev)
        bias = -F.softplus(self.metre_bias)[None, :, None, None] * (m[:, None] / 10.0)
        bias = bias + self.hop_bias(hop).permute(0, 3, 1, 2)
        return F.pad(bias, (1, 0, 1, 0))

    # --- training -------------------------------------------------------------------------------
    def rollout_loss(self, env: SoonEnv, episodes: list[Episode]) -> tuple[torch.Tensor, dict[str, float]]:
        """Imitation on teacher-forced episodes plus DAgger: sampled rollouts labelled at the agent's own
        positions by the shortest route to the nearest target."""
        il = self.rollout(env, episodes, "teacher", "reference") if self.weight("il") > 0 else None
        dagger = self.rollout(env, episodes, "sample", "shortest_route") if self.weight("ge") > 0 else None
        extra, named = {}, None
        if self.target_name is not None and self.name_logits is not None:  # the last rollout's instructions
            named = self.target_name.loss(self.name_logits, episodes)
            if named is not None:
                extra["name"] = named[0]
        loss, logs = self.losses(il=(il,) if il is not None else (), ge=dagger, extra=extra)
        if named is not None:
            logs["train_name_acc"] = named[1]
        return loss, logs
