"""The STNet network (`STNet`), its presets, losses and checkpoints.

See ``docs/model.md`` for the presets, every switch and the decision of the reference document each
implements.
"""

from .audio import GCFNet
from .checkpoint import (
    SHIPPED_WEIGHTS,
    CheckpointError,
    load_checkpoint,
    load_model,
    load_weights,
    read_checkpoint,
    save_checkpoint,
)
from .config import GRID_STEP, PAPER_THRESHOLDS, STNetConfig, Thresholds
from .losses import STNetLoss, gcf_pseudo_label, qam_label, stnet_loss
from .presets import PRESETS, get_preset
from .stnet import Observation, STNet, STNetOutput, TemplateFeatures, VisualObservation

__all__ = [
    "GRID_STEP",
    "PAPER_THRESHOLDS",
    "PRESETS",
    "SHIPPED_WEIGHTS",
    "CheckpointError",
    "GCFNet",
    "Observation",
    "STNet",
    "STNetConfig",
    "STNetLoss",
    "STNetOutput",
    "TemplateFeatures",
    "Thresholds",
    "VisualObservation",
    "gcf_pseudo_label",
    "get_preset",
    "load_checkpoint",
    "load_model",
    "load_weights",
    "qam_label",
    "read_checkpoint",
    "save_checkpoint",
    "stnet_loss",
]
