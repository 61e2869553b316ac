"""Predict an EvalAI submission for any FAO annotation file with a trained run (or the random agent)."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from soonav.agents import Agent, channel_words, make_agent
from soonav.agents.text import Vocab
from soonav.config import FeatureConfig, RunConfig
from soonav.datasets.fao import fao_episodes, read_fao
from soonav.env import SoonEnv
from soonav.errors import DataError
from soonav.evaluation.submission import write_submission
from soonav.evaluation.trajectory import Trajectory
from soonav.features import ViewFeatures, ZeroFeatures, make_features
from soonav.paths import data_root, objects_dir
from soonav.training.data import annotation_graphs
from soonav.training.trainer import load_run, run_agent


def run_features(run_dir: Path | None, config: FeatureConfig, objects: Path) -> ViewFeatures:
    """The view features a run was trained with, over the objects folder of the annotations' houses."""
    if config.kind == "objects":
        from soonav.features.objects import ObjectSemanticFeatures, ObjectVocabularies
        from soonav.scenes.objects import ObjectStore

        vocab_file = run_dir / "features.json" if run_dir is not None else None
        if vocab_file is None or not vocab_file.exists():
            raise DataError("the run has no features.json (object-feature vocabulary)", file=str(run_dir))
        return ObjectSemanticFeatures(ObjectStore(objects), ObjectVocabularies.read(vocab_file))
    return make_features(config.kind, config.path or None)


def objects_folder(annotations: Path, root: str | None) -> Path:
    """A benchmark's own ``BBox/`` beside ``FAO/``, else the real data's REVERIE objects."""
    beside = annotations.resolve().parent.parent / "BBox"
    return beside if beside.is_dir() else objects_dir(data_root(root))


def load_agent(
    name: str, run_dir: str | os.PathLike | None, objects: Path, device: str = "cpu", checkpoint: str = "best"
) -> tuple[Agent, ViewFeatures, RunConfig]:
    """An agent ready to act with its features: a run directory's ``checkpoint`` (``best`` or ``last``),
    or untrained ``random``."""
    if run_dir is None:
        if name != "random":
            raise DataError(f"agent '{name}' needs --checkpoint RUN_DIR (only random runs without one)")
        config = RunConfig(agent_name="random", features=FeatureConfig(kind="zero"))
        return make_agent("random", config.agent, Vocab([]), 1), ZeroFeatures(1), config
    run = Path(run_dir)
    config, vocab, state = load_run(run, checkpoint)
    if config.agent_name != name:
        raise DataError(f"the run trained '{config.agent_name}', not '{name}'", file=str(run / "config.json"))
    if state is None:
        raise DataError("the run has no checkpoint", file=str(run / "checkpoints"))
    features = run_features(run, config.features, objects)
    agent = make_agent(name, config.agent, vocab, features.dim, config.env.angle_dim, channel_words(features))
    agent.load_state_dict(state["model"])
    return agent.to(torch.device(device)), features, config


def predict(
    agent_name: str,
    annotations: str | os.PathLike,
    out: str | os.PathLike,
    checkpoint: str | os.PathLike | None = None,
    connectivity: str | None = None,
    root: str | None = None,
    batch_size: int = 64,
    device: str = "cpu",
) -> list[Trajectory]:
    """Write a submission: one trajectory per start point of every item (instruction group 0)."""
    annotations = Path(annotations)
    items = read_fao(annotations)
    graphs = annotation_graphs(annotations, connectivity, root)
    for it in items:
        graphs.get(it.scan)  # a missing scan fails here, named
    episodes = [ep for ep in fao_episodes(items) if ep.group_index == 0]
    agent, features, config = load_agent(agent_name, checkpoint, objects_folder(annotations, root), device)
    env = SoonEnv(graphs, features, config.env)
    trajectories = run_agent(agent, env, episodes, batch_size, desc="predict")
    write_submission(trajectories, out)
    return trajectories
