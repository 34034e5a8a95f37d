"""Training augmentation: labels and vgGCF maps follow the image, distractors and occluders stay where
they must, determinism per (seed, epoch, index), validation untouched, resume, bad settings."""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from torch.utils.data import Dataset, Subset

from stnet.model import read_checkpoint
from stnet.training import (
    DEFAULTS,
    AugmentConfig,
    AugmentedSet,
    SampleSet,
    augment_sample,
    build_task,
    cache_sequences,
    seed_everything,
    split,
    train,
    train_stage,
)
from stnet.training import pipeline as pipeline_module
from stnet.training.augment import OFF, grid_spacing
from tests._scenes import MovingFaceSequence
from tests.test_training import FAST, TINY

S, G = 120, 40
STEP = grid_spacing(S, G)
W, H = 30, 36
FACE_RGB = (250, 250, 250)
SEEDS = range(40)


def synthetic(x0: int = 45, y0: int = 40, gcf: np.ndarray | None = None, template_rgb: tuple = (10, 200, 30),
              seed: int = 0) -> dict:
    """A sample: a bright W x H face at pixels [x0, x0 + W) x [y0, y0 + H) on dark texture, label = the
    box centre (x0 + W/2, y0 + H/2) as the samples make it, a flat-coloured template."""
    rng = np.random.default_rng(seed)
    crop = rng.integers(20, 100, (S, S, 3), dtype=np.uint8)
    crop[y0:y0 + H, x0:x0 + W] = FACE_RGB
    gcf = rng.random((3, G, G), dtype=np.float32) if gcf is None else gcf
    tmpl = np.empty((TINY.template_size, TINY.template_size, 3), np.uint8)
    tmpl[:] = template_rgb
    return {"template": torch.from_numpy(tmpl).permute(2, 0, 1), "crop": torch.from_numpy(crop).permute(2, 0, 1),
            "gcf": torch.from_numpy(gcf), "target": torch.tensor([x0 + W / 2, y0 + H / 2]),
            "size": torch.tensor([float(W), float(H)]), "shard": 0, "frame": 7}


def run(item: dict, seed: int, **probabilities: float) -> dict:
    return augment_sample(item, replace(OFF, **probabilities), TINY.template_context, np.random.default_rng(seed))


def face_mask(crop: torch.Tensor, threshold: int | None = None) -> np.ndarray:
    c = crop.permute(1, 2, 0).numpy()
    if threshold is None:
        return (c == FACE_RGB).all(-1)
    return (c.astype(int).min(-1) > threshold)


def test_translation_moves_the_label_with_the_face() -> None:
    item = synthetic()
    before = np.argwhere(face_mask(item["crop"])).mean(0)[::-1] - item["target"].numpy()  # (u, v) centroid - label
    moved = 0
    for seed in SEEDS:
        out = run(item, seed, shift_p=1.0)
        mask = face_mask(out["crop"])
        assert mask.sum() == W * H  # the whole face is still in the crop
        after = np.argwhere(mask).mean(0)[::-1] - out["target"].numpy()
        np.testing.assert_allclose(after, before, atol=1e-6)
        u, v = np.rint(out["target"].numpy()).astype(int)
        assert mask[v, u]
        d = (out["target"] - item["target"]).numpy()
        assert (np.abs(d) <= 24 + 0.5).all() and torch.equal(out["size"], item["size"])
        moved += bool(np.any(d != 0))
    assert moved >= 30


def test_translation_can_keep_the_face_near_the_crop_centre() -> None:
    item = synthetic(x0=40, y0=35)  # face centre (55, 53), within 7 px of the crop centre 59.5
    centre = (S - 1) / 2
    kept = [run(item, seed, shift_p=1.0, shift_keep=10.0)["target"].numpy() for seed in SEEDS]
    free = [run(item, seed, shift_p=1.0)["target"].numpy() for seed in SEEDS]
    assert max(np.abs(t - centre).max() for t in kept) <= 10.0
    assert max(np.abs(t - centre).max() for t in free) > 10.0
    assert sum(bool(np.any(t != item["target"].numpy())) for t in kept) >= 30  # it still moves the face


def test_translation_moves_the_gcf_by_whole_cells() -> None:
    item = synthetic()
    old = item["gcf"].numpy()
    for seed in SEEDS:
        out = run(item, seed, shift_p=1.0)
        d = (out["target"] - item["target"]).numpy()
        ku, kv = np.rint(d / STEP).astype(int)
        assert np.abs(np.array([ku, kv]) * STEP - d).max() <= 0.5  # maps and pixels agree to half a pixel
        expected = np.zeros_like(old)  # plain loops: cell (r, c) shows cell (r - kv, c - ku), zero outside
        for r in range(G):
            for c in range(G):
                if 0 <= r - kv < G and 0 <= c - ku < G:
                    expected[:, r, c] = old[:, r - kv, c - ku]
        np.testing.assert_array_equal(out["gcf"].numpy(), expected)


def test_scale_about_the_target_scales_face_and_size() -> None:
    u, v = np.meshgrid(np.arange(G) * STEP, np.arange(G) * STEP)
    plane = np.stack([0.01 * u + 0.02 * v + k for k in range(3)]).astype(np.float32)  # linear in crop px
    item = synthetic(gcf=plane)
    target = item["target"].numpy()
    scales = []
    for seed in SEEDS:
        out = run(item, seed, scale_p=1.0)
        assert torch.equal(out["target"], item["target"])
        s = float(out["size"][0] / W)
        np.testing.assert_allclose(out["size"].numpy(), [s * W, s * H], rtol=1e-6)
        assert 1 / 1.25 - 1e-6 <= s <= 1.25 + 1e-6
        scales.append(s)
        mask = face_mask(out["crop"], threshold=160)
        tu, tv = np.rint(target).astype(int)
        assert mask[tv, tu]
        cols, rows = np.flatnonzero(mask.any(0)), np.flatnonzero(mask.any(1))
        assert abs(len(cols) - s * W) <= 1.5 and abs(len(rows) - s * H) <= 1.5
        # the maps are the same function of the image content: f(t + (q - t) / s) at grid points q
        src_u, src_v = target[0] + (u - target[0]) / s, target[1] + (v - target[1]) / s
        inside = (src_u >= 0) & (src_u <= (G - 1) * STEP) & (src_v >= 0) & (src_v <= (G - 1) * STEP)
        expected = np.stack([0.01 * src_u + 0.02 * src_v + k for k in range(3)])
        np.testing.assert_allclose(out["gcf"].numpy()[:, inside], expected[:, inside], atol=2e-3)
    assert min(scales) < 0.95 and max(scales) > 1.05


def test_distractor_lands_off_the_face_and_leaves_the_audio() -> None:
    green = (10, 200, 30)
    item = synthetic(template_rgb=green)
    for seed in SEEDS:
        out = run(item, seed, distractor_p=1.0)
        c = out["crop"].permute(1, 2, 0).numpy()
        pasted = (c == green).all(-1)
        assert pasted.sum() > 0.5 * 0.85**2 * W * H  # an ellipse of about the face's size
        assert not pasted[40:40 + H, 45:45 + W].any()
        assert face_mask(out["crop"]).sum() == W * H
        assert torch.equal(out["gcf"], item["gcf"]) and torch.equal(out["target"], item["target"])


def test_occlusion_covers_part_of_the_face_only() -> None:
    item = synthetic()
    for seed in SEEDS:
        out = run(item, seed, occlusion_p=1.0)
        visible = face_mask(out["crop"])[40:40 + H, 45:45 + W].mean()
        assert 1 - 0.7**2 - 1e-9 <= visible < 1
        changed = (out["crop"] != item["crop"]).any(0).numpy()
        rows, cols = np.flatnonzero(changed.any(1)), np.flatnonzero(changed.any(0))
        assert np.ptp(cols) + 1 <= 0.7 * W and np.ptp(rows) + 1 <= 0.7 * H  # one rectangle, smaller than the face


def test_photometric_changes_keep_geometry_and_darken() -> None:
    item = synthetic()
    mean = item["crop"].double().mean()
    for seed in range(10):
        dark = run(item, seed, dark_p=1.0)
        assert dark["crop"].double().mean() <= 0.3 * mean + 3
        for p in ("colour_p", "blur_p"):
            out = run(item, seed, **{p: 1.0})
            assert not torch.equal(out["crop"], item["crop"])
            assert all(torch.equal(out[k], item[k]) for k in ("target", "size", "gcf"))
    blurred = run(item, 0, blur_p=1.0)["crop"].double()
    assert blurred.diff(dim=2).abs().mean() < item["crop"].double().diff(dim=2).abs().mean()


def test_off_is_the_identity_and_pairs_without_gcf_work() -> None:
    item = synthetic()
    out = augment_sample(item, OFF, TINY.template_context, np.random.default_rng(0))
    assert all(torch.equal(out[k], item[k]) for k in ("template", "crop", "gcf", "target", "size"))
    pair = {k: v for k, v in item.items() if k != "gcf"}
    for seed in range(5):
        out = augment_sample(pair, AugmentConfig(), TINY.template_context, np.random.default_rng(seed))
        assert "gcf" not in out and out["crop"].shape == (3, S, S)


@pytest.fixture(scope="module")
def samples(tmp_path_factory: pytest.TempPathFactory) -> SampleSet:
    seqs = [MovingFaceSequence("aug-a", seed=0), MovingFaceSequence("aug-b", seed=1)]
    return SampleSet(cache_sequences(seqs, tmp_path_factory.mktemp("cache"), TINY, seed=1))


def test_shapes_dtypes_and_determinism(samples: SampleSet) -> None:
    a = AugmentedSet(samples, AugmentConfig(), TINY.template_context, seed=1)
    b = AugmentedSet(samples, AugmentConfig(), TINY.template_context, seed=1)
    other = AugmentedSet(samples, AugmentConfig(), TINY.template_context, seed=2)
    for i in range(len(samples)):
        raw, x, y = samples[i], a[i], b[i]
        for k in ("template", "crop", "gcf", "target", "size"):
            assert x[k].shape == raw[k].shape and x[k].dtype == raw[k].dtype
            assert torch.equal(x[k], y[k])
        assert (x["shard"], x["frame"]) == (raw["shard"], raw["frame"])
    crops = torch.stack([a[i]["crop"] for i in range(len(samples))])
    assert not torch.equal(crops, torch.stack([other[i]["crop"] for i in range(len(samples))]))
    a.set_epoch(1)
    assert not torch.equal(crops, torch.stack([a[i]["crop"] for i in range(len(samples))]))
    a.set_epoch(0)
    assert torch.equal(crops, torch.stack([a[i]["crop"] for i in range(len(samples))]))
    # each operation has its own stream: darkening more often leaves the geometry's draws as they were
    darker = AugmentedSet(samples, replace(AugmentConfig(), dark_p=0.9), TINY.template_context, seed=1)
    assert all(torch.equal(darker[i]["target"], a[i]["target"]) for i in range(len(samples)))


def test_resume_with_augmentation_equals_an_uninterrupted_run(samples: SampleSet, tmp_path: Path) -> None:
    train_idx, val_idx = split(samples, "random", 0.25, seed=1)
    data = (AugmentedSet(Subset(samples, train_idx), AugmentConfig(), TINY.template_context, seed=1),
            Subset(samples, val_idx))
    settings = replace(DEFAULTS["gcfnet"], **FAST)  # the cheapest stage: the loop is the same for all

    def stage(out: Path, epochs: int, resume: bool = False, init_seed: int = 1, sets: tuple = data) -> torch.nn.Module:
        seed_everything(init_seed)
        task = build_task("gcfnet", TINY, settings)
        train_stage("gcfnet", task, *sets, out, replace(settings, epochs=epochs), seed=1, resume=resume, progress=False)
        return task

    whole = stage(tmp_path / "a", 2).state_dict()
    stage(tmp_path / "b", 1)
    resumed = stage(tmp_path / "b", 2, resume=True, init_seed=99).state_dict()
    assert all(torch.equal(whole[k], resumed[k]) for k in whole)
    assert [r["epoch"] for r in json.loads((tmp_path / "b" / "log.json").read_text())] == [1, 2]
    plain = stage(tmp_path / "c", 2, sets=(data[0].dataset, data[1])).state_dict()
    assert any(not torch.equal(whole[k], plain[k]) for k in whole)  # the augmented samples were trained on


def test_pipeline_augments_training_samples_only(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    scene = MovingFaceSequence("aug-c", frames=8)
    summary = train(["gcfnet"], [scene], TINY, tmp_path / "run", progress=False, augment=AugmentConfig(),
                    settings={"epochs": 1, "batch": 2})
    header, _ = read_checkpoint(tmp_path / "run" / "gcfnet" / "best.safetensors")
    stored = json.loads((tmp_path / "run" / "train.json").read_text())["augment"]
    assert header["metadata"]["augment"] == stored == json.loads(json.dumps(asdict(AugmentConfig())))
    assert summary["augment"] == asdict(AugmentConfig())
    seen = {}

    def fake_stage(stage: str, task: object, train_set: Dataset, val_set: Dataset, out: Path, settings: object,
                   **kw: Any) -> dict:
        seen[stage] = (train_set, val_set, kw["metadata"])
        return {}

    monkeypatch.setattr(pipeline_module, "train_stage", fake_stage)
    train(["gcfnet"], [scene], TINY, tmp_path / "run", progress=False, augment=AugmentConfig())
    train_set, val_set, metadata = seen["gcfnet"]
    assert isinstance(train_set, AugmentedSet) and isinstance(val_set, Subset)
    raw = val_set.dataset
    assert isinstance(raw, SampleSet) and all(
        torch.equal(val_set[i]["crop"], raw[j]["crop"]) for i, j in enumerate(val_set.indices))
    assert metadata["augment"] == summary["augment"]
    train(["gcfnet"], [scene], TINY, tmp_path / "run", progress=False)
    assert isinstance(seen["gcfnet"][0], Subset) and seen["gcfnet"][2]["augment"] is None  # off by default


def test_cli_flag() -> None:
    from argparse import ArgumentParser

    from stnet.commands import train as train_command

    ap = ArgumentParser()
    train_command.add_parser(ap.add_subparsers())
    assert ap.parse_args(["train", "--data", "x", "--out", "y", "--augment"]).augment
    assert not ap.parse_args(["train", "--data", "x", "--out", "y"]).augment


@pytest.mark.parametrize(("changes", "field"), [
    ({"shift_p": 1.5}, "AugmentConfig.shift_p"),
    ({"scale_max": 0.5}, "AugmentConfig.scale_max"),
    ({"shift_keep": -1.0}, "AugmentConfig.shift_keep"),
    ({"dark_gain": (0.3, 0.1)}, "AugmentConfig.dark_gain"),
    ({"dark_gain": (0.0, 0.1)}, "AugmentConfig.dark_gain"),
    ({"occlusion_side": (0.5, 1.0)}, "AugmentConfig.occlusion_side"),
    ({"blur_sigma": 2.0}, "AugmentConfig.blur_sigma"),
    ({"brightness": float("nan")}, "AugmentConfig.brightness"),
])
def test_bad_settings_name_the_field(changes: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        AugmentConfig(**changes)
