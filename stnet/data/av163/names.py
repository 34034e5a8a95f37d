"""The file names of an AV16.3-layout sequence (the package docstring describes each file)."""

from __future__ import annotations

import re
from dataclasses import dataclass

MICS_PER_ARRAY = 8
"""Microphones per circular array; channel 8 (a - 1) + k - 1 is microphone k of array a."""


@dataclass(frozen=True)
class Av163Files:
    """File names of sequence `seq` (cameras and persons by number)."""

    seq: str

    def wav(self, channel: int) -> str:
        return f"{self.seq}_array{channel // MICS_PER_ARRAY + 1}_mic{channel % MICS_PER_ARRAY + 1}.wav"

    def timings(self, c: int) -> str:
        return f"{self.seq}_timings_cam{c}"

    def avi(self, c: int) -> str:
        return f"{self.seq}_cam{c}_divx_audio.avi"

    def jpg_folder(self, c: int) -> str:
        return f"{self.seq}_cam{c}_jpg"

    def mouth2d(self, c: int, p: int) -> str:
        return f"{self.seq}-cam{c}-person{p}-interpolated-reprojected.mouthgt"

    def mouth3d(self, p: int) -> str:
        return f"{self.seq}-person{p}-interpolated.3dmouthgt"

    def boxes(self, c: int, p: int | None) -> str:
        return f"{self.seq}_cam{c}_GT2D.txt" if p is None else f"{self.seq}_cam{c}-person{p}_GT2D.txt"

    def flags(self, c: int, p: int) -> str:
        return f"{self.seq}_cam{c}-person{p}_flags.csv"

    def info(self) -> str:
        return f"{self.seq}_stnet.json"


def numbered(key: str, prefix: str, what: str) -> int:
    m = re.fullmatch(rf"{prefix}(\d+)", str(key))
    if not m:
        raise ValueError(f"{what}: expected names like '{prefix}1', got {key!r}")
    return int(m.group(1))
