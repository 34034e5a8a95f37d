"""On-the-fly augmentation of training samples for tracking (`AugmentConfig`, `AugmentedSet`).

The cached samples (`stnet.training.samples`) hold one crop origin per frame forever; augmentation draws
new variations every epoch, for the training indices only (`stnet.training.pipeline` never wraps the
validation set). Each operation has a probability and a range in `AugmentConfig`; on one sample they run
in this order:

1. template jitter: the template is rescaled about its centre and shifted by a few px (bilinear,
   mean-colour border): the tracker's template comes from an imperfect box;
2. scale jitter of the search crop about the target: crop (bilinear, mean-colour border) and vgGCF maps
   (bilinear in grid coordinates, zero outside) are resampled with the same factor s about the label,
   which stays where it is; the face ``size`` label becomes s·size;
3. translation jitter: the crop content moves by an integer (du, dv) px (mean-colour padding) and the
   label by the same (du, dv); the vgGCF maps move by whole grid cells (k_u, k_v) (zero fill), with
   d = round(k · spacing): the maps' grid has spacing = S / (G − 1) px (`avgeom.box_grid`: G points over
   [0, S], ends included; 120 / 39 = 3.08 px), so maps and pixels agree to within 0.5 px. Scale and shift
   keep the samples' containment rule: the face box enlarged as the samples enlarge it
   (`enlarged_box`, 2w × 2h for AV16.3 faces) stays inside the crop;
4. look-alike distractor: the face region of the (un-jittered) template, resized to about the face
   ``size`` and cut to an ellipse, is pasted where it does not overlap the true face box. The audio maps
   are NOT changed: the audio still says which of the two faces talks, so the network must use it (and
   the context) rather than appearance alone;
5. partial occlusion: a rectangle of noise, a flat colour or another region of the crop (one not
   overlapping the face) over part of the face; its sides are fractions < 1 of the face's, so part of
   the face always stays visible;
6. colour jitter, crop and template independently: saturation, brightness, per-channel gain (colour
   cast), contrast;
7. darkening of the crop: the image times a gain down to 1 % (the robustness benchmark's dark scenes dim
   to 6 % and 1 %) plus the camera's read and shot noise, as the simulator adds it;
8. blur of the crop: Gaussian or linear motion blur at a random angle (the benchmark's camera blur is
   25–40 px).

Images are uint8 RGB; labels are crop px. Every draw depends on (seed, epoch, index) only
(`AugmentedSet.set_epoch`, which the training loop calls), so runs are reproducible, the workers and
processes of a run agree, and ``--resume`` equals an uninterrupted run.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, fields
from typing import Any

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from ..crops import ImageBox, crop_centre, mean_colour
from ..fields import real_field
from ..sim.render import line_kernel, unit_noise
from .samples import enlarged_box

_STREAM = zlib.crc32(b"augment")  # keeps these draws apart from other users of (seed, epoch, index)
_OPERATIONS = 8  # random streams per sample: one per operation of `augment_sample`
_LUMA = np.array([0.299, 0.587, 0.114], np.float32)
# Allowed values of the fields: (low, high) ranges (also checked low <= high), other pairs, and numbers.
_RANGES: dict[str, tuple[float, float]] = {
    "dark_gain": (0.0, 1.0), "blur_sigma": (0.0, 20.0), "motion_length": (1.0, 120.0),
    "occlusion_side": (0.0, 0.95), "distractor_scale": (0.25, 4.0)}
_PAIRS: dict[str, tuple[float, float]] = {"dark_noise": (0.0, 50.0)}
_BOUNDS: dict[str, tuple[float, float, str]] = {
    "shift_max": (0.0, 120.0, "[]"), "shift_keep": (0.0, 120.0, "[]"),
    "scale_max": (1.0, 4.0, "[]"), "template_scale_max": (1.0, 2.0, "[]"),
    "template_shift_max": (0.0, 32.0, "[]"), "brightness": (0.0, 1.0, "[)"), "contrast": (0.0, 1.0, "[)"),
    "saturation": (0.0, 1.0, "[]"), "colour_cast": (0.0, 1.0, "[)"), "motion_share": (0.0, 1.0, "[]")}


@dataclass(frozen=True)
class AugmentConfig:
    """Probabilities (``*_p``, in [0, 1]) and ranges of the augmentations (module docstring); the
    defaults are the ``stnet train --augment`` preset.

    shift_max: largest translation per axis, px (drawn in whole vgGCF grid cells); shift_keep: if set,
    only translations that leave the face centre within this many px of the crop centre per axis (the
    samples' ``max_shift``, so the face stays where the position head reaches); scale_max: the crop's
    scale factor is log-uniform in [1/scale_max, scale_max]; template_scale_max, template_shift_max: the
    same for the template (factor; px per axis, uniform). brightness, contrast, saturation, colour_cast:
    factors uniform in [1 − x, 1 + x] (colour_cast per channel). dark_gain: (low, high) gain,
    log-uniform; dark_noise: (read-noise standard deviation in 8-bit levels, shot-noise variance per
    level) added after darkening. blur_sigma: Gaussian standard deviation (low, high) px; motion_share:
    the share of blurs that are motion blurs, of a length uniform in motion_length px. occlusion_side:
    the occluder's sides as fractions of the face's, uniform per axis (high < 1: part of the face stays
    visible). distractor_scale: the distractor's size relative to the face, uniform.
    """

    template_p: float = 0.5
    template_scale_max: float = 1.1
    template_shift_max: float = 4.0
    scale_p: float = 0.5
    scale_max: float = 1.25
    shift_p: float = 0.5
    shift_max: float = 24.0
    shift_keep: float | None = None
    distractor_p: float = 0.2
    distractor_scale: tuple[float, float] = (0.85, 1.15)
    occlusion_p: float = 0.2
    occlusion_side: tuple[float, float] = (0.3, 0.7)
    colour_p: float = 0.8
    brightness: float = 0.3
    contrast: float = 0.3
    saturation: float = 0.3
    colour_cast: float = 0.1
    dark_p: float = 0.1
    dark_gain: tuple[float, float] = (0.01, 0.3)
    dark_noise: tuple[float, float] = (1.5, 0.06)
    blur_p: float = 0.2
    blur_sigma: tuple[float, float] = (0.5, 2.0)
    motion_share: float = 0.5
    motion_length: tuple[float, float] = (4.0, 40.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            name, value = f.name, getattr(self, f.name)
            where = f"AugmentConfig.{name}"
            if value is None and f.default is None:  # an optional setting left off
                continue
            if name.endswith("_p"):
                real_field(value, where, 0.0, 1.0)
            elif name in _BOUNDS:
                real_field(value, where, *_BOUNDS[name])
            else:
                low, high = _RANGES.get(name) or _PAIRS[name]
                if not (isinstance(value, tuple) and len(value) == 2):
                    raise ValueError(f"{where}: expected a pair (low, high), got {value!r}")
                for v in value:
                    real_field(v, where, low, high)
                if name in _RANGES and value[0] > value[1]:
                    raise ValueError(f"{where}: expected low <= high, got {value!r}")
        if self.dark_gain[0] <= 0:
            raise ValueError(f"AugmentConfig.dark_gain: expected gains > 0 (log-uniform), got {self.dark_gain!r}")


OFF = AugmentConfig(**{f.name: 0.0 for f in fields(AugmentConfig) if f.name.endswith("_p")})
"""Every probability 0: the sample passes through unchanged (the ranges as the preset's)."""


class AugmentedSet(Dataset):
    """`dataset`'s items (`SampleSet` or `PairSet` items: template, crop, optional gcf, target, size)
    augmented by `augment_sample` with a generator seeded by (seed, epoch, index). `template_context`:
    the model configuration's (the template's side over the face's larger side)."""

    def __init__(self, dataset: Dataset, config: AugmentConfig, template_context: float, seed: int = 1) -> None:
        self.dataset, self.config, self.template_context, self.seed = dataset, config, template_context, seed
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Draw the augmentations of `epoch` (and pass it on to a dataset that draws its own)."""
        self.epoch = epoch
        if hasattr(self.dataset, "set_epoch"):
            self.dataset.set_epoch(epoch)

    def __len__(self) -> int:
        return len(self.dataset)  # type: ignore[arg-type]

    def __getitem__(self, index: int) -> dict[str, Any]:
        rng = np.random.default_rng([self.seed, self.epoch, index, _STREAM])
        return augment_sample(self.dataset[index], self.config, self.template_context, rng)


def augment_sample(item: dict[str, Any], config: AugmentConfig, template_context: float,
                   rng: np.random.Generator) -> dict[str, Any]:
    """`item` with its template (3, T, T) and crop (3, S, S) uint8, gcf (m2, G, G) float32 (if any),
    target (2,) and size (2,) float32 crop px augmented (module docstring); other keys unchanged.
    Each operation draws from its own child of `rng`, so changing one probability leaves the others'
    draws as they were."""
    c = config
    streams = iter(rng.spawn(_OPERATIONS))
    crop = np.ascontiguousarray(item["crop"].permute(1, 2, 0).numpy())
    source = np.ascontiguousarray(item["template"].permute(1, 2, 0).numpy())
    gcf = item["gcf"].numpy() if "gcf" in item else None
    target = item["target"].numpy().astype(np.float64)
    size = item["size"].numpy().astype(np.float64)
    tmpl = source
    if (r := next(streams)).random() < c.template_p:
        tmpl = _jitter_template(tmpl, c, r)
    if (r := next(streams)).random() < c.scale_p:
        crop, gcf, size = _scale(crop, gcf, target, size, c.scale_max, r)
    if (r := next(streams)).random() < c.shift_p:
        crop, gcf, target = _shift(crop, gcf, target, size, c.shift_max, c.shift_keep, r)
    face = (target[0] - size[0] / 2, target[1] - size[1] / 2, size[0], size[1])
    if (r := next(streams)).random() < c.distractor_p:
        crop = _distractor(crop, source, face, template_context, c.distractor_scale, r)
    if (r := next(streams)).random() < c.occlusion_p:
        crop = _occlude(crop, face, c.occlusion_side, r)
    r = next(streams)
    if r.random() < c.colour_p:
        crop = _colour(crop, c, r)
    if r.random() < c.colour_p:
        tmpl = _colour(tmpl, c, r)
    if (r := next(streams)).random() < c.dark_p:
        crop = _darken(crop, c, r)
    if (r := next(streams)).random() < c.blur_p:
        crop = _blur(crop, c, r)
    out = {**item, "template": torch.from_numpy(np.ascontiguousarray(tmpl)).permute(2, 0, 1),
           "crop": torch.from_numpy(np.ascontiguousarray(crop)).permute(2, 0, 1),
           "target": torch.from_numpy(target.astype(np.float32)), "size": torch.from_numpy(size.astype(np.float32))}
    if gcf is not None:
        out["gcf"] = torch.from_numpy(np.ascontiguousarray(gcf, dtype=np.float32))
    return out


def grid_spacing(crop_size: int, gcf_size: int) -> float:
    """Px between neighbouring vgGCF grid points on a crop of `crop_size` px with `gcf_size` points per
    axis, ends included (`avgeom.box_grid`)."""
    return crop_size / (gcf_size - 1)


def _mean_colour(image: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in np.round(mean_colour(image)))


def _warp(image: np.ndarray, scale: float, centre: tuple[float, float], offset: tuple[float, float],
          fill: tuple[float, ...]) -> np.ndarray:
    """`image` (H, W, C) or (H, W) rescaled by `scale` about `centre` (x, y) px and moved by `offset`,
    bilinear, `fill` outside."""
    (cx, cy), (ox, oy) = centre, offset
    m = np.array([[scale, 0.0, (1 - scale) * cx + ox], [0.0, scale, (1 - scale) * cy + oy]])
    h, w = image.shape[:2]
    out = cv2.warpAffine(image, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=fill)
    return out.reshape(image.shape)


def _log_uniform(rng: np.random.Generator, largest: float) -> float:
    return math.exp(rng.uniform(-math.log(largest), math.log(largest)))


def _jitter_template(tmpl: np.ndarray, c: AugmentConfig, rng: np.random.Generator) -> np.ndarray:
    scale = _log_uniform(rng, c.template_scale_max)
    offset = rng.uniform(-c.template_shift_max, c.template_shift_max, 2)
    centre = (crop_centre(tmpl.shape[1]), crop_centre(tmpl.shape[0]))
    return _warp(tmpl, scale, centre, (float(offset[0]), float(offset[1])), _mean_colour(tmpl))


def _fits(target: np.ndarray, size: np.ndarray, crop_size: int) -> bool:
    """Whether the enlarged face box of centre `target` and `size` lies in the crop's pixels."""
    grown = enlarged_box((target[0] - size[0] / 2, target[1] - size[1] / 2, size[0], size[1]), crop_size - 2)
    return grown is not None and min(grown[:2]) >= 0 and max(grown[0] + grown[2], grown[1] + grown[3]) <= crop_size - 1


def _scale(crop: np.ndarray, gcf: np.ndarray | None, target: np.ndarray, size: np.ndarray, largest: float,
           rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    scale = _log_uniform(rng, largest)
    for _ in range(4):  # towards 1 until the enlarged face fits
        if _fits(target, size * scale, crop.shape[0]):
            break
        scale = math.sqrt(scale)
    else:
        return crop, gcf, size
    crop = _warp(crop, scale, (target[0], target[1]), (0.0, 0.0), _mean_colour(crop))
    if gcf is not None:
        step = grid_spacing(crop.shape[0], gcf.shape[-1])
        centre = (target[0] / step, target[1] / step)
        gcf = np.stack([_warp(m, scale, centre, (0.0, 0.0), (0.0,)) for m in gcf])
    return crop, gcf, size * scale


def _translate(a: np.ndarray, du: int, dv: int, fill: Any) -> np.ndarray:
    """`a` (H, W, ...) with its content moved by (du, dv) (columns, rows), `fill` where nothing moved in."""
    out = np.empty_like(a)
    out[:] = fill
    h, w = a.shape[:2]
    src = a[max(0, -dv):h - max(0, dv), max(0, -du):w - max(0, du)]
    out[max(0, dv):h + min(0, dv), max(0, du):w + min(0, du)] = src
    return out


def _shift(crop: np.ndarray, gcf: np.ndarray | None, target: np.ndarray, size: np.ndarray, largest: float,
           keep: float | None, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    s = crop.shape[0]
    step = grid_spacing(s, gcf.shape[-1]) if gcf is not None else 1.0
    grown = enlarged_box((target[0] - size[0] / 2, target[1] - size[1] / 2, size[0], size[1]), s - 2)
    if grown is None:
        return crop, gcf, target
    cells = np.arange(-math.floor(largest / step), math.floor(largest / step) + 1)
    moves = []
    for axis, (start, side) in enumerate(((grown[0], grown[2]), (grown[1], grown[3]))):
        d = np.rint(cells * step)
        fits = (d >= -start) & (d <= s - 1 - start - side)  # the enlarged face stays in [0, s - 1]
        if keep is not None:  # and its centre within `keep` px of the crop centre
            fits &= np.abs(target[axis] + d - crop_centre(s)) <= keep
        ok = cells[fits]
        moves.append(int(rng.choice(ok)) if ok.size else 0)
    (ku, kv), (du, dv) = moves, (round(moves[0] * step), round(moves[1] * step))
    crop = _translate(crop, du, dv, np.round(crop.reshape(-1, 3).mean(0)).astype(np.uint8))
    if gcf is not None:
        gcf = _translate(gcf.transpose(1, 2, 0), ku, kv, 0.0).transpose(2, 0, 1)
    return crop, gcf, target + np.array([du, dv], np.float64)


def _overlaps(a: ImageBox, b: ImageBox) -> bool:
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]


def _free_spot(w: int, h: int, crop_size: int, face: ImageBox, rng: np.random.Generator,
               tries: int = 20) -> tuple[int, int] | None:
    """A top-left (x, y) of a w × h box inside the crop and off the `face` box, or None."""
    if w > crop_size or h > crop_size:
        return None
    for _ in range(tries):
        x, y = int(rng.integers(0, crop_size - w + 1)), int(rng.integers(0, crop_size - h + 1))
        if not _overlaps((x, y, w, h), face):
            return x, y
    return None


def _distractor(crop: np.ndarray, tmpl: np.ndarray, face: ImageBox, context: float, scale_range: tuple[float, float],
                rng: np.random.Generator) -> np.ndarray:
    w, h = face[2], face[3]
    t = tmpl.shape[0]
    fw, fh = (max(1, round(t * side / (context * max(w, h)))) for side in (w, h))  # the face in the template
    x0, y0 = (t - fw) // 2, (t - fh) // 2
    scale = rng.uniform(*scale_range)
    dw, dh = max(2, round(w * scale)), max(2, round(h * scale))
    spot = _free_spot(dw, dh, crop.shape[0], face, rng)
    if spot is None:
        return crop
    patch = cv2.resize(tmpl[y0:y0 + fh, x0:x0 + fw], (dw, dh), interpolation=cv2.INTER_AREA)
    mask = cv2.ellipse(np.zeros((dh, dw), np.uint8), (((dw - 1) / 2, (dh - 1) / 2), (dw, dh), 0.0), 1, -1)
    out = crop.copy()
    x, y = spot
    region = out[y:y + dh, x:x + dw]
    region[mask > 0] = patch[mask > 0]
    return out


def _occlude(crop: np.ndarray, face: ImageBox, side_range: tuple[float, float],
             rng: np.random.Generator) -> np.ndarray:
    s = crop.shape[0]
    fx, fy, w, h = face
    ow = max(1, math.floor(rng.uniform(*side_range) * w))
    oh = max(1, math.floor(rng.uniform(*side_range) * h))
    cx, cy = rng.uniform(fx, fx + w), rng.uniform(fy, fy + h)  # the occluder's centre is on the face
    x = int(np.clip(round(cx - ow / 2), 0, s - ow))
    y = int(np.clip(round(cy - oh / 2), 0, s - oh))
    kind = int(rng.integers(3))
    out = crop.copy()
    if kind == 2 and (spot := _free_spot(ow, oh, s, face, rng)) is not None:  # another region of the crop
        out[y:y + oh, x:x + ow] = crop[spot[1]:spot[1] + oh, spot[0]:spot[0] + ow]
    elif kind == 0:
        out[y:y + oh, x:x + ow] = rng.integers(0, 256, (oh, ow, 3), dtype=np.uint8)
    else:
        out[y:y + oh, x:x + ow] = rng.integers(0, 256, 3, dtype=np.uint8)
    return out


def _colour(image: np.ndarray, c: AugmentConfig, rng: np.random.Generator) -> np.ndarray:
    x = image.astype(np.float32)
    gray = (x @ _LUMA)[..., None]
    x = gray + rng.uniform(1 - c.saturation, 1 + c.saturation) * (x - gray)
    x *= rng.uniform(1 - c.brightness, 1 + c.brightness) * rng.uniform(1 - c.colour_cast, 1 + c.colour_cast, 3)
    mean = float(x.mean())
    x = mean + rng.uniform(1 - c.contrast, 1 + c.contrast) * (x - mean)
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)


def _darken(image: np.ndarray, c: AugmentConfig, rng: np.random.Generator) -> np.ndarray:
    low, high = c.dark_gain
    x = image.astype(np.float32) * math.exp(rng.uniform(math.log(low), math.log(high)))
    read, shot = c.dark_noise
    x += np.sqrt(read * read + shot * x) * unit_noise(rng, x.shape)
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)


def _blur(image: np.ndarray, c: AugmentConfig, rng: np.random.Generator) -> np.ndarray:
    if rng.random() < c.motion_share:
        length, angle = rng.uniform(*c.motion_length), rng.uniform(0, math.pi)
        kernel = line_kernel(np.array([length * math.cos(angle), length * math.sin(angle)]))
        return cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REPLICATE)
    return cv2.GaussianBlur(image, (0, 0), max(rng.uniform(*c.blur_sigma), 1e-3), borderType=cv2.BORDER_REPLICATE)
