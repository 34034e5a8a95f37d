"""`stnet simulate` never writes or removes anything outside its output folder (issue 10): a sequence name
is one plain folder name, `--overwrite` replaces only a folder the simulator wrote, a failure leaves
nothing behind."""

from __future__ import annotations

import argparse

import pytest

from stnet.sim import simulate
from stnet.sim.cli import add_simulate_parser, run_simulate
from stnet.sim.pipeline import VideoJob

FAST = dict(cameras=["cam1"], rt60=0.0, workers=1, progress=False)


@pytest.fixture
def tree(tmp_path):
    """tmp/parent/{keep.txt, out/{other/x.txt}}: what must survive."""
    parent = tmp_path / "parent"
    (parent / "out" / "other").mkdir(parents=True)
    (parent / "keep.txt").write_text("keep")
    (parent / "out" / "other" / "x.txt").write_text("x")
    return parent


def _intact(parent) -> bool:
    return (parent / "keep.txt").read_text() == "keep" and (parent / "out" / "other" / "x.txt").read_text() == "x"


@pytest.mark.parametrize("name", ["..", ".", "../x", "a/b", "", ".hidden"])
def test_a_name_must_be_one_plain_folder_name(tree, name):
    with pytest.raises(ValueError, match="name"):
        simulate("sot-sit", 1, tree / "out", 0.4, name=name, overwrite=True, **FAST)
    assert _intact(tree) and not (tree / "x").exists()
    assert sorted(p.name for p in (tree / "out").iterdir()) == ["other"]


def test_an_absolute_name_writes_nothing(tree, tmp_path):
    outside = tmp_path / "elsewhere"
    with pytest.raises(ValueError, match="name"):
        simulate("sot-sit", 1, tree / "out", 0.4, name=str(outside), overwrite=True, **FAST)
    assert not outside.exists() and _intact(tree)


def test_overwrite_replaces_only_a_simulated_sequence(tree):
    with pytest.raises(ValueError, match="not a sequence written by the simulator"):
        simulate("sot-sit", 1, tree / "out", 0.4, name="other", overwrite=True, **FAST)
    assert _intact(tree)
    first = simulate("sot-sit", 1, tree / "out", 0.4, **FAST)
    again = simulate("sot-sit", 2, tree / "out", 0.4, name=first.name, overwrite=True, **FAST)
    assert again == first and '"seed": 2' in (again / f"{first.name}_simulation.json").read_text()
    assert _intact(tree)


def test_a_failure_leaves_nothing_behind(tmp_path, monkeypatch):
    def broken(self, cam, numbers):
        raise RuntimeError("renderer failed")

    monkeypatch.setattr(VideoJob, "frames", broken)
    out = tmp_path / "new"
    with pytest.raises(RuntimeError, match="renderer failed"):
        simulate("sot-sit", 1, out, 0.4, **FAST)
    assert not out.exists(), "the output folder the run made is removed again"
    assert list(tmp_path.iterdir()) == []


def test_cli_refuses_a_bad_name_in_one_line(tree, capsys):
    parser = argparse.ArgumentParser(prog="stnet")
    add_simulate_parser(parser.add_subparsers())
    args = parser.parse_args(["simulate", "sot-sit", "--out", str(tree / "out"), "--name", "..", "--overwrite",
                              "--duration", "0.4", "--cameras", "cam1", "--workers", "1", "--no-progress"])
    assert run_simulate(args) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("stnet simulate: name:") and "\n" not in err and _intact(tree)
