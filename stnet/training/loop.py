"""The loop every training stage runs: resumable, deterministic, distributed.

Stages (the paper's pre-training, which the reference code lacks; docs/decisions.md, D5, D21): ``visual``
pre-trains the Siamese branch (`VisualTask`),
``gcfnet`` the audio CNN with its GCFNet head (`GCFNetTask`), ``stnet`` the whole network from both
(`STNetTask`). One stage writes into its own folder::

    last.safetensors        the model after the last finished epoch (`stnet.model` checkpoint)
    last.state.safetensors  optimiser, scheduler, RNG and loop state (`stnet.training.state`)
    best.safetensors        the model of the lowest validation loss (what the next stage starts from)
    log.csv, log.json       one row per epoch: losses, validation error (px), learning rate, seconds
    val_epoch_NNN.png       validation figure: loss curves, predicted vs true face positions
    summary.json            what `train_stage` returns

Distributed: run under ``torchrun``; each process takes its share of every batch (DistributedSampler;
the batch size is per process), gradients are averaged (DDP, gloo on CPU, nccl on CUDA), the
validation sums are all-reduced, and rank 0 alone writes files. Resuming restarts after the last
finished epoch and gives the same weights as an uninterrupted run.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Dataset, DistributedSampler
from tqdm import tqdm

from ..atomic import write_text
from ..model import save_checkpoint
from ..strict_json import to_json
from .processes import Processes
from .reports import validation_figure, write_logs
from .settings import Stage, StageSettings
from .state import TrainState, load_state, save_state
from .tasks import trained_network


def _optimizer(task: nn.Module, s: StageSettings) -> torch.optim.Optimizer:
    params = [p for p in task.parameters() if p.requires_grad]
    if s.optimizer == "adam":
        return torch.optim.Adam(params, lr=s.lr)
    return torch.optim.SGD(params, lr=s.lr, momentum=s.momentum)


def train_stage(stage: Stage, task: nn.Module, train_set: Dataset, val_set: Dataset, out: str | os.PathLike[str],
                settings: StageSettings, *, seed: int = 1, resume: bool = False, progress: bool = True,
                processes: Processes | None = None, metadata: dict[str, Any] | None = None) -> dict[str, Any]:
    """Train `task` for ``settings.epochs`` epochs (fewer with early stopping) on `train_set`, validating
    on `val_set` after each; files in `out` (module docstring). With `resume`, continue from
    ``out/last.*`` when present. Seed with `seed_everything(seed)` before building `task` for a
    reproducible initialisation. Returns the summary written to ``out/summary.json``."""
    pr = processes or Processes()
    out = Path(out)
    if not len(train_set) or not len(val_set):
        raise ValueError(f"{stage}: {len(train_set)} training and {len(val_set)} validation samples; "
                         "both must be non-empty (more annotated frames, or another split)")
    task.to(pr.device)
    model = DistributedDataParallel(task) if pr.world > 1 else task
    optimizer = _optimizer(task, settings)
    scheduler = (torch.optim.lr_scheduler.StepLR(optimizer, settings.step_size, settings.gamma)
                 if settings.step_size else None)
    state = TrainState(history=[])
    if resume and (out / "last.state.safetensors").is_file():
        state = load_state(out, task, optimizer, scheduler)
    elif pr.main:
        out.mkdir(parents=True, exist_ok=True)
    sampler = DistributedSampler(train_set, pr.world, pr.rank, shuffle=True, seed=seed)
    loader = DataLoader(train_set, settings.batch, sampler=sampler, drop_last=settings.drop_last,
                        num_workers=settings.workers)
    if len(loader) == 0:
        raise ValueError(f"{stage}: {len(train_set)} training samples give no full batch of {settings.batch} "
                         f"x {pr.world} processes with drop_last; lower --batch")
    val_loader = DataLoader(val_set, settings.batch, sampler=DistributedSampler(val_set, pr.world, pr.rank,
                                                                                shuffle=False))
    meta = {"stage": stage, "seed": seed, "settings": asdict(settings), **(metadata or {})}
    while state.epoch < settings.epochs and not state.stopped_early:
        epoch, start = state.epoch, time.perf_counter()
        sampler.set_epoch(epoch)
        if hasattr(train_set, "set_epoch"):
            train_set.set_epoch(epoch)
        lr = optimizer.param_groups[0]["lr"]
        train = _run_epoch(model, task, loader, optimizer, pr, f"{stage} {epoch + 1}/{settings.epochs}", progress)
        if scheduler is not None:
            scheduler.step()
        if pr.world > 1:  # BatchNorm statistics drift apart in the last forward of each process: take rank 0's
            for buffer in task.buffers():
                dist.broadcast(buffer, 0)
        val, points = _validate(task, val_loader, pr)
        row = {"epoch": epoch + 1, **{f"train_{k}": v for k, v in train.items()},
               **{f"val_{k}": v for k, v in val.items()}, "lr": lr, "seconds": time.perf_counter() - start}
        state.history.append(row)
        state.epoch += 1
        improved = val["total"] < state.best
        if improved:
            state.best, state.best_epoch, state.bad_epochs = val["total"], epoch + 1, 0
        else:
            state.bad_epochs += 1
        state.stopped_early = settings.patience is not None and state.bad_epochs >= settings.patience
        if pr.main:
            info = {**meta, "epoch": epoch + 1, "val_loss": val["total"]}
            if improved:
                save_checkpoint(trained_network(task), out / "best.safetensors", metadata=info)
            save_state(out, task, optimizer, scheduler, state, info)
            write_logs(out, state.history)
            validation_figure(out / f"val_epoch_{epoch + 1:03d}.png", stage, state.history, points)
    summary = {**meta, "epochs_run": state.epoch, "best_epoch": state.best_epoch, "best_val_loss": state.best,
               "stopped_early": state.stopped_early, "final": state.history[-1] if state.history else None,
               "best": str(out / "best.safetensors"), "processes": pr.world}
    if pr.main:
        write_text(out / "summary.json", to_json(summary, indent=1))
    if pr.world > 1:
        dist.barrier()
    return summary


def _to(batch: dict[str, Any], device: torch.device) -> dict[str, Any]:
    return {k: v.to(device, non_blocking=True) if torch.is_tensor(v) else v for k, v in batch.items()}


def _run_epoch(model: nn.Module, task: nn.Module, loader: DataLoader, optimizer: torch.optim.Optimizer,
               pr: Processes, desc: str, progress: bool) -> dict[str, float]:
    task.train()
    sums: dict[str, torch.Tensor] = {}
    bar = tqdm(loader, desc=desc, unit="batch", disable=not (progress and pr.main), leave=False)
    for batch in bar:
        losses, _ = model(_to(batch, pr.device))
        total = float(losses["total"].detach())  # one device sync per step
        if not math.isfinite(total):
            raise FloatingPointError(f"{desc}: the loss is {total}; lower the learning rate")
        optimizer.zero_grad(set_to_none=True)
        losses["total"].backward()
        optimizer.step()
        for k, v in losses.items():
            sums[k] = sums.get(k, 0) + v.detach()
        bar.set_postfix(loss=f"{total:.4g}")
    means = torch.stack([sums[k] for k in sorted(sums)]) / max(1, len(loader))
    if pr.world > 1:
        dist.all_reduce(means)
        means /= pr.world
    return dict(zip(sorted(sums), means.tolist()))


@torch.no_grad()
def _validate(task: nn.Module, loader: DataLoader, pr: Processes) -> tuple[dict[str, float], np.ndarray]:
    """Validation in eval mode (validation data must not update the BatchNorm statistics, as the
    reference code's did; docs/decisions.md, B2): mean losses, mean position error (px), and
    (N, 4) predicted and true (u, v) of this process's samples."""
    task.eval()
    sums: dict[str, torch.Tensor] = {}
    points = []
    for batch in loader:
        batch = _to(batch, pr.device)
        losses, position = task(batch)
        target = batch["target"].to(position)
        n = torch.tensor(float(len(target)), dtype=torch.float64, device=pr.device)
        parts = {**{k: v.detach().double() * n for k, v in losses.items()}, "count": n,
                 "error_px": torch.linalg.vector_norm(position - target, dim=-1).double().sum()}
        for k, v in parts.items():
            sums[k] = sums.get(k, 0) + v
        points.append(torch.cat([position, target], 1).cpu())
    keys = sorted(sums)
    totals = torch.stack([sums[k] for k in keys])
    if pr.world > 1:
        dist.all_reduce(totals)
    values = dict(zip(keys, totals.tolist()))
    count = values.pop("count")
    return {k: v / count for k, v in values.items()}, torch.cat(points).numpy()
