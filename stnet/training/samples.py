"""Training samples as the paper makes them, cached on disk, and the train/validation split.

One sample per annotated frame, camera and person, made as the paper describes with the reference code's
sampling bugs fixed (a clamp that wrote the wrong axis, crop and label at different origins;
docs/decisions.md, B10–B12):

- the face box (x, y, w, h) px is enlarged by w/i, h/i on each side, for the smallest i in 2…99 whose
  enlarged sides are at most crop − 2 px (always i = 2 for AV16.3 faces: a 2w × 2h box);
- the crop origin (o_u, o_v) is ONE integer pair, uniform over the origins whose crop [o, o + 120)
  contains the enlarged box; pixels outside the image take the frame's mean colour (`stnet.crops.cut`);
- the label is the face-box centre in crop pixels, (x + w/2 − o_u, y + h/2 − o_v), the tracker's centre;
- the template is cut from the person's first annotated frame of that camera (the tracker's
  initialisation, "frame start − 1"; `stnet.crops.template`, edge pixels repeated outside the image), and
  samples start at the next frame;
- the audio input is the vgGCF of the same frame and crop, guided by the true face box, on the GCC of
  the m1 audio frames that end at the frame's timestamp (the tracker's window), search box
  (o_u, o_v, 120, 120).

Samples of one (sequence, camera, person) are a *shard*: a folder of ``.npy`` arrays (memory-mapped
when read) and a ``meta.json``, written atomically under a key that hashes everything they depend on,
so epochs never recompute vgGCF and a changed setting never reuses stale samples.
"""

from __future__ import annotations

import hashlib
import math
import os
import zlib
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from torch.utils.data import Dataset

from avgeom import AcousticSetup, Selection, vggcf
from avgeom.framing import Framing

from ..atomic import atomic_path
from ..crops import ImageBox, crop_centre, cut, template
from ..data import Sequence, default_depths
from ..model import STNetConfig
from ..strict_json import to_json

SHARD_VERSION = 1
_ARRAYS = ("crops", "gcf", "targets", "sizes", "origins", "frames")


@dataclass(frozen=True)
class SampleConfig:
    """How samples are made. m1, rule, penalty: the vgGCF window and selection (the tracker's
    defaults); frame_step: keep every n-th annotated frame; max_shift: if set, the face centre lies at
    most this many px from the crop centre per axis (SiamFC-like pairs; None = anywhere the enlarged box
    fits, the paper); require_speech: drop frames annotated as silent (speaking == 0)."""

    m1: int = 15
    rule: str = "frames"
    penalty: float = 0.0125
    frame_step: int = 1
    max_shift: float | None = None
    require_speech: bool = False

    def __post_init__(self) -> None:
        if not (self.m1 >= 1 and self.frame_step >= 1):
            raise ValueError(f"SampleConfig: m1, frame_step: expected >= 1, got {self.m1}, {self.frame_step}")
        if self.max_shift is not None and not self.max_shift >= 0:
            raise ValueError(f"SampleConfig.max_shift: expected None or >= 0 px, got {self.max_shift}")
        for name in ("penalty", "max_shift"):  # 20 and 20.0 are one setting, so they key one shard
            if getattr(self, name) is not None:
                object.__setattr__(self, name, float(getattr(self, name)))


def enlarged_box(box: ImageBox, limit: float) -> ImageBox | None:
    """The face box grown by (w/i, h/i) on each side for the smallest i in 2…99 with both sides <= limit
    px (reference `getSample`); None if even i = 99 is too large."""
    x, y, w, h = box
    for i in range(2, 100):
        dw, dh = w / i, h / i
        if w + 2 * dw <= limit and h + 2 * dh <= limit:
            return x - dw, y - dh, w + 2 * dw, h + 2 * dh
    return None


def origin_range(box: ImageBox, size: int, max_shift: float | None = None) -> tuple[tuple[int, int], tuple[int, int]]:
    """Integer crop origins, ((u_lo, u_hi), (v_lo, v_hi)) inclusive, whose crop of pixels [o, o + size)
    contains `box` (pixel coordinates o … o + size − 1); with `max_shift`, also those keeping the box
    centre within max_shift px of the crop centre (size − 1)/2. A box of side <= size − 2 always fits."""
    ranges = []
    for start, side in ((box[0], box[2]), (box[1], box[3])):
        lo, hi = math.ceil(start + side - (size - 1)), math.floor(start)
        if max_shift is not None:
            centre = start + side / 2 - crop_centre(size)
            lo, hi = max(lo, math.ceil(centre - max_shift)), min(hi, math.floor(centre + max_shift))
        if lo > hi:
            raise ValueError(f"box: {box} does not fit a {size} px crop (max_shift {max_shift})")
        ranges.append((lo, hi))
    return ranges[0], ranges[1]


def random_crop(image: np.ndarray, box: ImageBox, size: int, rng: np.random.Generator,
                max_shift: float | None = None) -> tuple[np.ndarray, tuple[int, int]] | None:
    """A random (size, size, 3) crop containing the enlarged `box`, and its integer origin (u, v); None
    when the face is too large for the crop."""
    grown = enlarged_box(box, size - 2)
    if grown is None:
        return None
    (u_lo, u_hi), (v_lo, v_hi) = origin_range(grown, size, max_shift)
    origin = int(rng.integers(u_lo, u_hi + 1)), int(rng.integers(v_lo, v_hi + 1))
    return cut(image, origin, size), origin


def valid_boxes(face_box: np.ndarray) -> np.ndarray:
    """(F,) True where the face box (F, 4) is finite with w, h > 0."""
    return np.isfinite(face_box).all(1) & (face_box[:, 2] > 0) & (face_box[:, 3] > 0)


class _GCCWindows:
    """GCC-PHAT (m1, P, width) float64 of the m1 audio frames ending at a time, each frame computed once
    (frames before the recording read as silence, whose GCC is 0)."""

    def __init__(self, sequence: Sequence, m1: int) -> None:
        self.audio, self.m1 = sequence.audio, m1
        self.setup = AcousticSetup.from_rig(sequence.rig)
        self.framing = Framing.from_seconds(self.setup.fs)
        self._cache: dict[int, torch.Tensor] = {}

    def at(self, t: float) -> torch.Tensor:
        newest = self.framing.audio_frame(t, 1.0)  # t seconds = frame t at 1 frame/s
        wanted = range(newest - self.m1 + 1, newest + 1)
        missing = [a for a in wanted if a not in self._cache]
        if missing:
            hop, length = self.framing.hop, self.framing.length
            signal = self.audio.read(missing[0] * hop, missing[-1] * hop + length)
            gcc = self.setup.gcc(self.framing.frames(torch.from_numpy(np.asarray(signal, np.float64))))
            self._cache.update(zip(missing, gcc))
        for a in [a for a in self._cache if a < wanted[0]]:
            del self._cache[a]
        return torch.stack([self._cache[a] for a in wanted])


def make_shard(sequence: Sequence, cam: str, person: str, model: STNetConfig, config: SampleConfig,
               seed: int, depths: Any = None) -> dict[str, np.ndarray]:
    """The samples of one person on one camera, as arrays: crops (N, S, S, 3) uint8, gcf (N, m2, G, G)
    float32, targets (N, 2) and sizes (N, 2) float32 (face centre and (w, h), crop px), origins (N, 2)
    int64, frames (N,) int64, template (T, T, 3) uint8. Deterministic for `seed`."""
    truths = sequence.truth(cam)
    if person not in truths:
        raise ValueError(f"{sequence.name} {cam}: no ground truth for person {person!r}; persons: {sorted(truths)}")
    truth = truths[person]
    keep = valid_boxes(truth.face_box)
    if not keep.any():
        raise ValueError(f"{sequence.name} {cam} {person}: no frame has a face box (x, y, w, h with w, h > 0)")
    first = int(np.argmax(keep))
    size, grid_step = model.crop_size, model.gcf_grid_step()
    tmpl = template(sequence.frame(cam, first), tuple(truth.face_box[first]), model.template_size,
                    model.template_context)
    keep[: first + 1] = False
    if config.require_speech:
        keep &= ~(truth.speaking == 0)
    frames = np.flatnonzero(keep)[:: config.frame_step]
    rng = np.random.default_rng([seed, zlib.crc32(f"{sequence.name}/{cam}/{person}".encode())])
    gccs = _GCCWindows(sequence, config.m1)
    camera = sequence.rig.cameras[cam]
    depths = default_depths(sequence, cam) if depths is None else torch.as_tensor(np.asarray(depths, np.float64))
    selection = Selection(model.gcf_maps, config.rule, config.penalty)
    times = sequence.frame_times(cam)
    rows: dict[str, list[Any]] = {k: [] for k in _ARRAYS}
    for f in frames:
        box = tuple(float(b) for b in truth.face_box[f])
        sample = random_crop(sequence.frame(cam, int(f)), box, size, rng, config.max_shift)
        if sample is None:
            continue
        crop, (ou, ov) = sample
        maps = vggcf(gccs.at(float(times[f])), camera, gccs.setup, depths, box, (ou, ov, size, size), selection,
                     grid_step)
        rows["crops"].append(crop)
        rows["gcf"].append(maps.maps.numpy().astype(np.float32))
        rows["targets"].append((box[0] + box[2] / 2 - ou, box[1] + box[3] / 2 - ov))
        rows["sizes"].append(box[2:])
        rows["origins"].append((ou, ov))
        rows["frames"].append(int(f))
    g, m2 = model.gcf_size, model.gcf_maps
    empty = {"crops": (0, size, size, 3), "gcf": (0, m2, g, g), "targets": (0, 2), "sizes": (0, 2),
             "origins": (0, 2), "frames": (0,)}
    dtypes = {"crops": np.uint8, "gcf": np.float32, "targets": np.float32, "sizes": np.float32,
              "origins": np.int64, "frames": np.int64}
    out = {k: np.asarray(v, dtypes[k]) if v else np.zeros(empty[k], dtypes[k]) for k, v in rows.items()}
    out["template"] = tmpl
    return out


def shard_key(sequence: Sequence, cam: str, person: str, model: STNetConfig, config: SampleConfig, seed: int) -> str:
    """A 16-hex digest of everything a shard depends on (sequence name and frame count, the model's input
    sizes, the sample settings, the seed, the shard format)."""
    inputs = {k: getattr(model, k) for k in ("template_size", "template_context", "crop_size", "gcf_maps", "gcf_size")}
    spec = {"version": SHARD_VERSION, "sequence": sequence.name, "frames": sequence.num_frames(cam), "cam": cam,
            "person": person, "model": inputs, "samples": asdict(config), "seed": seed}
    return hashlib.sha256(to_json(spec, sort_keys=True).encode()).hexdigest()[:16]


def cache_sequences(sequences: Iterable[Sequence], cache: str | os.PathLike[str], model: STNetConfig,
                    config: SampleConfig | None = None, seed: int = 1,
                    progress: bool = False) -> list[Path]:
    """Make (or reuse) the shards of every camera and annotated person of `sequences` under `cache`;
    returns the shard folders in order. Raises ValueError when no sequence has a face box."""
    from tqdm import tqdm

    config = config or SampleConfig()
    shards, seen = [], []
    jobs = [(s, cam, p) for s in sequences for cam in s.cameras for p in sorted(s.truth(cam))]
    for seq, cam, person in tqdm(jobs, desc="samples", unit="shard", disable=not progress):
        seen.append(f"{seq.name}/{cam}/{person}")
        if not valid_boxes(seq.truth(cam)[person].face_box).any():
            continue
        folder = Path(cache) / f"{seq.name}-{cam}-{person}-{shard_key(seq, cam, person, model, config, seed)}"
        if not (folder / "meta.json").is_file():
            _write_shard(folder, make_shard(seq, cam, person, model, config, seed),
                         {"sequence": seq.name, "cam": cam, "person": person, "seed": seed})
        shards.append(folder)
    if not shards:
        raise ValueError(f"data: no face boxes in any sequence, camera and person ({', '.join(seen) or 'none'}); "
                         "training needs ground-truth face boxes (x, y, w, h)")
    return shards


def _write_shard(folder: Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    with atomic_path(folder, folder=True) as tmp:
        for name, a in arrays.items():
            np.save(tmp / f"{name}.npy", a, allow_pickle=False)
        (tmp / "meta.json").write_text(to_json({**meta, "version": SHARD_VERSION, "count": len(arrays["frames"])}))


class SampleSet(Dataset):
    """The samples of some shards. Item i: template (3, T, T) uint8, crop (3, S, S) uint8, gcf
    (m2, G, G) float32, target (2,) and size (2,) float32 crop px, shard and frame (ints)."""

    def __init__(self, shards: Iterable[str | os.PathLike[str]]) -> None:
        self.shards = [Path(s) for s in shards]
        self._arrays = [{k: np.load(s / f"{k}.npy", mmap_mode="r", allow_pickle=False) for k in _ARRAYS}
                        for s in self.shards]
        self._templates = [torch.from_numpy(np.load(s / "template.npy", allow_pickle=False)).permute(2, 0, 1)
                           for s in self.shards]
        counts = [len(a["frames"]) for a in self._arrays]
        self.offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def locate(self, index: int) -> tuple[int, int]:
        """(shard, row) of sample `index`."""
        if not 0 <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} samples")
        shard = int(np.searchsorted(self.offsets, index, side="right")) - 1
        return shard, index - int(self.offsets[shard])

    def __getitem__(self, index: int) -> dict[str, Any]:
        shard, row = self.locate(index)
        a = self._arrays[shard]
        return {
            "template": self._templates[shard],
            "crop": torch.from_numpy(np.array(a["crops"][row])).permute(2, 0, 1),
            "gcf": torch.from_numpy(np.array(a["gcf"][row])),
            "target": torch.from_numpy(np.array(a["targets"][row])),
            "size": torch.from_numpy(np.array(a["sizes"][row])),
            "shard": shard,
            "frame": int(a["frames"][row]),
        }


def split(dataset: SampleSet, mode: Literal["random", "block"] = "random", fraction: float = 0.2,
          seed: int = 1) -> tuple[list[int], list[int]]:
    """(train, validation) sample indices (the paper does not say; docs/decisions.md, D22). random: a
    seeded shuffle of all samples, the last
    `fraction` validate (the reference; adjacent frames leak, so the validation loss is optimistic);
    block: in each shard, the last `fraction` of its frames (contiguous in time) validate."""
    if not 0 < fraction < 1:
        raise ValueError(f"fraction: expected a validation share in (0, 1), got {fraction}")
    n = len(dataset)
    if mode == "random":
        order = np.random.default_rng(seed).permutation(n)
        n_val = max(1, round(fraction * n)) if n > 1 else 0
        return sorted(order[: n - n_val].tolist()), sorted(order[n - n_val:].tolist())
    if mode != "block":
        raise ValueError(f"split: expected 'random' or 'block', got {mode!r}")
    train, val = [], []
    for lo, hi in zip(dataset.offsets[:-1], dataset.offsets[1:]):
        cut_at = int(hi) - (round(fraction * (hi - lo)) if hi - lo > 1 else 0)
        train += range(int(lo), cut_at)
        val += range(cut_at, int(hi))
    return train, val
