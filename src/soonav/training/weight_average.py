"""An exponential moving average of a model's weights (Polyak averaging), ``train.weight_average``.

The trainer steps the model as before and keeps, beside it, the average of its weights over the recent
iterations; validation, the selection of the run's model and every checkpoint's ``model`` are the average, so
that what is evaluated is not one noisy step's weights. The decay warms up as TensorFlow's
``ExponentialMovingAverage`` does (``min(decay, (1 + n) / (10 + n))`` at the n-th update), so that early
evaluations do not average in the untrained start. Integer buffers (counters) are the model's own.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch


class WeightAverage:
    """The moving average of ``module``'s floating-point parameters and buffers, by name."""

    def __init__(self, module: torch.nn.Module, decay: float):
        if not 0.0 < decay < 1.0:
            raise ValueError(f"a weight average's decay must lie in (0, 1), not {decay}")
        self.decay = decay
        self.updates = 0
        self.values = {k: v.detach().clone() for k, v in module.state_dict().items() if v.is_floating_point()}

    def rate(self) -> float:
        """The decay the next update uses (warmed up)."""
        return min(self.decay, (1.0 + self.updates) / (10.0 + self.updates))

    @torch.no_grad()
    def update(self, module: torch.nn.Module) -> None:
        """Move the average towards ``module``'s current weights by ``1 - rate()``."""
        weight = 1.0 - self.rate()
        current = module.state_dict()
        for name, value in self.values.items():
            value.lerp_(current[name].detach(), weight)
        self.updates += 1

    @contextmanager
    def applied(self, module: torch.nn.Module) -> Iterator[None]:
        """``module`` holds the averaged weights inside the block and its own again after it."""
        own = {k: v.detach().clone() for k, v in module.state_dict().items() if k in self.values}
        module.load_state_dict(self.values, strict=False)
        try:
            yield
        finally:
            module.load_state_dict(own, strict=False)

    def load(self, values: dict[str, torch.Tensor], updates: int) -> None:
        """Put back an average (a checkpoint's ``model``) and its update count."""
        missing = set(self.values) - set(values)
        if missing:
            raise KeyError(f"the saved weight average lacks {sorted(missing)[0]}")
        self.values = {k: values[k].detach().clone().to(v.device) for k, v in self.values.items()}
        self.updates = int(updates)
