"""Bad calibration input: every avgeom reader, fed damaged files, raises `CalibrationFormatError` naming
the file (never another exception type); rig files with unusable facts; cameras that must not be dropped;
rotations that are not rotations; NaN or infinite entries named by file and field."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import avgeom
from avgeom.formats import CalibrationFormatError, av163, cav3d

AV163 = avgeom.calibration_folder("av16.3")


@pytest.fixture
def av163_folder(tmp_path):
    out = tmp_path / "av163"
    shutil.copytree(AV163, out)
    return out


def _cav3d_camera(R=None) -> cav3d.Cav3dCamera:
    return cav3d.Cav3dCamera(np.eye(3) if R is None else R, np.array([-2.0, -3.0, 1.5]),
                             np.array([[800.0, 0, 512], [0, 800, 384], [0, 0, 1]]),
                             np.array([-0.1, 0.01, 0, 0, 0]), (768, 1024))


# --- a camera is never dropped silently ------------------------------------------------------------------

def test_missing_pmat_of_a_camera_with_its_rad_is_an_error(av163_folder):
    (av163_folder / "camera2.Pmat.cal").unlink()
    with pytest.raises(CalibrationFormatError, match=r"camera2\.Pmat\.cal: file not found \(camera cam2 has"):
        avgeom.load_rig(av163_folder)


def test_missing_rad_of_a_camera_with_its_pmat_is_an_error(av163_folder):
    (av163_folder / "cam3.rad").unlink()
    with pytest.raises(CalibrationFormatError, match=r"cam3\.rad: file not found"):
        avgeom.load_rig(av163_folder)


def test_a_camera_listed_in_rig_json_without_files_is_an_error(av163_folder):
    (av163_folder / "camera2.Pmat.cal").unlink()
    (av163_folder / "cam2.rad").unlink()
    with pytest.raises(CalibrationFormatError, match=r"rig\.json: cameras: cam2 listed but their calibration files"):
        avgeom.load_rig(av163_folder)
    info = json.loads((av163_folder / "rig.json").read_text())
    info["cameras"] = ["cam1", "cam3"]
    (av163_folder / "rig.json").write_text(json.dumps(info))
    rig = avgeom.load_rig(av163_folder)  # a rig of two cameras, as its file says
    assert sorted(rig.cameras) == ["cam1", "cam3"]
    with pytest.raises(KeyError, match=r"camera 'cam2': rig 'av163' has cam1, cam3"):
        rig.cameras["cam2"]


# --- rig.json ----------------------------------------------------------------------------------------------

def _edit_rig_json(folder: Path, edit) -> None:
    info = json.loads((folder / "rig.json").read_text())
    info = edit(info)
    (folder / "rig.json").write_text(json.dumps(info))


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: {**d, "video_fps": 0}, r"rig\.json: video_fps: expected a finite number > 0, got 0"),
    (lambda d: {**d, "audio_fs": 0}, r"rig\.json: audio_fs: expected a finite number > 0, got 0"),
    (lambda d: {**d, "audio_fs": -16000}, r"rig\.json: audio_fs: expected a finite number > 0"),
    (lambda d: {**d, "audio_fs": 16000.5}, r"rig\.json: audio_fs: expected a whole number"),
    (lambda d: {**d, "audio_fs": "16k"}, r"rig\.json: audio_fs: expected a finite number > 0, got '16k'"),
    (lambda d: {**d, "image_size": {"height": 288}}, r"rig\.json: image_size\.width: missing"),
    (lambda d: {k: v for k, v in d.items() if k != "video_fps"}, r"rig\.json: video_fps: missing"),
    (lambda d: [d], r"rig\.json: expected a JSON object, got a list"),
    (lambda d: {**d, "source_box_m": [[0, 0, 0], [1, 1, 1]]}, r"rig\.json: source_box_m: expected \{lo"),
    (lambda d: {**d, "source_box_m": {"lo": [1, 0, 0], "hi": [0, 1, 1]}},
     r"rig\.json: source_box_m: expected finite lo < hi"),
    (lambda d: {**d, "depth_lists_m": {"count": 9, "default": "seq99", "sequences": {}}}, r"rig\.json: depth_lists_m"),
    (lambda d: {**d, "cameras": "cam1"}, r"rig\.json: cameras: expected a list"),
])
def test_bad_rig_json_is_named(av163_folder, edit, message):
    _edit_rig_json(av163_folder, edit)
    with pytest.raises(CalibrationFormatError, match=message):
        avgeom.load_rig(av163_folder)


def test_a_folder_without_rig_json_uses_its_corpus_file(av163_folder, rig):
    (av163_folder / "rig.json").unlink()
    user = avgeom.load_rig(av163_folder)
    assert (user.fs, user.fps, user.cameras["cam1"].width) == (rig.fs, rig.fps, 360)
    assert all(np.array_equal(a, b) for a, b in zip(user.source_box, rig.source_box))


# --- CAV3D: rotations and the microphone layout ---------------------------------------------------------------

@pytest.mark.parametrize(("R", "why"), [
    (np.diag([1.0, 1.0, -1.0]), "det R = -1"),  # a reflection
    (np.eye(3) * 1.01, "max .R R.T - I. = 0.0201"),  # scaled
    (np.array([[1.0, 1e-3, 0], [0, 1, 0], [0, 0, 1]]), "max .R R.T - I. = 0.001"),  # sheared
])
def test_cav3d_rotation_must_be_a_rotation(tmp_path, R, why):
    cav3d.write_cav3d_camera(tmp_path / "C5SOT.mat", _cav3d_camera(R))
    with pytest.raises(CalibrationFormatError, match=rf"C5SOT\.mat: camData\.R: expected a rotation.*{why}"):
        cav3d.read_cav3d_camera(tmp_path / "C5SOT.mat")


def test_cav3d_rotation_within_tolerance_is_read(tmp_path):
    R = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))[0]
    R = R * np.sign(np.linalg.det(R))  # det +1
    cav3d.write_cav3d_camera(tmp_path / "C5SOT.mat", _cav3d_camera(R + 1e-8))
    assert np.allclose(cav3d.read_cav3d_camera(tmp_path / "C5SOT.mat").R, R, atol=1e-7)


def test_cav3d_three_microphones_are_read_in_the_corpus_layout(tmp_path):
    """A 3x3 matrix is the corpus layout (one column per mic), never guessed to be one row per mic."""
    mics = np.array([[0.0, 0.1, 0.2], [1.0, 1.1, 1.2], [2.0, 2.1, 2.2]])  # rows are mics
    cav3d.write_cav3d_mics(tmp_path / "MA0_pos.mat", mics)  # stored 3xM
    assert np.array_equal(cav3d.read_cav3d_mics(tmp_path / "MA0_pos.mat"), mics)
    scipy.io.savemat(str(tmp_path / "rows.mat"), {"pos": mics[:, :].repeat(2, axis=0)})  # 6x3: rows
    assert cav3d.read_cav3d_mics(tmp_path / "rows.mat").shape == (6, 3)


# --- NaN and infinite entries: file and field named ---------------------------------------------------------

def test_nan_alpha_c_and_kc_in_cam_mat_are_named(tmp_path):
    cams = [av163.Av163Camera(av163.read_pmat(AV163 / "camera1.Pmat.cal"), *av163.read_rad(AV163 / "cam1.rad"))]
    bad = [cams[0].__class__(cams[0].pmat, cams[0].K, cams[0].kc, float("nan"))]
    av163.write_cam_mat(tmp_path / "cam.mat", bad)
    with pytest.raises(CalibrationFormatError, match=r"cam\.mat: cam\(1\)\.alpha_c: contains NaN"):
        av163.read_cam_mat(tmp_path / "cam.mat")
    kc = cams[0].kc.copy()
    kc[2] = np.inf
    av163.write_cam_mat(tmp_path / "cam.mat", [cams[0].__class__(cams[0].pmat, cams[0].K, kc, 0.0)])
    with pytest.raises(CalibrationFormatError, match=r"cam\.mat: cam\(1\)\.kc: contains NaN or infinite"):
        av163.read_cam_mat(tmp_path / "cam.mat")


def test_infinite_kc_in_rad_is_named(av163_folder):
    f = av163_folder / "cam1.rad"
    text = "\n".join(line if not line.startswith("kc2") else "kc2 = 1e999" for line in f.read_text().splitlines())
    f.write_text(text)
    with pytest.raises(CalibrationFormatError, match=r"cam1\.rad: kc: contains NaN or infinite"):
        av163.read_rad(f)


def test_nan_image_size_in_cav3d_is_named(tmp_path):
    cav3d.write_cav3d_camera(tmp_path / "C5SOT.mat", _cav3d_camera())
    data = scipy.io.loadmat(str(tmp_path / "C5SOT.mat"))
    cd = data["camData"][0, 0]
    scipy.io.savemat(str(tmp_path / "C5SOT.mat"), {"camData": {n: cd[n] for n in cd.dtype.names} | {
        "ImgSize": np.array([np.nan, 1024.0])}})
    with pytest.raises(CalibrationFormatError, match=r"C5SOT\.mat: camData\.ImgSize: expected \[rows, cols\]"):
        cav3d.read_cav3d_camera(tmp_path / "C5SOT.mat")


# --- fuzzing every reader ------------------------------------------------------------------------------------

def _valid_files(folder: Path) -> dict[str, tuple[Path, object]]:
    """name -> (a valid file, its reader)."""
    cams = [av163.Av163Camera(av163.read_pmat(AV163 / f"camera{c}.Pmat.cal"), *av163.read_rad(AV163 / f"cam{c}.rad"))
            for c in (1, 2, 3)]
    av163.write_cam_mat(folder / "cam.mat", cams)
    cav3d.write_cav3d_camera(folder / "C5SOT.mat", _cav3d_camera())
    cav3d.write_cav3d_mics(folder / "MA0_pos.mat", np.random.default_rng(0).normal(size=(8, 3)))
    rig_folder = folder / "rig"
    shutil.copytree(AV163, rig_folder)
    return {
        "rad": (AV163 / "cam1.rad", av163.read_rad),
        "pmat": (AV163 / "camera1.Pmat.cal", av163.read_pmat),
        "rigid": (AV163 / "rigid010203.mat", av163.read_rigid),
        "mic_pos": (AV163 / "gt.mat", av163.read_mic_pos),
        "cam_mat": (folder / "cam.mat", av163.read_cam_mat),
        "cav3d_camera": (folder / "C5SOT.mat", cav3d.read_cav3d_camera),
        "cav3d_mics": (folder / "MA0_pos.mat", cav3d.read_cav3d_mics),
        "rig_json": (rig_folder / "rig.json", lambda path: avgeom.load_rig(path.parent)),
    }


@st.composite
def damage(draw, data: bytes) -> bytes:
    kind = draw(st.sampled_from(["random", "truncate", "flip"]))
    if kind == "random":
        return draw(st.binary(max_size=2 * len(data)))
    if kind == "truncate":
        return data[: draw(st.integers(0, len(data) - 1))]
    out = bytearray(data)
    for _ in range(draw(st.integers(1, 8))):
        i = draw(st.integers(0, len(out) - 1))
        out[i] ^= 1 << draw(st.integers(0, 7))
    return bytes(out)


@pytest.fixture(scope="module")
def valid_files(tmp_path_factory):
    return _valid_files(tmp_path_factory.mktemp("valid"))


READERS = ["rad", "pmat", "rigid", "mic_pos", "cam_mat", "cav3d_camera", "cav3d_mics", "rig_json"]


@pytest.mark.parametrize("reader", READERS)
@settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_damaged_calibration_file_gives_calibration_format_error(valid_files, tmp_path_factory, reader, data):
    path, read = valid_files[reader]
    original = path.read_bytes()
    damaged = data.draw(damage(original))
    folder = tmp_path_factory.mktemp("damaged")
    if reader == "rig_json":
        shutil.copytree(path.parent, folder, dirs_exist_ok=True)
    target = folder / path.name
    target.write_bytes(damaged)
    try:
        read(target)
    except CalibrationFormatError as exc:
        assert path.name in str(exc), str(exc)
