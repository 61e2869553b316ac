"""Faster drop-ins for PyTorch CPU kernels the agents run at every step: ``tanh``, dropout masks and small
embedding tables' lookups.

PyTorch's CPU ``tanh`` kernel runs at about 4 ns an element on one core (244-285 us for a replay-sized
``[576, 128]`` tensor, on an AVX-512 and an AVX2-only machine). NumPy's vectorised float32 ``tanh`` runs at
under 1 ns (49 us) where the CPU has AVX-512 (NumPy's SVML kernel), to within 6e-8 of it, but at torch's speed
where it has not (279 us); there ``2 sigmoid(2 x) - 1`` (torch's ``sigmoid`` kernel is fast everywhere) takes
121 us, to within 2e-7. ``tanh`` computes the values by whichever of the two this CPU runs fast
(:data:`KERNEL`) and the gradient as ``torch.tanh``'s (``grad (1 - y^2)``), above sizes where the copy and an
autograd function cost less than they save (:data:`FAST_FROM`);
elsewhere, and on other devices or dtypes, it is ``torch.tanh``.

Dropout masks from ``bernoulli_`` (or ``torch.rand``) cost 8-10 ns an element on one core, from NumPy's
PCG64 generator about 2 ns: :func:`dropout_mask` draws them there, seeded from torch's default generator
(a seeded run draws the same masks again); :class:`Dropout` and :class:`Tanh` are the modules.

An ``nn.Embedding``'s backward on a CPU sorts the indices (``embedding_dense_backward``): for a table of a few
rows looked up at every entry of a large index (the graph transformer's hop buckets ``[R, N, N]`` into 10 rows,
its visited flags into 2) it costs about 5x ``index_select``'s, whose backward adds the rows in one pass
(``index_add``; [64, 61, 61] indices into [10, 4]: 18.6 against 3.5 ms forward and backward). :class:`Embedding`
looks up by ``index_select`` (the same values and weight gradient, to float rounding).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

#: Elements from which :data:`KERNEL` wins over ``torch.tanh``: without autograd, and with it (the function's
#: own overhead), per kernel (measured on one core: the sigmoid form's three kernels cost more at small sizes).
FAST_FROM = {"numpy": 2048, "sigmoid": 8192}
FAST_FROM_WITH_GRAD = {"numpy": 16384, "sigmoid": 40000}


def cpu_features() -> dict[str, bool]:
    """NumPy's table of the CPU features its build dispatches on here (``{}`` where this NumPy has none)."""
    import importlib

    for module in ("numpy._core._multiarray_umath", "numpy.core._multiarray_umath"):  # NumPy 2, NumPy 1
        try:
            return dict(getattr(importlib.import_module(module), "__cpu_features__", {}))
        except ImportError:
            continue
    return {}


def has_avx512(features: dict[str, bool]) -> bool:
    """Whether NumPy dispatches AVX-512 kernels (its fast float32 ``tanh``) given :func:`cpu_features`."""
    return bool(features.get("AVX512_SKX") or features.get("AVX512F"))


#: How :func:`tanh` computes large CPU float32 values: ``"numpy"`` (NumPy's kernel, fast with AVX-512) or
#: ``"sigmoid"`` (``2 sigmoid(2 x) - 1`` with torch's kernels).
KERNEL = "numpy" if has_avx512(cpu_features()) else "sigmoid"


def _numpy_tanh(x: torch.Tensor) -> torch.Tensor:
    if KERNEL == "sigmoid":
        return (x.detach() * 2.0).sigmoid_().mul_(2.0).sub_(1.0)  # one new tensor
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
    if x.numel() < (FAST_FROM_WITH_GRAD if graph else FAST_FROM)[KERNEL]:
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


class Embedding(nn.Embedding):
    """``nn.Embedding`` looked up by ``index_select`` (see the module docstring; the same parameters and state
    dict). Only without ``padding_idx``, ``max_norm`` and sparse gradients, which it does not implement."""

    def __init__(self, num_embeddings: int, embedding_dim: int):
        super().__init__(num_embeddings, embedding_dim)

    def forward(self, index: torch.Tensor) -> torch.Tensor:
        return self.weight.index_select(0, index.reshape(-1)).view(*index.shape, self.embedding_dim)
