"""Loss pieces shared by the agents: masked imitation, discounted returns, A2C."""

from __future__ import annotations

import numpy as np
import torch
from torch.nn import functional as F

IGNORE = -100


def imitation_loss(logits: list[torch.Tensor], targets: list[np.ndarray]) -> tuple[torch.Tensor, int]:
    """Summed cross-entropy of per-step logits ``[B, A_t]`` against teacher actions (``IGNORE`` skipped).

    Returns the sum and the number of supervised steps.
    """
    total, count = None, 0
    for step_logits, target in zip(logits, targets, strict=True):
        valid = target != IGNORE
        if not valid.any():
            continue
        t = torch.from_numpy(target).to(step_logits.device)
        loss = F.cross_entropy(step_logits, t, ignore_index=IGNORE, reduction="sum")
        total = loss if total is None else total + loss
        count += int(valid.sum())
    if total is None:
        ref = logits[0] if logits else torch.zeros(())
        return ref.sum() * 0.0, 0
    return total, count


def discounted_returns(rewards: np.ndarray, masks: np.ndarray, gamma: float, bootstrap: np.ndarray) -> np.ndarray:
    """``R_t = r_t + gamma R_{t+1}`` over ``[T, B]`` rewards; ``masks[t]`` marks steps taken.

    ``bootstrap [B]`` is the value after the last step (0 for episodes that ended by stopping).
    """
    steps, batch = rewards.shape
    out = np.zeros((steps, batch), dtype=np.float64)
    running = np.asarray(bootstrap, dtype=np.float64).copy()
    for t in range(steps - 1, -1, -1):
        running = np.where(masks[t], rewards[t] + gamma * running, running)
        out[t] = running
    return out


def a2c_loss(
    log_probs: list[torch.Tensor],
    entropies: list[torch.Tensor],
    values: list[torch.Tensor],
    rewards: np.ndarray,
    masks: np.ndarray,
    bootstrap: np.ndarray,
    gamma: float,
    value_weight: float = 0.5,
    entropy_weight: float = 0.01,
    policy_masks: np.ndarray | None = None,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Advantage actor-critic over a sampled rollout; normalised by the steps taken. ``policy_masks [T, B]``
    (default ``masks``): the steps with a policy term (the critic and the entropy take every step)."""
    returns = discounted_returns(rewards, masks, gamma, bootstrap)
    device = values[0].device
    policy_masks = masks if policy_masks is None else masks & policy_masks
    policy, critic, entropy = 0.0, 0.0, 0.0
    for t in range(len(values)):
        m = torch.from_numpy(masks[t].astype(np.float32)).to(device)
        pm = torch.from_numpy(policy_masks[t].astype(np.float32)).to(device)
        r = torch.from_numpy(returns[t].astype(np.float32)).to(device)
        advantage = (r - values[t]).detach()
        policy = policy - (log_probs[t] * advantage * pm).sum()
        critic = critic + (((r - values[t]) ** 2) * m).sum()
        entropy = entropy + (entropies[t] * m).sum()
    n = max(float(masks.sum()), 1.0)
    loss = (policy + value_weight * critic - entropy_weight * entropy) / n
    logs = {
        "a2c_policy": float(policy.detach()) / n,
        "a2c_value": float(critic.detach()) / n,
        "entropy": float(entropy.detach()) / n,
    }
    return loss, logs


def move_log_probs(logits: list[torch.Tensor], choices: list[np.ndarray]) -> tuple[list[torch.Tensor], np.ndarray]:
    """Each step's log-probability of the action taken among the moves only (STOP, column 0 of ``logits [B, A]``,
    left out of the softmax) and ``[T, B]`` where a move was taken (``choices``: action indices, 0 STOP; elsewhere
    the value is that of the first move and meaningless)."""
    out = []
    for z, c in zip(logits, choices, strict=True):
        index = torch.from_numpy(np.maximum(np.asarray(c) - 1, 0)).to(z.device)
        out.append(torch.log_softmax(z[:, 1:], 1).gather(1, index[:, None]).squeeze(1))
    return out, np.stack([np.asarray(c) > 0 for c in choices])


def stop_recognition_loss(
    stop_logits: list[torch.Tensor],
    at_target: list[np.ndarray],
    active: list[np.ndarray],
    balanced: bool = True,
    counts: tuple[int, int] | None = None,
) -> torch.Tensor:
    """Binary cross-entropy of the STOP logit against "stands on a target viewpoint".

    Every step of a rollout says whether stopping there would be right, not only the one
    step the teacher says STOP. ``balanced``: the positives (about 1 step in 40) and the
    negatives are averaged apart and weighted equally (0 when a class is absent); else every
    active step weighs the same (the classes' own prior). ``stop_logits [B]`` per step.
    ``counts``: the active positives and negatives to average by (default: these steps'), when these
    steps are part of a batch's (the parts' losses then sum to the batch's).
    """
    z = torch.cat(stop_logits)
    y = torch.from_numpy(np.concatenate(at_target)).to(z.device)
    m = torch.from_numpy(np.concatenate(active)).to(z.device)
    if counts is None:
        counts = (int((y & m).sum()), int((~y & m).sum()))
    losses = F.binary_cross_entropy_with_logits(z, y.to(z.dtype), reduction="none")
    total = z.sum() * 0.0
    if not balanced:
        n = counts[0] + counts[1]
        return total + losses[m].sum() / n if n else total
    for cls, n in zip((y & m, ~y & m), counts, strict=True):
        if n:
            total = total + 0.5 * losses[cls].sum() / n
    return total


def stop_against_moves(logits: torch.Tensor) -> tuple[torch.Tensor, np.ndarray]:
    """The log-odds of STOP against every allowed move, ``z_stop - logsumexp(z_moves)`` ``[B]`` (its sigmoid is the
    softmax's STOP probability), and which rows have a move to weigh it against ``[B]`` (logits ``[B, A]``, STOP
    first, masked actions below -1e8)."""
    moves = logits[:, 1:]
    has_move = (moves.detach() > -1e8).any(1)
    return logits[:, 0] - torch.logsumexp(moves, 1), has_move.cpu().numpy()
