"""The training stages and their optimisation settings (the paper's §6.2 by default)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Literal

Stage = Literal["visual", "gcfnet", "stnet"]
STAGES: tuple[Stage, ...] = ("visual", "gcfnet", "stnet")
"""The stages in the order they run: visual and GCFNet pre-training, then the whole network."""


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


def with_overrides(settings: StageSettings, **changes: Any) -> StageSettings:
    """`settings` with the non-None `changes` applied (command-line overrides)."""
    return replace(settings, **{k: v for k, v in changes.items() if v is not None})
