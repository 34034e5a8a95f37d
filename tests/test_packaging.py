"""Packaging: the calibrations are data of avgeom that no `calib` folder can shadow, a wheel holds them
under avgeom (and no top-level `calib`, and not the repository's tool), `import stnet` without its
extra says what to install, and the version has one source."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import avgeom

REPO = Path(__file__).resolve().parents[1]


def test_a_calib_folder_in_the_working_directory_does_not_shadow_the_calibrations(tmp_path):
    (tmp_path / "calib" / "av163").mkdir(parents=True)
    (tmp_path / "calib" / "__init__.py").write_text("BUILT_IN = {}\n")
    code = "import avgeom; r = avgeom.load_rig('av16.3'); print(sorted(r.cameras), avgeom.calibration_folder('av16.3'))"
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True)
    assert out.stdout.startswith("['cam1', 'cam2', 'cam3']")
    assert str(tmp_path) not in out.stdout


def test_the_wheel_holds_the_calibrations_under_avgeom_only(tmp_path):
    pytest.importorskip("build")
    src = tmp_path / "src"
    for name in ("avgeom", "calib", "stnet"):
        shutil.copytree(REPO / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy(REPO / name, src / name)
    subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "-o", str(tmp_path / "dist"), str(src)],
                   check=True, capture_output=True)
    (wheel,) = (tmp_path / "dist").glob("*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "avgeom/calib/av163/rig.json" in names and "avgeom/calib/av163/camera1.Pmat.cal" in names
    assert "avgeom/calib/cav3d/rig.json" in names
    assert not [n for n in names if n.startswith("calib/")]
    assert not [n for n in names if n.endswith("make_av163.py")]
    top_level = zipfile.ZipFile(wheel).read(next(n for n in names if n.endswith("top_level.txt"))).decode().split()
    assert sorted(top_level) == ["avgeom", "stnet"]
    metadata = zipfile.ZipFile(wheel).read(next(n for n in names if n.endswith("METADATA"))).decode()
    assert f"Version: {avgeom.__version__}" in metadata
    required = sorted(re.findall(r"^Requires-Dist: ([a-z]+)[^;\n]*$", metadata, re.M))
    assert required == ["kornia", "numpy", "scipy", "torch"]  # the geometry library's own dependencies


def test_import_stnet_without_its_extra_says_what_to_install():
    code = ("import importlib.util as u; real = u.find_spec; "
            "u.find_spec = lambda name, *a: None if name == 'cv2' else real(name, *a); import stnet")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode != 0
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("ImportError: stnet needs its extra dependencies (missing: cv2)") and "[stnet]" in last


def test_the_version_has_one_source():
    assert re.fullmatch(r"\d+\.\d+\.\d+", avgeom.__version__)
    assert 'version = { attr = "avgeom._version.__version__" }' in (REPO / "pyproject.toml").read_text()
