"""This process's place in a (possibly distributed) run, and seeding."""

from __future__ import annotations

import os
import random
from dataclasses import dataclass

import numpy as np
import torch
import torch.distributed as dist

CPU = torch.device("cpu")


@dataclass(frozen=True)
class Processes:
    """This process's place in a run: rank, world size, device (one per process)."""

    rank: int = 0
    world: int = 1
    device: torch.device = CPU

    @property
    def main(self) -> bool:
        return self.rank == 0


def init_processes(device: str | None = None) -> Processes:
    """One process, or the process group ``torchrun`` describes (RANK, WORLD_SIZE, LOCAL_RANK): gloo on
    the CPU, nccl on CUDA (one GPU per local rank). `device` None: CUDA when available."""
    use_cuda = torch.cuda.is_available() if device is None else device.startswith("cuda")
    world = int(os.environ.get("WORLD_SIZE", "1"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    dev = torch.device(f"cuda:{local}" if use_cuda else "cpu")
    if use_cuda:
        torch.cuda.set_device(dev)
    if world == 1:
        return Processes(0, 1, dev)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if use_cuda else "gloo")
    return Processes(dist.get_rank(), dist.get_world_size(), dev)


def seed_everything(seed: int) -> None:
    """Seed python, numpy and torch (the reference's set_seed)."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
