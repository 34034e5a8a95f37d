"""The CAV3D layout, on a small fixture written in the corpus's formats (calibration .mat, sync file, GT)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import soundfile as sf

from avgeom.formats.cav3d import Cav3dCamera, write_cav3d_camera, write_cav3d_mics
from stnet.data import DataFormatError, MissingFilesError, read_cav3d_sequence

FS, FPS = 96000, 15
FRAMES = range(10, 15)  # the frame numbers on disk
SYNC_ROWS = "8 10 40 0 1.5 3.5 0 12 30\n23,0,30,0,0.25,2.25,0,2,28\n"
R = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # looking along +y, image v down = world -z
CENTRE = np.array([2.4, 0.5, 1.2])


def _camera(f: float) -> Cav3dCamera:
    K = np.array([[f, 0, 511.5], [0, f, 383.5], [0, 0, 1]])
    return Cav3dCamera(R, -R @ CENTRE, K, np.array([-0.1, 0.01, 0.0, 0.0, 0.0]), (768, 1024))


def _mouths(rows: int) -> np.ndarray:
    k = np.arange(rows)[:, None]
    mouth = CENTRE + np.hstack([0.05 * k - 0.5, 2.0 + 0.02 * k, 0.1 - 0.01 * k])
    mouth[13] = CENTRE + np.array([3.0, 0.2, 0.0])  # far off to the side: outside the image
    return mouth


def _make_sequence(root: Path, seq: str, channels: int = 8) -> None:
    (root / seq / "cam5").mkdir(parents=True)
    for n in FRAMES:
        image = np.full((768, 1024, 3), 10 * (n - 9), dtype=np.uint8)
        cv2.imwrite(str(root / seq / "cam5" / f"{n:06d}.jpg"), image)
    sf.write(root / seq / f"{seq}_MA0.wav", np.zeros((FS, channels), dtype=np.float32), FS, subtype="PCM_24")
    rows = [f"{r} {r / FPS:.4f} {x!r} {y!r} {z!r}\n" for r, (x, y, z) in enumerate(_mouths(14).tolist(), start=1)]
    (root / seq / f"{seq}_id1.3dmouthgt").write_text("".join(rows))


@pytest.fixture
def root(tmp_path) -> Path:
    write_cav3d_camera(tmp_path / "C5SOT.mat", _camera(800.0))
    write_cav3d_camera(tmp_path / "C5MOT.mat", _camera(700.0))
    angles = np.arange(8) * np.pi / 4
    write_cav3d_mics(tmp_path / "MA0_pos.mat", CENTRE + np.c_[0.1 * np.cos(angles), 0.1 * np.sin(angles),
                                                             np.full(8, -0.48)])
    (tmp_path / "sync").mkdir()
    (tmp_path / "sync" / "CAV3D_AVsync_content.txt").write_text(SYNC_ROWS)
    _make_sequence(tmp_path, "seq08")
    return tmp_path


def test_reads_frames_times_audio_and_calibration(root):
    seq = read_cav3d_sequence(root, 8)
    assert seq.name == "seq08" and seq.cameras == ["cam5"] and list(seq.rig.cameras) == ["cam5"]
    assert float(seq.rig.cameras["cam5"].K[0, 0]) == 800.0  # the SOT calibration for sequences <= 21
    assert np.array_equal(seq.frame_times("cam5"), 1.5 + (np.arange(10, 15) - 10) / FPS)
    assert seq.info["sync"]["tracked"] == (12, 30)
    assert (seq.audio.fs, seq.audio.num_channels, seq.audio.num_samples) == (FS, 8, FS)
    image = seq.frame("cam5", 2)
    assert image.shape == (768, 1024, 3) and abs(int(image[0, 0, 0]) - 30) <= 1
    assert seq.frame_at("cam5", 1.5 + 1.5 / FPS)[0] == 1


def test_ground_truth_is_the_projected_3d_mouth(root):
    seq = read_cav3d_sequence(root, "seq08")
    gt = seq.truth("cam5")["person1"]
    mouths = _mouths(14)
    assert np.array_equal(gt.mouth3d[:4], mouths[[10, 11, 12, 13]])  # row r = frame r - 1
    assert np.isnan(gt.mouth3d[4]).all()  # frame 14: past the file's last row
    camera = seq.rig.cameras["cam5"]
    assert np.array_equal(gt.mouth2d[:4], np.asarray(camera.project(mouths[10:14])))
    assert gt.visible.tolist() == [True, True, True, False, False]
    assert np.isnan(gt.face_box).all() and np.isnan(gt.speaking).all()


def test_mot_sequences_use_the_mot_calibration_and_a_configurable_audio_name(root):
    _make_sequence(root, "seq23")
    (root / "seq23" / "seq23_MA0.wav").rename(root / "seq23" / "array.wav")
    seq = read_cav3d_sequence(root, 23, audio="{seq}/array.wav")
    assert float(seq.rig.cameras["cam5"].K[0, 0]) == 700.0
    assert np.array_equal(seq.frame_times("cam5"), 0.25 + np.arange(10, 15) / FPS)
    (root / "C5MOT.mat").unlink()
    with pytest.raises(KeyError, match=r"seq23 needs camera C5MOT"):
        read_cav3d_sequence(root, 23, audio="{seq}/array.wav")


def test_missing_files_are_listed(root):
    (root / "seq08" / "seq08_MA0.wav").unlink()
    (root / "sync" / "CAV3D_AVsync_content.txt").unlink()
    with pytest.raises(MissingFilesError) as err:
        read_cav3d_sequence(root, 8)
    assert err.value.missing == ["CAV3D_AVsync_content.txt (or sync/CAV3D_AVsync_content.txt)", "seq08/seq08_MA0.wav"]
    with pytest.raises(MissingFilesError, match=r"seq09/cam5/\*\.jpg"):
        read_cav3d_sequence(root, 9)


def test_malformed_inputs_are_named(root):
    sync = root / "sync" / "CAV3D_AVsync_content.txt"
    sync.write_text("7 1 2 0 0 1\n")
    with pytest.raises(DataFormatError, match=r"CAV3D_AVsync_content\.txt: no row for sequence 8"):
        read_cav3d_sequence(root, 8)
    sync.write_text("8 10 x 0 0 1\n")
    with pytest.raises(DataFormatError, match="line 1: column 3: expected a number"):
        read_cav3d_sequence(root, 8)
    sync.write_text(SYNC_ROWS)
    sf.write(root / "seq08" / "seq08_MA0.wav", np.zeros((FS, 4), dtype=np.float32), FS)
    with pytest.raises(DataFormatError, match=r"seq08_MA0\.wav: 4 channels, but the calibration has 8 mics"):
        read_cav3d_sequence(root, 8)
    sf.write(root / "seq08" / "seq08_MA0.wav", np.zeros((FS, 8), dtype=np.float32), FS)
    (root / "seq08" / "seq08_id1.3dmouthgt").write_text("1 0 1.0 2.0\n")
    with pytest.raises(DataFormatError, match=r"seq08_id1.3dmouthgt, line 1: expected at least 5 fields"):
        read_cav3d_sequence(root, 8).truth("cam5")
