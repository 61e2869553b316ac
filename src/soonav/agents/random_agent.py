"""The random baseline: a uniformly random neighbour each step, STOP at random or at the step limit."""

from __future__ import annotations

import numpy as np
import torch

from soonav.agents.base import Agent, StepOutput
from soonav.agents.text import Vocab
from soonav.config import AgentConfig
from soonav.datasets.episode import Episode
from soonav.env import Observation, SoonEnv

#: The random agent points straight ahead at the horizon (normalised heading 0, elevation 0.5).
DIRECTION = (0.0, 0.5)


class RandomAgent(Agent):
    """Uniform over the neighbours; STOP with probability ``agent.random_stop`` per step (torch RNG)."""

    name = "random"

    def __init__(self, config: AgentConfig, vocab: Vocab | None = None, feature_dim: int = 0, angle_dim: int = 0):
        super().__init__(config, vocab or Vocab([]), feature_dim, angle_dim)

    def step(self, obs: Observation) -> StepOutput:
        mask = torch.from_numpy(obs.cand_mask)
        b, k = mask.shape
        logits = torch.zeros(b, k + 1).masked_fill(~torch.cat([torch.ones(b, 1, dtype=torch.bool), mask], 1), -1e9)
        stop = torch.rand(b) < self.config.random_stop
        no_cands = ~mask.any(1)
        choice = (
            torch.multinomial(torch.softmax(logits[:, 1:].masked_fill(no_cands[:, None], 0.0), 1), 1).squeeze(1) + 1
        )
        choice = torch.where(stop | no_cands, torch.zeros_like(choice), choice)
        logits = torch.full((b, k + 1), -1e9).scatter(1, choice[:, None], 0.0)  # the draw as a one-hot policy
        nodes = np.concatenate([np.full((b, 1), -1, dtype=np.int64), obs.cand_node], axis=1)
        return StepOutput(logits, nodes, torch.zeros(b, 1), torch.zeros(b, 36, 1))

    def locate(self, out: StepOutput) -> np.ndarray:
        return np.tile(np.array(DIRECTION), (out.logits.shape[0], 1))

    def rollout_loss(self, env: SoonEnv, episodes: list[Episode]) -> tuple[torch.Tensor, dict[str, float]]:
        """Nothing to learn: one rollout for the logs, a zero loss."""
        rec = self.rollout(env, episodes, "greedy")
        return torch.zeros(()), {"loss": 0.0, "train_success_sample": rec.success}
