"""Greedy decisions that charge the walk (``agent.greedy_travel_cost``): the explored-graph metres and the rule."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import line_graph
from test_training_fixtures import sampled_under, tiny_gbe

from soonav.agents.travel_cost import action_metres, charged_choice
from soonav.config import ConfigError, RunConfig, apply_overrides
from soonav.datasets.episode import Episode
from soonav.env import EnvConfig, SoonEnv
from soonav.features.base import ZeroFeatures
from soonav.scenes.graph import NavGraph


def _square_with_tail() -> NavGraph:
    """v0-v1-v2-v3-v0 a 1 m square, and v2-v4 a 5 m tail: from v0, v2 is 2 m away by either side."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [1, 6, 0]], dtype=float)
    return NavGraph.from_edges("sq", [f"v{i}" for i in range(5)], positions, [(0, 1), (1, 2), (2, 3), (3, 0), (2, 4)])


def _env(graph: NavGraph) -> SoonEnv:
    return SoonEnv({graph.scan: graph}, ZeroFeatures(4), EnvConfig(max_steps=10))


def _episode(graph: NavGraph, start: str) -> Episode:
    return Episode("e", 0, graph.scan, (start, "v4"), "a chair", ())


def test_explored_metres_walk_only_edges_with_a_visited_end() -> None:
    graph = _square_with_tail()
    env = _env(graph)
    env.reset([_episode(graph, "v0")])
    m = env.explored_metres(0)
    assert m[0] == 0 and m[1] == pytest.approx(1) and m[3] == pytest.approx(1)
    assert np.isinf(m[2]) and np.isinf(m[4])  # v1-v2 and v3-v2 have no visited end yet
    env.step([1])
    m = env.explored_metres(0)
    assert m[0] == pytest.approx(1) and m[2] == pytest.approx(1) and m[3] == pytest.approx(2)
    assert np.isinf(m[4])
    env.step([2])
    m = env.explored_metres(0)
    assert m[4] == pytest.approx(5) and m[3] == pytest.approx(1) and m[0] == pytest.approx(2)
    line = line_graph(4)
    env = _env(line)
    env.reset([Episode("e", 1, "line", ("v0", "v3"), "x", ())])
    env.step([1])
    assert list(env.explored_metres(0)[:3]) == pytest.approx([1, 0, 1])


def test_the_rule_keeps_stop_and_prefers_the_nearer_of_close_moves() -> None:
    graph = _square_with_tail()
    env = _env(graph)
    env.reset([_episode(graph, "v0")] * 3)
    env.step([1, 1, 1])
    env.step([2, 2, 2])  # at v2: frontier v3 (1 m) and v4 (5 m); v0 is 2 m back
    nodes = np.array([[-1, 3, 4, -1]] * 3)
    logits = torch.tensor(
        [
            [0.0, 1.0, 1.2, -1e9],  # v4 slightly likelier: a cost picks the nearer v3
            [0.0, 1.0, 4.0, -1e9],  # v4 far likelier: it stays
            [5.0, 1.0, 1.2, -1e9],  # STOP: it stays STOP
        ]
    )
    active = np.ones(3, dtype=bool)
    metres = action_metres(env, nodes, active)
    assert metres[0].tolist() == pytest.approx([0, 1, 5, 0])
    assert charged_choice(logits, nodes, env, active, 0.0).tolist() == [2, 2, 0]
    assert charged_choice(logits, nodes, env, active, 1.0).tolist() == [1, 2, 0]
    assert charged_choice(logits, nodes, env, active, 10.0).tolist() == [1, 1, 0]  # masked padding never chosen
    assert charged_choice(logits, nodes, env, np.array([False, True, True]), 10.0).tolist() == [2, 1, 0]


def test_greedy_rollouts_charge_the_walk_and_training_does_not(tmp_path) -> None:
    """With the cost, each greedy decision of a GBE is the rule's on that step's logits and explored metres, some
    differ from the argmax, STOP decisions stay; sampled (training) rollouts are the same with or without it; a
    negative cost is refused naming the option."""
    env, episodes, config, agent = tiny_gbe(tmp_path, 16, max_steps=10)
    agent.eval()
    plain = agent.run(env, episodes)
    steps: list[tuple] = []
    step = agent.step

    def recording_step(obs):
        out = step(obs)
        active = ~obs.done
        metres = action_metres(env, out.action_nodes, active)
        # an untrained GBE already scores far nodes lower: favour them, so that the cost has choices to change
        out.logits = out.logits * 20.0 + 0.3 * torch.from_numpy(metres).float()
        steps.append((out.logits.clone(), out.action_nodes.copy(), active, metres, obs.node.copy()))
        return out

    agent.step = recording_step
    config.greedy_travel_cost = 5.0
    charged = agent.run(env, episodes)
    differ = 0
    for t, (logits, nodes, active, metres, _) in enumerate(steps):
        logp = torch.log_softmax(logits.double(), 1).numpy()
        for b in np.flatnonzero(active):
            greedy = int(np.argmax(logp[b]))
            moves = [a for a in range(1, logp.shape[1]) if logits[b, a] > -1e8]
            want = greedy if greedy == 0 else max(moves, key=lambda a: logp[b, a] - 5.0 * metres[b, a] / 10.0)
            ids = env.graph(b).viewpoints
            after = ids[steps[t + 1][4][b]] if t + 1 < len(steps) else charged[b].path[-1]  # where it went
            if want == 0:
                assert t + 1 == len(steps) or not steps[t + 1][2][b]  # it stopped here
            else:
                assert after == ids[nodes[b, want]]
                differ += want != greedy
    assert differ > 0 and [t.path[0] for t in charged] == [t.path[0] for t in plain]
    agent.step = step
    sampled = sampled_under(agent, env, episodes, config, "greedy_travel_cost", (0.0, 5.0))
    assert sampled[0] == sampled[1]
    with pytest.raises(ConfigError, match="agent.greedy_travel_cost must be >= 0"):
        apply_overrides(RunConfig(), ["agent.greedy_travel_cost=-1"])
