"""Bad data that used to give a silent wrong answer: the readers and the checkpoint loader now say which
file, field or frame is wrong (or, for a damaged frame, mark only that frame bad)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import soundfile as sf
import torch
from safetensors import safe_open
from safetensors.torch import save_file

import avgeom
from stnet.data import DataFormatError, read_av163_sequence
from stnet.model import CheckpointError, GCFNet, STNet, load_checkpoint, save_checkpoint
from stnet.model.presets import LITE
from stnet.tracker import read_frame
from tests.test_cli import stored_blobs
from tests.test_data_cav3d import root  # noqa: F401 (the CAV3D fixture)


@pytest.fixture(scope="module")
def pristine(tmp_path_factory, rig):
    return stored_blobs(tmp_path_factory.mktemp("blobs"), rig, frames=6)


@pytest.fixture
def folder(tmp_path, pristine) -> Path:
    """A private copy of a stored 6-frame sequence (cam1, 16 wav files at 16 kHz)."""
    return Path(shutil.copytree(pristine[0], tmp_path / "blobs"))


def _images(folder: Path) -> list[Path]:
    return sorted((folder / "blobs_cam1_jpg" / "img").glob("*.jpg"))


def _set_info(folder: Path, **entries) -> Path:
    path = folder / "blobs_stnet.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), **entries}))
    return path


# --- the sidecar ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("entry", ["../../..", "/etc", "calib/../../..", "..", ".", "", "a/b", 5, None, ["av16.3"]])
def test_sidecar_rig_is_a_built_in_name_or_a_folder_inside_the_sequence(folder, entry):
    info = _set_info(folder, rig=entry)
    with pytest.raises(DataFormatError, match="rig") as exc:
        read_av163_sequence(folder)
    assert exc.value.path == info


@pytest.mark.parametrize("start", ["ten", None, [10], float("nan")])
def test_sidecar_audio_start_must_be_a_number(folder, start):
    info = _set_info(folder, audio_start_timecode_s=start)
    with pytest.raises(DataFormatError, match="audio_start_timecode_s") as exc:
        read_av163_sequence(folder)
    assert exc.value.path == info


# --- audio ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("fs", [8000, 48000])
def test_audio_at_another_rate_than_the_rig_is_an_error(folder, fs):
    for wav in folder.glob("*.wav"):
        x, _ = sf.read(wav)
        sf.write(wav, x, fs, subtype="PCM_16")
    with pytest.raises(DataFormatError, match=f"{fs} Hz.*16000 Hz") as exc:
        read_av163_sequence(folder)
    assert exc.value.path.suffix == ".wav"


def test_cav3d_audio_at_another_rate_is_an_error(root):  # noqa: F811 (the imported fixture)
    wav = root / "seq08" / "seq08_MA0.wav"
    x, fs = sf.read(wav)
    sf.write(wav, x, fs // 2, subtype="PCM_24")
    from stnet.data import read_cav3d_sequence

    with pytest.raises(DataFormatError, match=f"{fs // 2} Hz") as exc:
        read_cav3d_sequence(root, 8)
    assert exc.value.path == wav


def test_more_wav_files_than_microphones_is_an_error(folder, rig):
    eight = dataclasses.replace(rig, mics=avgeom.MicArray(rig.mics.positions[:8]))
    with pytest.raises(DataFormatError, match=r"16 .*8 microphones"):
        read_av163_sequence(folder, rig=eight)


def test_a_stereo_wav_does_not_count_as_one_microphone(folder):
    wav = folder / "blobs_array2_mic8.wav"
    x, fs = sf.read(wav)
    sf.write(wav, np.stack([x, x], 1), fs, subtype="PCM_16")
    with pytest.raises(DataFormatError, match="2 channels") as exc:
        read_av163_sequence(folder)
    assert exc.value.path == wav


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_or_inf_in_a_wav_names_the_file_and_sample(folder, bad):
    wav = folder / "blobs_array1_mic4.wav"
    x, fs = sf.read(wav)
    x[100] = bad
    sf.write(wav, x.astype(np.float32), fs, subtype="FLOAT")
    seq = read_av163_sequence(folder)
    with pytest.raises(DataFormatError, match="sample 100") as exc:
        seq.audio.read(0, 1000)
    assert exc.value.path == wav
    seq.audio.read(200, 1000)  # the other samples are fine


# --- frames -----------------------------------------------------------------------------------------------

def test_truncated_jpeg_is_a_bad_frame(folder):
    image = _images(folder)[3]
    data = image.read_bytes()
    image.write_bytes(data[: len(data) // 2])
    assert cv2.imread(str(image)) is not None  # OpenCV decodes it: a grey lower half
    seq = read_av163_sequence(folder)
    with pytest.raises(DataFormatError, match="truncated") as exc:
        seq.frame("cam1", 3)
    assert exc.value.path == image
    assert read_frame(seq, "cam1", 3, (288, 360, 3)) is None  # the tracker's "bad-frame"
    assert read_frame(seq, "cam1", 2, (288, 360, 3)) is not None


def test_jpeg_with_trailing_padding_is_fine(folder):
    image = _images(folder)[3]
    image.write_bytes(image.read_bytes() + b"\x00" * 7)
    assert read_av163_sequence(folder).frame("cam1", 3).shape == (288, 360, 3)


def test_frames_are_addressed_by_their_number(folder):
    images = _images(folder)
    expected = cv2.cvtColor(cv2.imread(str(images[4])), cv2.COLOR_BGR2RGB)
    images[3].unlink()  # 000004.jpg: frame 3
    seq = read_av163_sequence(folder)
    assert seq.num_frames("cam1") == 6
    with pytest.raises(DataFormatError, match="missing"):
        seq.frame("cam1", 3)
    assert np.array_equal(seq.frame("cam1", 4), expected)  # not shifted


def test_frame_numbers_beyond_the_timings_are_an_error(folder):
    images = _images(folder)
    images[3].rename(images[3].with_name("000099.jpg"))  # the count still agrees with the timings
    with pytest.raises(DataFormatError, match="99") as exc:
        read_av163_sequence(folder)
    assert exc.value.path.name == "000099.jpg"


# --- checkpoints ------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def lite_checkpoint(tmp_path_factory) -> Path:
    torch.manual_seed(0)
    return save_checkpoint(STNet(LITE), tmp_path_factory.mktemp("ckpt") / "lite.safetensors")


def _with_config(source: Path, target: Path, **changes) -> Path:
    with safe_open(source, framework="pt") as f:
        header = json.loads(f.metadata()["stnet"])
        tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118
    header["config"].update(changes)
    save_file(tensors, target, metadata={"stnet": json.dumps(header)})
    return target


BAD_CONFIG = [
    ("theta_v", math.nan), ("theta_v", "0.3"), ("theta_v", True),
    ("dropout", 5.0), ("dropout", -0.1), ("dropout", math.nan),
    ("xcorr_scale", 0.0), ("xcorr_scale", math.inf), ("bn_eps", 0.0), ("bn_eps", -1e-6),
    ("bn_momentum", 2.0), ("ln_eps", math.nan), ("template_context", math.inf),
    ("gcf_range", [math.nan, 0.5]), ("gcf_range", [0.1]), ("gcf_range", "ab"),
    ("template_size", True), ("template_size", 10.5), ("template_size", "103"), ("template_size", 0),
    ("search_sizes", [144, 4096, 208]), ("audio_size", 100000), ("crop_size", -120), ("gcf_maps", 1000),
    ("heads", 0), ("channels", [16, 32, 48, 48]), ("channels", 64), ("share_mha", "yes"),
    ("ln_after_sum", 1), ("name", 3), ("position_head", None),
]


@pytest.mark.parametrize(("field", "value"), BAD_CONFIG)
def test_every_config_value_is_checked_on_load(tmp_path, lite_checkpoint, field, value):
    path = _with_config(lite_checkpoint, tmp_path / "bad.safetensors", **{field: value})
    with pytest.raises(CheckpointError, match=field) as exc:
        load_checkpoint(path)
    assert str(path) in str(exc.value)


def test_the_good_config_still_loads(tmp_path, lite_checkpoint):
    path = _with_config(lite_checkpoint, tmp_path / "same.safetensors", theta_v=None)
    assert load_checkpoint(path).config.theta_v is None


def test_loading_the_wrong_kind_of_checkpoint_says_which(tmp_path):
    from stnet.model.checkpoint import load_checkpoint as load

    path = save_checkpoint(GCFNet(LITE), tmp_path / "gcfnet.safetensors")
    with pytest.raises(CheckpointError, match=r"GCFNet.*STNet"):
        load(path, model=STNet)
    assert isinstance(load(path, model=GCFNet), GCFNet)


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_checkpoints_get_normal_permissions(tmp_path, umask):
    old = os.umask(umask)
    try:
        path = save_checkpoint(GCFNet(LITE), tmp_path / "gcfnet.safetensors")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
