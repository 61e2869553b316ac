"""Greedy decisions that charge the walk (ours; ``agent.greedy_travel_cost``, off by default).

A graph agent's greedy step takes the action with the highest probability whatever the metres it walks: a jump to
a frontier across the house costs one decision, as a step to a neighbour does, while SPL charges every metre. With a
cost ``c`` an agent that does not stop takes the move maximising ``log p(move) - c * metres / 10``, the metres
walked to the move's node over the agent's explored edges; whether it stops stays its own argmax (STOP walks no
metres, and charging the moves against it would make the rule a stopping rule). Only what the agent has explored
is read, no target. Training is unchanged: the rule acts in greedy rollouts (evaluation and prediction).
"""

from __future__ import annotations

import numpy as np
import torch

from soonav.env import SoonEnv


def action_metres(env: SoonEnv, action_nodes: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Metres ``[B, A]`` walked to each action's node over the explored edges (0 for STOP, padding and finished
    agents)."""
    metres = np.zeros(action_nodes.shape)
    for b in np.flatnonzero(active):
        nodes = action_nodes[b]
        real = nodes >= 0
        metres[b, real] = env.explored_metres(b)[nodes[real]]
    return metres


def charged_choice(
    logits: torch.Tensor, action_nodes: np.ndarray, env: SoonEnv, active: np.ndarray, cost: float
) -> np.ndarray:
    """Action indices ``[B]``: STOP where the argmax is STOP (whether to stop is the agent's own); elsewhere the move
    with the highest log-probability less ``cost`` per 10 m walked to it."""
    raw = logits.detach().double()
    greedy = raw.argmax(1).cpu().numpy()
    moving = active & (greedy != 0)
    if not moving.any():
        return greedy
    logp = torch.log_softmax(raw, 1).cpu().numpy()
    metres = action_metres(env, action_nodes, moving)
    allowed = raw.cpu().numpy() > -1e8  # masked actions stay masked, whatever their walk
    allowed[:, 0] = False  # a moving agent picks among its moves
    score = np.where(allowed, logp - cost * np.nan_to_num(metres, posinf=1e9) / 10.0, -np.inf)
    return np.where(moving, score.argmax(1), greedy)
