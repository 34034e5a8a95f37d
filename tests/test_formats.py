"""Calibration file formats: round trips, the shipped AV16.3 folder, malformed files, load_rig."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

import avgeom
from avgeom.formats import CalibrationFormatError, av163, cav3d


def _make_av163():
    """The repository's tool calib/make_av163.py (not installed, so loaded from its file)."""
    path = Path(__file__).resolve().parents[1] / "calib" / "make_av163.py"
    spec = importlib.util.spec_from_file_location("make_av163", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def av163_folder(tmp_path):
    out = tmp_path / "av163"
    shutil.copytree(avgeom.calibration_folder("av16.3"), out)
    return out


# --- round trips -------------------------------------------------------------------------------------

def test_rad_round_trip(tmp_path):
    K = np.array([[387.0253411229, 0.0, 178.183769287], [0, 424.7346685663, 141.8695294334], [0, 0, 1]])
    kc = np.array([-0.2931432513, 0.0, 0.0051751909, -0.0046263238])
    av163.write_rad(tmp_path / "cam1.rad", K, kc, 0.001)
    K2, kc2, alpha = av163.read_rad(tmp_path / "cam1.rad")
    assert np.array_equal(K, K2) and np.array_equal(kc, kc2) and alpha == 0.001


def test_rad_reads_the_corpus_layout(tmp_path):
    """The corpus layout: `K11 = v` lines, separators, kc1..kc4, and an optional alpha_c line."""
    text = "\n".join([f"K{i}{j} = {v}" for (i, j), v in zip([(i, j) for i in (1, 2, 3) for j in (1, 2, 3)],
                                                             [400, 0, 180, 0, 410, 140, 0, 0, 1])])
    text += "\n\nkc1 = -0.3\nkc2 = 0.1\nkc3 = 1e-3\nkc4 = -2.5E-3\n"
    (tmp_path / "c.rad").write_text(text)
    K, kc, alpha = av163.read_rad(tmp_path / "c.rad")
    assert K[0, 0] == 400 and K[1, 2] == 140 and kc.tolist() == [-0.3, 0.1, 1e-3, -2.5e-3] and alpha == 0.0


def test_pmat_round_trip(tmp_path):
    P = np.random.default_rng(0).normal(size=(3, 4))
    av163.write_pmat(tmp_path / "camera1.Pmat.cal", P)
    assert np.array_equal(av163.read_pmat(tmp_path / "camera1.Pmat.cal"), P)


def test_rigid_and_mic_pos_round_trip(tmp_path):
    A = np.eye(4)
    A[:3, 3] = [0.1, -0.2, 0.3]
    av163.write_rigid(tmp_path / "rigid010203.mat", A)
    assert np.array_equal(av163.read_rigid(tmp_path / "rigid010203.mat"), A)
    mics = np.random.default_rng(1).normal(size=(16, 3))
    av163.write_mic_pos(tmp_path / "gt.mat", mics, cam_pos=np.zeros((3, 3)))
    assert np.array_equal(av163.read_mic_pos(tmp_path / "gt.mat"), mics)


def test_cam_mat_round_trip(tmp_path):
    g = np.random.default_rng(2)
    cams = [av163.Av163Camera(g.normal(size=(3, 4)), np.array([[300.0 + i, 0, 160], [0, 310, 120], [0, 0, 1]]),
                              g.normal(size=4) * 0.01, 0.0) for i in range(3)]
    av163.write_cam_mat(tmp_path / "cam.mat", cams)
    back = av163.read_cam_mat(tmp_path / "cam.mat")
    assert len(back) == 3
    for a, b in zip(cams, back):
        assert np.array_equal(a.pmat, b.pmat) and np.array_equal(a.K, b.K) and np.array_equal(a.kc, b.kc)


def test_cav3d_round_trip(tmp_path):
    R = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))[0]
    cam = cav3d.Cav3dCamera(R, np.array([0.1, 0.2, 2.0]), np.array([[800.0, 0, 512], [0, 800, 384], [0, 0, 1]]),
                            np.array([-0.2, 0.05, 0.001, -0.001, 0.01]), (768, 1024),
                            np.full((10, 12), 255, dtype=np.uint8))
    cav3d.write_cav3d_camera(tmp_path / "C5SOT.mat", cam)
    back = cav3d.read_cav3d_camera(tmp_path / "C5SOT.mat")
    for f in ("R", "T", "K", "kc", "valid_map"):
        assert np.array_equal(getattr(cam, f), getattr(back, f)), f
    assert back.image_size == (768, 1024)
    mics = np.random.default_rng(4).normal(size=(8, 3))
    cav3d.write_cav3d_mics(tmp_path / "MA0_pos.mat", mics)
    assert np.array_equal(cav3d.read_cav3d_mics(tmp_path / "MA0_pos.mat"), mics)


# --- the shipped folder and load_rig ------------------------------------------------------------------

def test_shipped_av163_matches_corpus_figures(av163_data, tmp_path):
    """calib/av163 holds exactly the figures of calibration.json, and regenerating it changes nothing."""
    d = json.loads((av163_data / "calibration.json").read_text())
    folder = avgeom.calibration_folder("av16.3")
    for name, cam in d["cameras"].items():
        c = name.removeprefix("cam")
        assert np.array_equal(av163.read_pmat(folder / f"camera{c}.Pmat.cal"), np.array(cam["Pmat"]))
        K, kc, alpha = av163.read_rad(folder / f"cam{c}.rad")
        assert np.array_equal(K, np.array(cam["K"])) and np.array_equal(kc, cam["kc"]) and alpha == cam["alpha_c"]
    assert np.array_equal(av163.read_rigid(folder / "rigid010203.mat"), np.array(d["align"]))
    mics = np.array(d["microphones"]["array1"] + d["microphones"]["array2"])
    assert np.array_equal(av163.read_mic_pos(folder / "gt.mat"), mics)
    (tmp_path / "regen").mkdir()
    shutil.copyfile(folder / "rig.json", tmp_path / "regen" / "rig.json")  # keeps its non-corpus fields
    _make_av163().write_av163_folder(av163_data / "calibration.json", tmp_path / "regen")
    for f in ("cam1.rad", "camera2.Pmat.cal", "rig.json"):
        assert (tmp_path / "regen" / f).read_text() == (folder / f).read_text()


def test_load_builtin_rig(rig):
    assert sorted(rig.cameras) == ["cam1", "cam2", "cam3"]
    assert rig.mics.positions.shape == (16, 3) and rig.mics.pairs.shape == (120, 2)
    assert rig.fs == 16000 and rig.fps == 25.0
    assert torch.allclose(rig.source_box[0], torch.tensor([-1.8, -7.2, -0.04], dtype=torch.float64))
    assert all(c.width == 360 and c.height == 288 for c in rig.cameras.values())
    # camera centres (derived in the reference notes): cam1 (-1.568, 2.021, 1.400) m
    assert torch.allclose(rig.cameras["cam1"].center, torch.tensor([-1.568, 2.021, 1.400], dtype=torch.float64),
                          atol=1e-3)
    # nominal geometry: radius 0.10 m, centres at y = +-0.4 m
    pos = rig.mics.positions
    assert torch.allclose((pos[:8, :2] - torch.tensor([0.0, 0.4], dtype=torch.float64)).norm(dim=1),
                          torch.full((8,), 0.1, dtype=torch.float64), atol=1e-5)
    assert float(rig.mics.spacing().max()) == pytest.approx(1.0, abs=1e-6)


def test_load_rig_from_user_folder_with_cam_mat(av163_folder, rig):
    """A user's folder in the `cam.mat` form gives the same cameras as the .rad/.Pmat.cal form."""
    cams = [av163.Av163Camera(av163.read_pmat(av163_folder / f"camera{c}.Pmat.cal"),
                              *av163.read_rad(av163_folder / f"cam{c}.rad")) for c in (1, 2, 3)]
    for f in list(av163_folder.glob("camera*.Pmat.cal")) + list(av163_folder.glob("cam*.rad")):
        f.unlink()
    av163.write_cam_mat(av163_folder / "cam.mat", cams)
    user = avgeom.load_rig(av163_folder)
    for name in ("cam1", "cam2", "cam3"):
        assert torch.equal(user.cameras[name].extrinsic, rig.cameras[name].extrinsic)
        assert torch.equal(user.cameras[name].K, rig.cameras[name].K)


def test_load_rig_measured_mics_override_nominal(av163_folder, rig):
    measured = rig.mics.positions.numpy() + 0.003
    av163.write_mic_pos(av163_folder / "gt.mat", measured)
    assert np.array_equal(avgeom.load_rig(av163_folder).mics.positions.numpy(), measured)


def test_load_rig_cav3d_folder(tmp_path):
    cam = cav3d.Cav3dCamera(np.eye(3), np.array([-2.0, -3.0, 1.5]), np.array([[800.0, 0, 512], [0, 800, 384],
                            [0, 0, 1]]), np.array([-0.1, 0.01, 0, 0, 0]), (768, 1024))
    cav3d.write_cav3d_camera(tmp_path / "C5SOT.mat", cam)
    cav3d.write_cav3d_mics(tmp_path / "MA0_pos.mat", np.random.default_rng(0).normal(size=(8, 3)))
    rig = avgeom.load_rig(tmp_path)
    c = rig.cameras["C5SOT"]
    assert (c.width, c.height) == (1024, 768) and len(rig.mics) == 8 and rig.mics.pairs.shape == (28, 2)
    assert rig.fs == 96000 and rig.fps == 15.0


# --- malformed files -----------------------------------------------------------------------------------

def test_missing_line_names_file_and_entry(av163_folder):
    f = av163_folder / "cam2.rad"
    f.write_text("\n".join(line for line in f.read_text().splitlines() if not line.startswith("K23")))
    with pytest.raises(CalibrationFormatError, match=r"cam2\.rad.*K23"):
        avgeom.load_rig(av163_folder)


def test_non_number(av163_folder):
    f = av163_folder / "cam1.rad"
    f.write_text(f.read_text().replace("kc3 = ", "kc3 = x"))
    with pytest.raises(CalibrationFormatError, match=r"cam1\.rad: line \d+: kc3"):
        av163.read_rad(f)
    p = av163_folder / "camera1.Pmat.cal"
    p.write_text(p.read_text().replace("886.67421", "8a6"))
    with pytest.raises(CalibrationFormatError, match=r"camera1\.Pmat\.cal: not a table of numbers"):
        av163.read_pmat(p)


def test_wrong_matrix_shape(av163_folder):
    p = av163_folder / "camera3.Pmat.cal"
    p.write_text("\n".join(p.read_text().splitlines()[:2]) + "\n")
    with pytest.raises(CalibrationFormatError, match=r"camera3\.Pmat\.cal: expected a 3x4 matrix"):
        av163.read_pmat(p)
    av163.write_rigid(av163_folder / "rigid010203.mat", np.eye(3))
    with pytest.raises(CalibrationFormatError, match=r"rigid\.Pmat: expected shape \(4, 4\)"):
        av163.read_rigid(av163_folder / "rigid010203.mat")


def test_singular_matrix(av163_folder):
    P = av163.read_pmat(av163_folder / "camera1.Pmat.cal")
    P[2, :3] = P[0, :3]
    av163.write_pmat(av163_folder / "camera1.Pmat.cal", P)
    with pytest.raises(CalibrationFormatError, match=r"Pmat\[:, :3\]: the matrix is singular"):
        av163.read_pmat(av163_folder / "camera1.Pmat.cal")
    A = np.zeros((4, 4))
    av163.write_rigid(av163_folder / "rigid010203.mat", A)
    with pytest.raises(CalibrationFormatError, match="singular"):
        av163.read_rigid(av163_folder / "rigid010203.mat")


def test_missing_field_and_file(tmp_path, av163_folder):
    import scipy.io

    scipy.io.savemat(str(tmp_path / "gt.mat"), {"gt": {"cam_pos": np.zeros((3, 3))}})
    with pytest.raises(CalibrationFormatError, match=r"gt\.mat: missing gt\.mic_pos \(found: cam_pos\)"):
        av163.read_mic_pos(tmp_path / "gt.mat")
    (tmp_path / "broken.mat").write_bytes(b"not a mat file at all")
    with pytest.raises(CalibrationFormatError, match="not a readable MATLAB"):
        av163.read_rigid(tmp_path / "broken.mat")
    (av163_folder / "rigid010203.mat").unlink()
    with pytest.raises(CalibrationFormatError, match=r"rigid010203\.mat: file not found"):
        avgeom.load_rig(av163_folder)


def test_load_rig_unknown(tmp_path):
    with pytest.raises(FileNotFoundError, match="no calibration found"):
        avgeom.load_rig(tmp_path)
    with pytest.raises(FileNotFoundError, match="neither a built-in rig"):
        avgeom.load_rig("av99")
