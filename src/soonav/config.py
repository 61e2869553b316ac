"""Run configuration: nested dataclasses, dotted ``a.b=value`` overrides, JSON round trip."""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from soonav.env.env import EnvConfig
from soonav.errors import SoonavError

GRANULARITIES = ("name", "name_attr_rel", "region", "full")


class ConfigError(SoonavError, ValueError):
    """A bad configuration key or value."""


@dataclass
class AgentConfig:
    """Model sizes, inputs (granularity, modality switches) and loss weights.

    A loss weight of ``None`` means "the agent's own default" (e.g. RCM turns A2C on,
    GBE turns A2C and GE on, GBE w/o GE sets GE to 0).
    """

    hidden: int = 128
    embed: int = 50
    glove: bool = False
    dropout: float = 0.1
    max_words: int = 80
    granularity: str = "full"  # name | name_attr_rel | region | full
    use_vision: bool = True
    use_language: bool = True
    gcn_layers: int = 2
    object_words: bool = True  # views also carry their match with the words (agents.encoders.WordGrounding)
    stop_scoring: str = "current_node"  # GBE's STOP: scored as the current node, or "constant" (a learned vector)
    ge_teacher: str = "nearest_frontier"  # GE labels: the paper's (nearest_frontier) or shortest_route (route cost)
    feedback: str = "mixed"  # follower IL rollouts: teacher (forcing), sample, or mixed (both each iteration)
    random_stop: float = 0.05  # random agent: stop probability per step
    il_weight: float | None = None
    rl_weight: float | None = None
    ge_weight: float | None = None
    loc_weight: float | None = None
    aux_weight: float | None = None
    stop_weight: float | None = None  # class-balanced "on a target?" loss on the STOP logit (every step)
    gamma: float = 0.9
    entropy: float = 0.01
    value_weight: float = 0.5


@dataclass
class FeatureConfig:
    """Which view features: ``objects`` (from the BBox files), ``tsv``/``hdf5`` files, or ``zero``."""

    kind: str = "objects"
    path: str = ""


@dataclass
class TrainConfig:
    """Optimisation, validation, checkpointing and run-time options."""

    iterations: int = 2000
    batch_size: int = 16
    optimizer: str = "rmsprop"
    lr: float = 1e-4
    weight_decay: float = 0.0
    grad_clip: float = 40.0
    seed: int = 0
    eval_every: int = 500
    eval_splits: tuple[str, ...] = ()  # empty: every split but train
    eval_max_episodes: int = 0  # 0: all episodes of each split
    final_eval_max_episodes: int = 0  # final evaluation: 0 = every episode, else this many spread over the split
    eval_batch_size: int = 64
    best_metric: str = "val_unseen_house/SFPL"
    checkpoint_every: int = 500
    threads: int = 1  # torch intra-op threads (small models run fastest on 1); 0: torch's default
    device: str = "cpu"
    progress: bool = True
    tensorboard: bool = True


@dataclass
class RunConfig:
    """Everything a training run needs; saved as ``config.json`` in the run directory."""

    agent_name: str = "gbe"
    data: str = "fao-synth"
    data_root: str = ""
    out: str = ""
    agent: AgentConfig = field(default_factory=AgentConfig)
    features: FeatureConfig = field(default_factory=FeatureConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    train: TrainConfig = field(default_factory=TrainConfig)


def to_dict(config: Any) -> dict:
    """A config dataclass as plain JSON-ready data."""
    data = dataclasses.asdict(config)
    return _listify(data)


def _listify(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _listify(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [_listify(v) for v in value]
    return value


#: Keys earlier versions wrote that no longer mean anything (ignored when a saved config is read).
RETIRED_KEYS = {"EnvConfig": {"pano"}}
#: Values a saved config without the key was run with (before the key existed).
LEGACY_VALUES = {"EnvConfig": {"reward": "distance"}, "AgentConfig": {"object_words": False}}


def from_dict(cls: type, data: dict) -> Any:
    """Build a config dataclass from :func:`to_dict` output (unknown keys are errors)."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    retired = RETIRED_KEYS.get(cls.__name__, set())
    kwargs = {k: v for k, v in LEGACY_VALUES.get(cls.__name__, {}).items() if k not in data}
    for key, value in data.items():
        if key in retired:
            continue
        if key not in names:
            raise ConfigError(f"unknown config key '{key}' for {cls.__name__}")
        kind = hints[key]
        if dataclasses.is_dataclass(kind):
            kwargs[key] = from_dict(kind, value)
        else:
            kwargs[key] = _coerce(value, kind, key)
    return cls(**kwargs)


def _coerce(value: Any, kind: Any, key: str) -> Any:
    """Convert a parsed value (or override text) to a field's declared type."""
    origin = typing.get_origin(kind)
    args = typing.get_args(kind)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null", "")):
            if type(None) in args:
                return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(value, inner[0], key)
    if origin is tuple:
        if isinstance(value, str):
            value = [v for v in value.split(",") if v.strip()]
        return tuple(_coerce(v, args[0], key) for v in value)
    try:
        if kind is bool:
            if isinstance(value, str):
                low = value.lower()
                if low not in ("1", "0", "true", "false", "yes", "no", "on", "off"):
                    raise ValueError(value)
                return low in ("1", "true", "yes", "on")
            return bool(value)
        if kind is int:
            if isinstance(value, float) and not value.is_integer():
                raise ValueError(value)
            return int(value)
        if kind is float:
            return float(value)
        if kind is str:
            return str(value)
    except (TypeError, ValueError):
        raise ConfigError(f"config '{key}': cannot read {value!r} as {kind.__name__}") from None
    return value


def apply_overrides(config: Any, overrides: Sequence[str]) -> Any:
    """Apply ``section.key=value`` overrides in place (e.g. ``train.iterations=200``) and return the config."""
    for text in overrides:
        if "=" not in text:
            raise ConfigError(f"override '{text}' is not key=value")
        dotted, value = text.split("=", 1)
        target = config
        parts = dotted.strip().split(".")
        for part in parts[:-1]:
            child = getattr(target, part, None)
            if not dataclasses.is_dataclass(child):
                raise ConfigError(f"unknown config section '{part}' in '{dotted}'")
            target = child
        hints = typing.get_type_hints(type(target))
        name = parts[-1]
        if name not in hints or dataclasses.is_dataclass(hints[name]):
            raise ConfigError(f"unknown config key '{dotted}'")
        setattr(target, name, _coerce(value, hints[name], dotted))
    validate(config)
    return config


def validate(config: Any) -> None:
    """Check enumerated values (raise ConfigError naming the key)."""
    if isinstance(config, RunConfig):
        if config.env.reward not in ("sign", "distance"):
            raise ConfigError(f"env.reward must be sign or distance, not '{config.env.reward}'")
        config = config.agent
    if isinstance(config, AgentConfig):
        if config.granularity not in GRANULARITIES:
            raise ConfigError(
                f"agent.granularity must be one of {', '.join(GRANULARITIES)}, not '{config.granularity}'"
            )
        if config.stop_scoring not in ("current_node", "constant"):
            raise ConfigError(f"agent.stop_scoring must be current_node or constant, not '{config.stop_scoring}'")
        if config.ge_teacher not in ("nearest_frontier", "shortest_route"):
            raise ConfigError(f"agent.ge_teacher must be nearest_frontier or shortest_route, not '{config.ge_teacher}'")
        if config.feedback not in ("teacher", "sample", "mixed"):
            raise ConfigError(f"agent.feedback must be teacher, sample or mixed, not '{config.feedback}'")
        if config.hidden < 2 or config.hidden % 2:
            raise ConfigError("agent.hidden must be an even number >= 2")
