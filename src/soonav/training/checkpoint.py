"""Checkpoints: model + optimizer + step + RNG states, written atomically, safe to load.

Everything stored is a tensor, a number, a string or a container of those, so
``torch.load(path, weights_only=True)`` reads it without running pickled code.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from soonav.errors import DataError
from soonav.io import atomic_path

FORMAT = 1


def rng_state(generator: np.random.Generator) -> dict:
    """Torch (CPU, and CUDA when present) and numpy generator states as safe data."""
    state = {"torch": torch.get_rng_state(), "numpy": json.dumps(generator.bit_generator.state)}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng(state: dict, generator: np.random.Generator) -> None:
    """Put back what :func:`rng_state` saved."""
    torch.set_rng_state(state["torch"].cpu())
    generator.bit_generator.state = json.loads(state["numpy"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def save_checkpoint(
    path: str | os.PathLike,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer | None,
    step: int,
    generator: np.random.Generator,
    extra: dict[str, Any] | None = None,
) -> None:
    """Write a checkpoint atomically (a crash mid-write leaves the previous file intact)."""
    state = {
        "format": FORMAT,
        "step": int(step),
        "model": model.state_dict(),
        "optimizer": optimizer.state_dict() if optimizer is not None else {},
        "rng": rng_state(generator),
        "extra": extra or {},
    }
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


def load_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> dict:
    """Read a checkpoint with ``weights_only=True``; a missing or foreign file raises DataError."""
    path = Path(path)
    if not path.exists():
        raise DataError("checkpoint not found", file=str(path))
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # torch raises several types for corrupt or unsafe files
        raise DataError(f"not a readable soonav checkpoint ({exc.__class__.__name__}: {exc})", file=str(path)) from None
    if not isinstance(state, dict) or state.get("format") != FORMAT or "model" not in state:
        raise DataError("not a soonav checkpoint", file=str(path))
    return state
