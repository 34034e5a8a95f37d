"""A stage's resumable state: the loop's position, the optimiser and scheduler, every RNG.

``last.state.safetensors`` holds the optimiser tensors and RNG states as tensors, and everything else
(epoch, optimiser groups, scheduler, RNG, history, early stopping) as a JSON header: nothing is unpickled.
It is written before ``last.safetensors`` (the model), and both carry the epoch, so an interruption
between the two writes is detected on resume.
"""

from __future__ import annotations

import json
import math
import random
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file
from torch import nn

from ..atomic import atomic_path
from ..model import load_weights, read_checkpoint, save_checkpoint
from ..strict_json import to_json
from .tasks import trained_network

STATE_FORMAT = "stnet-train-state"


@dataclass
class TrainState:
    """Where a stage's loop stands: epochs finished, the best validation loss and its epoch, epochs
    without improvement, one history row per epoch, whether early stopping ended it."""

    epoch: int = 0  # epochs finished
    best: float = math.inf
    best_epoch: int = -1
    bad_epochs: int = 0
    history: list[dict[str, float]] | None = None
    stopped_early: bool = False


def save_state(out: Path, task: nn.Module, optimizer: torch.optim.Optimizer,
               scheduler: torch.optim.lr_scheduler.LRScheduler | None, state: TrainState,
               info: dict[str, Any]) -> None:
    """last.state.safetensors (optimiser tensors, RNG) then last.safetensors (the model); the epoch in
    both lets `load_state` detect a crash between the two writes."""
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
    with atomic_path(out / "last.state.safetensors") as tmp:
        save_file(tensors, tmp, metadata={"state": to_json(header)})
    save_checkpoint(trained_network(task), out / "last.safetensors", metadata=info)


def load_state(out: Path, task: nn.Module, optimizer: torch.optim.Optimizer,
               scheduler: torch.optim.lr_scheduler.LRScheduler | None) -> TrainState:
    path = out / "last.state.safetensors"
    try:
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
    load_weights(trained_network(task), out / "last.safetensors")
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
    return TrainState(header["epoch"], header["best"], header["best_epoch"], header["bad_epochs"], header["history"],
                  header["stopped_early"])
