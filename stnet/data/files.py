"""Helpers shared by the dataset readers and writers: errors, file look-up, text tables.

Numbers that a format stores 1-based are shifted by exactly one in decimal arithmetic (`shift_decimal`),
so that writing a float and reading it back gives the same float, bit for bit.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from decimal import Context, Decimal, InvalidOperation
from pathlib import Path

import numpy as np

_DECIMAL = Context(prec=800, Emin=-999999, Emax=999999)
"""Enough digits for x + 1 to be exact for every finite float64 x (about 17 + 2 * 308 + 25 digits)."""


class DataFormatError(ValueError):
    """A dataset file is malformed: the message names the file (and line) and what was expected."""

    def __init__(self, path: str | Path, problem: str, line: int | None = None) -> None:
        where = f"{path}" if line is None else f"{path}, line {line}"
        super().__init__(f"{where}: {problem}")
        self.path = Path(path)
        self.line = line
        self.problem = problem


class MissingFilesError(FileNotFoundError):
    """Files a layout needs are absent; `missing` lists them all."""

    def __init__(self, folder: str | Path, missing: list[str]) -> None:
        super().__init__(f"{folder}: missing {len(missing)} file(s): " + ", ".join(missing))
        self.folder = Path(folder)
        self.missing = missing


class FileIndex:
    """The files under a folder (recursively), looked up by base name."""

    def __init__(self, folder: Path) -> None:
        if not folder.is_dir():
            raise FileNotFoundError(f"{folder}: not a folder")
        self.folder = folder
        self._by_name: dict[str, list[Path]] = {}
        for path in sorted(folder.rglob("*")):
            self._by_name.setdefault(path.name, []).append(path)

    def find(self, name: str) -> Path | None:
        """The one path named `name`, None if absent; raises if several files share the name."""
        paths = self._by_name.get(name, [])
        if len(paths) > 1:
            raise DataFormatError(self.folder, f"{name} appears {len(paths)} times: {', '.join(map(str, paths))}")
        return paths[0] if paths else None

    def matching(self, pattern: str) -> dict[str, re.Match]:
        """Base names that fully match the regular expression `pattern`, with their matches, sorted."""
        rx = re.compile(pattern)
        return {name: m for name in sorted(self._by_name) if (m := rx.fullmatch(name))}


def natural_key(name: str) -> list:
    """Sort key that orders embedded numbers numerically ("img2" before "img10")."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def shift_decimal(text: str, delta: int) -> str:
    """`text` (a decimal number) plus the integer `delta`, computed exactly in decimal."""
    return str(_DECIMAL.add(Decimal(text), Decimal(delta)))


def format_float(x: float) -> str:
    """Shortest text that reads back as the same float64 ("nan" for NaN)."""
    return "nan" if np.isnan(x) else repr(float(x))


def format_shifted(x: float, delta: int) -> str:
    """`x + delta` as exact decimal text; read back with `parse_shifted(text, -delta)` to get `x` again."""
    return "nan" if np.isnan(x) else shift_decimal(repr(float(x)), delta)


def parse_shifted(text: str, delta: int) -> float:
    """The decimal number `text` plus `delta`, rounded once to float64. Raises ValueError if not a number."""
    try:
        return float(_DECIMAL.add(Decimal(text), Decimal(delta)))
    except InvalidOperation:
        raise ValueError(f"{text!r} is not a number") from None


def read_rows(path: Path, min_fields: int, header: str | None = None) -> Iterator[tuple[int, list[str]]]:
    """(line number, fields) of each non-empty line of a text table, fields split on whitespace or commas.

    Raises DataFormatError naming the line when a row has fewer than `min_fields` fields, or when the
    first line is not `header` (if given).
    """
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError:
        raise DataFormatError(path, "not a text file") from None
    if header is not None and (not lines or lines[0].strip() != header):
        raise DataFormatError(path, f"expected the header {header!r}", 1)
    for number, line in enumerate(lines, start=1):
        if (header is not None and number == 1) or not line.strip():
            continue
        fields = [f for f in re.split(r"[,\s]+", line.strip()) if f]
        if len(fields) < min_fields:
            raise DataFormatError(path, f"expected at least {min_fields} fields, got {len(fields)}: {line!r}", number)
        yield number, fields


def number(path: Path, line: int, field: str, text: str, kind: type = float, delta: int = 0) -> float | int:
    """Parse one field, naming the file, line and field on failure; `delta` shifts floats exactly. A float
    may be nan (unknown), never infinite."""
    try:
        if kind is int:
            return int(text)
        value = parse_shifted(text, delta) if delta else float(text)
    except ValueError:
        raise DataFormatError(path, f"{field}: expected {'an integer' if kind is int else 'a number'}, "
                              f"got {text!r}", line) from None
    if math.isinf(value):
        raise DataFormatError(path, f"{field}: expected a finite number (or nan), got {text!r}", line)
    return value
