"""Output that appears whole or not at all: write under a temporary name, then rename.

Every file and folder stnet writes goes through `atomic_path` (or `write_text`, `staged_files` built on
the same naming): the work happens on a hidden sibling ``.<stem>.<random>.tmp<suffix>`` in the target's
folder (the same file system, so the final `os.replace` is atomic, and the suffix kept, so writers that
pick a format from the extension still do), and an interrupted or failed write leaves nothing behind.
"""

from __future__ import annotations

import os
import shutil
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _temporary(target: Path) -> Path:
    """A fresh hidden name beside `target`."""
    return target.with_name(f".{target.stem}.{uuid.uuid4().hex[:8]}.tmp{target.suffix}")


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    elif path.exists() or path.is_symlink():
        path.unlink()


@contextmanager
def atomic_path(target: str | os.PathLike[str], *, folder: bool = False, overwrite: bool = True) -> Iterator[Path]:
    """A temporary path beside `target` to write to; it replaces `target` when the block succeeds and is
    removed when it fails.

    folder: yield an empty folder (created) instead of a file path (not created). overwrite: replace an
    existing `target` (a folder is removed first); False raises FileExistsError before anything is written.
    The target's parent folder is created if needed.
    """
    target = Path(target)
    if not overwrite and target.exists():
        raise FileExistsError(f"{target}: already exists (pass overwrite=True to replace it)")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(target)
    if folder:
        tmp.mkdir()
    try:
        yield tmp
        if folder and target.is_dir():
            shutil.rmtree(target)
        os.replace(tmp, target)
    finally:
        _remove(tmp)


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write `text` to `path` atomically; returns the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


@contextmanager
def staged_files(folder: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary folder inside `folder` for a set of outputs: when the block succeeds, each file written
    there is renamed into `folder` (replacing a file of the same name); when it fails, none is."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(folder / "staged")
    tmp.mkdir()
    try:
        yield tmp
        for path in sorted(tmp.iterdir()):
            os.replace(path, folder / path.name)
    finally:
        _remove(tmp)
