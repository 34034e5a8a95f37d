"""`stnet track`: track the speakers of a sequence on one camera and write CSV, JSON, plots and a video.

    stnet track path/to/seq24-2p-0111 --camera cam1 --weights run/stnet.safetensors --out out/

The sequence is a folder in the AV16.3 layout (real corpus or `stnet simulate` output), or a CAV3D
sequence given as ROOT::seqNN. Initial boxes default to each person's first ground-truth face box.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import cv2
import numpy as np

from .data.av163 import read_av163_sequence
from .data.cav3d import read_cav3d_sequence
from .data.sequence import Sequence
from .model import STNet, load_checkpoint
from .tracker import TrackerConfig, read_frame, track_sequence
from .tracks import Track, write_csv, write_json
from .viz import plot_tracks

SHIPPED_WEIGHTS = Path(__file__).parent / "weights" / "stnet-lite.safetensors"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("track", help="track speakers in a sequence", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sequence", help="AV16.3-layout sequence folder, or ROOT::seqNN for CAV3D")
    p.add_argument("--camera", default="cam1", help="camera to track on (default: cam1)")
    p.add_argument("--init", action="append", default=[], metavar="SPEAKER=X,Y,W,H",
                   help="initial face box on frame 0 (pixels, 0-based); repeat per speaker")
    p.add_argument("--weights", type=Path, default=None,
                   help="STNet checkpoint (.safetensors); default: the weights shipped with the package")
    add_tracker_options(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--video", action="store_true", help="also write an MP4 overlay")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(run=run)


def add_tracker_options(p: argparse.ArgumentParser) -> None:
    """The STNet tracker switches a user may change from the command line."""
    p.add_argument("--theta1", type=float, default=TrackerConfig.theta1,
                   help=f"template update threshold on the quality q (default {TrackerConfig.theta1})")
    p.add_argument("--theta2", type=float, default=TrackerConfig.theta2,
                   help=f"template reset threshold on q (default {TrackerConfig.theta2})")
    p.add_argument("--update-reset", choices=("auto", "on", "off"), default=TrackerConfig.update_reset,
                   help="template update/reset rule: auto = for several speakers only (the paper), on, off")


def tracker_config(args: argparse.Namespace) -> TrackerConfig:
    return TrackerConfig(theta1=args.theta1, theta2=args.theta2, update_reset=args.update_reset)


def open_sequence(spec: str) -> Sequence:
    """A sequence from a folder (AV16.3 layout) or ROOT::seqNN (CAV3D layout)."""
    if "::" in spec:
        root, seq = spec.split("::", 1)
        return read_cav3d_sequence(root, seq)
    return read_av163_sequence(spec)


def load_model(weights: Path | None) -> STNet:
    path = weights or SHIPPED_WEIGHTS
    if not path.is_file():
        raise FileNotFoundError(f"weights: {path} does not exist" + (
            "; this install ships no trained weights yet: train some with `stnet train` and pass --weights"
            if weights is None else ""))
    return load_checkpoint(path)


def parse_boxes(specs: list[str]) -> dict[str, tuple[float, float, float, float]] | None:
    boxes = {}
    for spec in specs:
        try:
            speaker, values = spec.split("=", 1)
            box = tuple(float(v) for v in values.split(","))
        except ValueError:
            box = ()
        if len(box) != 4 or box[2] <= 0 or box[3] <= 0:
            raise ValueError(f"--init {spec!r}: expected SPEAKER=X,Y,W,H with W, H > 0 (pixels)")
        boxes[speaker] = box
    return boxes or None


def run(args: argparse.Namespace) -> dict:
    model = load_model(args.weights)
    sequence = open_sequence(args.sequence)
    if args.camera not in sequence.cameras:
        raise ValueError(f"--camera {args.camera}: the sequence has {', '.join(sequence.cameras)}")
    tracks = track_sequence(model, sequence, args.camera, parse_boxes(args.init), config=tracker_config(args))
    # write into a temporary folder first: a failure leaves no partial output
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=args.out) as tmp:
        tmp = Path(tmp)
        files = write_outputs(sequence, args.camera, tracks, tmp, video=args.video)
        for f in files:
            shutil.move(str(f), args.out / f.name)
    summary = {"sequence": sequence.name, "camera": args.camera, "speakers": [t.speaker for t in tracks],
               "frames": int(max(len(t.frames) for t in tracks)),
               "files": [str(args.out / f.name) for f in files],
               "states": {t.speaker: {s: t.state.count(s) for s in sorted(set(t.state))} for t in tracks}}
    if not args.json:
        print(f"tracked {len(tracks)} speaker(s) over {summary['frames']} frames of {sequence.name} {args.camera}")
        for f in summary["files"]:
            print(f"  wrote {f}")
    return summary


def write_outputs(sequence: Sequence, cam: str, tracks: list[Track], out: Path, video: bool = False) -> list[Path]:
    meta = {"sequence": sequence.name, "camera": cam}
    files = [write_csv(tracks, out / "tracks.csv"), write_json(tracks, out / "tracks.json", **meta)]
    truth = {p: g.mouth2d for p, g in sequence.truth(cam).items()}
    start = int(min(t.frames[0] for t in tracks))
    shown = next((img for img in _frames(sequence, cam, range(start, sequence.num_frames(cam))) if img is not None),
                 None)  # the first readable frame from the tracks' start
    files.append(plot_tracks(_grey(sequence, cam) if shown is None else shown, tracks, sequence.rig, cam,
                             out / "trajectories.png", truth, title=f"{sequence.name} {cam}"))
    if video:
        files.append(write_overlay(sequence, cam, tracks, out / "overlay.mp4"))
    return files


def write_overlay(sequence: Sequence, cam: str, tracks: list[Track], path: Path) -> Path:
    """MP4 (mp4v) of the camera's frames with each speaker's estimate and quality drawn on; a frame that
    cannot be read shows the previous one (grey before the first)."""
    camera = sequence.rig.cameras[cam]
    fps = float(sequence.rig.fps)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (camera.width, camera.height))
    if not writer.isOpened():
        raise RuntimeError(f"{path}: OpenCV cannot write MP4 (mp4v) here")
    colours = [(0, 0, 255), (0, 200, 0), (255, 0, 0), (0, 200, 200)]
    by_frame = [{int(f): i for i, f in enumerate(t.frames)} for t in tracks]
    shown = _grey(sequence, cam)
    try:
        for frame, image in enumerate(_frames(sequence, cam, range(sequence.num_frames(cam)))):
            shown = shown if image is None else image  # an unreadable frame shows the previous one
            img = cv2.cvtColor(shown, cv2.COLOR_RGB2BGR)
            for k, (tr, rows) in enumerate(zip(tracks, by_frame)):
                i = rows.get(frame)
                if i is None or not np.isfinite(tr.uv[i]).all():
                    continue
                u, v = (int(np.rint(x)) for x in tr.uv[i])
                cv2.drawMarker(img, (u, v), colours[k % len(colours)], cv2.MARKER_CROSS, 12, 2)
                cv2.putText(img, f"{tr.speaker} q={tr.quality[i]:.2f}", (u + 6, v - 6),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.35, colours[k % len(colours)], 1)
            writer.write(img)
    finally:
        writer.release()
    return path


def _frames(sequence: Sequence, cam: str, indices: range):
    """The frames `indices` of `cam` (RGB uint8), None for those that cannot be read."""
    camera = sequence.rig.cameras[cam]
    return (read_frame(sequence, cam, i, (camera.height, camera.width, 3)) for i in indices)


def _grey(sequence: Sequence, cam: str) -> np.ndarray:
    camera = sequence.rig.cameras[cam]
    return np.full((camera.height, camera.width, 3), 128, np.uint8)
