"""Training: samples, determinism, resume, stage hand-over, learning, DDP, errors (tiny configurations)."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from torch.utils.data import Subset

from stnet.model import STNet, get_preset, load_checkpoint
from stnet.training import (
    DEFAULTS,
    SampleConfig,
    SampleSet,
    build_task,
    cache_sequences,
    enlarged_box,
    make_shard,
    read_got10k,
    seed_everything,
    split,
    train,
    train_stage,
)
from stnet.training.got10k import PairSet
from tests._scenes import MovingFaceSequence

TINY = get_preset("lite").replace(name="tiny", channels=(8, 8, 8, 8, 16), search_sizes=(144, 176))
FAST = {"epochs": 2, "batch": 4}


@pytest.fixture(scope="module")
def shards(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    seqs = [MovingFaceSequence("blob-a", seed=0), MovingFaceSequence("blob-b", seed=1)]
    return cache_sequences(seqs, tmp_path_factory.mktemp("cache"), TINY, seed=1)


@pytest.fixture(scope="module")
def data(shards: list[Path]) -> tuple[Subset, Subset]:
    samples = SampleSet(shards)
    train_idx, val_idx = split(samples, "random", 0.25, seed=1)
    return Subset(samples, train_idx), Subset(samples, val_idx)


def test_samples_contain_the_face_and_labels_match_pixels(shards: list[Path]) -> None:
    seq = MovingFaceSequence("blob-a", seed=0)
    s = make_shard(seq, "cam1", "person1", TINY, SampleConfig(), seed=1)
    assert s["crops"].shape == (11, 120, 120, 3) and s["gcf"].shape == (11, 3, 40, 40)
    assert s["template"].shape == (TINY.template_size,) * 2 + (3,)
    assert s["frames"][0] == 1  # the template is frame 0 ("start - 1"), samples start after it
    for crop, target, origin, f in zip(s["crops"], s["targets"], s["origins"], s["frames"]):
        x, y, w, h = seq.boxes[f]
        np.testing.assert_allclose(target, (x + w / 2 - origin[0], y + h / 2 - origin[1]), atol=1e-4)
        ex, ey, ew, eh = enlarged_box((x, y, w, h), 118)
        assert origin[0] <= ex and ex + ew <= origin[0] + 119 and origin[1] <= ey and ey + eh <= origin[1] + 119
        u, v = np.rint(target).astype(int)
        assert crop[v, u, 0] == 220 and crop[v, u, 2] == 50  # the blob's centre pixel is at the label
        np.testing.assert_array_equal(crop, seq.frame("cam1", int(f))[origin[1]:origin[1] + 120,
                                                                       origin[0]:origin[0] + 120])
    again = make_shard(seq, "cam1", "person1", TINY, SampleConfig(), seed=1)
    assert all(np.array_equal(s[k], again[k]) for k in s)
    assert not np.array_equal(s["origins"], make_shard(seq, "cam1", "person1", TINY, SampleConfig(), 2)["origins"])
    assert np.array_equal(np.load(shards[0] / "crops.npy"), s["crops"])  # the cache holds the same samples


def test_crop_outside_the_image_is_mean_padded() -> None:
    seq = MovingFaceSequence()
    seq.boxes[:, 0] = -10  # face at the left edge: every crop reaches outside the image
    s = make_shard(seq, "cam1", "person1", TINY, SampleConfig(), seed=3)
    mean = np.round(seq.frame("cam1", 1).reshape(-1, 3).mean(0))
    assert np.array_equal(s["crops"][0, 60, 0], mean.astype(np.uint8)) and (s["origins"][:, 0] < 0).all()


def test_split_modes(shards: list[Path]) -> None:
    samples = SampleSet(shards)
    for mode in ("random", "block"):
        tr, va = split(samples, mode, 0.2, seed=1)
        assert sorted(tr + va) == list(range(len(samples))) and not set(tr) & set(va)
    _, va = split(samples, "block", 0.2)
    assert [samples[i]["frame"] for i in va] == [10, 11, 10, 11]  # the last frames of each shard


def _weights(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in model.state_dict().items()}


def _run(stage: str, data: tuple[Subset, Subset], out: Path, seed: int = 1, **changes) -> torch.nn.Module:
    settings = DEFAULTS[stage].__class__(**{**DEFAULTS[stage].__dict__, **FAST, **changes})
    seed_everything(seed)
    task = build_task(stage, TINY, settings)
    train_stage(stage, task, *data, out, settings, seed=seed, progress=False)
    return task


def test_determinism_and_resume(data: tuple[Subset, Subset], tmp_path: Path) -> None:
    a = _weights(_run("stnet", data, tmp_path / "a", epochs=2))
    b = _weights(_run("stnet", data, tmp_path / "b", epochs=2))
    assert all(torch.equal(a[k], b[k]) for k in a)
    _run("stnet", data, tmp_path / "c", epochs=1)  # interrupted after one epoch ...
    settings = DEFAULTS["stnet"].__class__(**{**DEFAULTS["stnet"].__dict__, **FAST, "epochs": 2})
    seed_everything(99)  # ... and resumed: the saved state, not this seed, decides
    task = build_task("stnet", TINY, settings)
    summary = train_stage("stnet", task, *data, tmp_path / "c", settings, seed=1, resume=True, progress=False)
    c = _weights(task)
    assert summary["epochs_run"] == 2 and all(torch.equal(a[k], c[k]) for k in a)
    log = json.loads((tmp_path / "c" / "log.json").read_text())
    assert [r["epoch"] for r in log] == [1, 2]
    assert (tmp_path / "c" / "log.csv").read_text().startswith("epoch,")
    assert (tmp_path / "c" / "val_epoch_002.png").stat().st_size > 1000


def test_stages_hand_over_and_learn(data: tuple[Subset, Subset], tmp_path: Path) -> None:
    _run("visual", data, tmp_path / "visual", epochs=3, lr=3e-3)
    _run("gcfnet", data, tmp_path / "gcfnet", epochs=3, lr=1e-3)
    for folder in ("visual", "gcfnet"):
        log = json.loads((tmp_path / folder / "log.json").read_text())
        assert log[-1]["train_total"] < log[0]["train_total"], (folder, log)
        assert load_checkpoint(tmp_path / folder / "best.safetensors").config == TINY
    init = {"visual": tmp_path / "visual" / "best.safetensors", "gcfnet": tmp_path / "gcfnet" / "best.safetensors"}
    net = build_task("stnet", TINY, DEFAULTS["stnet"], init).network
    best_vis = load_checkpoint(init["visual"])
    best_gcf = load_checkpoint(init["gcfnet"])
    for k, v in net.visual.state_dict().items():
        assert torch.equal(v, best_vis.visual.state_dict()[k])
    for k, v in net.audio.backbone.state_dict().items():
        assert torch.equal(v, best_gcf.backbone.state_dict()[k])


def test_stnet_stage_fine_tunes_a_whole_checkpoint(tmp_path: Path) -> None:
    from stnet.model import save_checkpoint

    seed_everything(5)
    trained = STNet(TINY.replace(theta_v=7.5))  # a calibrated threshold is not a weight: it may differ
    save_checkpoint(trained, tmp_path / "whole.safetensors")
    net = build_task("stnet", TINY, DEFAULTS["stnet"], {"stnet": tmp_path / "whole.safetensors"}).network
    assert all(torch.equal(v, trained.state_dict()[k]) for k, v in net.state_dict().items())
    with pytest.raises(ValueError, match="not both"):
        build_task("stnet", TINY, DEFAULTS["stnet"], {"stnet": tmp_path / "whole.safetensors", "visual": tmp_path})
    save_checkpoint(STNet(TINY.replace(position_head="regress")), tmp_path / "other-head.safetensors")
    with pytest.raises(Exception, match="configuration differs"):
        build_task("stnet", TINY, DEFAULTS["stnet"], {"stnet": tmp_path / "other-head.safetensors"})


def test_max_shift_keeps_the_face_near_the_crop_centre(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from argparse import ArgumentParser

    from stnet.commands import train as train_command

    seq = MovingFaceSequence("blob-d", seed=2)
    centre = (TINY.crop_size - 1) / 2
    near = make_shard(seq, "cam1", "person1", TINY, SampleConfig(max_shift=6.0), seed=1)["targets"]
    anywhere = make_shard(seq, "cam1", "person1", TINY, SampleConfig(), seed=1)["targets"]
    assert len(near) == len(anywhere) > 0
    assert np.abs(near - centre).max() <= 6.0 + 1e-4 < np.abs(anywhere - centre).max()
    captured: dict = {}
    monkeypatch.setattr(train_command, "train", lambda *a, **k: captured.update(k) or {})
    monkeypatch.setattr(train_command, "resolve_data", lambda items: [])
    ap = ArgumentParser()
    train_command.add_parser(ap.add_subparsers())
    args = ap.parse_args(["train", "--data", "x", "--out", str(tmp_path), "--max-shift", "6", "--frame-step", "3",
                          "--augment"])
    args.run(args)
    assert captured["samples"] == SampleConfig(frame_step=3, max_shift=6.0)
    assert captured["augment"].shift_keep == 6.0  # the translation keeps the faces as near


def test_a_setting_written_as_int_or_float_keys_one_shard(tmp_path: Path) -> None:
    seq = MovingFaceSequence("blob-e", seed=3)
    first = cache_sequences([seq], tmp_path, TINY, SampleConfig(max_shift=6, penalty=0), seed=1)
    again = cache_sequences([seq], tmp_path, TINY, SampleConfig(max_shift=6.0, penalty=0.0), seed=1)
    assert first == again and len(list(tmp_path.iterdir())) == len(first)  # reused, not made twice
    assert SampleConfig(max_shift=6).max_shift == 6.0 and isinstance(SampleConfig(max_shift=6).max_shift, float)


def test_stnet_loss_decreases(data: tuple[Subset, Subset], tmp_path: Path) -> None:
    _run("stnet", data, tmp_path, epochs=4, batch=4, optimizer="adam", lr=2e-2, step_size=None)
    log = json.loads((tmp_path / "log.json").read_text())
    assert log[-1]["train_position"] < 0.7 * log[0]["train_position"], log


def test_pipeline_and_cli(tmp_path: Path) -> None:
    from argparse import ArgumentParser

    from stnet.commands import train as train_command

    seq = MovingFaceSequence("blob-c", frames=10)
    summary = train(["stnet", "gcfnet"], [seq], TINY, tmp_path / "run", settings={"epochs": 1, "batch": 2},
                    progress=False, split_mode="block")
    assert list(summary["stages"]) == ["gcfnet", "stnet"]
    assert summary["stages"]["stnet"]["init"] == {"gcfnet": str(tmp_path / "run" / "gcfnet" / "best.safetensors")}
    ap = ArgumentParser()
    train_command.add_parser(ap.add_subparsers())
    assert "--stage" in ap._subparsers._group_actions[0].choices["train"].format_help()
    args = ap.parse_args(["train", "--data", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")])
    with pytest.raises(FileNotFoundError, match="not a sequence folder"):
        args.run(args)


def test_bad_inputs(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no face boxes"):
        cache_sequences([MovingFaceSequence(faces=False)], tmp_path, TINY)
    with pytest.raises(ValueError, match="no sequences"):
        train(["stnet"], [], TINY, tmp_path)
    with pytest.raises(FileNotFoundError, match=r"init stnet: .*no such checkpoint"):
        train(["stnet"], [MovingFaceSequence()], TINY, tmp_path / "run", init={"stnet": tmp_path / "none"})
    assert not (tmp_path / "run").exists()  # it stops before making any sample
    empty = tmp_path / "empty"
    empty.mkdir()
    from stnet.commands.train import resolve_data

    with pytest.raises(Exception, match="empty"):
        resolve_data([str(empty)])
    with pytest.raises(ValueError, match="both must be non-empty"):
        train_stage("stnet", build_task("stnet", TINY, DEFAULTS["stnet"]), [], [], tmp_path / "o", DEFAULTS["stnet"])


def test_got10k_reader_and_pairs(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    for name in ("GOT-10k_Train_000001", "GOT-10k_Train_000002"):
        folder = tmp_path / "train" / name
        folder.mkdir(parents=True)
        boxes = []
        for i in range(3):
            img = rng.integers(0, 255, (90, 160, 3), dtype=np.uint8)
            cv2.imwrite(str(folder / f"{i + 1:08d}.jpg"), img)
            boxes.append(f"{20 + 5 * i},{10 + i},60,40")
        (folder / "groundtruth.txt").write_text("\n".join(boxes) + "\n")
    seqs = read_got10k(tmp_path)
    assert [s.name for s in seqs] == ["GOT-10k_Train_000001", "GOT-10k_Train_000002"]
    np.testing.assert_array_equal(seqs[0].boxes[1], [25, 11, 60, 40])
    pairs = PairSet(seqs, TINY.template_size, TINY.template_context, seed=1)
    item = pairs[0]
    assert item["template"].shape == (3, TINY.template_size, TINY.template_size) and item["crop"].shape == (3, 120, 120)
    assert 20 <= float(item["size"].max()) <= 50 and (item["target"] - 59.5).abs().max() <= 16.5
    assert torch.equal(pairs[0]["crop"], item["crop"])
    (tmp_path / "train" / "GOT-10k_Train_000002" / "groundtruth.txt").write_text("1,2,3\n")
    with pytest.raises(Exception, match="line 1"):
        read_got10k(tmp_path)


DDP_JOB = """
import torch
from tests._scenes import MovingFaceSequence
from tests.test_training import TINY
from stnet.training import DEFAULTS, build_task, init_processes, seed_everything, train_stage, SampleSet, split
from stnet.training import cache_sequences
from torch.utils.data import Subset
from safetensors.torch import save_file
pr = init_processes("cpu")
shards = cache_sequences([MovingFaceSequence(frames=10)], {cache!r}, TINY) if pr.rank == 0 else None
torch.distributed.barrier()
shards = cache_sequences([MovingFaceSequence(frames=10)], {cache!r}, TINY)
data = SampleSet(shards)
tr, va = split(data, "random", 0.3)
settings = DEFAULTS["stnet"].__class__(**{{**DEFAULTS["stnet"].__dict__, "epochs": 2, "batch": 2}})
seed_everything(1)
task = build_task("stnet", TINY, settings)
train_stage("stnet", task, Subset(data, tr), Subset(data, va), {out!r}, settings, processes=pr, progress=False)
save_file({{k: v.contiguous() for k, v in task.state_dict().items()}}, {out!r} + f"/rank{{pr.rank}}.safetensors")
"""


def test_ddp_two_processes_identical_weights(tmp_path: Path) -> None:
    from safetensors.torch import load_file

    job = tmp_path / "job.py"
    out = tmp_path / "out"
    job.write_text(textwrap.dedent(DDP_JOB.format(cache=str(tmp_path / "cache"),
                                                  out=str(out))))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(Path(__file__).parents[1])}  # `tests` importable
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-addr",
                        "127.0.0.1", "--master-port", str(port), str(job)], capture_output=True, text=True,
                       timeout=120, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    a, b = load_file(out / "rank0.safetensors"), load_file(out / "rank1.safetensors")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    fresh = {f"network.{k}": v for k, v in STNet(TINY).state_dict().items()}
    assert any(not torch.equal(a[k], fresh[k]) for k in a)  # it trained
    assert json.loads((out / "summary.json").read_text())["processes"] == 2
