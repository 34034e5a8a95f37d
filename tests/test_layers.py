"""The layers import one way: avgeom below the stnet library below stnet.commands (docs/architecture.md)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def imported_modules(path: Path) -> set[str]:
    """The absolute names of the modules `path` imports (relative imports resolved against its package)."""
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            module = ".".join([*base, *([node.module] if node.module else [])])
            names.add(module)
            names |= {f"{module}.{alias.name}" for alias in node.names}  # `from . import x` imports module x
    return names


def test_the_library_never_imports_a_command():
    library = [p for p in (ROOT / "stnet").rglob("*.py")
               if "commands" not in p.relative_to(ROOT).parts and p.name != "__main__.py"]  # `python -m stnet`
    offenders = {str(p.relative_to(ROOT)): sorted(m for m in imported_modules(p) if m.startswith("stnet.commands"))
                 for p in library}
    assert not {p: m for p, m in offenders.items() if m}


def test_avgeom_never_imports_stnet():
    offenders = {str(p.relative_to(ROOT)): sorted(m for m in imported_modules(p) if m.split(".")[0] == "stnet")
                 for p in (ROOT / "avgeom").rglob("*.py")}
    assert not {p: m for p, m in offenders.items() if m}


def test_relative_imports_resolve():
    assert "stnet.commands.track" in imported_modules(ROOT / "stnet" / "commands" / "eval.py")
    assert "stnet.data.media" in imported_modules(ROOT / "stnet" / "data" / "av163" / "reader.py")
