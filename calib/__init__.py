"""Dataset calibrations shipped with the toolkit, as package data.

`calib.folder("av16.3")` is the AV16.3 calibration in the corpus's own file formats; load it with
`avgeom.load_rig("av16.3")`.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

BUILT_IN = {"av16.3": "av163"}


def folder(name: str) -> Path:
    """Folder of a built-in calibration (`av16.3`)."""
    key = name.lower().replace("av163", "av16.3")
    if key not in BUILT_IN:
        raise ValueError(f"no built-in calibration {name!r}; built in: {', '.join(BUILT_IN)}")
    return Path(str(resources.files(__name__) / BUILT_IN[key]))
