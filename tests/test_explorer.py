"""The name-only explorer: names read as channels, its stops follow its rule, nothing target-derived steers it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from test_training_fixtures import write_tiny_benchmark

from soonav.agents import channel_words, learns, make_agent
from soonav.agents.explorer import name_channels
from soonav.agents.text import Vocab, object_name
from soonav.config import AgentConfig, ConfigError, FeatureConfig, RunConfig, apply_overrides, validate
from soonav.data import Benchmark
from soonav.env import EnvConfig, SoonEnv

CHANNELS = [("category", "chair"), ("category", "dining chair"), ("category", "table"), ("colour", "chair")]


def test_names_read_as_category_channels() -> None:
    assert name_channels("dining chair", CHANNELS) == [1]  # the exact name first
    assert name_channels("office chair", CHANNELS) == [0, 1]  # else the head noun, in category channels only
    assert name_channels("chairs", CHANNELS) == [0] and name_channels("glass", [("category", "glass")]) == [0]
    assert name_channels("lamp", CHANNELS) == [] and name_channels("chair", None) == []


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    bench = Benchmark.open(write_tiny_benchmark(tmp_path_factory.mktemp("bench")))
    features = bench.features(FeatureConfig(detector="oracle"))
    env = SoonEnv(bench.graphs, features, EnvConfig(max_steps=12))
    return bench, features, env, bench.episodes("train")[:24]


def _explorer(features, **cfg):
    config = AgentConfig(explore_budget=10, **cfg)
    return make_agent("explorer", config, Vocab([]), features.dim, 128, channel_words(features))


def test_it_stops_where_the_name_fills_a_view_or_at_its_budget(setup) -> None:
    bench, features, env, episodes = setup
    agent = _explorer(features, explore_stop_area=0.05)
    assert not learns("explorer") and not list(agent.parameters())
    trajs = agent.run(env, episodes)
    ch = channel_words(features)
    early = 0
    for ep, tr in zip(episodes, trajs, strict=True):
        watch = name_channels(object_name(ep), ch)
        assert watch, f"{object_name(ep)!r} reads as no channel"
        area = features(ep.scan, tr.path[-1])[:, watch].sum(1).max()
        if area >= 0.05:
            early += 1
        else:  # not stopped by the area rule: it explored its budget, or the whole house, first
            assert len(set(tr.path)) > 3
    assert early > 0, "no episode ended by the area rule"


def test_its_path_ignores_everything_of_the_target_but_its_name(setup) -> None:
    bench, features, env, episodes = setup
    agent = _explorer(features)
    moved = []
    for ep in episodes:
        graph = bench.graphs[ep.scan]
        elsewhere = [v for v in graph.viewpoints if v not in ep.target_viewpoints]
        targets = tuple(dataclasses.replace(t, viewpoint=elsewhere[0], center=None) for t in ep.targets)
        moved.append(dataclasses.replace(ep, targets=targets))
    before = [t.path for t in agent.run(env, episodes)]
    after = [t.path for t in agent.run(env, moved)]
    assert before == after


def test_it_finds_more_than_random(setup) -> None:
    bench, features, env, episodes = setup
    explorer = _explorer(features)
    random = make_agent("random", AgentConfig(), Vocab([]), features.dim, 128)
    rng_sr = []
    for seed in range(3):
        torch.manual_seed(seed)
        random.run(env, episodes)
        rng_sr.append(np.mean(env.success()))
    explorer.run(env, episodes)
    assert np.mean(env.success()) > max(rng_sr)


def test_its_settings_are_checked() -> None:
    for bad in ("agent.explore_stop_area=0", "agent.explore_stop_area=2", "agent.explore_budget=0"):
        with pytest.raises(ConfigError, match=bad.split("=")[0]):
            validate(apply_overrides(RunConfig(agent_name="explorer"), [bad]))
