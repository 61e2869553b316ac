"""Teachers: the reference path's next hop (imitation), the graph-exploration teacher (GE), its
route-cost variant, and the distance to the nearest target (rewards). STOP is -1 throughout.

Each works on a :class:`SoonEnv` (one action per agent, ``[B]``) and has a graph-level form
for a single node (``*_at``) used by tests and by agents outside the environment.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from soonav.env.env import STOP, UNSEEN, SoonEnv
from soonav.scenes.graph import NavGraph


# --- graph level ---------------------------------------------------------------------------
def nearest_target_at(graph: NavGraph, node: int, targets: Sequence[int]) -> tuple[int, float]:
    """The target node nearest (shortest path) to ``node`` and its distance (lowest index on ties)."""
    targets = sorted(int(t) for t in targets)
    d = graph.dist[node, targets]
    k = int(np.argmin(d))
    return targets[k], float(d[k])


def next_hop_at(graph: NavGraph, node: int, targets: Sequence[int]) -> int:
    """Next node on the shortest path from ``node`` to its nearest target; STOP at a target or when unreachable."""
    goal, d = nearest_target_at(graph, node, targets)
    if d == 0.0 or not np.isfinite(d):
        return STOP
    return int(graph.pred[goal, node])  # undirected: node's predecessor on the path from goal


def exploration_choice_at(graph: NavGraph, node: int, targets: Sequence[int], frontier: Sequence[int]) -> int:
    """GE teacher: the frontier node nearest (shortest path) to a target; STOP at a target.

    With no reachable frontier node it falls back to :func:`next_hop_at`.
    """
    if int(node) in {int(t) for t in targets}:
        return STOP
    frontier = sorted(int(f) for f in frontier)
    if frontier:
        d = graph.dist[np.ix_(frontier, sorted(int(t) for t in targets))].min(axis=1)
        if np.isfinite(d).any():
            return frontier[int(np.argmin(d))]
    return next_hop_at(graph, node, targets)


def shortest_route_choice_at(
    graph: NavGraph, node: int, targets: Sequence[int], visited: Sequence[int], unvisited_targets: bool = False
) -> int:
    """Route-cost GE variant: the first unvisited node on the shortest path to the nearest target.

    Among frontier nodes ``f`` it minimises ``travel(node -> f) + D(f, target)``: the path's
    prefix runs over visited nodes (explored edges), so that sum is the shortest distance
    itself. STOP at a target (or when no target is reachable). ``unvisited_targets``
    (``env.route_unvisited_targets``): the nearest target not in ``visited``, while one is reachable.
    """
    goal, d = nearest_target_at(graph, node, targets)
    if d == 0.0 or not np.isfinite(d):
        return STOP
    unvisited = np.ones(len(graph), dtype=bool)
    unvisited[np.asarray(visited, dtype=np.int64)] = False
    near = nearest_open_target(graph, node, targets, unvisited) if unvisited_targets else None
    goal = goal if near is None else near
    first = first_unvisited_on_route(graph, int(node), goal, unvisited)
    return first if first >= 0 else exploration_choice_at(graph, node, targets, frontier=[])


def nearest_open_target(graph: NavGraph, node: int, targets: Sequence[int], unvisited: np.ndarray) -> int | None:
    """The target nearest ``node`` among those with ``unvisited`` set (lowest index on ties); None when no such
    target is reachable (``env.route_unvisited_targets``: one the agent can still stop at)."""
    open_targets = [int(t) for t in targets if unvisited[int(t)]]
    if not open_targets:
        return None
    near, d = nearest_target_at(graph, node, open_targets)
    return near if np.isfinite(d) else None


def first_unvisited_on_route(graph: NavGraph, node: int, goal: int, unvisited: np.ndarray) -> int:
    """The first node after ``node`` on its shortest path to ``goal`` with ``unvisited`` set (-1: none)."""
    pred, v, first = graph.pred[node], goal, -1
    while v != node:  # walk back from the goal; keep the unvisited node nearest the start
        if unvisited[v]:
            first = v
        v = int(pred[v])
    return first


# --- batched over an environment -----------------------------------------------------------
def distance_to_target(env: SoonEnv) -> np.ndarray:
    """Shortest-path distance from each agent's node to its nearest target ``[B]`` (inf: unreachable)."""
    return env.distance_to_target()


def reference_next_hop(env: SoonEnv) -> np.ndarray:
    """Per agent: the next hop of the shortest path to its nearest target; STOP at a target.

    Finished agents and agents whose targets are unreachable get STOP.
    """
    b = env.batch_size
    rows = np.arange(b)
    node = env._node
    goal = env._nearest[rows, node]
    out = np.full(b, STOP, dtype=np.int64)
    move = ~env.done & ~env._is_target[rows, node] & np.isfinite(env._to_target[rows, node])
    for r in np.flatnonzero(move).tolist():
        out[r] = env._graph[r].pred[goal[r], node[r]]
    return out


def exploration_teacher(env: SoonEnv) -> np.ndarray:
    """Per agent (GE): among observed-but-unvisited nodes, the one nearest to a target; STOP at a target.

    Ties go to the lowest node index; an agent with no reachable frontier node gets the
    reference next hop; finished agents get STOP.
    """
    rows = np.arange(env.batch_size)
    node = env._node
    frontier = (env._seen_hop < UNSEEN) & (env._visit_hop == UNSEEN)
    masked = np.where(frontier, env._to_target, np.inf)
    choice = masked.argmin(axis=1)
    best = masked[rows, choice]
    out = np.where(np.isfinite(best), choice, reference_next_hop(env))
    out[env._is_target[rows, node] | env.done] = STOP
    return out.astype(np.int64)


def shortest_route_teacher(env: SoonEnv) -> np.ndarray:
    """Per agent (route-cost GE variant, ``agent.ge_teacher=shortest_route``): the first unvisited
    node on the shortest path to the nearest target, i.e. the frontier node that minimises
    travel there plus the remaining distance; STOP at a target; finished agents get STOP.
    When the whole route is visited already (the agent left a target) it falls back to
    :func:`exploration_teacher`. With ``env.route_unvisited_targets`` the route goes to the nearest target not
    walked on yet (one the agent can still stop at) while one is reachable."""
    rows = np.arange(env.batch_size)
    node = env._node
    goal = env._nearest[rows, node]
    out = np.full(env.batch_size, STOP, dtype=np.int64)
    move = ~env.done & ~env._is_target[rows, node] & np.isfinite(env._to_target[rows, node])
    if env.config.route_unvisited_targets:
        goal = nearest_unvisited_target(env, np.flatnonzero(move), goal)
    fallback = None
    for r in np.flatnonzero(move).tolist():
        first = first_unvisited_on_route(env._graph[r], int(node[r]), int(goal[r]), env._visit_hop[r] == UNSEEN)
        if first < 0:
            fallback = exploration_teacher(env) if fallback is None else fallback
            first = int(fallback[r])
        out[r] = first
    return out


def nearest_unvisited_target(env: SoonEnv, rows: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """``goal [B]`` with each agent of ``rows`` aimed at its nearest target not visited yet (the lowest index on
    ties, as the nearest target is chosen); an agent with none reachable keeps its own."""
    goal = goal.copy()
    for r in rows.tolist():
        n = int(env._size[r])
        targets = np.flatnonzero(env._is_target[r, :n])
        near = nearest_open_target(env._graph[r], int(env._node[r]), targets, env._visit_hop[r, :n] == UNSEEN)
        if near is not None:
            goal[r] = near
    return goal
