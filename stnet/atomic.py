"""Output that appears whole or not at all: write under a temporary name, then rename.

Every file and folder stnet writes goes through `atomic_path` (or `write_text`, `staged_files` built on
the same naming): the work happens on a hidden sibling ``.<stem>.<random>.tmp<suffix>`` in the target's
folder (the same file system, so the final `os.replace` is atomic, and the suffix kept, so writers that
pick a format from the extension still do), and an interrupted or failed write leaves nothing behind.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import threading
import uuid
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

from .strict_json import to_json


def _temporary(target: Path) -> Path:
    """A fresh hidden name beside `target`."""
    return target.with_name(f".{target.stem}.{uuid.uuid4().hex[:8]}.tmp{target.suffix}")


def _umask() -> int:
    """The process's file-creation mask."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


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
        if not folder:  # normal permissions whatever the writer chose (safetensors makes its files -rw-------)
            tmp.chmod(0o666 & ~_umask())
        os.replace(tmp, target)
    finally:
        _remove(tmp)


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write `text` to `path` atomically; returns the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


OUTPUTS_LIST = ".stnet-outputs.json"
"""The file in an output folder that names the entries the last run of a command wrote there."""


def plain_name(name: object, what: str) -> str:
    """`name` if it is one plain path component (a file or folder name: not empty, no '/', '\\', ':' or NUL,
    not starting with '.', so neither '.' nor '..'), else ValueError naming `what`. For every name that
    comes from a user or a file and becomes part of a path."""
    if not isinstance(name, str) or not name or name.startswith(".") or any(c in name for c in "/\\:\0") \
            or Path(name).name != name:
        raise ValueError(f"{what}: expected a plain file or folder name (no '/', '\\', ':', no leading '.'), "
                         f"got {name!r}")
    return name


@contextmanager
def staged_files(folder: str | os.PathLike[str], what: str = "out") -> Iterator[Path]:
    """A temporary folder inside the output folder `folder` for one run's outputs.

    Checked at once, before any work: `folder` must be a folder that can be written in, or be creatable
    as one; else ValueError naming `what` (e.g. "--out"). When the block succeeds, each entry written in
    the temporary folder replaces the one of that name in `folder`; the entries that the previous run
    listed in `folder/.stnet-outputs.json` and this run did not write are removed, so no stale output
    stays beside the new ones; the list is rewritten. Other files in `folder` are left alone. Ctrl-C
    waits while the entries move. When the block fails, Ctrl-C included, nothing is moved, and the
    folders this call created are removed again: nothing is left behind.
    """
    folder = Path(folder)
    created = _create_folders(folder, what)
    tmp = _temporary(folder / "staged")
    try:
        tmp.mkdir()
    except OSError as exc:
        _remove_empty(created)
        raise ValueError(f"{what}: cannot write in {folder} ({exc.strerror})") from None
    try:
        yield tmp
        with _interrupts_held():
            _replace_outputs(tmp, folder)
    except BaseException:
        _remove(tmp)
        _remove_empty(created)
        raise
    _remove(tmp)


def _create_folders(folder: Path, what: str) -> list[Path]:
    """Create `folder` and its missing parents; returns those created, innermost first."""
    missing, existing = [], folder
    while not existing.exists() and not existing.is_symlink():
        missing.append(existing)
        existing = existing.parent
    if not existing.is_dir():
        where = "is a file" if existing == folder else f"lies under {existing}, which is a file"
        raise ValueError(f"{what}: {folder} {where}; expected a folder")
    created: list[Path] = []
    for path in reversed(missing):
        try:
            path.mkdir()
        except OSError as exc:
            _remove_empty(created)
            raise ValueError(f"{what}: cannot create {folder} ({exc.strerror})") from None
        created.insert(0, path)
    return created


def _remove_empty(folders: list[Path]) -> None:
    for path in folders:
        with suppress(OSError):
            path.rmdir()


def _replace_outputs(staged: Path, folder: Path) -> None:
    """Move the entries of `staged` into `folder`, remove the previous run's other outputs, list the new."""
    names = sorted(p.name for p in staged.iterdir())
    stale = sorted(_listed_outputs(folder) - set(names))
    aside = _temporary(folder / "old")
    aside.mkdir()
    try:
        for name in stale + names:  # stale entries and folders move aside: os.replace cannot replace a folder
            path = folder / name
            if (path.exists() or path.is_symlink()) and (name in stale or (path.is_dir() and not path.is_symlink())):
                os.replace(path, aside / name)
        for name in names:
            os.replace(staged / name, folder / name)
        write_text(folder / OUTPUTS_LIST, to_json({"written_by": "stnet", "outputs": names}, indent=1) + "\n")
    finally:
        _remove(aside)


def _listed_outputs(folder: Path) -> set[str]:
    """The plain names the previous run listed in `folder/.stnet-outputs.json` (none without a readable list)."""
    try:
        listed = json.loads((folder / OUTPUTS_LIST).read_text()).get("outputs")
    except (OSError, ValueError, AttributeError):
        return set()
    plain = set()
    for name in listed if isinstance(listed, list) else []:
        with suppress(ValueError):
            plain.add(plain_name(name, OUTPUTS_LIST))
    return plain


@contextmanager
def _interrupts_held() -> Iterator[None]:
    """Hold Ctrl-C (SIGINT) and SIGTERM back until the block is done (in the main thread; elsewhere, a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)
