"""Agents: random, Speaker-Follower, RCM, AuxRN, GBE w/o GE and GBE, over shared encoders."""

from __future__ import annotations

from soonav.agents.base import Agent
from soonav.agents.gbe import GBE, GBENoGE
from soonav.agents.random_agent import RandomAgent
from soonav.agents.seq2seq import RCM, AuxRN, Follower
from soonav.agents.text import Vocab
from soonav.config import AgentConfig, ConfigError

AGENTS: dict[str, type[Agent]] = {
    "random": RandomAgent,
    "speaker_follower": Follower,
    "rcm": RCM,
    "auxrn": AuxRN,
    "gbe_no_ge": GBENoGE,
    "gbe": GBE,
}


def make_agent(name: str, config: AgentConfig, vocab: Vocab, feature_dim: int, angle_dim: int = 128) -> Agent:
    """Build an agent by registry name (``angle_dim``: the environment's direction channels)."""
    try:
        cls = AGENTS[name]
    except KeyError:
        raise ConfigError(f"unknown agent '{name}' (choose from {', '.join(AGENTS)})") from None
    return cls(config, vocab, feature_dim, angle_dim)


__all__ = ["AGENTS", "Agent", "make_agent"]
