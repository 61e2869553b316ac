"""Distributed data parallel under ``torchrun``: process group, model wrapping, sharding, gathering.

Without ``WORLD_SIZE > 1`` in the environment everything here is a no-op on one process.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeVar

import torch
import torch.distributed as dist
from torch import nn

from soonav.config import ConfigError

T = TypeVar("T")


@dataclass(frozen=True)
class DistInfo:
    """This process's rank, the world size and its device."""

    rank: int = 0
    world: int = 1
    device: torch.device = torch.device("cpu")

    @property
    def main(self) -> bool:
        """Rank 0 writes the outputs."""
        return self.rank == 0

    @property
    def active(self) -> bool:
        """Whether a process group is in use."""
        return self.world > 1


def init_distributed(device: str = "cpu") -> DistInfo:
    """Join the process group torchrun describes (gloo on CPU, nccl on CUDA); pick this rank's device."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    dev = torch.device(device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"train.device={device}, but torch sees no CUDA device here (use train.device=cpu)")
    if dev.type == "mps" and not torch.backends.mps.is_available():
        raise ConfigError(f"train.device={device}, but torch has no MPS device here (use train.device=cpu)")
    if world <= 1:
        return DistInfo(0, 1, dev)
    cuda = dev.type == "cuda"
    if not dist.is_initialized():
        dist.init_process_group("nccl" if cuda else "gloo")
    if cuda:
        local = int(os.environ.get("LOCAL_RANK", "0"))
        torch.cuda.set_device(local)
        dev = torch.device("cuda", local)
    return DistInfo(dist.get_rank(), dist.get_world_size(), dev)


def wrap(model: nn.Module, info: DistInfo) -> nn.Module:
    """DistributedDataParallel around a model with parameters (unchanged on one process)."""
    if not info.active or not any(p.requires_grad for p in model.parameters()):
        return model
    ids = [info.device.index] if info.device.type == "cuda" else None
    return nn.parallel.DistributedDataParallel(model, device_ids=ids, find_unused_parameters=True)


def shard(items: Sequence[T], info: DistInfo) -> list[T]:
    """This rank's share (every ``world``-th item from ``rank``)."""
    return list(items[info.rank :: info.world])


def gather(values: list[T], info: DistInfo) -> list[T]:
    """Concatenate every rank's list on every rank (rank order; a no-op on one process)."""
    if not info.active:
        return values
    parts: list = [None] * info.world
    dist.all_gather_object(parts, values)
    return [v for part in parts for v in part]


def any_rank(flag: bool, info: DistInfo) -> bool:
    """Whether ``flag`` is set on any rank (every rank gets the same answer; ``flag`` itself on one process)."""
    if not info.active:
        return flag
    value = torch.tensor([int(flag)], device=info.device)
    dist.all_reduce(value, op=dist.ReduceOp.MAX)
    return bool(value.item())


def barrier(info: DistInfo) -> None:
    """Wait for every rank."""
    if info.active:
        dist.barrier()


def shutdown(info: DistInfo) -> None:
    """Leave the process group."""
    if info.active and dist.is_initialized():
        dist.destroy_process_group()
