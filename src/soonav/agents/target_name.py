"""Which object the instruction asks for: a learned head that names the target among the category channels.

A channel's relevance to an instruction is otherwise its name's best cosine with any of the words
(:class:`~soonav.agents.graph_transformer.NameGrounding`), which cannot tell the target from the
other objects a description mentions ("grab the bottle to the right of the mirror" matches the
mirror as well as the bottle). The head attends over MiniLM's contextual token embeddings (which
know "bottle" is what is grabbed), projects the pooled vector into the name space and scores every
category name by cosine: a distribution over the category channels. Trained by cross-entropy on
the training target's category (a training label, never an input); a category no training
instruction names can still win through its name embedding.

Offline on fao-reverie (10,254 train instructions, 1,749 val_unseen_house; the head alone, 30
passes): the top channel is the target's category for 72% of val_unseen_house instructions (85% of
those whose category is in the training vocabulary) against 47% (55%) for the best word cosine.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from soonav.config import ConfigError
from soonav.datasets.episode import Episode
from soonav.features.objects import normalise_name

#: The block of object-category channels (``ObjectFeatures.channel_words``).
CATEGORY = "category"


class TargetName(nn.Module):
    """``[B, C]`` logits over the category channels from an instruction's token embeddings."""

    def __init__(self, channels: Sequence[tuple[str, str]], names: torch.Tensor, hidden: int = 128):
        super().__init__()
        picked = [i for i, (block, words) in enumerate(channels) if block == CATEGORY and words]
        if not picked:
            raise ConfigError("agent.target_name needs category channels with names (object features)")
        self.register_buffer("channels", torch.tensor(picked, dtype=torch.long), persistent=False)
        self.register_buffer("names", names[picked].clone(), persistent=False)  # [C, DIM], unit rows
        self.index = {channels[i][1]: k for k, i in enumerate(picked)}  # category word -> position
        dim = names.shape[1]
        self.score = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, 1))
        self.proj = nn.Linear(dim, dim)
        nn.init.eye_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)
        self.scale = nn.Parameter(torch.tensor(10.0))

    def forward(self, tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Logits ``[B, C]`` from MiniLM token embeddings ``[B, L, DIM]`` with their mask ``[B, L]``."""
        attention = self.score(tokens).squeeze(2).masked_fill(~mask, -1e9).softmax(1)
        pooled = F.normalize(self.proj((attention[..., None] * tokens).sum(1)), dim=1)
        return self.scale * pooled @ self.names.t()

    def relevance(self, logits: torch.Tensor, relevance: torch.Tensor) -> torch.Tensor:
        """``relevance [B, D]`` with the category channels' entries replaced by the head's probabilities."""
        return relevance.index_copy(1, self.channels, logits.softmax(1).to(relevance.dtype))

    def labels(self, episodes: Sequence[Episode]) -> np.ndarray:
        """Each episode's target category as a position among the channels (-1: none, or not a channel)."""
        out = np.full(len(episodes), -1, dtype=np.int64)
        for b, ep in enumerate(episodes):
            name = next((normalise_name(t.obj_name) for t in ep.targets if t.obj_name), "")
            out[b] = self.index.get(name, -1)
        return out

    def loss(self, logits: torch.Tensor, episodes: Sequence[Episode]) -> tuple[torch.Tensor, float] | None:
        """Cross-entropy of the episodes' target categories (those that are channels) and the top-1 accuracy;
        None when no episode's target is one."""
        labels = torch.from_numpy(self.labels(episodes)).to(logits.device)
        known = labels >= 0
        if not bool(known.any()):
            return None
        ce = F.cross_entropy(logits[known], labels[known])
        return ce, float((logits[known].argmax(1) == labels[known]).float().mean())
