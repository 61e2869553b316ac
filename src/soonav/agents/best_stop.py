"""DUET's end of a greedy episode (Chen et al., CVPR 2022; ``agent.return_to_best_stop``).

Each visited node keeps the STOP probability and the object direction of the agent's latest decision there. When
the agent chooses STOP, or reaches its last allowed decision, it walks to the node with the highest probability
(a graph move over its explored edges) and stops there, pointing as it did from there. Nothing but the agent's
own scores is read: no target reaches it.
"""

from __future__ import annotations

import numpy as np
import torch

from soonav.env import STOP, Observation


def stop_probability(logits: torch.Tensor) -> np.ndarray:
    """Each row's STOP probability ``[B]`` (the softmax of a step's logits, STOP first)."""
    return torch.softmax(logits.detach().float(), 1)[:, 0].cpu().numpy()


class BestStop:
    """One greedy rollout's per-agent record of STOP probabilities, and the rule that ends its episodes."""

    def __init__(self, batch: int):
        self.scores: list[dict[int, tuple[float, np.ndarray | None]]] = [{} for _ in range(batch)]
        self.returning = np.zeros(batch, dtype=bool)

    def settle(
        self, obs: Observation, p_stop: np.ndarray, nodes: np.ndarray, direction: np.ndarray | None, last: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The decisions ``nodes [B]`` (-1 STOP) and object directions ``[B, 2]`` (or None) after the rule, given
        this step's STOP probabilities ``p_stop [B]`` and ``last [B]`` (the agents at their final decision)."""
        nodes = nodes.copy()
        direction = None if direction is None else direction.copy()
        for b in np.flatnonzero(~obs.done):
            here, scores = int(obs.node[b]), self.scores[b]
            if self.returning[b]:  # arrived at the best node: stop, pointing as from there before
                nodes[b] = STOP
                if direction is not None:
                    direction[b] = scores[here][1]
                continue
            scores[here] = (float(p_stop[b]), None if direction is None else direction[b].copy())
            if nodes[b] != STOP and not last[b]:
                continue
            best = max(scores, key=lambda node: scores[node][0])  # the first visited among equals
            if best == here:
                nodes[b] = STOP
                continue
            nodes[b] = best
            if direction is not None:
                direction[b] = scores[best][1]
            self.returning[b] = True
        return nodes, direction
