"""The `stnet` command: help texts and the demo on a fresh output folder."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from stnet.commands import main


def test_help_lists_commands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    assert "demo" in capsys.readouterr().out


def test_demo_tracks_two_speakers_and_writes_everything(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "out"), "--duration", "2", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (tmp_path / "out" / "rig.png").stat().st_size > 10_000
    for name in ("tracks.csv", "tracks.json", "trajectories.png", "overlay.mp4", "metrics.md", "metrics.json"):
        assert (tmp_path / "out" / name).stat().st_size > 0, name
    assert [r["method"] for r in summary["metrics"]] == ["stnet", "vo", "ao", "gcf", "csrt", "pf"]
    assert all(r["persons"] == 2 for r in summary["metrics"])
    saved = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert sorted(saved["cameras"]) == ["cam1", "cam2", "cam3"]
    for cam in summary["cameras"].values():
        assert len(cam["depths_m"]) == 9 and cam["grid"] == [96, 120]
        assert 0 < min(cam["points_in_room_per_plane"]) <= max(cam["points_in_room_per_plane"]) <= 11520


def test_module_entry_point_reports_errors(tmp_path):
    r = subprocess.run([sys.executable, "-m", "stnet", "demo", "--out", str(tmp_path), "--sequence", "seq99"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "seq99" in r.stderr


def test_track_command_writes_every_output(tmp_path, rig, capsys):
    """`stnet track` on a sequence stored in the AV16.3 layout, with a (random) lite checkpoint."""
    from tests._scenes import CAM

    n = 8
    folder, weights = stored_blobs(tmp_path, rig, frames=n)
    out = tmp_path / "out"
    assert main(["track", str(folder), "--camera", CAM, "--weights", str(weights),
                 "--out", str(out), "--video", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["speakers"] == ["person1", "person2"] and summary["frames"] == n
    for name in ("tracks.csv", "tracks.json", "trajectories.png", "overlay.mp4"):
        assert (out / name).stat().st_size > 0, name
    assert not [p for p in out.iterdir() if p.is_dir()]  # no temporary folder left behind


def stored_blobs(tmp_path, rig, **options):
    """A `BlobSequence` written in the AV16.3 layout, and a random lite checkpoint beside it."""
    import torch

    from stnet.data.av163 import write_av163_sequence
    from stnet.model import STNet, save_checkpoint
    from tests._scenes import CAM, BlobSequence

    blobs = BlobSequence(rig, **options)
    n = len(blobs.times)
    folder = write_av163_sequence(
        tmp_path, "blobs", "av16.3", {CAM: (blobs.frame(CAM, i) for i in range(n))}, {CAM: blobs.times},
        blobs.audio.read(0, blobs.audio.num_samples), 16000, {CAM: blobs.truth(CAM)})
    torch.manual_seed(0)
    return folder, save_checkpoint(STNet("lite"), tmp_path / "lite.safetensors")


def test_track_command_keeps_going_and_says_what_it_did(tmp_path, rig, capsys):
    """Corrupt first and middle frames, audio shorter than the video, a box partly outside the image:
    every frame is written, with the states that say why."""
    import csv

    folder, weights = stored_blobs(tmp_path, rig, frames=10, audio_s=0.5)
    images = sorted((folder / "blobs_cam1_jpg" / "img").glob("*.jpg"))
    for bad in (images[0], images[4]):
        bad.write_bytes(b"not a jpeg")
    out = tmp_path / "out"
    assert main(["track", str(folder), "--camera", "cam1", "--weights", str(weights), "--init",
                 "p1=-12,100,30,30", "--out", str(out), "--video", "--json"]) == 0
    rows = list(csv.DictReader((out / "tracks.csv").open()))
    assert [int(r["frame"]) for r in rows] == list(range(1, 10))  # frame 0 unreadable: the start waits
    states = [r["state"] for r in rows]
    assert "bad-frame" in states[3] and all("no-audio" in s for s in states[-3:])
    assert all(r["u"] != "nan" for r in rows)
    video = __import__("cv2").VideoCapture(str(out / "overlay.mp4"))
    assert int(video.get(__import__("cv2").CAP_PROP_FRAME_COUNT)) == 10


def test_track_command_writes_nothing_when_it_fails(tmp_path, rig, monkeypatch):
    from stnet.commands import build_parser, track

    folder, weights = stored_blobs(tmp_path, rig, frames=4)

    def broken_plot(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(track, "plot_tracks", broken_plot)
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="disk full"):
        track.run(build_parser().parse_args(["track", str(folder), "--camera", "cam1", "--weights", str(weights),
                                             "--out", str(out), "--json"]))
    assert not out.exists()  # neither the CSV and JSON written before the plot, a temporary folder, nor --out


def test_track_command_errors(tmp_path, capsys):
    assert main(["track", str(tmp_path), "--weights", str(tmp_path / "none.safetensors"),
                 "--out", str(tmp_path / "o")]) == 2
    assert "weights" in capsys.readouterr().err
    assert main(["track", str(tmp_path), "--out", str(tmp_path / "o")]) == 2  # the shipped weights, no sequence
    assert "missing" in capsys.readouterr().err
