"""The three training stages and the loop they share: resumable, deterministic, distributed.

Stages (reference §6.2, decisions D5, D21): ``visual`` pre-trains the Siamese branch (`VisualTask`),
``gcfnet`` the audio CNN with its GCFNet head (`GCFNetTask`), ``stnet`` the whole network from both
(`STNetTask`). One stage writes into its own folder::

    last.safetensors        the model after the last finished epoch (`stnet.model` checkpoint)
    last.state.safetensors  optimiser tensors + RNG, with a JSON header: epoch, optimiser groups,
                            scheduler, RNG, history, early-stopping state (nothing is unpickled)
    best.safetensors        the model of the lowest validation loss (what the next stage starts from)
    log.csv, log.json       one row per epoch: losses, validation error (px), learning rate, seconds
    val_epoch_NNN.png       validation figure: loss curves, predicted vs true face positions

Distributed: run under ``torchrun``; each process takes its share of every batch (DistributedSampler;
the batch size is per process), gradients are averaged (DDP, gloo on CPU, nccl on CUDA), the
validation sums are all-reduced, and rank 0 alone writes files. Resuming restarts after the last
finished epoch and gives the same weights as an uninterrupted run.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import random
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
import torch.distributed as dist
from safetensors.torch import load_file, save_file
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Dataset, DistributedSampler
from tqdm import tqdm

from ..model import (
    CheckpointError,
    GCFNet,
    STNet,
    STNetConfig,
    load_checkpoint,
    load_weights,
    read_checkpoint,
    save_checkpoint,
)
from .tasks import GCFNetTask, STNetTask, VisualTask

Stage = Literal["visual", "gcfnet", "stnet"]
STAGES: tuple[Stage, ...] = ("visual", "gcfnet", "stnet")
STATE_FORMAT = "stnet-train-state"
CPU = torch.device("cpu")


@dataclass(frozen=True)
class StageSettings:
    """Optimisation of one stage. optimizer "adam" or "sgd" (with momentum), lr; step_size, gamma:
    StepLR every step_size epochs (None: constant); patience: early stopping after that many epochs
    without a better validation loss (None: off); batch: samples per process and step; drop_last:
    drop a last incomplete batch; r_pos: visual positives' radius, score cells; workers: DataLoader
    processes."""

    epochs: int
    batch: int
    optimizer: Literal["adam", "sgd"]
    lr: float
    momentum: float = 0.9
    step_size: int | None = None
    gamma: float = 0.1
    patience: int | None = None
    drop_last: bool = False
    r_pos: float = 2.0
    workers: int = 0

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch < 1 or not self.lr > 0:
            raise ValueError(f"StageSettings: epochs, batch, lr: expected >= 1, >= 1, > 0, got "
                             f"{self.epochs}, {self.batch}, {self.lr}")
        if self.optimizer not in ("adam", "sgd"):
            raise ValueError(f"StageSettings.optimizer: expected 'adam' or 'sgd', got {self.optimizer!r}")


DEFAULTS: dict[Stage, StageSettings] = {
    "visual": StageSettings(epochs=50, batch=32, optimizer="adam", lr=1e-3),
    "gcfnet": StageSettings(epochs=50, batch=16, optimizer="adam", lr=1e-4, patience=5),
    "stnet": StageSettings(epochs=50, batch=16, optimizer="sgd", lr=1e-4, momentum=0.9, step_size=10, gamma=0.1,
                           drop_last=True),
}
"""The paper's settings (§6.2): visual Adam 1e-3 batch 32; GCFNet Adam 1e-4 batch 16 with early stopping
(patience ours); STNet SGD 1e-4 momentum 0.9 batch 16, StepLR(10, 0.1), 50 epochs, drop_last."""


# --- processes -----------------------------------------------------------------------------------------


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


# --- models of each stage ------------------------------------------------------------------------------


def build_task(stage: Stage, config: STNetConfig, settings: StageSettings, init: dict[str, Path] | None = None
               ) -> VisualTask | GCFNetTask | STNetTask:
    """The stage's task with a freshly initialised network (the reference's Xavier initialisation);
    for ``stnet``, `init` = {"visual": checkpoint, "gcfnet": checkpoint} of the pre-training stages
    (either may be missing: that branch starts from scratch)."""
    if stage == "visual":
        return VisualTask(STNet(config), settings.r_pos)
    if stage == "gcfnet":
        return GCFNetTask(GCFNet(config))
    if stage != "stnet":
        raise ValueError(f"stage: expected one of {STAGES}, got {stage!r}")
    network = STNet(config)
    init = init or {}
    if "visual" in init:
        network.visual.load_state_dict(_pretrained(init["visual"], config, STNet).visual.state_dict())
    if "gcfnet" in init:  # D5: conv1-conv6, fresh FC
        network.audio.backbone.load_state_dict(_pretrained(init["gcfnet"], config, GCFNet).backbone.state_dict())
    return STNetTask(network)


def _pretrained(path: Path, config: STNetConfig, kind: type[STNet] | type[GCFNet]) -> STNet | GCFNet:
    """A pre-training stage's checkpoint for the stnet stage: the same preset and model type, and branch
    settings equal to `config`'s (the heads, which the stnet stage trains afresh, may differ)."""
    model = load_checkpoint(path, preset=config.name)
    if not isinstance(model, kind):
        raise CheckpointError(f"{path}: holds a {type(model).__name__}, expected a {kind.__name__}")
    heads = {"position_head": config.position_head}
    if model.config.replace(**heads) != config:
        raise CheckpointError(f"{path}: its {config.name} configuration differs from the model's beyond the heads")
    return model


def _network(task: nn.Module) -> STNet | GCFNet:
    return task.network  # type: ignore[return-value]


def _optimizer(task: nn.Module, s: StageSettings) -> torch.optim.Optimizer:
    params = [p for p in task.parameters() if p.requires_grad]
    if s.optimizer == "adam":
        return torch.optim.Adam(params, lr=s.lr)
    return torch.optim.SGD(params, lr=s.lr, momentum=s.momentum)


# --- the loop ------------------------------------------------------------------------------------------


@dataclass
class _State:
    epoch: int = 0  # epochs finished
    best: float = math.inf
    best_epoch: int = -1
    bad_epochs: int = 0
    history: list[dict[str, float]] | None = None
    stopped_early: bool = False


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
    state = _State(history=[])
    if resume and (out / "last.state.safetensors").is_file():
        state = _load_state(out, task, optimizer, scheduler)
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
                save_checkpoint(_network(task), out / "best.safetensors", metadata=info)
            _save_state(out, task, optimizer, scheduler, state, info)
            _write_logs(out, state.history)
            validation_figure(out / f"val_epoch_{epoch + 1:03d}.png", stage, state.history, points)
    summary = {**meta, "epochs_run": state.epoch, "best_epoch": state.best_epoch, "best_val_loss": state.best,
               "stopped_early": state.stopped_early, "final": state.history[-1] if state.history else None,
               "best": str(out / "best.safetensors"), "processes": pr.world}
    if pr.main:
        _atomic_text(out / "summary.json", json.dumps(summary, indent=1))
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
    """Validation in eval mode (B2: no BatchNorm update): mean losses, mean position error (px), and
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


# --- files ---------------------------------------------------------------------------------------------


def _atomic_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _write_logs(out: Path, history: list[dict[str, float]]) -> None:
    keys = list(dict.fromkeys(k for row in history for k in row))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, keys)
    writer.writeheader()
    writer.writerows(history)
    _atomic_text(out / "log.csv", buf.getvalue())
    _atomic_text(out / "log.json", json.dumps(history, indent=1))


def _save_state(out: Path, task: nn.Module, optimizer: torch.optim.Optimizer,
                scheduler: torch.optim.lr_scheduler.LRScheduler | None, state: _State, info: dict[str, Any]) -> None:
    """last.state.safetensors (optimiser tensors, RNG) then last.safetensors (the model); the epoch in
    both lets `_load_state` detect a crash between the two writes."""
    sd = optimizer.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, Any] = {}
    for pid, entries in sd["state"].items():
        for k, v in entries.items():
            if torch.is_tensor(v):
                tensors[f"optimizer.{pid}.{k}"] = v.detach().cpu().contiguous()
            else:
                scalars[f"{pid}.{k}"] = v
    tensors["rng.torch"] = torch.get_rng_state()
    if torch.cuda.is_available():
        for i, s in enumerate(torch.cuda.get_rng_state_all()):
            tensors[f"rng.cuda.{i}"] = s
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    tensors["rng.numpy"] = torch.from_numpy(np.asarray(keys, dtype=np.int64))
    version, py_state, py_gauss = random.getstate()
    header = {
        "format": STATE_FORMAT, "epoch": state.epoch, "best": state.best, "best_epoch": state.best_epoch,
        "bad_epochs": state.bad_epochs, "stopped_early": state.stopped_early, "history": state.history,
        "optimizer": {"param_groups": sd["param_groups"], "scalars": scalars},
        "scheduler": scheduler.state_dict() if scheduler is not None else None,
        "numpy": [kind, pos, has_gauss, gauss], "python": [version, list(py_state), py_gauss],
    }
    tmp = out / ".last.state.tmp"
    save_file(tensors, tmp, metadata={"state": json.dumps(header)})
    os.replace(tmp, out / "last.state.safetensors")
    save_checkpoint(_network(task), out / "last.safetensors", metadata=info)


def _load_state(out: Path, task: nn.Module, optimizer: torch.optim.Optimizer,
                scheduler: torch.optim.lr_scheduler.LRScheduler | None) -> _State:
    path = out / "last.state.safetensors"
    try:
        from safetensors import safe_open

        with safe_open(path, framework="pt") as f:
            header = json.loads((f.metadata() or {})["state"])
        tensors = load_file(path)
    except Exception as e:  # any unreadable or foreign file
        raise ValueError(f"{path}: not a readable training state ({e!r}); delete it to start afresh") from None
    if header.get("format") != STATE_FORMAT:
        raise ValueError(f"{path}: not a {STATE_FORMAT} file")
    model_header, _ = read_checkpoint(out / "last.safetensors")
    if model_header["metadata"].get("epoch") != header["epoch"]:
        raise ValueError(f"{out}: last.safetensors (epoch {model_header['metadata'].get('epoch')}) and "
                         f"last.state.safetensors (epoch {header['epoch']}) disagree; the run was interrupted "
                         "while saving: delete both to restart the stage")
    load_weights(_network(task), out / "last.safetensors")
    entries: dict[int, dict[str, Any]] = {}
    for name, t in tensors.items():
        if name.startswith("optimizer."):
            _, pid, k = name.split(".", 2)
            entries.setdefault(int(pid), {})[k] = t
    for key, v in header["optimizer"]["scalars"].items():
        pid, k = key.split(".", 1)
        entries.setdefault(int(pid), {})[k] = v
    try:
        optimizer.load_state_dict({"state": entries, "param_groups": header["optimizer"]["param_groups"]})
    except (ValueError, KeyError) as e:
        raise ValueError(f"{path}: the optimiser state does not fit this stage's optimiser ({e})") from None
    if scheduler is not None and header["scheduler"] is not None:
        scheduler.load_state_dict(header["scheduler"])
    torch.set_rng_state(tensors["rng.torch"])
    cuda = [tensors[k] for k in sorted(k for k in tensors if k.startswith("rng.cuda."))]
    if cuda and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(cuda)
    kind, pos, has_gauss, gauss = header["numpy"]
    np.random.set_state((kind, tensors["rng.numpy"].numpy().astype(np.uint32), pos, has_gauss, gauss))
    version, py_state, py_gauss = header["python"]
    random.setstate((version, tuple(py_state), py_gauss))
    return _State(header["epoch"], header["best"], header["best_epoch"], header["bad_epochs"], header["history"],
                  header["stopped_early"])


def validation_figure(path: Path, stage: str, history: list[dict[str, float]], points: np.ndarray) -> None:
    """PNG: training and validation loss per epoch, and predicted against true u and v (crop px) of the
    validation samples of the last epoch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.2))
    epochs = [r["epoch"] for r in history]
    for key, label in (("train_total", "train"), ("val_total", "validation")):
        left.plot(epochs, [r[key] for r in history], "o-", label=label)
    left.set(xlabel="epoch", ylabel="loss", title=f"{stage}: loss", yscale="log")
    left.legend()
    for (col, name), colour in zip(((0, "u"), (1, "v")), ("tab:blue", "tab:orange")):
        right.scatter(points[:, col + 2], points[:, col], s=6, c=colour, label=name, alpha=0.6)
    lim = (min(0.0, float(points.min())), max(120.0, float(points.max())))
    right.plot(lim, lim, "k--", lw=0.8)
    right.set(xlim=lim, ylim=lim, xlabel="true (crop px)", ylabel="predicted (crop px)", aspect="equal",
              title=f"epoch {epochs[-1]}: mean error {history[-1]['val_error_px']:.1f} px")
    right.legend()
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=80)
    plt.close(fig)
    os.replace(tmp, path)


def with_overrides(settings: StageSettings, **changes: Any) -> StageSettings:
    """`settings` with the non-None `changes` applied (command-line overrides)."""
    return replace(settings, **{k: v for k, v in changes.items() if v is not None})

