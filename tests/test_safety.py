"""The commands `stnet track`, `eval` and `demo` as a careless user runs them: unusable output folders,
failures and Ctrl-C half way, reruns into the same folder, boxes and checkpoints of the wrong kind.

What holds for each: an error is one line that names the argument or file (exit status 2; 130 for
Ctrl-C), comes before any work when the output folder is unusable, and leaves nothing behind — no
partial file, no temporary folder, no output folder that did not exist before.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import stnet.commands.demo
import stnet.commands.eval
import stnet.commands.track
from stnet.commands import main
from tests.test_cli import stored_blobs


@pytest.fixture(scope="module")
def pristine(tmp_path_factory, rig):
    """A stored 4-frame blob sequence and a random lite checkpoint (written once per module)."""
    return stored_blobs(tmp_path_factory.mktemp("blobs"), rig, frames=4)


@pytest.fixture
def blobs(tmp_path, pristine):
    """A private copy of the stored sequence (tests may damage it) and the checkpoint."""
    folder, weights = pristine
    return Path(shutil.copytree(folder, tmp_path / "seq" / folder.name)), weights


def track(blobs, out, *extra) -> list[str]:
    folder, weights = blobs
    return ["track", str(folder), "--camera", "cam1", "--weights", str(weights), "--out", str(out), *extra]


def error_line(capsys) -> str:
    """The command's message on stderr, which must be exactly one line (besides progress bars)."""
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("stnet ")]
    assert len(lines) == 1, err
    return lines[0]


# --- the output folder -----------------------------------------------------------------------------------

def _refuse_work(monkeypatch):
    """Make every step of the commands' work fail loudly, to prove an error comes before it."""
    def refuse(*args, **kwargs):
        raise AssertionError("the command started working before it checked --out")

    for module, name in ((stnet.commands.track, "load_model"), (stnet.commands.track, "open_sequence"),
                         (stnet.commands.eval, "load_model"), (stnet.commands.demo, "simulate"),
                         (stnet.commands.demo, "plot_rig")):
        monkeypatch.setattr(module, name, refuse)


@pytest.mark.parametrize("command", ["track", "eval", "demo"])
@pytest.mark.parametrize("where", ["file", "under a file"])
def test_unusable_out_fails_at_once_with_one_line(tmp_path, blobs, monkeypatch, capsys, command, where):
    (tmp_path / "taken").write_text("a user's file\n")
    out = tmp_path / "taken" if where == "file" else tmp_path / "taken" / "sub"
    _refuse_work(monkeypatch)
    argv = {"track": track(blobs, out), "eval": ["eval", str(blobs[0]), "--methods", "ao", "--out", str(out)],
            "demo": ["demo", "--out", str(out)]}[command]
    assert main(argv) == 2
    line = error_line(capsys)
    assert "--out" in line and str(out) in line
    assert (tmp_path / "taken").read_text() == "a user's file\n"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders: a file in the way stands in")
def test_read_only_out_fails_at_once(tmp_path, blobs, monkeypatch, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    _refuse_work(monkeypatch)
    try:
        assert main(track(blobs, locked / "out")) == 2
    finally:
        locked.chmod(0o755)
    assert "--out" in error_line(capsys)


def test_track_failure_late_leaves_nothing_not_even_the_folder(tmp_path, blobs, monkeypatch):
    def broken_plot(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(stnet.commands.track, "plot_tracks", broken_plot)
    out = tmp_path / "new" / "out"
    with pytest.raises(RuntimeError, match="disk full"):
        main(track(blobs, out))
    assert not (tmp_path / "new").exists()  # neither the CSV/JSON written before the plot nor the folders


def test_track_failure_keeps_what_was_there(tmp_path, blobs, monkeypatch):
    out = tmp_path / "out"
    assert main(track(blobs, out)) == 0
    (out / "notes.txt").write_text("mine\n")
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def broken_plot(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(stnet.commands.track, "plot_tracks", broken_plot)
    with pytest.raises(RuntimeError, match="disk full"):
        main(track(blobs, out))
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # the last good run, whole


def test_eval_failure_leaves_nothing(tmp_path, blobs, monkeypatch):
    def broken_tables(rows):
        raise RuntimeError("disk full")

    monkeypatch.setattr(stnet.commands.eval, "tables", broken_tables)
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="disk full"):
        main(["eval", str(blobs[0]), "--methods", "ao", "--out", str(out)])
    assert not out.exists()


def test_demo_failure_leaves_nothing(tmp_path, monkeypatch):
    def broken_simulate(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(stnet.commands.demo, "simulate", broken_simulate)
    with pytest.raises(RuntimeError, match="disk full"):
        main(["demo", "--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()  # rig.png and summary.json were written before the scene


def test_rerun_replaces_the_earlier_outputs(tmp_path, blobs, capsys):
    out = tmp_path / "out"
    assert main(track(blobs, out, "--video")) == 0
    assert (out / "overlay.mp4").is_file()
    (out / "notes.txt").write_text("mine\n")  # not an output of the command: kept
    capsys.readouterr()
    assert main(track(blobs, out, "--json")) == 0
    written = {Path(f).name for f in json.loads(capsys.readouterr().out)["files"]}
    assert "overlay.mp4" not in written
    assert {p.name for p in out.iterdir() if not p.name.startswith(".")} == written | {"notes.txt"}
    assert (out / "notes.txt").read_text() == "mine\n"


def test_all_frames_unreadable_is_an_error_and_leaves_no_folder(tmp_path, blobs, capsys):
    for image in (blobs[0] / "blobs_cam1_jpg" / "img").glob("*.jpg"):
        image.write_bytes(b"not a jpeg")
    out = tmp_path / "out"
    assert main(track(blobs, out)) == 2
    line = error_line(capsys)
    assert "cam1" in line and "frame" in line
    assert not out.exists()


def test_frames_of_the_wrong_size_are_an_error(tmp_path, blobs, capsys):
    import cv2

    for image in (blobs[0] / "blobs_cam1_jpg" / "img").glob("*.jpg"):
        cv2.imwrite(str(image), cv2.resize(cv2.imread(str(image)), (180, 144)))
    out = tmp_path / "out"
    assert main(track(blobs, out)) == 2
    line = error_line(capsys)
    assert "(288, 360, 3)" in line and "(144, 180, 3)" in line
    assert not out.exists()


# --- Ctrl-C ------------------------------------------------------------------------------------------------

def test_ctrl_c_in_any_command_is_one_line_and_status_130(monkeypatch, capsys):
    import stnet.commands

    def interrupted(args):
        raise KeyboardInterrupt

    class Parsed:  # the parser of any command, whose run is interrupted
        def __init__(self, command: str) -> None:
            self.command = command

        def parse_args(self, argv):
            return argparse.Namespace(command=self.command, run=interrupted, json=False)

    for command in stnet.commands.COMMANDS:
        monkeypatch.setattr(stnet.commands, "build_parser", lambda c=command: Parsed(c))
        assert main([]) == 130
        assert error_line(capsys) == f"stnet {command}: interrupted"


def test_ctrl_c_during_track_leaves_nothing(tmp_path, blobs):
    """A real SIGINT while the outputs are being written: status 130, one line, no partial files."""
    folder, weights = blobs
    out = tmp_path / "out"
    script = textwrap.dedent(f"""
        import sys, time
        import stnet.commands.track as command
        from stnet.commands import main

        def slow_plot(*args, **kwargs):
            print("writing", flush=True)
            time.sleep(60)

        command.plot_tracks = slow_plot
        sys.exit(main({track((folder, weights), out)!r}))
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        assert proc.stdout.readline().strip() == "writing"  # tracked; tracks.csv and tracks.json are written
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1] == "stnet track: interrupted"
    assert not out.exists()


# --- what the user gives ---------------------------------------------------------------------------------

def test_init_box_larger_than_the_image_is_refused(tmp_path, blobs, capsys):
    # 4000 px is harmless here; 50000 asked today's code for 27.9 GiB: the bound is the image itself
    assert main(track(blobs, tmp_path / "out", "--init", "person1=180,150,4000,4000")) == 2
    line = error_line(capsys)
    assert "--init" in line and "360x288" in line
    assert not (tmp_path / "out").exists()


def test_library_refuses_a_box_larger_than_the_image(rig):
    import numpy as np
    import torch

    from stnet.model import STNet
    from stnet.tracker import StreamingTracker
    from tests._scenes import DEPTHS

    torch.manual_seed(0)
    tracker = StreamingTracker(STNet("lite"), rig, "cam1", DEPTHS)
    image = np.zeros((288, 360, 3), np.uint8)
    with pytest.raises(ValueError, match="box"):
        tracker.add_speaker("p", image, (180, 150, 4000, 4000))
    tracker.add_speaker("p", image, (-12, 100, 30, 30))  # partly outside the image: still fine


def test_gcfnet_checkpoint_given_to_track_says_what_it_is(tmp_path, blobs, capsys):
    from stnet.model import GCFNet, save_checkpoint
    from stnet.model.presets import LITE

    gcfnet = save_checkpoint(GCFNet(LITE), tmp_path / "gcfnet.safetensors")
    assert main(["track", str(blobs[0]), "--weights", str(gcfnet), "--out", str(tmp_path / "out")]) == 2
    line = error_line(capsys)
    assert "GCFNet" in line and "STNet" in line and str(gcfnet) in line
    assert not (tmp_path / "out").exists()


def test_outputs_are_strict_json(tmp_path, blobs):
    """No NaN reaches tracks.csv or tracks.json (kept from before), with an unreadable first frame."""
    (blobs[0] / "blobs_cam1_jpg" / "img" / "000001.jpg").write_bytes(b"not a jpeg")
    out = tmp_path / "out"
    assert main(track(blobs, out)) == 0
    assert "nan" not in (out / "tracks.csv").read_text().lower()
    json.loads((out / "tracks.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in tracks.json"))


def test_a_writer_that_fails_half_way_leaves_no_partial_file(tmp_path):
    from stnet.tracks import Track, write_csv

    def tracks():
        yield Track("p", [0, 1], [0.0, 0.04], [[1, 2], [3, 4]])
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        write_csv(tracks(), tmp_path / "tracks.csv")
    assert list(tmp_path.iterdir()) == []  # no tracks.csv.partial


@pytest.mark.parametrize("duration", ["1e6", "0", "nan", "-1"])
def test_demo_duration_is_bounded(tmp_path, monkeypatch, capsys, duration):
    _refuse_work(monkeypatch)
    assert main(["demo", "--duration", duration, "--out", str(tmp_path / "out")]) == 2
    assert "--duration" in error_line(capsys)
    assert not (tmp_path / "out").exists()
