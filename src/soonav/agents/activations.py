"""``tanh`` as a faster drop-in for ``torch.tanh`` on CPU float32 tensors.

PyTorch's CPU ``tanh`` kernel runs at about 4 ns an element here (one core; 244 us for a replay-sized
``[576, 128]`` tensor), NumPy's vectorised float32 ``tanh`` at under 1 ns (49 us), to within 6e-8 of it.
``tanh`` computes the values with NumPy and the gradient as ``torch.tanh``'s (``grad (1 - y^2)``), above
sizes where the copy and an autograd function cost less than they save (measured: 2,048 elements
without gradients, 16,384 with); elsewhere, and on other devices or dtypes, it is ``torch.tanh``.
"""

from __future__ import annotations

import numpy as np
import torch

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
