"""A hand-written floor: explore the nearest frontier, stop where the named object fills the view.

The explorer reads only what an agent could read at test time: the object's *name* (the
instruction at granularity ``name``, Table 5 row 1), the perception channels of its
panoramas (the object detector's category channels, whatever ``features.detector`` says)
and the candidates it has observed. It learns nothing:

1. STOP when the named category fills at least ``agent.explore_stop_area`` of one view.
2. Else, when the category shows in some candidate's direction, step towards the candidate
   whose view shows it largest (approach what it sees).
3. Else walk to the nearest frontier: the observed-but-unvisited node cheapest to reach over
   the edges it has walked or observed (their metres as observed), a graph jump like GBE's.
4. After ``agent.explore_budget`` decisions, or with no frontier left, go back to the
   visited node where the category looked largest and STOP there.

It points at the view where the category is largest (the horizon straight ahead when none).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from soonav.agents.base import Agent, StepOutput
from soonav.agents.random_agent import DIRECTION
from soonav.agents.text import Vocab, object_name, tokenize
from soonav.config import AgentConfig
from soonav.datasets.episode import Episode
from soonav.env import Observation, SoonEnv
from soonav.scenes import geometry


def name_channels(name: str, channels: Sequence[tuple[str, str]] | None) -> list[int]:
    """The category channels a name reads as: the channels named exactly so, else those whose
    words end with the name's last word (``dining chair`` -> ``chair``; a plural ``s`` aside), else none."""
    if not channels or not name:
        return []
    words = [_singular(w) for w in tokenize(name)]
    cats = [
        (i, [_singular(t) for t in tokenize(w)]) for i, (block, w) in enumerate(channels) if block == "category" and w
    ]
    exact = [i for i, w in cats if w == words]
    if exact:
        return exact
    return [i for i, w in cats if w and words and w[-1] == words[-1]]


def _singular(word: str) -> str:
    """``candles`` -> ``candle``; words of three letters or fewer and ``ss`` endings stay."""
    return word[:-1] if len(word) > 3 and word.endswith("s") and not word.endswith("ss") else word


class Explorer(Agent):
    """The name-only heuristic explorer (see the module docstring); ``channels`` names the feature
    channels (:func:`soonav.agents.channel_words`); without category channels it never sees the object."""

    name = "explorer"
    reads_channels = True
    points = True

    def __init__(
        self,
        config: AgentConfig,
        vocab: Vocab | None = None,
        feature_dim: int = 0,
        angle_dim: int = 0,
        channels: Sequence[tuple[str, str]] | None = None,
    ):
        super().__init__(config, vocab or Vocab([]), feature_dim, angle_dim)
        self.channels = list(channels) if channels is not None else None
        self._cache: dict[str, list[int]] = {}

    def reset(self, episodes: list[Episode]) -> None:
        super().reset(episodes)
        b = len(episodes)
        self._watch = [self._name_channels(object_name(ep)) for ep in episodes]
        self._edges: list[dict[tuple[int, int], float]] = [{} for _ in range(b)]
        self._visited: list[set[int]] = [set() for _ in range(b)]
        self._best: list[tuple[float, int, int]] = [(0.0, -1, -1) for _ in range(b)]  # (area, node, view)
        self._view = np.full(b, -1, dtype=np.int64)  # where the category is largest at the current node

    def _name_channels(self, name: str) -> list[int]:
        if name not in self._cache:
            self._cache[name] = name_channels(name, self.channels)
        return self._cache[name]

    def step(self, obs: Observation) -> StepOutput:
        b, k = obs.cand_node.shape
        pano = obs.pano
        d = pano.shape[2]
        choice = np.full(b, -1, dtype=np.int64)  # -1: STOP
        for i in range(b):
            if obs.done[i]:
                continue
            node = int(obs.node[i])
            self._visited[i].add(node)
            cands = [(int(n), int(v), float(m)) for n, v, m, ok in zip(
                obs.cand_node[i], obs.cand_view[i], obs.cand_distance[i], obs.cand_mask[i]) if ok]  # fmt: skip
            for n, _, m in cands:
                self._edges[i][(node, n)] = self._edges[i][(n, node)] = m
            watch = [c for c in self._watch[i] if c < d]
            area = pano[i][:, watch].sum(1) if watch else np.zeros(pano.shape[1], dtype=np.float32)
            view = int(area.argmax())
            self._view[i] = view if area[view] > 0 else -1
            if area[view] > self._best[i][0]:
                self._best[i] = (float(area[view]), node, view)
            choice[i] = self._decide(i, node, float(area[view]), area, cands, int(obs.steps[i]))
        # the chosen node as the only allowed non-STOP action (a one-hot policy, as the random agent's)
        nodes = np.concatenate([np.full((b, 1), -1, dtype=np.int64), choice[:, None]], axis=1)
        logits = torch.full((b, 2), -1e9)
        logits[torch.from_numpy(choice < 0), 0] = 0.0
        logits[torch.from_numpy(choice >= 0), 1] = 0.0
        return StepOutput(logits, nodes, torch.zeros(b, 1), torch.zeros(b, 36, 1))

    def _decide(
        self, i: int, node: int, here: float, area: np.ndarray, cands: list[tuple[int, int, float]], steps: int
    ) -> int:
        """The next node for agent ``i`` (-1: STOP)."""
        if here >= self.config.explore_stop_area:
            return -1
        best_area, best_node, _ = self._best[i]
        if steps >= self.config.explore_budget:  # out of exploring: back to the best sighting and STOP
            return best_node if best_area > 0 and best_node != node else -1
        towards = [(area[v], n) for n, v, _ in cands if v >= 0 and area[v] > 0 and n not in self._visited[i]]
        if towards:
            return max(towards)[1]
        frontier = self._nearest_frontier(i, node)
        if frontier >= 0:
            return frontier
        return best_node if best_area > 0 and best_node != node else -1

    def _nearest_frontier(self, i: int, node: int) -> int:
        """The observed, unvisited node nearest to ``node`` over the known edges (-1: none)."""
        edges = self._edges[i]
        ids = sorted({n for pair in edges for n in pair} | {node})
        frontier = [n for n in ids if n not in self._visited[i]]
        if not frontier:
            return -1
        index = {n: j for j, n in enumerate(ids)}
        src, dst = zip(*edges) if edges else ((), ())
        graph = csr_matrix(
            (list(edges.values()), ([index[s] for s in src], [index[t] for t in dst])), shape=(len(ids), len(ids))
        )
        dist = dijkstra(graph, indices=index[node])
        return min(frontier, key=lambda n: (dist[index[n]], n))

    def locate(self, out: StepOutput) -> np.ndarray:
        """The centre of the view where the named category is largest (straight ahead when unseen)."""
        out_dir = np.tile(np.array(DIRECTION), (len(self._view), 1))
        seen = self._view >= 0
        views = self._view[seen]
        out_dir[seen, 0] = geometry.normalise_heading(geometry.view_heading(views))
        out_dir[seen, 1] = geometry.normalise_elevation(geometry.view_elevation(views))
        return out_dir

    def rollout_loss(self, env: SoonEnv, episodes: list[Episode]) -> tuple[torch.Tensor, dict[str, float]]:
        """Nothing to learn: one rollout for the logs, a zero loss."""
        rec = self.rollout(env, episodes, "greedy")
        return torch.zeros(()), {"loss": 0.0, "train_success_sample": rec.success}
