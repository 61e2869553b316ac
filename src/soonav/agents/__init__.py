"""Agents: random, the name-only explorer, Speaker-Follower (and its speaker), RCM, AuxRN, GBE w/o GE, GBE, the paper's GBE and the graph transformer."""

from __future__ import annotations

from collections.abc import Sequence

from soonav.agents.base import Agent, LearnedAgent
from soonav.agents.explorer import Explorer
from soonav.agents.gbe import GBE, GBENoGE
from soonav.agents.gbe_paper import GBEPaper
from soonav.agents.graph_transformer import GraphTransformer
from soonav.agents.random_agent import RandomAgent
from soonav.agents.seq2seq import RCM, AuxRN, Follower
from soonav.agents.speaker import Speaker
from soonav.agents.text import Vocab
from soonav.config import AgentConfig, ConfigError

AGENTS: dict[str, type[Agent]] = {
    "random": RandomAgent,
    "explorer": Explorer,
    "speaker_follower": Follower,
    "rcm": RCM,
    "auxrn": AuxRN,
    "gbe_no_ge": GBENoGE,
    "gbe": GBE,
    "gbe_paper": GBEPaper,
    "graph_transformer": GraphTransformer,
    "speaker": Speaker,
}


def make_agent(
    name: str,
    config: AgentConfig,
    vocab: Vocab,
    feature_dim: int,
    angle_dim: int = 128,
    channels: Sequence[tuple[str, str]] | None = None,
) -> Agent:
    """Build an agent by registry name (``angle_dim``: the environment's direction channels;
    ``channels``: what each feature channel stands for, when the features say, see :func:`channel_words`)."""
    try:
        cls = AGENTS[name]
    except KeyError:
        raise ConfigError(f"unknown agent '{name}' (choose from {', '.join(AGENTS)})") from None
    if issubclass(cls, LearnedAgent) or getattr(cls, "reads_channels", False):
        return cls(config, vocab, feature_dim, angle_dim, channels)
    return cls(config, vocab, feature_dim, angle_dim)


def learns(name: str) -> bool:
    """Whether the agent ``name`` has weights to train (the random agent and the explorer have none)."""
    if name not in AGENTS:
        raise ConfigError(f"unknown agent '{name}' (choose from {', '.join(AGENTS)})")
    return AGENTS[name].trains


def channel_words(features: object) -> list[tuple[str, str]] | None:
    """``(block, words)`` per channel of a feature provider that names its channels (object features), else None."""
    names = getattr(features, "channel_words", None)
    return names() if callable(names) else None


__all__ = ["AGENTS", "Agent", "channel_words", "learns", "make_agent"]
