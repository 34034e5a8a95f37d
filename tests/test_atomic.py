"""Atomic output: a file or folder appears whole when the block succeeds, and nothing is left when it fails."""

from __future__ import annotations

import pytest

from stnet.atomic import OUTPUTS_LIST, atomic_path, staged_files, write_text


def test_file_replaces_the_target_only_on_success(tmp_path):
    target = tmp_path / "out" / "tracks.csv"
    with atomic_path(target) as tmp:
        assert tmp.parent == target.parent and tmp.name.startswith(".") and tmp.suffix == ".csv"
        tmp.write_text("new")
        assert not target.exists()  # nothing under the final name before the block ends
    assert target.read_text() == "new"
    with pytest.raises(RuntimeError, match="disk full"), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("disk full")
    assert target.read_text() == "new"  # the old file is untouched
    assert sorted(p.name for p in target.parent.iterdir()) == ["tracks.csv"]  # no temporary file left


def test_folder_replaces_an_existing_folder(tmp_path):
    target = tmp_path / "seq"
    target.mkdir()
    (target / "old.txt").write_text("old")
    with atomic_path(target, folder=True) as tmp:
        assert tmp.is_dir() and not list(tmp.iterdir())
        (tmp / "new.txt").write_text("new")
    assert [p.name for p in target.iterdir()] == ["new.txt"]
    with pytest.raises(FileExistsError, match="already exists"), atomic_path(target, folder=True, overwrite=False):
        pass
    with pytest.raises(ValueError), atomic_path(target, folder=True) as tmp:
        (tmp / "partial.txt").write_text("x")
        raise ValueError("bad input")
    assert [p.name for p in tmp_path.iterdir()] == ["seq"] and [p.name for p in target.iterdir()] == ["new.txt"]


def test_write_text_and_staged_files(tmp_path):
    assert write_text(tmp_path / "a.json", "{}").read_text() == "{}"
    with staged_files(tmp_path) as tmp:
        (tmp / "b.txt").write_text("b")
        (tmp / "a.json").write_text("[]")
        assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == ["a.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([OUTPUTS_LIST, "a.json", "b.txt"])
    assert (tmp_path / "a.json").read_text() == "[]"
    with pytest.raises(OSError), staged_files(tmp_path) as tmp:
        (tmp / "c.txt").write_text("c")
        raise OSError("interrupted")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([OUTPUTS_LIST, "a.json", "b.txt"])
