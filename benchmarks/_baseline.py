"""Baselines from an earlier commit in the same run: a timing snippet runs in a fresh process, either on
this checkout or on a temporary git worktree of a revision, so that each benchmark can print the code
before a change beside the code after it, measured minutes apart on the same machine."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BASELINE = "230643a"
"""The default baseline: the last commit before the speed work on grids, back-projection and vgGCF."""

_BYPASS_EDITABLE = (
    "import sys\n"  # import the baseline's avgeom from PYTHONPATH, not the editable install's finder
    "sys.meta_path[:] = [f for f in sys.meta_path if '__editable__' not in getattr(f, '__module__', '')]\n")


def run_snippet(code: str, checkout: Path | None = None) -> dict:
    """Run `code` (which prints one JSON object on its last line) in a fresh Python process importing the
    installed avgeom, or that of `checkout`; return the object."""
    env = dict(os.environ)
    if checkout is not None:
        env["PYTHONPATH"] = str(checkout)
        code = _BYPASS_EDITABLE + code + f"\nassert avgeom.__file__.startswith({str(checkout)!r})\n"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=checkout or REPO)
    if out.returncode != 0:
        raise RuntimeError(f"benchmark process for {checkout or 'this checkout'} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


@contextmanager
def checkout_of(revision: str) -> Iterator[Path]:
    """A temporary git worktree of `revision`, removed afterwards."""
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "baseline"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(tree), revision],
                       check=True, capture_output=True)
        if not (tree / "avgeom" / "calib").exists():  # installed as avgeom.calib; a plain checkout has calib/
            (tree / "avgeom" / "calib").symlink_to(tree / "calib", target_is_directory=True)
        try:
            yield tree
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], check=True)


def load_average() -> str:
    """The 1, 5 and 15 minute load averages, e.g. "0.52 0.61 0.70" (other jobs on the cores slow torch)."""
    return " ".join(f"{v:.2f}" for v in os.getloadavg())
