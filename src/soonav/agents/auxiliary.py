"""AuxRN's four auxiliary tasks (Zhu et al. 2020) on a follower's teacher-forced rollout.

- ``retell``: trajectory retelling, the instruction decoded (teacher forcing) from the trajectory.
- ``progress``: progress estimation, ``1 - d_t / d_0`` regressed from the navigation state.
- ``angle``: angle prediction, the direction of the action taken regressed from the decision state.
- ``match``: trajectory-instruction matching, the trajectory's encoding against its instruction and
  the other instructions of the batch (other items only) as negatives, a softmax over them.

Retelling and matching read a trajectory encoding built from what the agent saw and did only (the
mean of the projected views and the chosen action at every step, through an LSTM of its own),
never the navigation state, which starts as the instruction's summary: matching must look at the
trajectory, it cannot read the instruction back out of the state.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from soonav.agents.base import Rollout, StepOutput
from soonav.agents.speaker import InstructionDecoder

#: The tasks, by the name each loss is logged under.
TASKS = ("retell", "progress", "angle", "match")


def mean_view(out: StepOutput) -> torch.Tensor:
    """A step's mean projected view ``[B, H]``: the replay's (``extra["views_mean"]``, it keeps no views) or the
    step's own views'."""
    held = out.extra.get("views_mean")
    return held if held is not None else out.views.mean(1)


class AuxiliaryTasks(nn.Module):
    """The four heads and the trajectory encoder they share."""

    def __init__(self, vocab_size: int, embed: int, hidden: int, dropout: float):
        super().__init__()
        self.trajectory = nn.LSTM(2 * hidden, hidden, batch_first=True)
        self.decoder = InstructionDecoder(vocab_size, embed, hidden, dropout)
        self.progress = nn.Linear(hidden, 1)
        self.angle = nn.Linear(hidden, 4)
        self.match = nn.Linear(hidden, hidden, bias=False)

    def encode(self, rollout: Rollout) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The trajectory encoding at every step ``[B, T, H]``, its mask ``[B, T]`` and the final one ``[B, H]``."""
        steps = [torch.cat([mean_view(out), out.extra["chosen"]], 1) for out in rollout.outputs]
        x = torch.stack(steps, 1)
        mask = torch.from_numpy(np.stack(rollout.masks, 1)).to(x.device)
        states, _ = self.trajectory(x)
        last = torch.from_numpy(np.maximum(np.stack(rollout.masks).sum(0) - 1, 0)).to(x.device)
        return states, mask, states[torch.arange(len(last), device=x.device), last]

    def forward(
        self, rollout: Rollout, summary: torch.Tensor, tokens: torch.Tensor, item_ids: Sequence[object]
    ) -> dict[str, torch.Tensor]:
        """The four unweighted losses on a rollout of the batch whose instruction summaries are ``summary [B, H]``
        and tokens ``tokens [B, L]``."""
        dev = summary.device
        states, mask, final = self.encode(rollout)
        logp = self.decoder.log_probs(states, mask, final, tokens)
        out = {"retell": -logp.sum() / (tokens != 0).sum().clamp(min=1)}
        out["progress"] = self.progress_loss(rollout, dev)
        out["angle"] = self.angle_loss(rollout, dev)
        if len(final) > 1:
            out["match"] = self.match_loss(final, summary, item_ids)
        return out

    def progress_loss(self, rollout: Rollout, dev: torch.device) -> torch.Tensor:
        """Squared error of ``sigmoid(w . h_t)`` against ``1 - d_t / d_0`` (clipped to [0, 1]) over active steps."""
        d0 = np.maximum(rollout.distances[0], 1e-6)
        preds, targets, masks = [], [], []
        for out, dist, m in zip(rollout.outputs, rollout.distances, rollout.masks, strict=True):
            preds.append(torch.sigmoid(self.progress(out.extra["h"]).squeeze(1)))
            targets.append(np.clip(1.0 - dist / d0, 0.0, 1.0))
            masks.append(m)
        pred = torch.stack(preds)
        target = torch.from_numpy(np.stack(targets).astype(np.float32)).to(dev)
        m = torch.from_numpy(np.stack(masks)).to(dev)
        return ((pred - target) ** 2)[m].mean() if m.any() else pred.sum() * 0.0

    def angle_loss(self, rollout: Rollout, dev: torch.device) -> torch.Tensor:
        """Squared error of the predicted ``(sin h, cos h, sin e, cos e)`` of each move taken (not STOP)."""
        preds, targets = [], []
        for out, m in zip(rollout.outputs, rollout.masks, strict=True):
            choice = np.asarray(out.extra["choice"])
            rows = np.flatnonzero(m & (choice > 0))
            if not rows.size:
                continue
            angle4 = np.asarray(out.extra["angle4"])
            targets.append(angle4[rows, choice[rows] - 1])
            preds.append(torch.tanh(self.angle(out.state[torch.from_numpy(rows).to(dev)])))
        if not preds:
            return rollout.outputs[0].state.sum() * 0.0
        target = torch.from_numpy(np.concatenate(targets).astype(np.float32)).to(dev)
        return ((torch.cat(preds) - target) ** 2).sum(1).mean()

    def match_loss(self, final: torch.Tensor, summary: torch.Tensor, item_ids: Sequence[object]) -> torch.Tensor:
        """Cross-entropy of each trajectory's own instruction among the batch's (other items' only as negatives)."""
        scores = self.match(final) @ summary.t()  # [B, B]
        ids = np.array([str(i) for i in item_ids])
        same = torch.from_numpy((ids[:, None] == ids[None, :]) & ~np.eye(len(ids), dtype=bool)).to(final.device)
        return F.cross_entropy(scores.masked_fill(same, -1e9), torch.arange(len(ids), device=final.device))

    @torch.no_grad()
    def match_accuracy(self, rollout: Rollout, summary: torch.Tensor, item_ids: Sequence[object]) -> float:
        """How often a trajectory scores its own instruction above every other item's in the batch."""
        final = self.encode(rollout)[2]
        scores = self.match(final) @ summary.t()
        ids = np.array([str(i) for i in item_ids])
        other = torch.from_numpy(ids[:, None] != ids[None, :]).to(final.device)
        own = scores.diagonal()[:, None]
        return float(((scores < own) | ~other).all(1).float().mean())
