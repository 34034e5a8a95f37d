"""Units and coordinate frames of everything stnet writes, stated once: the ``"units"`` block of its JSON
files and the Table Schema beside each tracks.csv (docs/outputs.md)."""

from __future__ import annotations

from pathlib import Path

from .atomic import write_text
from .strict_json import to_json

PIXELS = ("image pixels, 0-based, (u, v) = (column, row); the centre of the top-left pixel is (0, 0)")
WORLD = ("world metres in the rig's frame (AV16.3: the corpus frame, origin on the table plane midway between "
         "the two microphone arrays, z up)")
CLOCK = "seconds on the sequence's audio clock (t = 0 at the first audio sample)"
FRAME = "0-based index of the camera's video frames"

TRACK_UNITS = {"frames": FRAME, "times": CLOCK, "uv": PIXELS, "xyz": WORLD,
               "quality": "the tracker's quality score q in (0, 1), null without one",
               "state": "what the tracker did: tags joined by '+' (docs/outputs.md)"}
"""The `"units"` block of tracks.json (keys: its per-track arrays)."""

METRIC_UNITS = {
    "mae_px": "mean image error, pixels", "mae_3d_m": "mean 3D error, metres",
    "acc": "% of ground-truth instances with an image error at most half the face-box diagonal",
    "mota": "% (CLEAR-MOT)", "mota_paper": "% (the paper's identity-fixed rule)",
    "motp_px": "mean matched image distance, pixels", "fp": "count", "fn": "count", "ids": "count",
    "persons": "people with ground truth on the camera",
}
"""The `"units"` block of metrics.json and results.json (keys: the score rows')."""

TRACKS_CSV_FIELDS = [
    ("frame", "integer", "", FRAME),
    ("time", "number", "s", CLOCK),
    ("speaker", "string", "", "the tracked person (person<p>), or 'audio' for an audio-only estimate"),
    ("u", "number", "px", "image column, " + PIXELS),
    ("v", "number", "px", "image row, " + PIXELS),
    ("x", "number", "m", "x, " + WORLD),
    ("y", "number", "m", "y, " + WORLD),
    ("z", "number", "m", "z, " + WORLD),
    ("quality", "number", "", TRACK_UNITS["quality"]),
    ("state", "string", "", TRACK_UNITS["state"]),
]
"""Columns of tracks.csv: (name, Table Schema type, unit, description)."""


def write_tracks_schema(csv_path: str | Path) -> Path:
    """Write `<name>.schema.json` beside the tracks CSV `csv_path`: a Frictionless Table Schema
    (https://specs.frictionlessdata.io/table-schema/) naming each column's type, unit and frame."""
    csv_path = Path(csv_path)
    schema = {
        "description": f"{csv_path.name}: one row per video frame and speaker; an empty cell is a value that does "
                       "not exist (e.g. no 3D for an image-only method)",
        "fields": [{"name": n, "type": t, **({"unit": u} if u else {}), "description": d}
                   for n, t, u, d in TRACKS_CSV_FIELDS],
        "missingValues": [""],
        "primaryKey": ["frame", "speaker"],
    }
    return write_text(csv_path.with_name(csv_path.stem + ".schema.json"), to_json(schema, indent=1) + "\n")
