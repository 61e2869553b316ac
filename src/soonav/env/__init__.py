"""The batched SOON environment and its teachers."""

from soonav.env.env import STOP, EnvConfig, Observation, SoonEnv

__all__ = ["STOP", "EnvConfig", "Observation", "SoonEnv"]
