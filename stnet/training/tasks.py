"""What each training stage optimises: one module per stage whose forward maps a batch to its losses.

A task holds only the submodules it trains (so DistributedDataParallel sees no unused parameter) and
keeps the whole network to save in `network`. Batches are dicts of `SampleSet` / `PairSet` items,
positions in crop pixels. Each forward returns (losses, predicted face centre (B, 2) crop px): the
losses dict holds "total" and its parts, batch means.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import Tensor, nn
from torch.nn.functional import binary_cross_entropy_with_logits, mse_loss

from ..model import CheckpointError, GCFNet, STNet, STNetConfig, gcf_pseudo_label, load_checkpoint, stnet_loss
from .settings import STAGES, Stage, StageSettings

Batch = dict[str, Tensor]
TaskOutput = tuple[dict[str, Tensor], Tensor]


class VisualTask(nn.Module):
    """Visual pre-training, SiamFC's logistic loss on the score map F^v (the channel sum of f^v) as
    logits: cells within ``r_pos`` cells of the target are positive, the rest negative, each class
    weighted to half the loss (SiamFC's balanced weights). Cell i of the fused map sits at crop pixel
    a i + b of the middle search scale (`VisualBranch.cell_to_crop`); the prediction is the arg-max
    cell there."""

    def __init__(self, network: STNet, r_pos: float = 2.0) -> None:
        super().__init__()
        self.visual = network.visual
        self.__dict__["network"] = network  # not a submodule: DDP must see only the visual branch
        self.r_pos = r_pos
        a, b = network.visual.cell_to_crop()[len(network.config.search_sizes) // 2].tolist()
        self.register_buffer("cells", a * torch.arange(network.feature_size, dtype=torch.float32) + b,
                             persistent=False)
        self.pitch = a

    def forward(self, batch: Batch) -> TaskOutput:
        score = self.visual(self.visual.embed(batch["template"]), batch["crop"]).fused.sum(1)  # (B, n, n)
        target = batch["target"].to(score)
        du = (self.cells[None, :] - target[:, :1]) / self.pitch  # (B, n) cells
        dv = (self.cells[None, :] - target[:, 1:]) / self.pitch
        positive = (dv[:, :, None] ** 2 + du[:, None, :] ** 2 <= self.r_pos**2).to(score)
        n_pos = positive.sum((1, 2), keepdim=True)
        n_neg = positive[0].numel() - n_pos
        weight = torch.where(positive > 0, 0.5 / n_pos.clamp(min=1), 0.5 / n_neg.clamp(min=1))
        loss = binary_cross_entropy_with_logits(score, positive, weight, reduction="sum") / score.shape[0]
        return {"total": loss}, _argmax_position(score, self.cells)


class GCFNetTask(nn.Module):
    """GCFNet pre-training: MSE between the activation map f^z and the binarised Gaussian pseudo-label
    (iota, lam) on the face, at the cells' crop positions (`AudioBackbone.cell_centers`)."""

    def __init__(self, network: GCFNet, iota: float = 2.5, lam: float = 0.5) -> None:
        super().__init__()
        self.network = network
        self.iota, self.lam = iota, lam
        self.register_buffer("cells", network.backbone.cell_centers().float(), persistent=False)

    def forward(self, batch: Batch) -> TaskOutput:
        activation = self.network(batch["gcf"])
        label = gcf_pseudo_label(batch["target"].to(activation), batch["size"].to(activation), self.cells,
                                 iota=self.iota, lam=self.lam)
        return {"total": mse_loss(activation, label)}, _argmax_position(activation, self.cells)


class STNetTask(nn.Module):
    """Full STNet training: MSE on the position + MSE on the QAM label 2/(exp(0.05 e) + 1)."""

    def __init__(self, network: STNet) -> None:
        super().__init__()
        self.network = network

    def forward(self, batch: Batch) -> TaskOutput:
        out = self.network(batch["template"], batch["crop"], batch["gcf"])
        loss = stnet_loss(out.position, out.quality, batch["target"].to(out.position))
        return {"total": loss.total, "position": loss.position, "quality": loss.quality}, out.position.detach()


def _argmax_position(maps: Tensor, cells: Tensor) -> Tensor:
    """(B, 2) crop (u, v) of the maximum of maps (B, n, n) [row = v, col = u]."""
    n = maps.shape[-1]
    index = maps.detach().flatten(1).argmax(1)
    return torch.stack([cells[index % n], cells[index // n]], -1)


def build_task(stage: Stage, config: STNetConfig, settings: StageSettings, init: dict[str, Path] | None = None
               ) -> VisualTask | GCFNetTask | STNetTask:
    """The stage's task with a freshly initialised network (the reference's Xavier initialisation);
    for ``stnet``, `init` = {"visual": checkpoint, "gcfnet": checkpoint} of the pre-training stages
    (either may be missing: that branch starts from scratch), or {"stnet": checkpoint}, a whole STNet to
    fine-tune (every weight, heads included)."""
    if stage == "visual":
        return VisualTask(STNet(config), settings.r_pos)
    if stage == "gcfnet":
        return GCFNetTask(GCFNet(config))
    if stage != "stnet":
        raise ValueError(f"stage: expected one of {STAGES}, got {stage!r}")
    network = STNet(config)
    init = init or {}
    if "stnet" in init:
        if len(init) > 1:
            raise ValueError(f"init: a whole STNet ({init['stnet']}) or the pre-trained branches, not both: "
                             f"got {sorted(init)}")
        network.load_state_dict(_pretrained(init["stnet"], config, STNet, same_heads=True).state_dict())
    if "visual" in init:
        network.visual.load_state_dict(_pretrained(init["visual"], config, STNet).visual.state_dict())
    if "gcfnet" in init:  # conv1-conv6 only: the head is task-specific (docs/decisions.md, D5)
        network.audio.backbone.load_state_dict(_pretrained(init["gcfnet"], config, GCFNet).backbone.state_dict())
    return STNetTask(network)


def _pretrained(path: Path, config: STNetConfig, kind: type[STNet] | type[GCFNet],
                same_heads: bool = False) -> STNet | GCFNet:
    """A checkpoint for the stnet stage: the same preset and model type, and settings equal to `config`'s
    except the tracker's visual threshold theta_v (calibrated per weights) and, unless `same_heads`, the
    heads (which the stnet stage trains afresh from a pre-training stage)."""
    model = load_checkpoint(path, preset=config.name)
    if not isinstance(model, kind):
        raise CheckpointError(f"{path}: holds a {type(model).__name__}, expected a {kind.__name__}")
    free = {"theta_v": config.theta_v, **({} if same_heads else {"position_head": config.position_head})}
    if model.config.replace(**free) != config:
        differ = "" if same_heads else " beyond the heads"
        raise CheckpointError(f"{path}: its {config.name} configuration differs from the model's{differ}")
    return model


def trained_network(task: nn.Module) -> STNet | GCFNet:
    """The whole network a task trains (what its checkpoints hold)."""
    return task.network  # type: ignore[return-value]
