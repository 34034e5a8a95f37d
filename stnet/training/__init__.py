"""Training STNet: samples as the paper makes them, their augmentation, the three stages, distributed and
resumable runs.

See ``docs/training.md``.
"""

from .augment import AugmentConfig, AugmentedSet, augment_sample
from .got10k import PairSet, TrackSequence, read_got10k
from .loop import train_stage
from .pipeline import train
from .processes import Processes, init_processes, seed_everything
from .samples import (
    SampleConfig,
    SampleSet,
    cache_sequences,
    enlarged_box,
    make_shard,
    origin_range,
    random_crop,
    split,
)
from .settings import DEFAULTS, STAGES, StageSettings
from .tasks import GCFNetTask, STNetTask, VisualTask, build_task

__all__ = [
    "DEFAULTS",
    "STAGES",
    "AugmentConfig",
    "AugmentedSet",
    "GCFNetTask",
    "PairSet",
    "Processes",
    "STNetTask",
    "SampleConfig",
    "SampleSet",
    "StageSettings",
    "TrackSequence",
    "VisualTask",
    "augment_sample",
    "build_task",
    "cache_sequences",
    "enlarged_box",
    "init_processes",
    "make_shard",
    "origin_range",
    "random_crop",
    "read_got10k",
    "seed_everything",
    "split",
    "train",
    "train_stage",
]
