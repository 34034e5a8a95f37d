"""Every file reader of `stnet`, fed damaged copies of a valid file: random bytes, truncations, bit flips
and fields replaced by awkward tokens. Each either reads the file or raises the project's own error
(`DataFormatError`, `CheckpointError`) naming the file; never another exception type.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from stnet.data import DataFormatError, read_av163_sequence
from stnet.data.av163 import read_boxes, read_flags, read_mouth2d, read_mouth3d, read_timings
from stnet.data.cav3d import read_cav3d_mouth3d, read_sync
from stnet.data.media import ImageFolderFrames, WavAudio
from stnet.model import CheckpointError, load_checkpoint
from stnet.tracks import read_csv
from tests.test_cli import stored_blobs

TOKENS = ["nan", "-nan", "inf", "-inf", "1e999", "-1", "0", "", "x", "1.5", "99999999999999999999", "null",
          "[]", "{}", '"a"', "true", "-0", "00:00:99.99", "1,2"]
"""Replacements for one field of a text file."""


@st.composite
def damaged(draw, data: bytes) -> bytes:
    """`data` with one kind of damage."""
    kind = draw(st.sampled_from(["random", "truncate", "flip", "token"]))
    if kind == "random":
        return draw(st.binary(max_size=512))
    if kind == "truncate":
        return data[:draw(st.integers(0, max(len(data) - 1, 0)))]
    if kind == "flip":
        out = bytearray(data)
        for bit in draw(st.lists(st.integers(0, 8 * len(data) - 1), min_size=1, max_size=3)):
            out[bit // 8] ^= 1 << bit % 8
        return bytes(out)
    fields = [m.span() for m in re.finditer(rb"[^\s,:{}\[\]]+", data)]
    if not fields:
        return data
    a, b = draw(st.sampled_from(fields))
    return data[:a] + draw(st.sampled_from(TOKENS)).encode() + data[b:]


@pytest.fixture(scope="module")
def files(tmp_path_factory, rig) -> dict[str, Path]:
    """One valid file of each kind, and a scratch folder for the damaged copies."""
    root = tmp_path_factory.mktemp("fuzz")
    folder, weights = stored_blobs(root, rig, frames=4)
    (root / "blobs-person1-interpolated.3dmouthgt").write_text("10.0 250 0.5 0.2 1.1\n10.04 251 0.51 0.2 1.1\n")
    (root / "sync.txt").write_text("8 10 40 0 1.5 3.5 0 12 30\n23,0,30,0,0.25,2.25,0,2,28\n")
    (root / "seq08_id1.3dmouthgt").write_text("1 0.0 1.0 2.0 1.2\n2 0.0667 1.01 2.0 1.2\n")
    (root / "tracks.csv").write_text("frame,time,speaker,u,v,x,y,z,quality,state\n"
                                     "0,0.4000,person1,150,120,,,,0.5,track\n1,0.4400,person1,152,121,1,2,1,0.9,update\n")
    return {
        "folder": folder, "scratch": root / "scratch",
        "timings": folder / "blobs_timings_cam1",
        "mouth2d": folder / "blobs-cam1-person1-interpolated-reprojected.mouthgt",
        "boxes": folder / "blobs_cam1-person1_GT2D.txt", "flags": folder / "blobs_cam1-person1_flags.csv",
        "mouth3d": root / "blobs-person1-interpolated.3dmouthgt", "sync": root / "sync.txt",
        "cav3d_mouth3d": root / "seq08_id1.3dmouthgt", "wav": folder / "blobs_array1_mic1.wav",
        "jpeg": folder / "blobs_cam1_jpg" / "img" / "000002.jpg", "checkpoint": weights,
        "tracks": root / "tracks.csv", "sidecar": folder / "blobs_stnet.json",
    }


def _only_own_errors(read: Callable[[Path], object], path: Path, damage: bytes,
                     errors: tuple[type[Exception], ...] = (DataFormatError,)) -> None:
    path.write_bytes(damage)
    try:
        read(path)
    except errors as exc:
        assert path.name in str(exc), exc


def _reader(kind: str) -> Callable[[Path], object]:
    frames = 4
    return {
        "timings": read_timings,
        "mouth2d": lambda p: read_mouth2d(p, frames),
        "boxes": lambda p: read_boxes(p, frames),
        "flags": lambda p: read_flags(p, frames),
        "mouth3d": read_mouth3d,
        "sync": lambda p: read_sync(p, 8),
        "cav3d_mouth3d": read_cav3d_mouth3d,
        "tracks": read_csv,
        "wav": lambda p: (audio := WavAudio([p])).read(0, audio.num_samples),
        "jpeg": lambda p: ImageFolderFrames(p.parent, [p])[0],
    }[kind]


TEXT_AND_MEDIA = ["timings", "mouth2d", "boxes", "flags", "mouth3d", "sync", "cav3d_mouth3d", "tracks", "wav",
                  "jpeg"]


@pytest.mark.parametrize("kind", TEXT_AND_MEDIA)
def test_damaged_file_gives_the_readers_error(files, kind):
    valid = files[kind].read_bytes()
    suffix = files[kind].suffix
    scratch = files["scratch"] / kind
    scratch.mkdir(parents=True, exist_ok=True)
    path = scratch / f"damaged{suffix}"
    read = _reader(kind)

    @given(damaged(valid))
    def check(damage: bytes) -> None:
        _only_own_errors(read, path, damage)

    check()


def test_damaged_checkpoint_gives_checkpoint_error(files):
    valid = files["checkpoint"].read_bytes()
    path = files["scratch"] / "damaged.safetensors"
    path.parent.mkdir(parents=True, exist_ok=True)

    @given(damaged(valid[:4096]).map(lambda head: head + valid[4096:]) | damaged(valid))
    def check(damage: bytes) -> None:
        _only_own_errors(load_checkpoint, path, damage, (CheckpointError,))

    check()


def test_damaged_sidecar_gives_the_readers_error(files, tmp_path_factory):
    folder = Path(shutil.copytree(files["folder"], tmp_path_factory.mktemp("sidecar") / "blobs"))
    path = folder / "blobs_stnet.json"
    valid = path.read_bytes()

    @given(damaged(valid))
    def check(damage: bytes) -> None:
        _only_own_errors(lambda p: read_av163_sequence(p.parent), path, damage)

    check()


@pytest.mark.parametrize("row", ["8 nan 40 0 1.5 3.5", "8 10 1e999 0 1.5 3.5", "8 10 40 0 inf 3.5", "8 10 40 0 1.5 nan",
                                 "8 10.5 40 0 1.5 3.5", "8 10 40 0 1.5 3.5 0 12 -inf", "8 10 40 0 1.5 3.5 0 x 30"])
def test_sync_rows_with_non_numbers_are_named(tmp_path, row):
    path = tmp_path / "CAV3D_AVsync_content.txt"
    path.write_text(row + "\n")
    with pytest.raises(DataFormatError, match="column") as exc:
        read_sync(path, 8)
    assert exc.value.path == path and exc.value.line == 1


@pytest.mark.parametrize("text", ["1 t 1 inf 5\n", "2 t 1 5 1e999\n"])
def test_infinite_coordinates_are_named(tmp_path, text):
    path = tmp_path / "blobs-cam1-person1-interpolated-reprojected.mouthgt"
    path.write_text(text)
    with pytest.raises(DataFormatError, match="finite"):
        read_mouth2d(path, 4)
