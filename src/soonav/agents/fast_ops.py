"""Faster drop-ins for two PyTorch CPU kernels the agents run at every step: ``tanh`` and dropout masks.

PyTorch's CPU ``tanh`` kernel runs at about 4 ns an element here (one core; 244 us for a replay-sized
``[576, 128]`` tensor), NumPy's vectorised float32 ``tanh`` at under 1 ns (49 us), to within 6e-8 of it.
``tanh`` computes the values with NumPy and the gradient as ``torch.tanh``'s (``grad (1 - y^2)``), above
sizes where the copy and an autograd function cost less than they save (measured: 2,048 elements
without gradients, 16,384 with); elsewhere, and on other devices or dtypes, it is ``torch.tanh``.

Dropout masks from ``bernoulli_`` (or ``torch.rand``) cost 8-10 ns an element on one core, from NumPy's
PCG64 generator about 2 ns: :func:`dropout_mask` draws them there, seeded from torch's default generator
(a seeded run draws the same masks again); :class:`Dropout` and :class:`Tanh` are the modules.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

#: Elements from which NumPy's kernel wins: without autograd, and with it (the function's own overhead).
NUMPY_FROM = 2048
NUMPY_FROM_WITH_GRAD = 16384


def _numpy_tanh(x: torch.Tensor) -> torch.Tensor:
    out = torch.empty(x.shape, dtype=x.dtype)
    np.tanh(x.detach().contiguous().numpy(), out=out.numpy())
    return out


class _Tanh(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:  # noqa: ANN001 - autograd's context
        y = _numpy_tanh(x)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:  # noqa: ANN001
        (y,) = ctx.saved_tensors
        return torch.ops.aten.tanh_backward(grad, y)


def tanh(x: torch.Tensor) -> torch.Tensor:
    """``torch.tanh(x)`` (same values to float rounding, same gradient), faster for large CPU float32 tensors."""
    if x.device.type != "cpu" or x.dtype != torch.float32:
        return torch.tanh(x)
    graph = torch.is_grad_enabled() and x.requires_grad
    if x.numel() < (NUMPY_FROM_WITH_GRAD if graph else NUMPY_FROM):
        return torch.tanh(x)
    return _Tanh.apply(x) if graph else _numpy_tanh(x)


#: Elements from which NumPy's generator (plus its seeding, about 18 us) beats ``bernoulli_``.
NUMPY_MASK_FROM = 1024


def dropout_mask(shape: tuple[int, ...] | torch.Size, p: float, device: torch.device | str = "cpu") -> torch.Tensor:
    """An inverted-dropout mask of ``shape`` (float32: kept entries ``1 / (1 - p)``, each with probability
    ``1 - p``; dropped ones 0). On a CPU from a NumPy generator seeded with one draw of torch's default generator
    (a seeded run draws the same masks again); small masks and other devices from ``bernoulli_``."""
    device = torch.device(device)
    if device.type != "cpu" or math.prod(shape) < NUMPY_MASK_FROM:
        return torch.empty(shape, device=device).bernoulli_(1.0 - p).div_(1.0 - p)
    rng = np.random.default_rng(int(torch.randint(0, 2**62, ())))
    keep = rng.random(tuple(shape), dtype=np.float32) >= p
    return torch.from_numpy(np.multiply(keep, np.float32(1.0 / (1.0 - p)), dtype=np.float32))


class Dropout(nn.Dropout):
    """``nn.Dropout`` with :func:`dropout_mask`'s masks (the same parameters, none: state dicts unchanged)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p <= 0:
            return x
        return x * dropout_mask(x.shape, self.p, x.device).to(x.dtype)


class Tanh(nn.Module):
    """``nn.Tanh`` computed by :func:`tanh`."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return tanh(x)
