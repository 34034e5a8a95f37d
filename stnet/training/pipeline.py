"""Stages in order on a set of sequences: samples (cached), the split, then visual → gcfnet → stnet.

``train(["visual", "gcfnet", "stnet"], sequences, get_preset("lite"), "runs/lite")`` writes
``runs/lite/samples/`` (the shards), ``runs/lite/<stage>/`` (`train_stage`'s files) and
``runs/lite/train.json``; the ``stnet`` stage starts from ``visual/best.safetensors`` and
``gcfnet/best.safetensors`` of the same run folder when they exist (or from `init`).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch.distributed as dist
from torch.utils.data import Dataset, Subset

from ..atomic import write_text
from ..data import Sequence
from ..model import STNetConfig
from ..strict_json import to_json
from .augment import AugmentConfig, AugmentedSet
from .got10k import PairSet, read_got10k
from .loop import train_stage
from .processes import init_processes, seed_everything
from .samples import SampleConfig, SampleSet, cache_sequences, split
from .settings import DEFAULTS, STAGES, Stage, with_overrides
from .tasks import build_task


def train(stages: Iterable[Stage], sequences: Iterable[Sequence], config: STNetConfig, out: str | os.PathLike[str],
          *, seed: int = 1, resume: bool = False, split_mode: Literal["random", "block"] = "random",
          val_fraction: float = 0.2, samples: SampleConfig | None = None, cache: str | os.PathLike[str] | None = None,
          got10k: str | os.PathLike[str] | None = None, settings: Mapping[str, Any] | None = None,
          init: Mapping[str, str | os.PathLike[str]] | None = None, progress: bool = True,
          device: str | None = None, augment: AugmentConfig | None = None) -> dict[str, Any]:
    """Run `stages` (any of "visual", "gcfnet", "stnet", in that order) on the samples of `sequences`.

    settings: StageSettings fields to override in every stage (epochs, batch, lr, workers; None values
    ignored). got10k: a GOT-10k root for the visual stage's pairs instead of the sequences' samples.
    init: {"visual" | "gcfnet": checkpoint} for the stnet stage, or {"stnet": checkpoint} to fine-tune a
    whole STNet there (then this run's own visual/gcfnet checkpoints are not used). augment: on-the-fly
    augmentation of the training samples of every stage (`AugmentedSet`; never of the validation samples; None: off).
    Returns the run summary.
    """
    stages = [s for s in STAGES if s in set(stages)]
    samples = samples or SampleConfig()
    pr = init_processes(device)
    out = Path(out)
    cache = out / "samples" if cache is None else Path(cache)
    sequences = list(sequences)
    if not sequences:
        raise ValueError("data: no sequences given")
    init = {k: Path(v) for k, v in (init or {}).items()}
    for branch, path in init.items():  # before the samples are made, which may take hours
        if not path.is_file():
            raise FileNotFoundError(f"init {branch}: {path}: no such checkpoint file")
    if pr.main:
        shards = cache_sequences(sequences, cache, config, samples, seed, progress)
    if pr.world > 1:
        dist.barrier()  # rank 0 made the shards; the others find them in the cache
    if not pr.main:
        shards = cache_sequences(sequences, cache, config, samples, seed)
    data = SampleSet(shards)
    train_idx, val_idx = split(data, split_mode, val_fraction, seed)
    summary: dict[str, Any] = {"samples": len(data), "train": len(train_idx), "validation": len(val_idx),
                               "split": split_mode, "shards": [str(s) for s in shards],
                               "augment": None if augment is None else asdict(augment), "stages": {}}
    for stage in stages:
        stage_settings = with_overrides(DEFAULTS[stage], **dict(settings or {}))
        train_set, val_set = _stage_data(stage, data, train_idx, val_idx, config, got10k, seed)
        if augment is not None:
            train_set = AugmentedSet(train_set, augment, config.template_context, seed)
        if stage == "stnet" and "stnet" not in init:
            for branch in ("visual", "gcfnet"):
                if branch not in init and (out / branch / "best.safetensors").is_file():
                    init[branch] = out / branch / "best.safetensors"
        seed_everything(seed)
        task = build_task(stage, config, stage_settings, init if stage == "stnet" else None)
        summary["stages"][stage] = train_stage(
            stage, task, train_set, val_set, out / stage, stage_settings, seed=seed, resume=resume,
            progress=progress, processes=pr,
            metadata={"preset": config.name, "init": {k: str(v) for k, v in init.items()} if stage == "stnet" else {},
                      "augment": summary["augment"]})
    if pr.main:
        write_text(out / "train.json", to_json(summary, indent=1))
    return summary


def _stage_data(stage: Stage, data: SampleSet, train_idx: list[int], val_idx: list[int], config: STNetConfig,
                got10k: str | os.PathLike[str] | None, seed: int) -> tuple[Dataset, Dataset]:
    if stage != "visual" or got10k is None:
        return Subset(data, train_idx), Subset(data, val_idx)
    root = Path(got10k)
    pairs = {"template_size": config.template_size, "template_context": config.template_context,
             "crop_size": config.crop_size}
    sequences = read_got10k(root, "train")
    if (root / "val").is_dir():
        return PairSet(sequences, **pairs, seed=seed), PairSet(read_got10k(root, "val"), **pairs, seed=seed + 1)
    order = np.random.default_rng(seed).permutation(len(sequences))
    n_val = max(1, len(sequences) // 5)
    if len(sequences) < 2:
        raise ValueError(f"{root}: a GOT-10k root without val/ needs at least 2 train sequences to split")
    return (PairSet([sequences[i] for i in order[n_val:]], **pairs, seed=seed),
            PairSet([sequences[i] for i in order[:n_val]], **pairs, seed=seed + 1))
