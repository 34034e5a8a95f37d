"""Reading MATLAB v5 .mat files safely.

`scipy.io.loadmat` trusts a file's element tags: on a damaged file (a reserved data type, an element
longer than its parent) it can crash the interpreter (segmentation fault, seen with scipy 1.17) or
allocate without bound. `load_mat` first walks the file's element tags and checks each against the v5
layout (known data types, sizes inside their parent, numeric data that matches the array's dimensions,
compressed elements inflated under a size cap), and only then hands the file to scipy.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path
from typing import Any

import scipy.io

from .errors import CalibrationFormatError

MAX_INFLATED = 1 << 26
"""Most bytes a compressed element may inflate to (64 MiB; calibration files hold kilobytes)."""

_ITEM_SIZE = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 9: 8, 12: 8, 13: 8, 16: 1, 17: 2, 18: 4}
"""Bytes per item of the v5 numeric and text data types (miINT8 ... miUTF32)."""
_MATRIX, _COMPRESSED = 14, 15
_NUMERIC_CLASSES = set(range(6, 16))  # mxDOUBLE_CLASS ... mxUINT64_CLASS


def load_mat(path: Path) -> dict[str, Any]:
    """The variables of a .mat file (squeezed, structs as objects), or `CalibrationFormatError` naming
    the file for anything that is not a well-formed MATLAB .mat file."""
    if not path.is_file():
        raise CalibrationFormatError(path, "file not found")
    data = path.read_bytes()
    if len(data) >= 128 and data[126:128] in (b"IM", b"MI"):  # v5; v4 files have no such header
        try:
            _check_elements(data[128:], "<" if data[126:128] == b"IM" else ">", 0)
        except (ValueError, struct.error, zlib.error) as exc:
            raise CalibrationFormatError(path, f"not a readable MATLAB .mat file ({exc})") from None
    try:
        return scipy.io.loadmat(str(path), squeeze_me=True, struct_as_record=False)
    except Exception as exc:  # scipy raises several types for a damaged file
        raise CalibrationFormatError(path, f"not a readable MATLAB .mat file ({exc})") from None


def _tags(buf: bytes, order: str) -> list[tuple[int, bytes]]:
    """The (type, payload) of each tagged element in `buf`, sizes checked against `buf`."""
    out, pos = [], 0
    while pos < len(buf):
        if len(buf) - pos < 8:
            raise ValueError(f"{len(buf) - pos} stray bytes after the last element")
        first, second = struct.unpack_from(order + "II", buf, pos)
        if first >> 16:  # small data element: size in the upper half, payload in the next 4 bytes
            kind, size, start, step = first & 0xFFFF, first >> 16, pos + 4, 8
            if size > 4:
                raise ValueError(f"small element of {size} bytes")
        else:
            kind, size, start = first, second, pos + 8
            step = 8 + (size if kind == _COMPRESSED else (size + 7) // 8 * 8)
        if start + size > len(buf):
            raise ValueError(f"element of {size} bytes runs past the end of its container")
        out.append((kind, buf[start:start + size]))
        pos += step
    return out


def _check_elements(buf: bytes, order: str, depth: int) -> None:
    if depth > 32:
        raise ValueError("elements nested too deep")
    for kind, payload in _tags(buf, order):
        if kind == _COMPRESSED:
            inflater = zlib.decompressobj()
            inner = inflater.decompress(payload, MAX_INFLATED)
            if inflater.unconsumed_tail:
                raise ValueError(f"a compressed element inflates past {MAX_INFLATED} bytes")
            _check_elements(inner, order, depth + 1)
        elif kind == _MATRIX:
            _check_matrix(payload, order, depth)
        elif kind not in _ITEM_SIZE:
            raise ValueError(f"unknown data type {kind}")
        elif len(payload) % _ITEM_SIZE[kind]:
            raise ValueError(f"{len(payload)} bytes of data type {kind} is not a whole number of items")


def _check_matrix(payload: bytes, order: str, depth: int) -> None:
    if not payload:
        return  # an empty matrix
    parts = _tags(payload, order)
    if len(parts) < 3 or parts[0][0] != 6 or len(parts[0][1]) != 8 or parts[1][0] != 5:
        raise ValueError("an array without its flags, dimensions and name")
    flags = struct.unpack_from(order + "I", parts[0][1])[0]
    array_class, is_complex = flags & 0xFF, bool(flags & 0x800)
    if array_class == 5:
        raise ValueError("a sparse array (not used by calibration files)")
    dims = struct.unpack(order + f"{len(parts[1][1]) // 4}i", parts[1][1])
    if any(d < 0 for d in dims):
        raise ValueError(f"negative dimensions {dims}")
    count = 1
    for d in dims:
        count *= d
    if count > 8 * len(payload):  # cells, structs, text: at least a byte per item, bounding the work
        raise ValueError(f"dimensions {dims} for {len(payload)} bytes of array")
    if array_class in _NUMERIC_CLASSES and len(parts) != 4 + is_complex:
        raise ValueError(f"a {'complex' if is_complex else 'real'} array with {len(parts) - 3} parts of data")
    for kind, data in parts[3:]:
        if kind == _MATRIX:
            _check_matrix(data, order, depth + 1)
        elif kind not in _ITEM_SIZE:
            raise ValueError(f"unknown data type {kind}")
        elif array_class in _NUMERIC_CLASSES and len(data) != count * _ITEM_SIZE[kind]:
            raise ValueError(f"{len(data)} bytes of data for an array of {count} numbers")
