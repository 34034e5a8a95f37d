"""`stnet eval`: every method on the sequences and cameras of splits or folders; results.md and results.json."""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np

from .. import evaluate as protocol
from ..atomic import staged_files, write_text
from ..condition_tables import condition_scores, condition_tables, view_labels
from ..data import Sequence
from ..data.av163 import read_av163_sequence
from ..data.view import SequenceView
from ..evaluate import METHODS, axis_table, fused_runs, method_legend, metrics_document, runs, score, tables
from ..model import STNet, load_model
from ..protocols import PROTOCOLS, evaluate_protocol, open_protocol, protocol_tables
from ..sim.pipeline import split_sequences
from ..sim.splits import split_entries
from ..strict_json import loads_strict, to_json
from ..tracker import TrackerConfig
from .track import add_tracker_options, fusion_config, tracker_config

QUICK_FRAMES, QUICK_LEAD = 100, 25
"""`--quick`: frames per view, and how many of them come before the view's first condition frame."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="evaluate every method on a split (tables like the paper's)",
                       description=protocol.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sources", nargs="*", metavar="SOURCE",
                   help="split names or folders: a sequence folder, or a folder holding sequence folders at any "
                        "depth (default: --split)")
    p.add_argument("--split", default="av16.3-sim:test",
                   help="split name, when no SOURCE is given (default: av16.3-sim:test)")
    p.add_argument("--quick", action="store_true",
                   help=f"a smaller selection: one camera per sequence (in turn, preferring labelled ones) and about "
                        f"{QUICK_FRAMES} frames: {QUICK_LEAD} visible ones before its first condition frame and "
                        f"{QUICK_FRAMES - QUICK_LEAD} from it (or the first {QUICK_FRAMES})")
    p.add_argument("--weights", type=Path, default=None, help="STNet checkpoint (default: shipped weights)")
    p.add_argument("--methods", default=",".join(METHODS), help=f"comma-separated subset of {','.join(METHODS)}")
    p.add_argument("--cameras", default=None, help="comma-separated cameras (default: all)")
    p.add_argument("--fuse", action="store_true",
                   help="also fuse each sequence's stnet tracks over its cameras into one 3D track per speaker "
                        "(method stnet-fused, scored on every camera; with --feedback on or single also "
                        "stnet-multicam, each camera's tracker recentred by the others; needs stnet in --methods)")
    add_tracker_options(p)
    p.add_argument("--protocol", choices=tuple(PROTOCOLS), default=None,
                   help="the paper's protocol on your copy of a real corpus (with --data): its test sequences, "
                        "cameras, frame ranges and rules; tables beside the paper's published numbers")
    p.add_argument("--data", type=Path, default=None, metavar="PATH",
                   help="with --protocol: the corpus folder (AV16.3: the folder of the sequence folders; CAV3D: "
                        "the dataset folder)")
    p.add_argument("--sequences", default=None,
                   help="with --protocol: comma-separated subset of its sequences (e.g. seq08,seq11)")
    p.add_argument("--max-frames", type=int, default=None, metavar="N",
                   help="with --protocol: only the first N frames of each range (a quick check)")
    p.add_argument("--merge", nargs="+", type=Path, default=None, metavar="RESULTS",
                   help="run nothing: combine the rows of earlier results.json files (or folders holding one) "
                        "into one results.md and results.json; a later file's rows replace an earlier one's for "
                        "the same sequence, camera and method")
    p.add_argument("--out", type=Path, required=True, help="output folder for results.md and results.json")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> dict:
    with staged_files(args.out, "--out") as out:  # --out checked first; a failure leaves no partial output
        return _merge(args, out) if args.merge else _evaluate(args, out)


def merged_results(files: list[Path]) -> tuple[list[dict], list[dict], list[Path]]:
    """The score rows and per-condition rows of several results.json files (a folder stands for its
    results.json), a later file's replacing an earlier one's for the same (sequence, camera, method);
    with the files read."""
    rows: dict[tuple, dict] = {}
    conditions: dict[tuple, list[dict]] = {}
    paths = []

    def key(r: dict) -> tuple:
        return r.get("sequence"), r.get("camera"), r.get("method")

    for given in files:
        path = given / "results.json" if given.is_dir() else given
        try:
            doc = loads_strict(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise ValueError(f"--merge: cannot read {path} as the results.json of stnet eval ({exc})") from None
        if not isinstance(doc, dict) or not isinstance(doc.get("rows"), list) or not all(
                isinstance(r, dict) and {"sequence", "camera", "method", "persons"} <= r.keys() for r in doc["rows"]):
            raise ValueError(f"--merge: {path} holds no score rows (expected the results.json of stnet eval)")
        paths.append(path)
        fresh: dict[tuple, list[dict]] = {}
        for c in doc.get("conditions") or []:
            if isinstance(c, dict):
                fresh.setdefault(key(c), []).append(c)
        for r in doc["rows"]:
            rows[key(r)] = r
            conditions[key(r)] = fresh.get(key(r), [])
    return list(rows.values()), [c for group in conditions.values() for c in group], paths


def _merge(args: argparse.Namespace, out: Path) -> dict:
    """`run --merge`: one results.md / results.json of the rows of earlier ones."""
    if args.sources:
        raise ValueError(f"--merge combines earlier results and runs nothing: give no SOURCE (got {args.sources})")
    rows, by_condition, paths = merged_results(args.merge)
    md = (f"# merged from {len(paths)} results files\n\n" + "\n".join(f"- {p}" for p in paths) + "\n\n"
          + _score_tables(rows, by_condition))
    doc = {**metrics_document(rows), "conditions": by_condition, "merged_from": [str(p) for p in paths]}
    return _write_results(args, out, md, doc, rows)


def _tracker_line(config: TrackerConfig) -> str:
    """The results header's line on the STNet tracker's settings."""
    return (f"STNet tracker: θ1 {config.theta1}, θ2 {config.theta2}, update/reset {config.update_reset}, "
            f"observer {config.observer}")


def _score_tables(rows: list[dict], by_condition: list[dict]) -> str:
    """Markdown of score rows and per-condition rows: the overall tables, the 3D error per axis, the
    per-condition tables and the method legend."""
    return tables(rows) + axis_table(rows) + condition_tables(by_condition) + "\n" + method_legend(rows)


def _write_results(args: argparse.Namespace, out: Path, md: str, doc: dict, rows: list[dict]) -> dict:
    """results.md and results.json into `out` (staged for --out), `md` printed unless --json."""
    write_text(out / "results.md", md + "\n")
    write_text(out / "results.json", to_json(doc, indent=1) + "\n")
    if not args.json:
        print(md)
    return {"rows": rows, "files": [str(args.out / "results.md"), str(args.out / "results.json")]}


def _evaluate(args: argparse.Namespace, out: Path) -> dict:
    """`run` with the outputs written to `out` (they move to --out when it returns)."""
    methods = tuple(m for m in args.methods.split(",") if m)
    unknown = set(methods) - set(METHODS)
    if unknown:
        raise ValueError(f"--methods: unknown {sorted(unknown)}; expected a subset of {', '.join(METHODS)}")
    if args.fuse and "stnet" not in methods:
        raise ValueError("--fuse fuses the stnet tracks of each camera: add stnet to --methods")
    model = load_model(args.weights) if {"stnet", "vo"} & set(methods) else None
    config = tracker_config(args, model)
    if args.protocol or args.data or args.sequences or args.max_frames is not None:
        return run_protocol(args, methods, model, config, out)
    sources = args.sources or [args.split]
    views = select_views(load_sources(sources), args.cameras.split(",") if args.cameras else None, args.quick)
    rows, by_condition, stnet_runs = [], [], []
    # fused_runs reads stnet_runs only once the single-camera runs are done (a generator starts on first use)
    for r in itertools.chain(runs(views, model, methods, config=config),
                             fused_runs(stnet_runs, model, fusion_config(args), config)):
        if args.fuse and r.method == "stnet":
            stnet_runs.append(r)
        rows.append(score(r.sequence, r.camera, r.tracks, r.method, r.truth))
        by_condition += condition_scores(r.sequence, r.camera, r.tracks, r.method, r.truth,
                                         view_labels(r.sequence, r.camera))
    md = (f"# {', '.join(sources)}{' (quick)' if args.quick else ''}\n\n{_tracker_line(config)}\n\n"
          + _score_tables(rows, by_condition))
    return _write_results(args, out, md, {**metrics_document(rows), "conditions": by_condition}, rows)


def run_protocol(args: argparse.Namespace, methods: tuple[str, ...], model: STNet | None,
                 config: TrackerConfig, out: Path) -> dict:
    """`stnet eval --data PATH --protocol NAME`: the protocol's views, checked complete before anything runs."""
    if args.protocol is None or args.data is None:
        raise ValueError("--protocol and --data go together: --data PATH (your copy of the corpus) "
                         f"--protocol {'|'.join(PROTOCOLS)}")
    if args.sources:
        raise ValueError(f"--protocol: the corpus comes from --data, not from SOURCE ({', '.join(args.sources)})")
    views = open_protocol(args.protocol, args.data, _names(args.sequences), _names(args.cameras), args.max_frames)
    rows = evaluate_protocol(args.protocol, views, model, methods, config)
    complete = args.sequences is None and args.cameras is None and args.max_frames is None
    notes = [f"{v.name} {n}" for v in views for n in v.info.get("protocol_notes", [])]
    shifts = sorted({v.info["session_shift"] for v in views if v.info.get("session_shift")})
    md = (f"# {args.protocol} on {args.data}\n\n{_tracker_line(config)}; "
          f"session pixel shifts: {', '.join(shifts) or 'none found'}"
          f"{'' if complete else '; part of the protocol (--sequences, --cameras or --max-frames)'}\n\n"
          + protocol_tables(args.protocol, rows, complete) + "\n\n" + method_legend(rows)
          + "".join(f"\n\nSync: {n}" for n in notes))
    doc = {"protocol": args.protocol, "data": str(args.data), "complete": complete, "sync_notes": notes,
           "session_shifts": shifts, **metrics_document(rows)}
    return _write_results(args, out, md, doc, rows)


def _names(text: str | None) -> list[str] | None:
    return None if text is None else [t for t in text.split(",") if t]


def load_sources(sources: list[str]) -> list[Sequence]:
    """The sequences of each source in turn: a split name (simulated where missing, `split_sequences`), a
    sequence folder (AV16.3 layout), or a folder searched for sequence folders at any depth."""
    sequences = []
    for source in sources:
        if _is_split(source):
            sequences += split_sequences(source)
            continue
        folder = Path(source)
        if not folder.is_dir():
            raise ValueError(f"{source}: neither a split name nor a folder")
        found = sequence_folders(folder)
        if not found:
            raise ValueError(f"{folder}: no sequence folder in it (expected <name>/<name>_timings_cam<c> files "
                             "of the AV16.3 layout)")
        sequences += [read_av163_sequence(f) for f in found]
    return sequences


def _is_split(name: str) -> bool:
    try:
        split_entries(name)
    except ValueError:
        return False
    return True


def sequence_folders(folder: Path) -> list[Path]:
    """`folder` itself if it is a sequence folder (it holds `<its name>_timings_cam<c>`), else the
    sequence folders below it, in name order."""
    if any(folder.glob(f"{folder.name}_timings_cam*")):
        return [folder]
    return [f for sub in sorted(p for p in folder.iterdir() if p.is_dir()) for f in sequence_folders(sub)]


def select_views(sequences: list[Sequence], cameras: list[str] | None, quick: bool) -> list[tuple[Sequence, str]]:
    """The (sequence, camera) views to run: every camera (or `cameras`) of every sequence; with `quick`,
    one camera per sequence (sequence k its k-th, cyclically, among those with condition labels if any)
    and a view of it that holds the
    `QUICK_LEAD` last frames with someone visible before the first frame any condition labels on that
    camera, and `QUICK_FRAMES - QUICK_LEAD` frames from that one on (the first `QUICK_FRAMES` frames
    when nothing is labelled)."""
    views = []
    for k, seq in enumerate(sequences):
        cams = [c for c in seq.cameras if cameras is None or c in cameras]
        if cameras and not cams:
            raise ValueError(f"--cameras: {seq.name} has none of {', '.join(cameras)} "
                             f"(it has {', '.join(seq.cameras)})")
        if not quick:
            views += [(seq, c) for c in cams]
            continue
        labelled_cams = [c for c in cams if len(view_labels(seq, c))]
        pool = labelled_cams or cams
        cam = pool[k % len(pool)]
        labelled = view_labels(seq, cam).frame
        n = seq.num_frames(cam)
        start = int(labelled.min()) if len(labelled) else 0
        seen = np.flatnonzero(np.any([g.visible[:start] for g in seq.truth(cam).values()], axis=0)) if start \
            else np.zeros(0, dtype=int)
        first = int(seen[-QUICK_LEAD:][0]) if len(seen) else start
        last = min(n, start + QUICK_FRAMES - QUICK_LEAD if len(labelled) else QUICK_FRAMES) - 1
        views.append((SequenceView(seq, {cam: (first, last)}), cam))
    return views
