"""GOT-10k-layout tracking corpora for visual pre-training, and template/search pairs cut from them.

Layout: ``<root>/<split>/<sequence>/00000001.jpg …`` with ``groundtruth.txt`` (one ``x,y,w,h`` line per
frame, pixels, top-left corner; used as written) and optionally ``absence.label`` (one 0/1 per frame, 1 =
target absent). A ``list.txt`` in the split folder, if present, names the sequences in order.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from ..crops import template
from ..data import DataFormatError
from .samples import random_crop, valid_boxes


@dataclass(frozen=True)
class TrackSequence:
    """One annotated video: frame files (F,) and boxes (F, 4) x, y, w, h px (NaN or w, h <= 0 = absent)."""

    name: str
    frames: tuple[Path, ...]
    boxes: np.ndarray

    def image(self, i: int) -> np.ndarray:
        """Frame i as RGB uint8 (H, W, 3)."""
        bgr = cv2.imread(str(self.frames[i]), cv2.IMREAD_COLOR)
        if bgr is None:
            raise DataFormatError(self.frames[i], "not a readable image")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def read_got10k(root: str | os.PathLike[str], split: str = "train") -> list[TrackSequence]:
    """The sequences of `<root>/<split>/`; raises FileNotFoundError / DataFormatError naming the file."""
    base = Path(root) / split
    if not base.is_dir():
        raise FileNotFoundError(f"{base}: no such folder (expected the GOT-10k layout <root>/{split}/<seq>/)")
    listing = base / "list.txt"
    names = listing.read_text().split() if listing.is_file() else sorted(p.name for p in base.iterdir() if p.is_dir())
    sequences = [_read_sequence(base / n) for n in names]
    if not sequences:
        raise FileNotFoundError(f"{base}: no sequence folders")
    return sequences


def _read_sequence(folder: Path) -> TrackSequence:
    gt = folder / "groundtruth.txt"
    if not gt.is_file():
        raise FileNotFoundError(f"{gt}: missing (one 'x,y,w,h' line per frame)")
    rows = []
    for n, line in enumerate(gt.read_text().splitlines(), start=1):
        try:
            rows.append([float(v) for v in line.replace(",", " ").split()])
        except ValueError:
            raise DataFormatError(gt, f"expected 'x,y,w,h' numbers, got {line!r}", n) from None
        if len(rows[-1]) != 4:
            raise DataFormatError(gt, f"expected 4 values x,y,w,h, got {line!r}", n)
    frames = tuple(sorted(folder.glob("*.jpg")))
    if len(frames) != len(rows):
        raise DataFormatError(folder, f"{len(frames)} jpg frames but {len(rows)} lines in groundtruth.txt")
    boxes = np.asarray(rows, dtype=np.float64).reshape(-1, 4)
    absence = folder / "absence.label"
    if absence.is_file():
        absent = np.asarray(absence.read_text().split(), dtype=np.int64).astype(bool)
        if absent.shape != (len(rows),):
            raise DataFormatError(absence, f"expected {len(rows)} 0/1 values, got {absent.size}")
        boxes[absent] = np.nan
    return TrackSequence(folder.name, frames, boxes)


class PairSet(Dataset):
    """SiamFC-style pairs: a template from one frame and a search crop from another frame of the same
    sequence at most `max_gap` frames apart. The search frame is rescaled so that the target's larger
    side is a random length in `target_sides` px (AV16.3 faces are 20–50 px; GOT-10k targets are any
    size), then cropped to contain it (`random_crop`, at most `max_shift` px off-centre). Items as
    `SampleSet`'s, without gcf. The draw depends on (seed, epoch,
    index) only: call `set_epoch` for new pairs each epoch."""

    def __init__(self, sequences: list[TrackSequence], template_size: int, template_context: float,
                 crop_size: int = 120, max_gap: int = 100, max_shift: float | None = 16.0,
                 target_sides: tuple[float, float] = (20.0, 50.0), seed: int = 1) -> None:
        self.sequences = [s for s in sequences if valid_boxes(s.boxes).sum() >= 2]
        if not self.sequences:
            raise ValueError("sequences: none has two frames with a target box")
        self.template_size, self.context, self.crop_size = template_size, template_context, crop_size
        self.max_gap, self.max_shift, self.target_sides = max_gap, max_shift, target_sides
        self.seed, self.epoch = seed, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.sequences)

    def __getitem__(self, index: int) -> dict[str, Any]:
        seq = self.sequences[index]
        rng = np.random.default_rng([self.seed, self.epoch, index])
        valid = np.flatnonzero(valid_boxes(seq.boxes))
        a = int(rng.choice(valid))
        near = valid[(np.abs(valid - a) <= self.max_gap) & (valid != a)]
        b = int(rng.choice(near)) if near.size else int(rng.choice(valid[valid != a]))
        tmpl = template(seq.image(a), tuple(seq.boxes[a]), self.template_size, self.context)
        scale = rng.uniform(*self.target_sides) / float(seq.boxes[b, 2:].max())
        image = seq.image(b)
        height, width = image.shape[:2]
        size = (max(1, round(width * scale)), max(1, round(height * scale)))
        image = cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)
        sx, sy = size[0] / width, size[1] / height  # frame pixel p is at (p + 0.5) s - 0.5 after the resize
        x, y, w, h = (float(v) for v in seq.boxes[b])
        box = ((x + 0.5) * sx - 0.5, (y + 0.5) * sy - 0.5, w * sx, h * sy)
        sample = random_crop(image, box, self.crop_size, rng, self.max_shift)
        if sample is None:
            raise ValueError(f"target_sides: {self.target_sides} px targets do not fit a {self.crop_size} px crop")
        crop, (ou, ov) = sample
        return {
            "template": torch.from_numpy(tmpl).permute(2, 0, 1),
            "crop": torch.from_numpy(crop).permute(2, 0, 1),
            "target": torch.tensor([box[0] + box[2] / 2 - ou, box[1] + box[3] / 2 - ov], dtype=torch.float32),
            "size": torch.tensor(box[2:], dtype=torch.float32),
            "shard": index,
            "frame": b,
        }
