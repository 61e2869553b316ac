"""Teachers on hand-computed tiny graphs."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import line_graph
from test_env import episode, make_env, ring_graph

from soonav.datasets.episode import Target
from soonav.env import STOP
from soonav.env.teachers import (
    distance_to_target,
    exploration_choice_at,
    exploration_teacher,
    nearest_target_at,
    next_hop_at,
    reference_next_hop,
    shortest_route_choice_at,
    shortest_route_teacher,
)
from soonav.scenes.graph import NavGraph


def test_graph_level_teachers_on_a_line():
    g = line_graph(5)
    assert nearest_target_at(g, 1, [4, 0]) == (0, 1.0)
    assert next_hop_at(g, 1, [0, 4]) == 0
    assert next_hop_at(g, 2, [4]) == 3
    assert next_hop_at(g, 4, [4]) == STOP
    assert exploration_choice_at(g, 2, [4], frontier=[1, 3]) == 3
    assert exploration_choice_at(g, 4, [4], frontier=[3]) == STOP
    assert exploration_choice_at(g, 1, [4], frontier=[]) == 2  # nothing to explore: walk on


def test_unreachable_target_stops():
    g = NavGraph.from_edges("split", ["a", "b", "c"], [[0, 0, 0], [0, 1, 0], [5, 5, 0]], [(0, 1)])
    assert next_hop_at(g, 0, [2]) == STOP


def test_batched_reference_next_hop_and_distance():
    env = make_env(line_graph(6))
    env.reset(
        [
            episode("line", "v0", ("v3",)),
            episode("line", "v4", ("v0", "v5"), item=2),  # nearest target: v5 (1 m)
            episode("line", "v3", ("v3",), item=3),  # already there
        ]
    )
    assert reference_next_hop(env).tolist() == [1, 5, STOP]
    assert distance_to_target(env).tolist() == [3.0, 1.0, 0.0]
    # imitation: following the teacher reaches the targets and stops there
    for _ in range(5):
        env.step(reference_next_hop(env))
    assert env.done.all() and (distance_to_target(env) == 0).all()
    assert [t.path for t in env.trajectories()] == [("v0", "v1", "v2", "v3"), ("v4", "v5"), ("v3",)]


def test_exploration_teacher_picks_the_frontier_node_nearest_to_a_target():
    env = make_env(line_graph(5))
    env.reset([episode("line", "v2", ("v4",))])
    assert exploration_teacher(env).tolist() == [3]  # frontier {v1: 3 m, v3: 1 m}
    env.step([1])  # the agent wanders off to v1; frontier {v3, v0}
    assert exploration_teacher(env).tolist() == [3]  # a graph action back past v2
    env.step([3])
    assert env.trajectories()[0].path == ("v2", "v1", "v2", "v3")
    assert exploration_teacher(env).tolist() == [4]
    env.step([4])
    assert exploration_teacher(env).tolist() == [STOP]


def test_exploration_teacher_non_adjacent_choice_on_a_ring():
    env = make_env(ring_graph())
    env.reset([episode("ring", "a0", ("t3",))])
    env.step([1])  # at b1: frontier {t3 (0 m), c2}
    assert exploration_teacher(env).tolist() == [3]
    # the reference teacher instead follows the scan's shortest path (via c2)
    assert reference_next_hop(env).tolist() == [2]


def test_finished_agents_get_stop():
    env = make_env(line_graph(3))
    env.reset([episode("line", "v0", ("v2",)), episode("line", "v0", ("v2",), item=2)])
    env.step([STOP, 1])
    assert reference_next_hop(env).tolist() == [STOP, 2]
    assert exploration_teacher(env).tolist() == [STOP, 2]


@pytest.mark.parametrize("seed", [0, 1])
def test_exploration_teacher_matches_graph_level_form(seed):
    rng = np.random.default_rng(seed)
    n = 9
    pos = rng.uniform(0, 6, (n, 3))
    edges = [(i, i + 1) for i in range(n - 1)] + [(int(a), int(b)) for a, b in rng.integers(0, n, (6, 2))]
    g = NavGraph.from_edges("rand", [f"v{i}" for i in range(n)], pos, edges)
    env = make_env(g)
    from soonav.datasets.episode import Episode

    env.reset([Episode("e", 1, "rand", ("v0",), "go", (Target("v8"), Target("v5")))])
    for _ in range(12):
        if env.done.all():
            break
        b = 0
        want = exploration_choice_at(g, int(env.node[b]), [8, 5], env.frontier(b))
        assert exploration_teacher(env)[b] == want
        route = shortest_route_choice_at(g, int(env.node[b]), [8, 5], np.flatnonzero(env.visited(b)))
        assert shortest_route_teacher(env)[b] == route  # the batched and graph-level forms agree
        env.step(exploration_teacher(env))
    assert env.done.all() and env.trajectories()[0].path[-1] in ("v8", "v5")


def two_routes_graph() -> NavGraph:
    """s-a-t (5 m) and s-c-e-t; e is nearer to t (1.4 m) than a (2.5 m) but 6 m from c."""
    names = ["a0", "b1", "t2", "c3", "d4"]  # s, a, t, c, e
    pos = [[0, 0, 0], [0, 2.5, 0], [0, 5, 0], [-1, 0, 0], [-1, 6, 0]]
    return NavGraph.from_edges("two", names, pos, [(0, 1), (1, 2), (0, 3), (3, 4), (4, 2)])


def test_shortest_route_teacher_weighs_the_travel_the_paper_teacher_ignores():
    g = two_routes_graph()
    env = make_env(g)
    env.reset([episode("two", "a0", ("t2",))])
    env.step([3])  # a wrong turn: s -> c; frontier {a, e}
    assert exploration_teacher(env).tolist() == [4]  # e: nearest to the target, 6 m away
    assert shortest_route_teacher(env).tolist() == [1]  # a: back over s, 6 m in all vs 7.4 m via e
    assert shortest_route_choice_at(g, 3, [2], visited=[0, 3]) == 1
    env.step([1])  # c -> s -> a
    assert shortest_route_teacher(env).tolist() == [2] and exploration_teacher(env).tolist() == [2]
    env.step([2])
    assert shortest_route_teacher(env).tolist() == [STOP]


def test_shortest_route_teacher_falls_back_once_the_route_is_walked():
    env = make_env(line_graph(4))
    env.reset([episode("line", "v1", ("v2",))])
    env.step([2])  # on the target
    env.step([3])  # and past it: the way back (v2) is visited, v0 is the only frontier node
    assert shortest_route_teacher(env).tolist() == exploration_teacher(env).tolist() == [0]


def test_route_to_unvisited_targets_leaves_a_target_walked_past_for_one_still_ahead():
    """``env.route_unvisited_targets``: after walking past a target (visited nodes are no actions, so it can never
    stop there), the route teacher aims at the nearest target not walked on; off, at the one behind it."""
    for unvisited, want in ((False, [0]), (True, [4])):
        env = make_env(line_graph(8), route_unvisited_targets=unvisited)
        env.reset([episode("line", "v1", ("v2", "v7"))])
        assert shortest_route_teacher(env).tolist() == [2]  # no target walked on: the same label either way
        env.step([2])
        assert shortest_route_teacher(env).tolist() == [STOP]
        env.step([3])  # past v2: frontier v0 (2 m from v2) and v4 (2 m from v2, 3 m from v7)
        assert shortest_route_teacher(env).tolist() == want
        visited = np.flatnonzero(env.visited(0))
        assert shortest_route_choice_at(env.graph(0), 3, [2, 7], visited, unvisited_targets=unvisited) == (
            4 if unvisited else 2  # the graph-level form knows no frontier: the next hop, towards v2 when off
        )


@pytest.mark.parametrize("seed", [0, 1, 6])  # seeds whose walks pass a target and then differ
def test_route_to_unvisited_targets_batched_and_graph_level_forms_agree(seed):
    """On random graphs and random frontier walks that never stop: the batched teacher equals the graph-level form
    whenever the route is not walked already, and equals the default wherever no target has been walked on."""
    rng = np.random.default_rng(seed)
    n = 12
    pos = rng.uniform(0, 8, (n, 3))
    edges = [(i, i + 1) for i in range(n - 1)] + [(int(a), int(b)) for a, b in rng.integers(0, n, (8, 2)) if a != b]
    g = NavGraph.from_edges("rand", [f"v{i}" for i in range(n)], pos, edges)
    targets = (3, 7, 10)
    on, off = make_env(g, route_unvisited_targets=True), make_env(g)
    from soonav.datasets.episode import Episode

    ep = Episode("e", 1, "rand", ("v0",), "go", tuple(Target(f"v{t}") for t in targets))
    on.reset([ep]), off.reset([ep])
    differed = 0
    for _ in range(10):
        frontier = on.frontier(0)
        if on.done.all() or not len(frontier):
            break
        node, visited = int(on.node[0]), np.flatnonzero(on.visited(0))
        label_on, label_off = int(shortest_route_teacher(on)[0]), int(shortest_route_teacher(off)[0])
        if not any(on.visited(0)[list(targets)]):
            assert label_on == label_off
        if any(not on.visited(0)[t] for t in targets):
            assert label_on == shortest_route_choice_at(g, node, targets, visited, unvisited_targets=True)
        if label_on != label_off:
            differed += 1
            assert label_on == STOP or not on.visited(0)[label_on]
        move = [int(rng.choice(frontier))]
        on.step(move), off.step(move)
    assert not on.done.any() and differed > 0
