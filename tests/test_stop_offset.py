"""A greedy STOP offset (``agent.greedy_stop_offset``): STOP's logit shifted at greedy decisions only."""

from __future__ import annotations

import pytest
import torch
from test_training_fixtures import write_tiny_benchmark

from soonav.agents import make_agent
from soonav.agents.base import offset_stop
from soonav.agents.text import build_vocab
from soonav.config import AgentConfig, ConfigError, FeatureConfig, RunConfig, apply_overrides
from soonav.data import Benchmark
from soonav.env import EnvConfig, SoonEnv


def test_the_offset_moves_an_allowed_stop_only() -> None:
    logits = torch.tensor([[0.5, 1.0, -1e9], [-1e9, 2.0, 0.0]])
    shifted = offset_stop(logits, 2.0)
    assert shifted[0].tolist() == pytest.approx([2.5, 1.0, -1e9])
    assert shifted[1].tolist() == pytest.approx([-1e9, 2.0, 0.0])  # a finished row's STOP stays masked
    assert logits[0, 0] == 0.5  # the input is not changed


def test_greedy_episodes_stop_later_with_a_negative_offset_and_training_is_unchanged(tmp_path) -> None:
    """A large negative offset never stops before the decision limit, a large positive one stops at once, zero is
    the plain greedy run; sampled (training) rollouts are the same whatever the offset; a non-finite one is refused."""
    bench = Benchmark.open(write_tiny_benchmark(tmp_path))
    features = bench.features(FeatureConfig())
    env = SoonEnv(bench.graphs, features, EnvConfig(max_steps=6))
    episodes = bench.episodes("train")[:8]
    torch.manual_seed(0)
    config = AgentConfig(hidden=32, dropout=0.0)
    agent = make_agent("gbe", config, build_vocab(episodes), features.dim, env.config.angle_dim)
    agent.eval()
    plain = agent.run(env, episodes)
    config.greedy_stop_offset = 0.0
    assert agent.run(env, episodes) == plain
    config.greedy_stop_offset = -1e6
    late = agent.run(env, episodes)
    config.greedy_stop_offset = 1e6
    early = agent.run(env, episodes)
    assert all(len(t.path) == 1 for t in early)  # STOP at the start
    assert all(len(t.path) > 1 for t in late)
    assert sum(len(t.path) for t in late) > sum(len(t.path) for t in plain)
    sampled = []
    for offset in (0.0, -1e6):
        config.greedy_stop_offset = offset
        torch.manual_seed(1)
        with torch.no_grad():
            sampled.append(agent.rollout(env, episodes, "sample").trajectories)
    assert sampled[0] == sampled[1]
    with pytest.raises(ConfigError, match="agent.greedy_stop_offset must be a finite number"):
        apply_overrides(RunConfig(), ["agent.greedy_stop_offset=nan"])
