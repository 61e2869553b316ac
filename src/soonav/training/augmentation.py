"""Speaker-Follower's augmented training items, written by a trained speaker run.

:func:`write_augmentation` samples (object, start) pairs in the benchmark's train houses
(:func:`soonav.datasets.augment.sample_pairs`), has the speaker run's last checkpoint describe each
path and writes them atomically as an FAO file the follower trains on (``agent.augment=FILE``).
``soonav data augment`` and the recipes' Speaker-Follower rows both call it.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from soonav.data import Benchmark
from soonav.datasets.augment import augmented_items, pair_episodes, sample_pairs
from soonav.datasets.episode import FaoItem
from soonav.datasets.fao import read_fao, validate_items, write_fao
from soonav.env import SoonEnv
from soonav.errors import DataError
from soonav.training.run import Run


def write_augmentation(
    speaker_dir: str | os.PathLike,
    bench: Benchmark,
    paths: int,
    out: str | os.PathLike,
    seed: int = 0,
    batch_size: int = 64,
    log: Callable[[str], None] = print,
) -> list[FaoItem]:
    """Describe ``paths`` sampled train pairs with the speaker of ``speaker_dir`` and write them to ``out``
    (validated against the benchmark's graphs after writing); logs the speaker's per-word NLL on the
    validation splits first. Returns the items written."""
    from soonav.agents.speaker import likelihood_gap

    if paths < 1:
        raise DataError(f"the number of augmented paths must be >= 1, not {paths}")
    run = Run.open(speaker_dir)
    if run.agent_name != "speaker":
        raise DataError(f"the run trained '{run.agent_name}', not a speaker", file=str(speaker_dir))
    features = run.features(bench)
    speaker = run.agent("last", features)
    speaker.eval()
    env = SoonEnv(bench.graphs, features, run.config.env)
    torch.manual_seed(seed)
    for split in bench.eval_splits:
        if split != "test":
            gap = likelihood_gap(speaker.scorer, env, bench.episodes(split)[: batch_size * 4])
            log(f"speaker on {split}: NLL per word {gap['nll_word']:.3f} (other items' descriptions "
                f"{gap['nll_word_other']:.3f}; true one likelier for {100 * gap['own_preferred']:.0f}%)")  # fmt: skip
    pairs = sample_pairs(bench.items("train"), bench.graphs, paths, np.random.default_rng(seed))
    episodes = pair_episodes(pairs)
    texts: list[str] = []
    with torch.no_grad():
        for start in range(0, len(episodes), batch_size):
            texts += speaker.scorer.describe(env, episodes[start : start + batch_size])
    items = augmented_items(pairs, texts)
    write_fao(items, out)
    validate_items(read_fao(out), bench.graphs, file=str(out))
    log(f"wrote {len(items)} speaker-described items to {out}, e.g. '{texts[0]}'")
    return items


def augmentation_file(speaker_dir: str | os.PathLike, paths: int, seed: int) -> Path:
    """Where a recipe keeps the items a speaker run wrote (inside the run: they are its output)."""
    return Path(speaker_dir) / f"augment-{paths}-seed{seed}.json"
