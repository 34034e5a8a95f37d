"""Write the AV16.3 calibration folder from the corpus figures in `calibration.json` (a tool of the
repository; it is not installed).

    python calib/make_av163.py path/to/calibration.json calib/av163

writes `cam<c>.rad`, `camera<c>.Pmat.cal`, `rigid010203.mat`, `gt.mat` (field `mic_pos`: the nominal
geometry) and the corpus fields of `rig.json` (image size, rates, source box, microphone provenance,
sessions), i.e. the corpus's own formats, so that `avgeom.load_rig` reads the built-in rig and a user's
download the same way. Fields of an existing `rig.json` that do not come from the corpus figures (the
reference code's depth lists, the simulated room, notes) are kept.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from avgeom.formats.av163 import write_mic_pos, write_pmat, write_rad, write_rigid


def write_av163_folder(calibration_json: Path, out: Path) -> None:
    d = json.loads(Path(calibration_json).read_text())
    out.mkdir(parents=True, exist_ok=True)
    for name, cam in d["cameras"].items():
        c = name.removeprefix("cam")
        write_pmat(out / f"camera{c}.Pmat.cal", np.array(cam["Pmat"]))
        write_rad(out / f"cam{c}.rad", np.array(cam["K"]), np.array(cam["kc"]), cam["alpha_c"])
    write_rigid(out / "rigid010203.mat", np.array(d["align"]))
    mics = np.array(d["microphones"]["array1"] + d["microphones"]["array2"])
    write_mic_pos(out / "gt.mat", mics)
    rb = d["room_bounds_m"]
    path = out / "rig.json"
    rig = json.loads(path.read_text()) if path.is_file() else {}
    rig.update({
        "dataset": "AV16.3",
        "image_size": d["image_size"],
        "video_fps": d["video_fps"],
        "audio_fs": d["audio_fs"],
        "cameras": sorted(d["cameras"]),
        "source_box_m": {"lo": [rb["x"][0], rb["y"][0], rb["z"][0]], "hi": [rb["x"][1], rb["y"][1], rb["z"][1]]},
        "microphones": "gt.mat holds the NOMINAL positions: " + d["provenance"]["microphones"],
        "sequence_session": d["sequence_session"],
    })
    path.write_text(json.dumps(rig, indent=1) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("calibration_json", type=Path)
    ap.add_argument("out", type=Path)
    args = ap.parse_args()
    write_av163_folder(args.calibration_json, args.out)


if __name__ == "__main__":
    main()
