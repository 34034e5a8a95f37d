"""The STNet paper's per-sequence AV16.3 settings as data, and a check of the audio lags against a sequence.

Tables keyed by the short sequence name (``"seq08"`` for ``seq08-1p-0100``: `avgeom.sequence_key`), one entry
per camera (cam1, cam2, cam3):

- `LAG_FRAMES`: the reference code's audio lags (`cfgSeqSet`), in 25 Hz video frames (every lag is a
  whole number of frames; lag seconds = frames / 25). Audio sample 0 of the lagged signal lines up with
  video frame 0, i.e. the lag is the time of the first video frame on the audio clock.
- `TIMECODE_LAG_FRAMES`: the same quantity from the corpus timecodes, first timecode - 10 s (the AV3T
  recipe), for the MOT sequences; it fills in seq25 and seq30, which the reference code lacks.
- `START_END`: the tracked frame range (`getSE`), 1-based and inclusive as published.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from avgeom import sequence_key

from ..sequence import Sequence

FPS = 25
CAMERAS = ("cam1", "cam2", "cam3")

LAG_FRAMES: dict[str, tuple[int, int, int]] = {
    "seq01": (146, 152, 181),
    "seq02": (197, 152, 181),
    "seq03": (149, 124, 175),
    "seq08": (120, 140, 131),
    "seq11": (166, 168, 138),
    "seq12": (11, -23, 13),
    "seq18": (58, 45, 83),
    "seq24": (21, -7, 40),
    "seq45": (62, 18, 93),
}

TIMECODE_LAG_FRAMES: dict[str, tuple[int, int, int]] = {
    "seq24": (21, -7, 40),
    "seq25": (87, -9, 59),
    "seq30": (27, 58, 78),
    "seq45": (62, 18, 93),
}

START_END: dict[str, tuple[tuple[int, int, int], tuple[int, int, int]]] = {
    "seq01": ((109, 103, 74), (5314, 5308, 5279)),
    "seq02": ((143, 183, 104), (4425, 4465, 4386)),
    "seq03": ((243, 268, 217), (5742, 5767, 5716)),
    "seq08": ((34, 28, 27), (515, 496, 513)),
    "seq11": ((71, 70, 101), (549, 545, 578)),
    "seq12": ((90, 124, 105), (1150, 1184, 1148)),
    "seq18": ((125, 138, 100), (1326, 1339, 1301)),
    "seq24": ((315, 315, 260), (500, 528, 481)),
    "seq25": ((125, 210, 80), (225, 351, 270)),
    "seq30": ((128, 90, 60), (248, 195, 145)),
    "seq45": ((302, 360, 360), (900, 900, 900)),
}

def _entry(table: Mapping[str, tuple], table_name: str, sequence: str, cam: str) -> tuple[str, int]:
    key = sequence_key(sequence)
    if key not in table:
        raise KeyError(f"{table_name}: no entry for {key}; known: {', '.join(sorted(table))}")
    if cam not in CAMERAS:
        raise KeyError(f"cam: expected one of {', '.join(CAMERAS)}, got {cam!r}")
    return key, CAMERAS.index(cam)


def paper_lag(sequence: str, cam: str) -> float:
    """The reference code's audio lag of `cam` in seconds (time of video frame 0 on the audio clock)."""
    key, c = _entry(LAG_FRAMES, "LAG_FRAMES", sequence, cam)
    return LAG_FRAMES[key][c] / FPS


def start_end(sequence: str, cam: str) -> tuple[int, int]:
    """The tracked frame range of `cam` as 0-based frame indices (first, last), both inclusive."""
    key, c = _entry(START_END, "START_END", sequence, cam)
    return START_END[key][0][c] - 1, START_END[key][1][c] - 1


@dataclass(frozen=True)
class LagCheck:
    """One camera's audio lag: the table's and the measured one (seconds); `agrees` within tolerance."""

    sequence: str
    cam: str
    table_s: float
    measured_s: float
    agrees: bool

    def __str__(self) -> str:
        verdict = "agrees" if self.agrees else "DISAGREES"
        return (f"{self.sequence} {self.cam}: table {self.table_s:+.2f} s, measured {self.measured_s:+.2f} s "
                f"({(self.measured_s - self.table_s) * FPS:+.0f} frames) {verdict}")


def check_lags(sequence: str, measured: Mapping[str, float], tolerance_s: float = 0.5 / FPS) -> list[LagCheck]:
    """Compare measured lags (seconds per camera, e.g. first timecode - 10 s) with `LAG_FRAMES`.

    Cameras without a measurement are skipped. Raises KeyError for a sequence the table lacks.
    """
    checks = []
    for cam, value in measured.items():
        table = paper_lag(sequence, cam)
        checks.append(LagCheck(sequence_key(sequence), cam, table, float(value), abs(value - table) <= tolerance_s))
    return checks


def check_sequence_lags(sequence: Sequence, tolerance_s: float = 0.5 / FPS) -> list[LagCheck]:
    """`check_lags` of a `Sequence` whose frame times come from its timing files (see `av163`)."""
    return check_lags(sequence.name, {cam: sequence.offset(cam) for cam in sequence.cameras if cam in CAMERAS},
                      tolerance_s)
