"""The fast training paths compute what the agents at 6a83043 computed (``benchmarks/reference``).

On a fixed batch, with the same weights and dropout off, every step's logits, values, log-probabilities
and entropies, the localisation loss and the trajectories of the replayed rollouts (teacher-forced and
sampled) equal the reference's to 1e-5; pieces (sparse fused encoder, padded bidirectional LSTM, local
GCN read-out, split scorer) equal their dense forms. With dropout on, the replay reuses the masks the
rollout drew, and training still lowers the loss (the one change of maths: view dropout moved from the
36 projected views to their pooled vector).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from test_training_fixtures import write_tiny_benchmark

from soonav.agents import channel_words, make_agent
from soonav.agents.encoders import ActionScorer, CrossModalAttention, LanguageEncoder
from soonav.agents.graph_planner import GCN, GraphMemory, graph_output, normalised_adjacency
from soonav.agents.text import build_vocab
from soonav.config import AgentConfig, FeatureConfig
from soonav.data import Benchmark
from soonav.env import EnvConfig, SoonEnv

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import reference  # noqa: E402  (the frozen agents of 6a83043)

AGENTS = ["speaker_follower", "rcm", "auxrn", "gbe_no_ge", "gbe"]
TOL = 1e-5
#: AuxRN's 6a83043 auxiliary heads, since replaced by its four tasks (issue 17); the rollout never reads them.
AUX_HEADS = ("progress_head.", "match.")


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    bench = Benchmark.open(write_tiny_benchmark(tmp_path_factory.mktemp("bench")))
    features = bench.features(FeatureConfig())
    env = SoonEnv(bench.graphs, features, EnvConfig(max_steps=12))
    episodes = bench.episodes("train")
    return features, env, episodes, build_vocab(episodes)


def pair(name: str, setup, **overrides) -> tuple[torch.nn.Module, torch.nn.Module]:
    """The fast agent and the reference with the same weights."""
    features, env, _, vocab = setup
    if name != "gbe" and name != "gbe_no_ge":  # the followers' later additions off: the 6a83043 model
        overrides = {"stop_scoring": "constant", "travel": False, **overrides}
    config = AgentConfig(**{k: v for k, v in overrides.items() if k in AgentConfig.__dataclass_fields__})
    torch.manual_seed(0)
    fast = make_agent(name, config, vocab, features.dim, env.config.angle_dim, channel_words(features))
    ref = reference.AGENTS[name](config, vocab, features.dim, env.config.angle_dim, channel_words(features))
    missing, _ = ref.load_state_dict(fast.state_dict(), strict=False)  # later parts (critics, speakers) extra
    assert not [k for k in missing if not k.startswith(AUX_HEADS)]
    return fast, ref


def close(new: list[torch.Tensor], old: list[torch.Tensor], masks: list[np.ndarray]) -> float:
    """Largest difference over the agents active at each step (the replay pads actions to the last width)."""
    out = 0.0
    for a, b, m in zip(new, old, masks, strict=True):
        if m.any():
            out = max(out, float((a.detach()[m][..., : b.shape[-1]] - b.detach()[m]).abs().max()))
    return out


@pytest.mark.parametrize("name", AGENTS)
@pytest.mark.parametrize("mode,teacher", [("teacher", "reference"), ("sample", "nearest_frontier")])
def test_replayed_rollouts_equal_the_reference(setup, name, mode, teacher) -> None:
    _, env, episodes, _ = setup
    fast, ref = pair(name, setup)
    fast.eval(), ref.eval()
    batch = episodes[:6]
    torch.manual_seed(1)
    new = fast.rollout(env, batch, mode, teacher)  # gradients on: the replay path
    torch.manual_seed(1)
    old = ref.rollout(env, batch, mode, teacher)
    assert [t.path for t in new.trajectories] == [t.path for t in old.trajectories]
    assert len(new.logits) == len(old.logits)
    for field in ("logits", "values", "log_probs", "entropies"):
        assert close(getattr(new, field), getattr(old, field), old.masks) < TOL, field
    if old.loc_loss is not None:
        assert abs(float(new.loc_loss.detach()) - float(old.loc_loss.detach())) < TOL
    if mode == "teacher":
        assert abs(float(fast.losses(il=(new,))[0].detach()) - float(ref.losses(il=(old,))[0].detach())) < TOL
    assert new.logits[0].requires_grad


@pytest.mark.parametrize("name", ["speaker_follower", "gbe"])
def test_greedy_runs_equal_the_reference(setup, name) -> None:
    _, env, episodes, _ = setup
    fast, ref = pair(name, setup)
    fast.eval(), ref.eval()
    new, old = fast.run(env, episodes[:6]), ref.run(env, episodes[:6])
    assert [t.path for t in new] == [t.path for t in old]
    assert np.allclose([t.obj_heading for t in new], [t.obj_heading for t in old], atol=TOL)


@pytest.mark.parametrize("name", ["speaker_follower", "gbe"])
@pytest.mark.parametrize("dropout", [{"dropout": 0.3}, {"input_dropout": 0.4}])
def test_replay_reuses_the_rollouts_dropout_masks(setup, name, dropout) -> None:
    """Sampled with dropout on (``agent.dropout``'s masks, ``agent.input_dropout``'s dropped inputs): the replayed
    logits are the ones the actions were drawn from."""
    _, env, episodes, _ = setup
    fast, _ = pair(name, setup, **dropout)
    fast.train()
    steps = []
    original = fast.step

    def record(obs):
        out = original(obs)
        steps.append(out.logits.detach().clone())
        return out

    fast.step = record
    rec = fast.rollout(env, episodes[:6], "sample", "nearest_frontier")
    assert close(rec.logits, steps, rec.masks) < TOL


def test_state_dict_keys_are_kept(setup) -> None:
    """Every parameter of the 6a83043 agents keeps its name (their checkpoints load)."""
    for name in AGENTS:
        fast, ref = pair(name, setup)
        assert {k for k in ref.state_dict() if not k.startswith(AUX_HEADS)} <= set(fast.state_dict())


@pytest.mark.parametrize("name", AGENTS)
def test_training_still_lowers_the_loss(setup, name) -> None:
    """Dropout on (placed on the pooled view vector now): a few steps on one batch lower its loss."""
    _, env, episodes, _ = setup
    fast, _ = pair(name, setup, dropout=0.1)
    opt = torch.optim.Adam(fast.parameters(), lr=3e-3)
    batch = episodes[:6]

    def il_loss() -> float:
        fast.eval()
        with torch.no_grad():
            torch.manual_seed(5)
            rec = fast.rollout(env, batch, "teacher", "reference")  # no gradients: the per-step path
            out = float(fast.losses(il=(rec,))[0])
        fast.train()
        return out

    before = il_loss()
    for _ in range(12):
        torch.manual_seed(2)
        loss, _ = fast(env, batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert il_loss() < before


def test_padded_language_lstm_equals_the_packed_one() -> None:
    from torch.nn.utils.rnn import pack_padded_sequence, pad_packed_sequence

    torch.manual_seed(0)
    enc = LanguageEncoder(50, 8, 16, 0.0)
    tokens = torch.randint(1, 50, (7, 9))
    lengths = torch.tensor([9, 1, 0, 4, 9, 2, 6])
    tokens[torch.arange(9)[None] >= lengths[:, None]] = 0
    ctx, _, summary = enc(tokens)
    packed = pack_padded_sequence(enc.embedding(tokens), lengths.clamp(min=1), batch_first=True, enforce_sorted=False)
    out, (h_n, _) = enc.lstm(packed)
    ref_ctx, _ = pad_packed_sequence(out, batch_first=True, total_length=9)
    ref_summary = torch.tanh(enc.summary(torch.cat([h_n[0], h_n[1]], 1)))
    assert torch.allclose(ctx, ref_ctx, atol=TOL) and torch.allclose(summary, ref_summary, atol=TOL)


def test_local_gcn_read_out_and_split_scorer_equal_the_dense_forms() -> None:
    torch.manual_seed(0)
    gcn, scorer = GCN(8, 2), ActionScorer(8)
    x = torch.randn(3, 6, 8)
    mask = torch.tensor([[1, 1, 1, 1, 0, 0], [1, 1, 1, 1, 1, 1], [1, 0, 0, 0, 0, 0]], dtype=torch.bool)
    adj = (torch.rand(3, 6, 6) > 0.5).float()
    adj = normalised_adjacency(((adj + adj.transpose(1, 2)) > 0).float(), mask)
    local = mask & (torch.rand(3, 6) > 0.4)
    local[:, 0] = True
    assert torch.allclose(gcn.local_mean(x, adj, local), graph_output(gcn(x, adj), local), atol=TOL)
    state, cands = torch.randn(3, 8), torch.randn(3, 6, 8)
    stop = scorer.stop.expand(3, -1)
    dense = scorer.score(
        torch.tanh(scorer.fuse(torch.cat([state[:, None].expand(-1, 7, -1), torch.cat([stop[:, None], cands], 1)], 2)))
    ).squeeze(2)
    dense = dense.masked_fill(~torch.cat([torch.ones(3, 1, dtype=torch.bool), mask], 1), -1e9)
    assert torch.allclose(scorer(state, cands, mask), dense, atol=TOL)


def test_word_attention_over_all_steps_equals_the_per_step_one() -> None:
    """The replays' cross-modal attention of every step's states at once (two matmuls over the shared words)
    equals the per-step attention with the words repeated, padding words included."""
    torch.manual_seed(0)
    cross = CrossModalAttention(8)
    states, ctx = torch.randn(5, 3, 8), torch.randn(3, 7, 8)
    mask = torch.arange(7)[None, :] < torch.tensor([[7], [4], [1]])
    per_step = torch.stack([cross(s, ctx, mask) for s in states])
    assert torch.allclose(cross.over_steps(states, ctx, mask), per_step, atol=TOL)
    attended, weights = cross.attn(states[0], ctx, mask)
    assert torch.allclose(weights.sum(1), torch.ones(3)) and (weights[~mask] == 0).all()
    assert torch.allclose(attended, torch.bmm(weights.unsqueeze(1), ctx).squeeze(1), atol=TOL)


def test_compact_paths_equal_the_full_ones(setup) -> None:
    """What only the acting agents' rows and the real candidates compute equals the full computation there:
    the scorer over candidate entries, the GCN over selected nodes, the encoder over selected panoramas."""
    torch.manual_seed(0)
    gcn, scorer = GCN(8, 2), ActionScorer(8)
    x = torch.randn(3, 6, 8)
    mask = torch.tensor([[1, 1, 1, 1, 0, 0], [1, 1, 1, 1, 1, 1], [1, 0, 0, 0, 0, 0]], dtype=torch.bool)
    x = x * mask[..., None]  # padding slots hold zero features, as the graph memory's do
    adj = (torch.rand(3, 6, 6) > 0.5).float()
    adj = normalised_adjacency(((adj + adj.transpose(1, 2)) > 0).float(), mask)
    local = mask & (torch.rand(3, 6) > 0.4)
    local[:, 0] = True
    assert torch.allclose(gcn.local_mean(x, adj, local, mask), gcn.local_mean(x, adj, local), atol=TOL)
    state, cands, stop = torch.randn(3, 8), torch.randn(3, 6, 8), torch.randn(3, 8)
    rows, cols = mask.nonzero(as_tuple=True)
    for here in (None, stop):
        compact = scorer.entries(state, cands[rows, cols], rows, cols, 6, here)
        assert torch.equal(compact <= -1e8, scorer(state, cands, mask, here) <= -1e8)
        assert torch.allclose(compact, scorer(state, cands, mask, here), atol=TOL)
    features, env, episodes, vocab = setup
    agent = make_agent(
        "gbe", AgentConfig(dropout=0.0), vocab, features.dim, env.config.angle_dim, channel_words(features)
    )
    agent.eval()
    batch = episodes[:5]
    obs = env.reset(batch)
    agent.reset(batch)
    with torch.no_grad():
        views, cands_all = agent.encode(obs)
        some = np.array([0, 2, 3])
        views_some, cands_some = agent.encode(obs, some)
    assert torch.allclose(views_some, views[some], atol=TOL) and torch.allclose(cands_some, cands_all[some], atol=TOL)


def random_tree(batch: int, n: int, rng: np.random.Generator) -> torch.Tensor:
    """0/1 adjacency ``[B, n, n]`` of random trees plus a few extra edges: sparse graphs, where a read-out
    of a few nodes depends on part of the graph only."""
    adj = np.zeros((batch, n, n), dtype=np.float32)
    for b in range(batch):
        for j in range(1, n):
            i = rng.integers(0, j)
            adj[b, i, j] = adj[b, j, i] = 1.0
        for _ in range(2):
            i, j = rng.integers(0, n, 2)
            if i != j:
                adj[b, i, j] = adj[b, j, i] = 1.0
    return torch.from_numpy(adj)


@pytest.mark.parametrize("layers", [0, 1, 2, 3])
def test_local_gcn_read_out_on_sparse_graphs_equals_the_dense_form(layers: int) -> None:
    """On trees (a read-out that depends on a few hops only) the hop-restricted layers equal the dense GCN,
    given the features as a tensor or as :class:`NodeFeatures` rows, with or without the rows restriction."""
    from soonav.agents.graph_planner import NodeFeatures

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    gcn, n = GCN(8, layers), 12
    mask = torch.arange(n)[None, :] < torch.tensor([[12], [9], [1], [5]])
    adj = normalised_adjacency(random_tree(4, n, rng), mask)
    x = torch.randn(4, n, 8) * mask[..., None]
    local = torch.zeros(4, n, dtype=torch.bool)
    local[:, 0] = True
    local |= (adj[:, 0] > 0) & mask  # the current node (slot 0) and its neighbours
    dense = graph_output(gcn(x, adj), local)
    assert torch.allclose(gcn.local_mean(x, adj, local), dense, atol=TOL)
    assert torch.allclose(gcn.local_mean(x, adj, local, mask), dense, atol=TOL)
    table = torch.cat([torch.zeros(1, 8), x.reshape(-1, 8)])
    nodes = NodeFeatures(table, 1 + torch.arange(4 * n).view(4, n))
    assert torch.allclose(gcn.local_mean(nodes, adj, local, mask), dense, atol=TOL)
    wide = gcn.double()  # float64 models: the links' weights follow the features' dtype
    assert torch.allclose(wide.local_mean(x.double(), adj.double(), local, mask), dense.double(), atol=TOL)
    gcn.float()
    used = torch.tensor([True, False, True, True])[:, None]  # graph 1's output is not used: anything goes
    out = gcn.local_mean(x, adj, local, mask & used)
    assert torch.allclose(out[used[:, 0]], dense[used[:, 0]], atol=TOL) and torch.isfinite(out).all()


@pytest.mark.parametrize("layers", [0, 2])
def test_joined_read_out_hops_equal_each_steps_read_out(layers: int) -> None:
    """A replay's one read-out over every step's recorded hops (graphs renamed to rows of the acting pairs)
    equals each step's own read-out, and the NumPy normalised adjacency the steps record equals the torch one."""
    from soonav.agents.graph_planner import joined_hops, normalised_adjacency_np, read_out_hops

    torch.manual_seed(0)
    rng = np.random.default_rng(1)
    gcn, n, b = GCN(8, layers), 10, 4
    sizes = [torch.tensor([[10], [7], [1], [4]]), torch.tensor([[6], [10], [3], [2]])]
    acting = [np.array([True, False, True, True]), np.array([True, True, False, True])]
    steps, want = [], []
    for size, active in zip(sizes, acting):
        mask = torch.arange(n)[None, :] < size
        raw = random_tree(b, n, rng) * (mask[:, None, :] & mask[:, :, None])
        adj = normalised_adjacency_np(raw.numpy(), mask.numpy())
        assert np.allclose(adj, normalised_adjacency(raw, mask).numpy(), atol=1e-7)
        local = mask.numpy() & ((adj[:, 0] > 0) | (np.arange(n) == 0))
        x = torch.randn(b, n, 8) * mask[..., None]
        rows = mask.numpy() & active[:, None]
        hops = read_out_hops(adj, local, rows, layers)
        steps.append((x, hops))
        want.append(gcn.read_out(x, hops, b)[torch.from_numpy(active)])
        assert torch.allclose(
            want[-1],
            gcn.local_mean(x, torch.from_numpy(adj), torch.from_numpy(local), torch.from_numpy(rows))[
                torch.from_numpy(active)
            ],
        )
    acted = np.stack(acting)
    row = np.cumsum(acted.reshape(-1)).reshape(acted.shape) - 1
    x_all = torch.cat([x for x, _ in steps])[torch.from_numpy(np.flatnonzero(acted))]  # [R, N, H]
    out = gcn.read_out(x_all, joined_hops([h for _, h in steps], list(row)), int(acted.sum()))
    assert torch.allclose(out, torch.cat(want), atol=TOL)


def test_replayed_node_features_equal_the_memorys_at_every_step() -> None:
    """The replay's table of running means and visits gives every step what :meth:`GraphMemory.features`
    gave then: nodes seen several times (running means), visited later (their own encoding from then on),
    episodes that end early; and the gradients reach the same encodings."""
    from soonav.agents.graph_planner import GraphMemory, replayed_features, replayed_nodes, snapshot

    rng = np.random.default_rng(1)
    b, h, t_n, nodes = 3, 4, 7, 9
    own = torch.randn(t_n, b, h, requires_grad=True)
    cands = torch.randn(t_n, b, 3, h, requires_grad=True)
    mem, steps, per_step = GraphMemory(b, h), [], []
    here, going = np.zeros(b, dtype=np.int64), np.ones(b, dtype=bool)
    for t in range(t_n):
        going &= np.array([True, t < 4, t < 6])
        cand = np.full((b, 3), -1, dtype=np.int64)
        for e in range(b):
            k = rng.integers(1, 4)
            cand[e, :k] = rng.choice([v for v in range(nodes) if v != here[e]], k, replace=False)
        mem.update(going, here, cand, own[t], cands[t])
        per_step.append(mem.features()[0])
        steps.append(snapshot(mem))
        for e in np.flatnonzero(going):  # move to an observed node not yet visited (a frontier node), or end
            frontier = mem.slot_nodes()[e][mem.frontier()[e]]
            going[e] = len(frontier) > 0
            if going[e]:
                here[e] = frontier[rng.integers(len(frontier))]
    dense = replayed_features(steps, own, cands)
    for t, feats in enumerate(per_step):
        assert torch.allclose(dense[t, :, : feats.shape[1]], feats, atol=TOL)
    picked = torch.tensor([0, 4, 8, 13, 20])  # (step, episode) rows of the flat grid
    rows = replayed_nodes(steps, own, cands)[picked]
    assert torch.allclose(rows.full(), dense.view(t_n * b, *dense.shape[2:])[picked], atol=TOL)
    grads = torch.autograd.grad(dense.sum(), (own, cands))
    expected = torch.autograd.grad(sum(f.sum() for f in per_step), (own, cands))
    for got, want in zip(grads, expected):
        assert torch.allclose(got, want, atol=TOL)


@pytest.mark.parametrize("dense_views", [False, True])
def test_fused_encoder_equals_the_dense_layers(dense_views: bool, monkeypatch) -> None:
    """The views' bag (or dense product) and the candidates' bags over their views' nonzeros equal the
    dense layers, padded candidates and views without any nonzero included."""
    from soonav.agents import encoders

    monkeypatch.setattr(encoders, "DENSE_ABOVE", 0.0 if dense_views else 1.0)
    torch.manual_seed(0)
    rows, d, h, angle = 10, 6, 5, 8
    views, cands = torch.nn.Linear(d, h), torch.nn.Linear(d + angle, h)
    x = torch.randn(rows, d) * (torch.rand(rows, d) < 0.3)
    x[3] = 0.0
    cand_rows = np.array([0, 3, -1, 9, 9, 2, -1])
    angle4 = np.random.default_rng(0).standard_normal((len(cand_rows), 4)).astype(np.float32)
    view, cand = encoders.fused_encode(views, cands, encoders.sparse_rows(x.numpy()), rows, cand_rows, angle4)
    assert torch.allclose(view, torch.tanh(views(x)), atol=TOL)
    picked = torch.cat([x, torch.zeros(1, d)])[torch.from_numpy(np.where(cand_rows >= 0, cand_rows, rows))]
    tiled = torch.from_numpy(angle4).repeat(1, angle // 4)
    dense_cand = torch.tanh(cands(torch.cat([picked, tiled], 1)))
    assert torch.allclose(cand, dense_cand, atol=TOL)
    weight = torch.randn(rows, h)  # the weight gradients (the bag's own backward) equal the dense layers'
    got = torch.autograd.grad((view * weight).sum() + cand.sum(), (views.weight, cands.weight))
    want = torch.autograd.grad((torch.tanh(views(x)) * weight).sum() + dense_cand.sum(), (views.weight, cands.weight))
    for g, w in zip(got, want, strict=True):
        assert torch.allclose(g, w, atol=TOL)
    with torch.no_grad():  # a rollout's steps
        again = encoders.fused_encode(views, cands, encoders.sparse_rows(x.numpy()), rows, cand_rows, angle4)
    assert torch.allclose(again[0], view, atol=TOL) and torch.allclose(again[1], cand, atol=TOL)


def test_fused_encoders_kept_weight_copy_follows_the_weight() -> None:
    """Outside autograd the candidates' transposed weight is kept between steps: an optimiser step (an in-place
    change) and a load make a new one, so the encoding is always the current weights'."""
    from soonav.agents import encoders

    torch.manual_seed(0)
    rows, d, h, angle = 6, 5, 4, 8
    views, cands = torch.nn.Linear(d, h), torch.nn.Linear(d + angle, h)
    x = torch.randn(rows, d) * (torch.rand(rows, d) < 0.5)
    cand_rows, angle4 = np.array([0, 2, 5, -1]), np.zeros((4, 4), dtype=np.float32)
    sparse = encoders.sparse_rows(x.numpy())
    picked = torch.cat([x, torch.zeros(1, d)])[torch.from_numpy(np.where(cand_rows >= 0, cand_rows, rows))]

    def encoded() -> torch.Tensor:
        with torch.no_grad():
            return encoders.fused_encode(views, cands, sparse, rows, cand_rows, angle4)[1]

    def expected() -> torch.Tensor:
        with torch.no_grad():
            return torch.tanh(cands(torch.cat([picked, torch.zeros(len(cand_rows), angle)], 1)))

    first = encoded()
    assert torch.allclose(first, expected(), atol=TOL) and torch.equal(encoded(), first)  # the kept copy reused
    opt = torch.optim.SGD(cands.parameters(), lr=1.0)
    cands.weight.grad = torch.ones_like(cands.weight)
    opt.step()
    assert torch.allclose(encoded(), expected(), atol=TOL) and not torch.allclose(encoded(), first)
    cands.load_state_dict({"weight": torch.randn(h, d + angle), "bias": cands.bias.detach()})
    assert torch.allclose(encoded(), expected(), atol=TOL)
    assert "_bag_weight" not in "".join(cands.state_dict())


@pytest.mark.parametrize("kernel", ["numpy", "sigmoid"])
@pytest.mark.parametrize("size", [100, 3000, 10000, 50000])
def test_fast_tanh_equals_torch_tanh_values_and_gradients(size: int, kernel: str, monkeypatch) -> None:
    """Both kernels (whichever this CPU would pick), below and above the sizes where they take over, with and
    without autograd; float64 passes through to ``torch.tanh``."""
    from soonav.agents import fast_ops
    from soonav.agents.fast_ops import tanh

    monkeypatch.setattr(fast_ops, "KERNEL", kernel)
    torch.manual_seed(0)
    x = (torch.randn(size) * 3).requires_grad_()
    y, ref = tanh(x), torch.tanh(x)
    assert torch.allclose(y, ref, atol=1e-6) and y.requires_grad
    g = torch.randn(size)
    # the gradient g (1 - y^2) carries y's rounding (sigmoid form: 2e-7) times 2 |y g|
    assert torch.allclose(torch.autograd.grad(y, x, g)[0], torch.autograd.grad(ref, x, g)[0], atol=5e-6)
    with torch.no_grad():
        assert torch.allclose(tanh(x), ref, atol=1e-6)
    wide = torch.randn(size, dtype=torch.float64)
    assert torch.equal(tanh(wide), torch.tanh(wide))
    strided = torch.randn(2, size)[:, ::2].T  # not contiguous
    assert torch.allclose(tanh(strided), torch.tanh(strided), atol=1e-6)


def test_fast_embedding_equals_nn_embedding_values_gradients_and_state() -> None:
    """The index_select lookup: the same values and weight gradient as ``nn.Embedding`` (a small table read at
    many entries, the graph transformer's hop buckets), the same initial weights and state dict keys."""
    from soonav.agents.fast_ops import Embedding

    torch.manual_seed(0)
    fast = Embedding(10, 4)
    torch.manual_seed(0)
    ref = torch.nn.Embedding(10, 4)
    assert torch.equal(fast.weight, ref.weight) and list(fast.state_dict()) == list(ref.state_dict())
    index = torch.randint(0, 10, (3, 7, 7))
    g = torch.randn(3, 7, 7, 4)
    fast(index).backward(g)
    ref(index).backward(g)
    assert torch.equal(fast(index), ref(index)) and fast(index).shape == (3, 7, 7, 4)
    assert torch.allclose(fast.weight.grad, ref.weight.grad, atol=1e-5)
    assert fast.weight.grad.abs().sum() > 0


def test_fast_tanh_kernel_follows_the_cpu() -> None:
    """NumPy's kernel only where NumPy dispatches AVX-512 (elsewhere it is as slow as torch's)."""
    import numpy as _np

    from soonav.agents import fast_ops

    features = fast_ops.cpu_features()
    if int(_np.__version__.split(".")[0]) >= 2:
        assert "AVX2" in features or "ASIMD" in features or "VSX" in features  # the table was found
    assert fast_ops.KERNEL == ("numpy" if fast_ops.has_avx512(features) else "sigmoid")
    assert fast_ops.has_avx512({"AVX512F": True, "AVX2": True}) and fast_ops.has_avx512({"AVX512_SKX": True})
    assert not fast_ops.has_avx512({"AVX2": True, "AVX512F": False}) and not fast_ops.has_avx512({})


def test_acted_rows_read_the_stops_of_the_acted_pairs_only() -> None:
    from soonav.agents.base import ActedRows

    acted = np.array([[True, True, True], [True, False, True], [False, False, True]])  # [T, B]
    flat = np.flatnonzero(acted)
    values = torch.arange(len(flat) * 2, dtype=torch.float32).view(-1, 2)
    rows = ActedRows(values, flat, 3)
    grid = torch.zeros(9, 2).index_copy(0, torch.from_numpy(flat), values).view(3, 3, 2)
    step, episode = np.array([2, 0, 1]), np.array([2, 1, 0])
    assert torch.equal(rows.at(step, episode), grid[step, episode])
    with pytest.raises(IndexError):
        rows.at(np.array([1]), np.array([1]))  # episode 1 had ended at step 1


def test_an_agents_device_follows_a_move(setup) -> None:
    """:attr:`Agent.device` is read once and again after ``.to()`` (here to the meta device: no memory)."""
    features, env, _, vocab = setup
    agent = make_agent("gbe", AgentConfig(), vocab, features.dim, env.config.angle_dim, channel_words(features))
    assert agent.device == torch.device("cpu")
    agent.to("meta")
    assert agent.device == torch.device("meta")


def test_greedy_graph_memory_written_in_place_equals_the_autograd_one() -> None:
    """Without autograd the memory's feature tables are updated in place: the features equal those of the same
    updates with autograd on, at every step."""
    rng = np.random.default_rng(3)
    b, h = 2, 4
    own, cands = torch.randn(5, b, h), torch.randn(5, b, 3, h)
    graph, plain = GraphMemory(b, h), GraphMemory(b, h)
    for t in range(5):
        here = np.array([t, t + 1])
        cand = np.stack([rng.choice(np.arange(10, 20), 3, replace=False) for _ in range(b)])
        cand[1, 2] = -1
        graph.update(np.ones(b, dtype=bool), here, cand, own[t].requires_grad_(), cands[t])
        with torch.no_grad():
            plain.update(np.ones(b, dtype=bool), here, cand, own[t].detach(), cands[t])
        assert torch.allclose(graph.features()[0], plain.features()[0], atol=TOL)


def test_dropout_masks_keep_one_minus_p_scaled_and_follow_torchs_seed() -> None:
    from soonav.agents.fast_ops import Dropout, dropout_mask

    for shape in ((200, 300), (4, 5)):  # NumPy's generator, bernoulli_ (small)
        torch.manual_seed(7)
        m = dropout_mask(shape, 0.25)
        assert m.dtype == torch.float32 and m.shape == shape
        assert set(torch.unique(m).tolist()) <= {0.0, float(torch.tensor(1 / 0.75))}
        torch.manual_seed(7)
        assert torch.equal(dropout_mask(shape, 0.25), m) and not torch.equal(dropout_mask(shape, 0.25), m)
    torch.manual_seed(7)
    m = dropout_mask((200, 300), 0.25)
    assert abs(float((m > 0).float().mean()) - 0.75) < 0.01 and abs(float(m.mean()) - 1.0) < 0.02
    drop, x = Dropout(0.5), torch.randn(40, 50, requires_grad=True)
    y = drop(x)
    kept = y != 0
    assert torch.allclose(y[kept], 2 * x[kept]) and 0.4 < float(kept.float().mean()) < 0.6
    (grad,) = torch.autograd.grad(y.sum(), x)
    assert torch.equal(grad, kept.float() * 2)
    drop.eval()
    assert torch.equal(drop(x), x)


@pytest.mark.parametrize("dense_product", [False, True])
def test_speakers_sparse_panoramas_equal_the_dense_encoding(setup, dense_product: bool, monkeypatch) -> None:
    """The speaker reads a walk's panoramas as their nonzeros: the same panoramas as the environment's along
    the path (zeros after an episode ended) and the same memory where the paths are (each step computes the paths
    still on it), state, instruction log-probabilities and gradients as the dense layers over ``squash`` of the
    dense panoramas stepped over every path."""
    from soonav.agents import encoders
    from soonav.agents.speaker import SpeakerModel, reference_inputs, squash, walk
    from soonav.scenes import geometry

    monkeypatch.setattr(encoders, "DENSE_ABOVE", 0.0 if dense_product else 1.0)
    features, env, episodes, vocab = setup
    batch = episodes[:6]
    paths, directions, valid = reference_inputs(batch)
    path = walk(env, batch, paths, directions, valid, torch.device("cpu"))
    t_n, b_n = path.mask.shape
    grid = np.zeros((t_n * b_n * 36, features.dim), dtype=np.float32)
    row, col, val = path.pano
    grid[row, col] = val
    dense = torch.from_numpy(grid).view(t_n, b_n, 36, -1)  # the walk's panoramas [T, B, 36, D]
    assert torch.equal(dense[0], torch.from_numpy(env.reset(batch).pano))
    lengths = np.array([len(p) for p in paths])
    assert path.mask.sum(0).tolist() == lengths.tolist()
    assert not dense[~path.mask].any() and dense[path.mask].any()
    for b in np.flatnonzero(valid):  # the object's view: that view of the path's last panorama
        view = int(geometry.view_index(directions[b, 0], directions[b, 1]))
        assert torch.equal(path.target[b], dense[lengths[b] - 1, b, view])
    assert valid.any() and not path.target[~torch.from_numpy(valid)].any()
    torch.manual_seed(0)
    model = SpeakerModel(len(vocab), features.dim, features.dim + env.config.angle_dim, 16, 24, 0.0)
    memory, mask, init = model.encode(path)

    def dense_encode(p):
        d = p.target.shape[1]
        views = model.view(squash(dense))
        action = torch.cat([squash(p.action[..., :d]), p.action[..., d:]], 2)
        acts = model.action(action)
        h = views.new_zeros(p.mask.shape[1], views.shape[3])
        c = torch.zeros_like(h)
        states = []
        for view, act, m in zip(views.unbind(0), acts.unbind(0), p.mask[..., None].unbind(0)):
            h2, c2 = model.cell(torch.cat([model.attn(h, view)[0], act], 1), (h, c))
            h, c = torch.where(m, h2, h), torch.where(m, c2, c)
            states.append(h2)
        obj = model.object(squash(p.target))
        return torch.cat([torch.stack(states, 1), obj.unsqueeze(1)], 1), h + obj

    want_memory, want_init = dense_encode(path)
    assert mask.shape == want_memory.shape[:2] and mask[:, -1].all() and not mask.all()
    # the slots past a path's end are masked in the decoder's attention: equal where the paths are
    assert torch.allclose(memory[mask], want_memory[mask], atol=TOL) and torch.allclose(init, want_init, atol=TOL)
    tokens = torch.from_numpy(vocab.batch([ep.instruction for ep in batch], 20))
    got_logp = model.decoder.log_probs(memory, mask, init, tokens)
    want_logp = model.decoder.log_probs(want_memory, mask, want_init, tokens)
    assert torch.allclose(got_logp, want_logp, atol=TOL) and got_logp.abs().sum() > 0
    got = torch.autograd.grad(memory[mask].sum() + init.sum() + got_logp.sum(), model.view[0].weight)[0]
    want = torch.autograd.grad(want_memory[mask].sum() + want_init.sum() + want_logp.sum(), model.view[0].weight)[0]
    assert torch.allclose(got, want, atol=TOL) and got.abs().sum() > 0


def test_speaker_decoders_attention_over_all_words_equals_the_per_word_one() -> None:
    """Every word's attention over its path's memory in two products equals each word's query against the memory
    repeated per word (the form before), values and gradients."""
    from soonav.agents.encoders import masked_softmax
    from soonav.agents.speaker import InstructionDecoder

    torch.manual_seed(0)
    b, length, m, hid = 3, 7, 5, 8
    dec = InstructionDecoder(20, 6, hid, 0.0)
    h = torch.randn(b, length, hid, requires_grad=True)
    memory = torch.randn(b, m, hid, requires_grad=True)
    mask = torch.rand(b, m) < 0.7
    mask[:, -1] = True
    got = dec._logits(h, memory, mask)
    flat = h.reshape(b * length, hid)
    mem = memory.repeat_interleave(length, 0)
    weights = masked_softmax(dec.attn.scores(flat, mem), mask.repeat_interleave(length, 0))
    ctx = torch.bmm(weights.unsqueeze(1), mem).squeeze(1)
    want = dec.out(torch.tanh(dec.fuse(torch.cat([flat, ctx], 1)))).view(b, length, -1)
    assert torch.allclose(got, want, atol=TOL)
    g = torch.randn_like(want)
    for x, y in zip(torch.autograd.grad(got, (h, memory), g), torch.autograd.grad(want, (h, memory), g)):
        assert torch.allclose(x, y, atol=TOL)


@pytest.mark.parametrize("mode,teacher", [("teacher", "reference"), ("sample", "nearest_frontier")])
def test_auxrns_tasks_on_a_replayed_rollout_equal_the_step_by_step_ones(setup, mode, teacher) -> None:
    """The replay keeps views at the acting rows only and hands AuxRN each step's mean view: the four losses
    (and the follower's logits) equal those of the same rollout run step by step with gradients."""
    _, env, episodes, _ = setup
    agent, _ = pair("auxrn", setup)
    agent.eval()
    batch = episodes[:6]
    tokens = torch.from_numpy(agent.vocab.batch([ep.instruction for ep in batch], agent.config.max_words))
    ids = [ep.item_id for ep in batch]
    losses = []
    for rollout in (agent.rollout, agent._rollout):  # the replay, then the plain step-by-step path
        torch.manual_seed(1)
        rec = rollout(env, batch, mode, teacher)
        losses.append((rec, {k: float(v.detach()) for k, v in agent.aux(rec, agent.summary, tokens, ids).items()}))
    (replayed, new), (plain, old) = losses
    assert [t.path for t in replayed.trajectories] == [t.path for t in plain.trajectories]
    assert len({len(t.path) for t in plain.trajectories}) > 1  # episodes end at different steps
    assert close(replayed.logits, plain.logits, plain.masks) < TOL
    assert new.keys() == old.keys() == {"retell", "progress", "angle", "match"}
    for key in new:
        assert abs(new[key] - old[key]) < TOL, key


def test_followers_attention_over_the_acting_episodes_equals_the_one_over_zero_padded_views(setup) -> None:
    """The replay attends over the views of the episodes still acting only: their rows equal the attention over
    every episode's views with the ended ones' at zero, and the ended ones get what those zero views give."""
    agent, _ = pair("speaker_follower", setup)
    torch.manual_seed(3)
    b, h = 5, agent.config.hidden
    query = torch.randn(b, h)
    for who in (np.array([1, 3, 4]), np.array([2]), np.arange(b)):
        acting = torch.randn(len(who), 36, h)
        padded = torch.zeros(b, 36, h)
        padded[torch.from_numpy(who)] = acting
        expected = agent.views(padded, query)
        got = agent.attend_acting(acting, query, who)
        assert torch.allclose(got, expected, atol=TOL)
