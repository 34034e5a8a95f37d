"""Every decision code (D# or B#) the repository cites is explained in docs/decisions.md."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CODE = re.compile(r"\b[DB]\d{1,2}\b")


def test_every_cited_code_is_explained():
    decisions = (ROOT / "docs" / "decisions.md").read_text()
    explained = set(re.findall(r"^\| ([DB]\d{1,2}) \|", decisions, re.MULTILINE))
    assert {"B1", "D1", "D22"} <= explained
    cited: dict[str, str] = {}
    for folder in ("avgeom", "stnet", "calib", "tests", "benchmarks", "docs"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix in (".py", ".md") and path.name != "decisions.md":
                for code in CODE.findall(path.read_text(encoding="utf-8")):
                    cited.setdefault(code, str(path.relative_to(ROOT)))
    for code in CODE.findall((ROOT / "README.md").read_text(encoding="utf-8")):
        cited.setdefault(code, "README.md")
    missing = {code: where for code, where in cited.items() if code not in explained}
    assert not missing, f"codes cited but not in docs/decisions.md (first place each): {missing}"
