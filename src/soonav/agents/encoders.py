"""Parts every learned agent shares: language, view and candidate encoders, attention, localisation head."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from soonav.agents.fast_ops import Dropout, Tanh, tanh
from soonav.agents.text import Vocab, tokenize
from soonav.scenes import geometry

#: Half-width of the localisation offset around the chosen view's centre (radians).
LOC_SPAN = geometry.VIEW_STEP / 2


def masked_softmax(scores: torch.Tensor, mask: torch.Tensor | None, dim: int = -1) -> torch.Tensor:
    """Softmax over ``dim`` with invalid entries (mask False) at zero probability."""
    if mask is not None:
        scores = scores.masked_fill(~mask, -1e9)
    return torch.softmax(scores, dim=dim)


class Attention(nn.Module):
    """Dot-product attention of a query over keys: ``softmax(keys . W q)``."""

    def __init__(self, query_dim: int, key_dim: int):
        super().__init__()
        self.proj = nn.Linear(query_dim, key_dim, bias=False)

    # One query per row: products and sums, not ``bmm`` (a matrix-vector bmm's backward runs [N, 1] x [1, K]
    # outer products through the GEMM kernel: 1.8x the time forward and backward on one core).
    def scores(self, query: torch.Tensor, keys: torch.Tensor) -> torch.Tensor:
        """Unnormalised scores ``[B, N]`` of ``query [B, Q]`` against ``keys [B, N, K]``."""
        return (keys * self.proj(query).unsqueeze(1)).sum(2)

    def forward(
        self, query: torch.Tensor, keys: torch.Tensor, mask: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The attended vector ``[B, K]`` and the weights ``[B, N]``."""
        weights = masked_softmax(self.scores(query, keys), mask)
        return (weights.unsqueeze(2) * keys).sum(1), weights

    def many(self, queries: torch.Tensor, keys: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """:meth:`forward`'s attended vectors ``[B, Q, K]`` for several queries ``[B, Q, Hq]`` over the same
        keys ``[B, N, K]`` (``mask [B, N]``): two matrix products, instead of the keys repeated per query."""
        scores = self.proj(queries) @ keys.transpose(1, 2)  # [B, Q, N]
        return masked_softmax(scores, mask[:, None, :] if mask is not None else None) @ keys


class LanguageEncoder(nn.Module):
    """Word embedding + bidirectional LSTM: word contexts ``[B, L, H]``, their mask and a summary ``[B, H]``."""

    def __init__(self, vocab_size: int, embed: int, hidden: int, dropout: float, glove: np.ndarray | None = None):
        super().__init__()
        self.embedding = nn.Embedding(vocab_size, embed, padding_idx=0)
        if glove is not None:
            with torch.no_grad():
                self.embedding.weight.copy_(torch.from_numpy(glove))
        self.lstm = nn.LSTM(embed, hidden // 2, batch_first=True, bidirectional=True)
        self.summary = nn.Linear(hidden, hidden)
        self.drop = Dropout(dropout)

    def forward(self, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Encode padded token ids ``[B, L]`` (0 = padding)."""
        mask = tokens != 0
        lengths = mask.sum(1).clamp(min=1)
        embedded = self.drop(self.embedding(tokens))
        ctx, h_n = self._padded_lstm(embedded, lengths)  # a packed LSTM unrolls into per-word autograd nodes
        summary = torch.tanh(self.summary(torch.cat([h_n[0], h_n[1]], dim=1)))
        return self.drop(ctx), mask, summary

    def _padded_lstm(self, x: torch.Tensor, lengths: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The packed bidirectional LSTM's outputs ``[B, L, H]`` (zero after each length) and final states
        ``[2, B, H / 2]`` from two fused one-direction passes over the padded batch: the backward
        direction reads each sequence reversed within its length."""
        b, l_max = x.shape[:2]
        pos = torch.arange(l_max, device=x.device).expand(b, l_max)
        valid = pos < lengths[:, None]
        rev = torch.where(valid, lengths[:, None] - 1 - pos, pos)  # an involution: reverses the valid part
        lstm, outs, last = self.lstm, [], []
        for suffix, seq in (("", x), ("_reverse", x.gather(1, rev[..., None].expand_as(x)))):
            weights = [getattr(lstm, f"{n}_l0{suffix}") for n in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")]
            zeros = x.new_zeros(1, b, lstm.hidden_size)
            out = torch.lstm(seq, (zeros, zeros), weights, True, 1, 0.0, True, False, True)[0]
            last.append(out[torch.arange(b, device=x.device), lengths - 1])
            outs.append(out if suffix == "" else out.gather(1, rev[..., None].expand_as(out)))
        ctx = torch.cat(outs, 2) * valid[..., None].to(x.dtype)
        return ctx, torch.stack(last)


class ViewEncoder(nn.Module):
    """Projects the 36 view features and attends over them with a query (the panorama encoding g)."""

    def __init__(self, feature_dim: int, hidden: int, dropout: float):
        super().__init__()
        self.proj = nn.Sequential(nn.Linear(feature_dim, hidden), Tanh(), Dropout(dropout))
        self.attn = Attention(hidden, hidden)

    def project(self, views: torch.Tensor) -> torch.Tensor:
        """``[B, 36, D] -> [B, 36, H]``."""
        return self.proj(views)

    def forward(self, projected: torch.Tensor, query: torch.Tensor) -> torch.Tensor:
        """The query-attended panorama ``[B, H]``."""
        return self.attn(query, projected)[0]


class WordGrounding(nn.Module):
    """How much of what the words describe a view shows (``agent.object_words``).

    Feature channels that stand for words (an object category, an attribute value) are read
    with the language encoder's own word embedding: a channel's relevance to an instruction is
    ``sigmoid(scale * (r - shift))``, ``r`` the mean over the channel's tokens of their best
    cosine with any instruction word (``dining chair`` vs "... the chair": 0.5 + half the
    ``dining`` match). A view's grounded features are, per block of channels (categories, each
    attribute key), the sum of its channel values times their relevance: "the described lamp,
    desk and chair are this much in view", "something glass is in view". The same word in the
    text and in view starts out matched, instead of each category's link to its word being
    learnt from the few episodes that mention it.
    """

    #: Gain before the log compression of the grounded features.
    GAIN = 20.0

    def __init__(self, channel_tokens: np.ndarray, channel_block: np.ndarray, blocks: int):
        super().__init__()
        channel_tokens = np.asarray(channel_tokens, dtype=np.int64)  # [D, T] word ids, <= 2: none
        words = np.unique(channel_tokens[channel_tokens > 2])
        slots = np.where(channel_tokens > 2, np.searchsorted(words, channel_tokens), len(words))
        self.register_buffer("words", torch.from_numpy(words))  # [U] the distinct words channels stand for
        self.register_buffer("slots", torch.from_numpy(slots))  # [D, T] into words (U: no word)
        onehot = np.zeros((len(channel_block), blocks), dtype=np.float32)
        named = (channel_block >= 0) & (channel_tokens > 2).any(1)
        onehot[np.flatnonzero(named), channel_block[named]] = 1.0
        self.register_buffer("blocks", torch.from_numpy(onehot))  # [D, G]
        self.scale = nn.Parameter(torch.tensor(10.0))
        self.shift = nn.Parameter(torch.tensor(0.75))

    @property
    def dim(self) -> int:
        """Grounded channels added to each view (one per block)."""
        return self.blocks.shape[1]

    def relevance(self, embedding: nn.Embedding, text: torch.Tensor) -> torch.Tensor:
        """``[B, D]`` relevance of each channel to each instruction (``text [B, L]`` word ids, 0 padding);
        0 for channels standing for no known word."""
        unit = nn.functional.normalize(embedding.weight, dim=1)
        cos = torch.einsum("ble,ue->blu", unit[text], unit[self.words])  # [B, L, U]
        real = (text > 2)[:, :, None]  # real words: not padding, unknown or end of sentence
        best = cos.masked_fill(~real, -1.0).amax(1)  # [B, U]: each channel word's best match in the text
        best = torch.cat([best, torch.zeros_like(best[:, :1])], dim=1)  # slot U: no word
        named = (self.slots < len(self.words)).float()  # [D, T]
        mean = best[:, self.slots].mul(named).sum(2) / named.sum(1).clamp(min=1.0)  # [B, D]
        rel = torch.sigmoid(self.scale * (mean - self.shift))
        return rel * self.blocks.sum(1)  # unnamed channels: 0

    def forward(self, features: torch.Tensor, relevance: torch.Tensor) -> torch.Tensor:
        """``[B, N, D]`` view features -> ``[B, N, G]`` grounded features, ``log(1 + GAIN x)``-compressed
        (a described object covers a few percent of a view: this puts it near 1)."""
        return torch.log1p(self.GAIN * torch.matmul(features * relevance[:, None, :], self.blocks))


def word_grounding(channels: Sequence[tuple[str, str]], vocab: Vocab) -> WordGrounding:
    """A :class:`WordGrounding` over feature channels given as ``(block, words)`` (see
    ``ObjectSemanticFeatures.channel_words``), their words looked up in the instruction ``vocab``."""
    names = list(dict.fromkeys(block for block, _ in channels))
    token_lists = [[vocab.index.get(t, 1) for t in tokenize(words)] for _, words in channels]
    width = max([1, *(len(t) for t in token_lists)])
    tokens = np.zeros((len(channels), width), dtype=np.int64)
    for i, t in enumerate(token_lists):
        tokens[i, : len(t)] = t
    block = np.array([names.index(b) if words else -1 for b, words in channels], dtype=np.int64)
    return WordGrounding(tokens, block, len(names))


class CandidateEncoder(nn.Module):
    """One vector per navigable candidate (its view feature plus direction features)."""

    def __init__(self, in_dim: int, hidden: int, dropout: float):
        super().__init__()
        self.proj = nn.Sequential(nn.Linear(in_dim, hidden), Tanh(), Dropout(dropout))

    def forward(self, candidates: torch.Tensor) -> torch.Tensor:
        """``[B, K, D + A] -> [B, K, H]``."""
        return self.proj(candidates)


def sparse_rows(features: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nonzeros of ``[R, D]`` features in row-major order: ``(row, channel, value)``."""
    row, col = np.nonzero(features)
    return row, col, features[row, col]


#: Fraction of nonzero view features above which one dense matmul beats the bag's forward (measured on one AVX2
#: core, [576, 132] x 128: the bag is faster up to 30% nonzeros; [24588, 132] x 128 at 5%: 1.1 against 17.2 ms).
#: With gradients too: the bag's forward, and the weight gradient over the nonzeros (:class:`_BagProduct`).
DENSE_ABOVE = 0.25


def bag_weight(layer: nn.Linear, stop: int) -> torch.Tensor:
    """``layer.weight[:, :stop].t()``, contiguous (the bag kernel's layout). Outside autograd (a rollout's steps)
    the copy is kept on the layer until the weight changes (an optimiser step, a load) or moves."""
    weight = layer.weight
    if torch.is_grad_enabled() and weight.requires_grad:
        return weight[:, :stop].t().contiguous()
    key = (weight.data_ptr(), weight._version, stop)
    held = getattr(layer, "_bag_weight", None)
    if held is None or held[0] != key:
        held = (key, weight.detach()[:, :stop].t().contiguous())
        layer._bag_weight = held  # a plain attribute: not a buffer, not in the state dict
    return held[1]


class _BagProduct(torch.autograd.Function):
    """``x @ table`` of sparse rows ``x`` (not differentiated): the bag's forward, and the weight gradient
    ``x^T g`` as a sparse-dense product over the nonzeros (one thread, ``[24588, D]`` rows, H = 128: D = 132 at 5%
    nonzeros 5.5 ms against the dense product's 12.2 and the bag's own backward's 17.9; D = 301 at 1%, 3.0 against
    25.8 and 11.6)."""

    @staticmethod
    def forward(ctx, table, row, index, weights, offsets, rows, bag):  # noqa: ANN001, ANN205 - autograd's signature
        ctx.sparse = (row, index, weights, rows)
        ctx.table_shape = table.shape
        return F.embedding_bag(index, bag.detach(), offsets, mode="sum", per_sample_weights=weights)

    @staticmethod
    def backward(ctx, grad):  # noqa: ANN001, ANN205
        row, index, weights, rows = ctx.sparse
        at = torch.stack([index, torch.from_numpy(row).to(index.device)])
        x_t = torch.sparse_coo_tensor(
            at, weights, (ctx.table_shape[0], rows), is_coalesced=False, check_invariants=False
        )
        return torch.sparse.mm(x_t, grad), None, None, None, None, None, None


def nonzeros_product(
    table: torch.Tensor,
    row: np.ndarray,
    index: torch.Tensor,
    weights: torch.Tensor,
    offsets: torch.Tensor,
    rows: int,
    bag_table: Callable[[], torch.Tensor] | None = None,
) -> torch.Tensor:
    """``x @ table`` (``table [D, H]``) of ``rows`` feature rows given by their nonzeros (``row`` ascending,
    channels ``index``, values ``weights``; ``offsets`` each row's first nonzero): an ``EmbeddingBag`` with
    per-sample weights (over ``bag_table()``, the table laid out for the bag kernel, when given; with gradients
    of ``table`` the :class:`_BagProduct`), or one dense product when the nonzeros are more than
    :data:`DENSE_ABOVE` of the entries. ``[rows, H]``."""
    d = table.shape[0]
    weights = weights.to(table.dtype)
    if len(weights) > DENSE_ABOVE * rows * d:
        dense = torch.zeros(rows, d, device=table.device, dtype=table.dtype)
        dense[torch.from_numpy(row).to(table.device), index] = weights
        return dense @ table
    if torch.is_grad_enabled() and table.requires_grad and not weights.requires_grad:
        with torch.no_grad():
            bag = table.contiguous() if bag_table is None else bag_table()
        return _BagProduct.apply(table, row, index, weights, offsets, rows, bag)
    bag = table if bag_table is None else bag_table()
    return F.embedding_bag(index, bag, offsets, mode="sum", per_sample_weights=weights)


def sparse_product(
    layer: nn.Linear,
    d: int,
    row: np.ndarray,
    index: torch.Tensor,
    weights: torch.Tensor,
    offsets: torch.Tensor,
    rows: int,
) -> torch.Tensor:
    """``x @ layer.weight[:, :d].t()`` (no bias) of ``rows`` feature rows given by their nonzeros: a
    :func:`nonzeros_product` whose bag reads the contiguous :func:`bag_weight`. ``[rows, H]``."""
    table = layer.weight[:, :d].t()
    return nonzeros_product(table, row, index, weights, offsets, rows, lambda: bag_weight(layer, d))


def fused_encode(
    views: nn.Linear,
    cands: nn.Linear,
    sparse: tuple[np.ndarray, np.ndarray, np.ndarray],
    rows: int,
    cand_rows: np.ndarray,
    angle4: np.ndarray,
    grounding: WordGrounding | None = None,
    relevance: torch.Tensor | None = None,
    batch_of_row: np.ndarray | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The view projection ``tanh(W_v x + b)`` of ``rows`` view features and the candidate projection
    ``tanh(W_c [x, g(x), angle] + b)`` of the candidates, from the features' nonzeros only.

    Same function as the dense layers (:class:`ViewEncoder`, :class:`CandidateEncoder` over
    :meth:`LearnedAgent.visual`'s tensors), dropout aside. The views' product is :func:`sparse_product` (a bag
    over the nonzeros, or one dense matmul where that is faster); candidates multiply only their own rows
    (``cand_rows`` into the views, -1 padding), and their tiled angle encoding folds to the
    four values ``angle4 [C, 4]``. ``grounding`` (with ``relevance [B, D]`` and each row's
    batch entry) adds the word-grounded channels. Returns ``[rows, H]`` and ``[C, H]`` before dropout.
    """
    row, col, val = sparse
    device = views.weight.device
    h = views.out_features
    wv, wc = views.weight, cands.weight
    d = wv.shape[1] - (grounding.dim if grounding is not None else 0)
    starts = np.searchsorted(row, np.arange(rows))
    offsets = torch.from_numpy(starts).to(device)
    index = torch.from_numpy(col).to(device)
    weights = torch.from_numpy(val).to(device)
    view_pre = sparse_product(views, d, row, index, weights, offsets, rows)
    # each candidate's bag: its view row's nonzeros (none for padding: a zero row)
    lens = np.where(cand_rows >= 0, np.bincount(row, minlength=rows)[np.maximum(cand_rows, 0)], 0)
    cand_offsets = np.cumsum(lens) - lens
    pick = np.repeat(starts[np.maximum(cand_rows, 0)] - cand_offsets, lens) + np.arange(lens.sum())
    pick = torch.from_numpy(pick).to(device)
    cand_row = np.repeat(np.arange(len(cand_rows)), lens)
    cand_offsets_t = torch.from_numpy(cand_offsets).to(device)
    cand_pre = sparse_product(cands, d, cand_row, index[pick], weights[pick], cand_offsets_t, len(cand_rows))
    if grounding is not None and relevance is not None and batch_of_row is not None:
        b = torch.from_numpy(batch_of_row[row]).to(device)
        per = weights * relevance[b, index]
        amount = F.embedding_bag(index, grounding.blocks, offsets, mode="sum", per_sample_weights=per)
        grounded = torch.log1p(grounding.GAIN * amount)  # [rows, G]
        g = grounding.dim
        rows_t = torch.from_numpy(np.where(cand_rows >= 0, cand_rows, rows)).to(device)  # padding: the zero row
        view_pre = view_pre + grounded @ wv[:, d:].t()
        cand_pre = cand_pre + torch.cat([grounded, grounded.new_zeros(1, g)])[rows_t] @ wc[:, d : d + g].t()
    view = tanh(view_pre + views.bias)
    repeat = (wc.shape[1] - wv.shape[1]) // 4
    angle_w = wc[:, wv.shape[1] :].reshape(h, repeat, 4).sum(1)  # the tiled angle channels, folded
    cand = tanh(cand_pre + torch.from_numpy(angle4).to(device) @ angle_w.t() + cands.bias)
    return view, cand


class CrossModalAttention(nn.Module):
    """Cross-modal matching: attend over the words with a state, fuse: ``tanh(W [attended, state])``."""

    def __init__(self, hidden: int):
        super().__init__()
        self.attn = Attention(hidden, hidden)
        self.out = nn.Linear(2 * hidden, hidden)

    def forward(self, state: torch.Tensor, ctx: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``f~ [B, H]`` from a state ``[B, H]`` and word contexts ``[B, L, H]``."""
        attended, _ = self.attn(state, ctx, mask)
        return tanh(self.out(torch.cat([attended, state], dim=1)))

    def over_steps(self, states: torch.Tensor, ctx: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """:meth:`forward` of every step's states ``[T, B, H]`` over the episodes' words ``[B, L, H]`` at once:
        ``[T, B, H]`` (a replay's queries share their episode's words: no copy of them per step)."""
        attended = self.attn.many(states.transpose(0, 1), ctx, mask).transpose(0, 1)
        return tanh(self.out(torch.cat([attended, states], dim=2)))


class ActionScorer(nn.Module):
    """``z_i = w . tanh(W [f~, f_ci])`` for every candidate, STOP (a learned candidate) at index 0."""

    def __init__(self, hidden: int):
        super().__init__()
        self.stop = nn.Parameter(torch.zeros(hidden))
        self.fuse = nn.Linear(2 * hidden, hidden)
        self.score = nn.Linear(hidden, 1)

    def forward(
        self, state: torch.Tensor, candidates: torch.Tensor, mask: torch.Tensor, stop: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Logits ``[B, 1 + K]`` (invalid candidates at -1e9); ``mask [B, K]`` marks real candidates.

        ``stop [B, H]`` (optional) is added to the learned STOP candidate (e.g. the current node's features).
        """
        batch, h = state.shape
        stop_cand = self.stop.expand(batch, -1) if stop is None else self.stop + stop
        cands = torch.cat([stop_cand.unsqueeze(1), candidates], dim=1)
        w = self.fuse.weight  # W [f~, c] = W_s f~ + W_c c: the state's half once per row, not per candidate
        fused = tanh(torch.addmm(self.fuse.bias, state, w[:, :h].t()).unsqueeze(1) + cands @ w[:, h:].t())
        logits = self.score(fused).squeeze(2)
        full_mask = torch.cat([torch.ones(batch, 1, dtype=torch.bool, device=mask.device), mask], dim=1)
        return logits.masked_fill(~full_mask, -1e9)

    def entries(
        self, state: torch.Tensor, entries: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor, width: int,
        stop: torch.Tensor | None = None,
    ) -> torch.Tensor:  # fmt: skip
        """:meth:`forward` given the real candidates only: ``entries [E, H]`` at ``(rows, cols)`` of a
        ``[B, width]`` candidate grid (the rest at -1e9). The same logits (to float rounding) for a
        fraction of the work when most of the grid is padding, as a replay's graphs are."""
        batch, h = state.shape
        w = self.fuse.weight
        own = torch.addmm(self.fuse.bias, state, w[:, :h].t())  # [B, H]
        stop_cand = self.stop.expand(batch, -1) if stop is None else self.stop + stop
        score = self.score.weight[0]
        stop_logit = tanh(own + stop_cand @ w[:, h:].t()) @ score + self.score.bias
        picked = tanh(own[rows] + entries @ w[:, h:].t()) @ score + self.score.bias
        grid = stop_logit.new_full((batch, width), -1e9).index_put((rows, cols), picked)
        return torch.cat([stop_logit.unsqueeze(1), grid], dim=1)


def direction_targets(heading: np.ndarray, elevation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The view containing each (heading, elevation) and the offset from its centre in ``[-1, 1]^2``."""
    view = geometry.view_index(heading, elevation)
    dh = geometry.wrap_angle(np.asarray(heading) - geometry.view_heading(view)) / LOC_SPAN
    de = (np.asarray(elevation) - geometry.view_elevation(view)) / LOC_SPAN
    return view.astype(np.int64), np.clip(np.stack([dh, de], axis=-1), -1.0, 1.0).astype(np.float32)


class LocalisationHead(nn.Module):
    """Object direction at stop: attention over the 36 views picks one, a regression refines it.

    Outputs normalised units (``h / 2pi``, ``(e + pi) / 2pi``); trained with cross-entropy on the
    view holding the target centre plus MSE on the offset from that view's centre.
    """

    def __init__(self, hidden: int):
        super().__init__()
        self.attn = Attention(hidden, hidden)
        self.offset = nn.Linear(2 * hidden, 2)

    def forward(self, state: torch.Tensor, views: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """View logits ``[B, 36]`` and the per-view offsets ``[B, 36, 2]`` in ``(-1, 1)``."""
        logits = self.attn.scores(state, views)
        offsets = torch.tanh(self.offset(torch.cat([views, state.unsqueeze(1).expand_as(views)], dim=2)))
        return logits, offsets

    @torch.no_grad()
    def predict(self, state: torch.Tensor, views: torch.Tensor) -> np.ndarray:
        """Normalised ``[B, 2]`` (heading, elevation) of the most likely view plus its offset."""
        view = self.attn.scores(state, views).argmax(1)
        chosen = views[torch.arange(len(view), device=view.device), view]
        off = torch.tanh(self.offset(torch.cat([chosen, state], dim=1))).cpu().numpy().astype(np.float64)
        v = view.cpu().numpy()
        heading = np.mod(geometry.view_heading(v) + off[:, 0] * LOC_SPAN, geometry.TWO_PI)
        elevation = geometry.view_elevation(v) + off[:, 1] * LOC_SPAN
        return np.stack([geometry.normalise_heading(heading), geometry.normalise_elevation(elevation)], axis=1)

    def loss(self, state: torch.Tensor, views: torch.Tensor, centres: np.ndarray, valid: np.ndarray) -> torch.Tensor:
        """Mean loss over rows with ``valid``; ``centres [B, 2]`` radians (heading, elevation)."""
        if not valid.any():
            return state.sum() * 0.0
        rows = torch.from_numpy(np.flatnonzero(valid)).to(state.device)
        view, offset = direction_targets(centres[valid, 0], centres[valid, 1])
        logits, offsets = self(state[rows], views[rows])
        view_t = torch.from_numpy(view).to(state.device)
        chosen = offsets[torch.arange(len(rows), device=state.device), view_t]
        mse = ((chosen - torch.from_numpy(offset).to(state.device)) ** 2).sum(1).mean()
        return nn.functional.cross_entropy(logits, view_t) + mse
