"""`stnet track`: track the speakers of a sequence on one camera (or several, fused in 3D) and write CSV, JSON,
plots and a video.

    stnet track path/to/seq24-2p-0111 --camera cam1 --weights run/stnet.safetensors --out out/
    stnet track path/to/seq24-2p-0111 --cameras cam1,cam2,cam3 --out out/   # one fused 3D track per speaker

The sequence is a folder in the AV16.3 layout (real corpus or `stnet simulate` output), or a CAV3D
sequence given as ROOT::seqNN. Initial boxes default to each person's first ground-truth face box.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from ..atomic import plain_name, staged_files
from ..crops import ImageBox
from ..data import Sequence, default_depths, read_av163_sequence, read_cav3d_sequence
from ..evaluate import ground_truth
from ..model import PAPER_THRESHOLDS, PRESETS, STNet, get_preset, load_model
from ..multicam import FEEDBACK, FusionConfig, track_cameras, write_fused_csv, write_fused_json
from ..observers import OBSERVERS
from ..plots import (
    MapRecorder,
    full_image_maps,
    plot_acoustic_maps,
    plot_errors,
    plot_trajectories3d,
    snapshot_frames,
    snapshots,
)
from ..schema import write_tracks_schema
from ..tracker import TrackerConfig, check_box, initial_boxes, track_sequence
from ..tracks import Track, write_csv, write_json
from ..viz import grey_frame, plot_tracks, readable_frames, write_overlay


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("track", help="track speakers in a sequence", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sequence", help="AV16.3-layout sequence folder, or ROOT::seqNN for CAV3D")
    p.add_argument("--camera", default="cam1", help="camera to track on (default: cam1)")
    p.add_argument("--cameras", default=None, metavar="CAM1,CAM2,...",
                   help="track on each of these cameras and fuse them into one 3D track per speaker (tracks3d.csv, "
                        "tracks3d.json, trajectories3d.png, and one folder of per-camera files each); the first is "
                        "the reference camera whose frames the 3D track follows")
    p.add_argument("--init", action="append", default=[], metavar="SPEAKER=X,Y,W,H",
                   help="initial face box on frame 0 (pixels, 0-based); repeat per speaker")
    p.add_argument("--weights", type=Path, default=None,
                   help="STNet checkpoint (.safetensors); default: the weights shipped with the package")
    add_tracker_options(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--video", action="store_true", help="also write an MP4 overlay")
    p.add_argument("--maps", action="store_true",
                   help="with --video, draw the acoustic maps in it (stGCF over the frame, each speaker's vgGCF)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(run=run)


def add_tracker_options(p: argparse.ArgumentParser) -> None:
    """The STNet tracker switches a user may change from the command line."""
    p.add_argument("--theta1", type=float,
                   help="template update threshold on the quality q (default: the weights' calibrated one, "
                        f"else the paper's {PAPER_THRESHOLDS.theta1})")
    p.add_argument("--theta2", type=float,
                   help="template reset threshold on q (default: the weights' calibrated one, else the paper's "
                        f"{PAPER_THRESHOLDS.theta2})")
    p.add_argument("--thresholds", choices=("weights", "paper"), default="weights",
                   help="weights: θ1, θ2, θv calibrated for the weights (`stnet calibrate`; default); paper: the "
                        f"paper's θ1 {PAPER_THRESHOLDS.theta1}, θ2 {PAPER_THRESHOLDS.theta2} and the preset's θv")
    p.add_argument("--observer", choices=OBSERVERS, default=TrackerConfig.observer,
                   help="visual observer: stnet = STNet's own visual branch, csrt = OpenCV's CSRT checked by it, "
                        "kcf = OpenCV's KCF the same way (fast, weaker where people cross), "
                        "auto = csrt while several speakers are tracked and stnet while one is "
                        f"(default {TrackerConfig.observer}; docs/tracker.md)")
    p.add_argument("--patience", type=int, default=TrackerConfig.patience,
                   help="with --observer csrt or auto: frames in a row with nothing confirming CSRT's box (no "
                        "visual peak, the fused position away from it) before CSRT is set aside until a peak "
                        "appears; 0 = never "
                        f"(default {TrackerConfig.patience})")
    p.add_argument("--reacquire", type=int, default=TrackerConfig.reacquire, metavar="FRAMES",
                   help="after this many frames in a row without a face, and every this many while it lasts, "
                        "search the whole image for the speaker's template and continue at the best match "
                        f"(a lost speaker re-acquired); 0 = off (default {TrackerConfig.reacquire})")
    p.add_argument("--colour-margin", type=float, default=TrackerConfig.colour_margin, metavar="RHO",
                   help="with several speakers: tell them apart by the colour of their clothes (the box under the "
                        "face): a speaker on clothes that match another's better by this Bhattacharyya margin is "
                        "lost, and is searched for where its clothes match; 0 = off "
                        f"(default {TrackerConfig.colour_margin}; docs/tracker.md)")
    p.add_argument("--update-reset", choices=("auto", "on", "off"), default=TrackerConfig.update_reset,
                   help="template update/reset rule: auto = for several speakers only (the paper), on, off")
    p.add_argument("--depth", choices=("ray", "dkmax"), default=TrackerConfig.depth,
                   help="3D depth: ray = the audio along the camera ray through the estimate, smoothed by a 3D "
                        "Kalman filter (default); dkmax = the depth plane of the highest vgGCF peak (the paper)")
    p.add_argument("--feedback", choices=FEEDBACK, default=FusionConfig.feedback,
                   help="with several cameras (track --cameras, eval --fuse): on = a camera whose estimate strays "
                        "from the point the other cameras fix is recentred on it; single = the same while one "
                        "speaker is tracked; off = each camera on its own, fused afterwards "
                        f"(default {FusionConfig.feedback}; docs/tracker.md)")


def tracker_config(args: argparse.Namespace, model: STNet | None) -> TrackerConfig:
    """The `TrackerConfig` of the options `add_tracker_options` added, for `model`'s weights. With
    ``--thresholds paper`` the model's θv is set back to its preset's (the paper's)."""
    paper = args.thresholds == "paper" or model is None
    if args.thresholds == "paper" and model is not None and model.config.name in PRESETS:
        model.config = model.config.replace(theta_v=get_preset(model.config.name).theta_v)
    base = TrackerConfig() if paper else TrackerConfig.for_model(model)  # type: ignore[arg-type]
    theta1 = base.theta1 if args.theta1 is None else args.theta1
    theta2 = base.theta2 if args.theta2 is None else args.theta2
    return dataclasses.replace(base, theta1=theta1, theta2=theta2, update_reset=args.update_reset, depth=args.depth,
                               observer=args.observer, patience=args.patience, reacquire=args.reacquire,
                               colour_margin=args.colour_margin)


def fusion_config(args: argparse.Namespace) -> FusionConfig:
    """The `FusionConfig` of the options `add_tracker_options` added."""
    return FusionConfig(feedback=args.feedback)


def open_sequence(spec: str) -> Sequence:
    """A sequence from a folder (AV16.3 layout) or ROOT::seqNN (CAV3D layout)."""
    if "::" in spec:
        root, seq = spec.split("::", 1)
        return read_cav3d_sequence(root, seq)
    return read_av163_sequence(spec)


def parse_boxes(specs: list[str]) -> dict[str, ImageBox] | None:
    """The --init boxes {speaker: (x, y, w, h)}, or None when none is given."""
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
    if args.cameras is not None:
        return run_cameras(args)
    with staged_files(args.out, "--out") as tmp:  # --out checked first; a failure leaves no partial output
        model = load_model(args.weights)
        sequence = open_sequence(args.sequence)
        if args.camera not in sequence.cameras:
            raise ValueError(f"--camera {args.camera}: the sequence has {', '.join(sequence.cameras)}")
        config, boxes = tracker_config(args, model), parse_boxes(args.init)
        camera = sequence.rig.cameras[args.camera]
        for speaker, box in (boxes or {}).items():
            try:
                check_box(box, camera.width, camera.height)
            except ValueError as exc:
                raise ValueError(f"--init {speaker}={','.join(f'{v:g}' for v in box)}: {exc}") from None
        recorder = map_recorder(sequence, args.camera, boxes, every_frame=args.video and args.maps)
        tracks = track_sequence(model, sequence, args.camera, boxes, config=config, on_frame=recorder)
        files = write_outputs(sequence, args.camera, tracks, tmp, video=args.video, recorder=recorder,
                              video_maps=args.maps, thresholds=(config.theta1, config.theta2))
    summary = {"sequence": sequence.name, "camera": args.camera, "speakers": [t.speaker for t in tracks],
               "frames": int(max(len(t.frames) for t in tracks)),
               "files": [str(args.out / f.name) for f in files],
               "states": {t.speaker: {s: t.state.count(s) for s in sorted(set(t.state))} for t in tracks}}
    if not args.json:
        print(f"tracked {len(tracks)} speaker(s) over {summary['frames']} frames of {sequence.name} {args.camera}")
        for f in summary["files"]:
            print(f"  wrote {f}")
    return summary


def run_cameras(args: argparse.Namespace) -> dict:
    """`stnet track SEQ --cameras cam1,cam2,...`: every camera tracked, then fused (`stnet.multicam`)."""
    cameras = [plain_name(c, "--cameras") for c in args.cameras.split(",") if c]  # each names a folder in --out
    if args.init:
        raise ValueError("--init: initial boxes are per camera; with --cameras each camera starts from the ground "
                         "truth's first face boxes")
    if args.video or args.maps:
        raise ValueError("--video, --maps: not available with --cameras; run one camera with --camera")
    if not cameras or len(set(cameras)) != len(cameras):
        raise ValueError(f"--cameras {args.cameras}: expected distinct camera names separated by commas")
    with staged_files(args.out, "--out") as tmp:
        model = load_model(args.weights)
        sequence = open_sequence(args.sequence)
        missing = [c for c in cameras if c not in sequence.cameras]
        if missing:
            raise ValueError(f"--cameras: {', '.join(missing)} not in the sequence; it has "
                             f"{', '.join(sequence.cameras)}")
        config = tracker_config(args, model)
        result = track_cameras(model, sequence, cameras, config=config, fusion=fusion_config(args))
        fused = result.fused
        meta = {"sequence": sequence.name, "cameras": cameras}
        files = [write_fused_csv(fused, tmp / "tracks3d.csv"), tmp / "tracks3d.schema.json",
                 write_fused_json(fused, tmp / "tracks3d.json", **meta)]
        reference = sequence.truth(fused.reference)
        truth = {p: (sequence.frame_times(fused.reference), g.mouth3d) for p, g in reference.items()}
        files.append(plot_trajectories3d(fused.tracks, sequence.rig, tmp / "trajectories3d.png", truth,
                                         f"{sequence.name}: fused 3D tracks ({', '.join(cameras)})"))
        for cam in cameras:
            (tmp / cam).mkdir()
            write_outputs(sequence, cam, fused.per_camera[cam], tmp / cam, thresholds=(config.theta1, config.theta2))
            write_csv(result.single[cam], tmp / cam / "tracker.csv")
            files.append(tmp / cam)
    summary = {"sequence": sequence.name, "cameras": cameras, "reference_camera": fused.reference,
               "speakers": [t.speaker for t in fused.tracks],
               "frames": int(max((len(t.frames) for t in fused.tracks), default=0)),
               "files": [str(args.out / f.name) for f in files],
               "states": {t.speaker: {s: t.state.count(s) for s in sorted(set(t.state))} for t in fused.tracks}}
    if not args.json:
        print(f"tracked {len(fused.tracks)} speaker(s) on {', '.join(cameras)} of {sequence.name}, fused in 3D over "
              f"{summary['frames']} frames of {fused.reference}")
        for f in summary["files"]:
            print(f"  wrote {f}")
    return summary


def map_recorder(sequence: Sequence, cam: str, boxes: dict | None, every_frame: bool = False) -> MapRecorder:
    """A `MapRecorder` of the tracker's maps at the frames `acoustic_maps.png` shows (four frames spread from
    the last speaker's start to the end), or at every frame for a video with maps."""
    if every_frame:
        return MapRecorder()
    first = 0 if boxes else max(f for f, _ in initial_boxes(sequence, cam).values())
    return MapRecorder(snapshot_frames(first, sequence.num_frames(cam) - 1))


def write_outputs(sequence: Sequence, cam: str, tracks: list[Track], out: Path, video: bool = False,
                  recorder: MapRecorder | None = None, video_maps: bool = False,
                  thresholds: tuple[float, float] | None = None) -> list[Path]:
    """The files of a tracked (sequence, camera) in `out` (docs/outputs.md): tracks.csv with its
    tracks.schema.json, tracks.json, trajectories.png, errors.png (with ground truth), acoustic_maps.png
    (with the `recorder` of the tracking run) and, with `video`, overlay.mp4 (its maps with `video_maps`);
    returns their paths. `thresholds`: the tracker's (theta1, theta2), drawn in errors.png."""
    meta = {"sequence": sequence.name, "camera": cam}
    files = [write_csv(tracks, out / "tracks.csv"), write_tracks_schema(out / "tracks.csv"),
             write_json(tracks, out / "tracks.json", **meta)]
    truth = {p: g.mouth2d for p, g in sequence.truth(cam).items()}
    evaluated = ground_truth(sequence, cam)  # the face-box centres the metrics use
    scored = {p: evaluated.uv[:, k] for k, p in enumerate(evaluated.persons)}
    title = f"{sequence.name} {cam}"
    start = int(min((t.frames[0] for t in tracks if len(t.frames)), default=0))
    shown = next((img for img in readable_frames(sequence, cam, range(start, sequence.num_frames(cam)))
                  if img is not None), None)  # the first readable frame from the tracks' start
    files.append(plot_tracks(grey_frame(sequence, cam) if shown is None else shown, tracks, sequence.rig, cam,
                             out / "trajectories.png", truth, title=title,
                             truth3d={p: g.mouth3d for p, g in sequence.truth(cam).items()}))
    if any(t.speaker in scored for t in tracks):
        files.append(plot_errors(tracks, scored, out / "errors.png", title, thresholds))
    depths = default_depths(sequence, cam)
    if recorder is not None and (shots := snapshots(sequence, cam, tracks, depths, recorder, scored)):
        files.append(plot_acoustic_maps(shots, out / "acoustic_maps.png", f"{title}: acoustic maps"))
    if video:
        full = full_image_maps(sequence, cam, depths) if video_maps else None
        files.append(write_overlay(sequence, cam, tracks, out / "overlay.mp4",
                                   recorder.maps if video_maps and recorder else None, full))
    return files
