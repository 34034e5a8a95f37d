"""`stnet train`: the training stages from the command line (``stnet train --help``).

Under ``torchrun --nproc-per-node N -m stnet train ...`` the same command trains with N processes.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..data import Sequence, read_av163_sequence
from ..model import get_preset
from ..sim.pipeline import split_sequences
from ..training import DEFAULTS, STAGES, AugmentConfig, SampleConfig, train


def add_parser(sub: argparse._SubParsersAction) -> None:
    d = DEFAULTS
    p = sub.add_parser(
        "train", help="train STNet: visual and GCFNet pre-training, then the whole network",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=(
            "Train the STNet stages on sequences in the AV16.3 layout (with face boxes) or named splits.\n"
            "Stages: visual (Siamese branch, logistic score-map loss), gcfnet (audio CNN, pseudo-label MSE,\n"
            "early stopping), stnet (all branches from the pre-trained ones, position + quality MSE), or all.\n"
            f"Defaults: visual Adam {d['visual'].lr:g} batch {d['visual'].batch}; gcfnet Adam {d['gcfnet'].lr:g} "
            f"batch {d['gcfnet'].batch} patience {d['gcfnet'].patience};\nstnet SGD {d['stnet'].lr:g} momentum "
            f"{d['stnet'].momentum} batch {d['stnet'].batch}, StepLR({d['stnet'].step_size}, {d['stnet'].gamma}); "
            f"{d['stnet'].epochs} epochs each.\n"
            "Writes OUT/samples/ (cached samples), OUT/<stage>/ (checkpoints, log.csv, log.json, validation\n"
            "figures) and OUT/train.json. Run under torchrun for several processes (DDP)."),
        epilog="example: stnet train --stage all --data data/seq01 data/seq02 --preset lite --out runs/lite")
    p.add_argument("--stage", choices=[*STAGES, "all"], default="all", help="stage to run (default: all, in order)")
    p.add_argument("--data", nargs="+", required=True, metavar="DIR",
                   help="sequence folders (AV16.3 layout) or split names such as av16.3-sim:train")
    p.add_argument("--preset", default="lite", help="model preset: lite, paper, reference (default: lite)")
    p.add_argument("--out", required=True, metavar="RUNDIR", help="run folder")
    p.add_argument("--epochs", type=int, help="epochs per stage (default: 50)")
    p.add_argument("--batch", type=int, help="batch per process (default: per stage, see above)")
    p.add_argument("--lr", type=float, help="learning rate of every stage run (default: per stage)")
    p.add_argument("--seed", type=int, default=1, help="seed of samples, split, initialisation, order (default 1)")
    p.add_argument("--resume", action="store_true", help="continue each stage from its last finished epoch")
    p.add_argument("--split", choices=("random", "block"), default="random",
                   help="validation split: random by frame (reference) or the last block of each shard")
    p.add_argument("--val-fraction", type=float, default=0.2, help="validation share (default 0.2)")
    p.add_argument("--frame-step", type=int, default=1, help="use every n-th annotated frame (default 1)")
    p.add_argument("--max-shift", type=float, metavar="PX",
                   help="crop origins keep the face centre within PX of the crop centre per axis (default: "
                        "anywhere the enlarged face fits, the paper); the lite preset's position head reaches "
                        "only the middle of the crop (docs/training.md)")
    p.add_argument("--augment", action="store_true",
                   help="augment the training samples on the fly (translation, scale, template, colour, darkening, "
                        "blur, occlusion, look-alike distractors; the AugmentConfig defaults, docs/training.md); "
                        "never the validation samples")
    p.add_argument("--cache", metavar="DIR", help="sample cache folder (default: RUNDIR/samples)")
    p.add_argument("--got10k", metavar="ROOT", help="GOT-10k root: visual pre-training on its pairs instead")
    p.add_argument("--init-visual", metavar="CKPT", help="visual checkpoint for the stnet stage")
    p.add_argument("--init-gcfnet", metavar="CKPT", help="GCFNet checkpoint for the stnet stage")
    p.add_argument("--init-stnet", metavar="CKPT",
                   help="a whole STNet checkpoint (same preset) to fine-tune in the stnet stage, e.g. the "
                        "shipped weights; instead of --init-visual/--init-gcfnet")
    p.add_argument("--workers", type=int, help="DataLoader worker processes (default 0)")
    p.add_argument("--device", help="cpu or cuda (default: cuda when available)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="print the run summary as JSON")
    p.set_defaults(run=run)


def resolve_data(items: list[str]) -> list[Sequence]:
    """Sequences of --data: existing folders are read as AV16.3-layout sequences, NAME:PART names are
    benchmark splits (`stnet.sim.pipeline.split_sequences`)."""
    sequences: list[Sequence] = []
    for item in items:
        if Path(item).is_dir():
            sequences.append(read_av163_sequence(item))
        elif ":" in item:
            sequences += split_sequences(item)
        else:
            raise FileNotFoundError(f"--data: {item!r} is not a sequence folder or a split name (NAME:PART)")
    return sequences


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Run the stages of `args`; returns the run summary."""
    stages = list(STAGES) if args.stage == "all" else [args.stage]
    given = (("visual", args.init_visual), ("gcfnet", args.init_gcfnet), ("stnet", args.init_stnet))
    init = {k: v for k, v in given if v}
    return train(stages, resolve_data(args.data), get_preset(args.preset),
                 args.out, seed=args.seed, resume=args.resume, split_mode=args.split, val_fraction=args.val_fraction,
                 samples=SampleConfig(frame_step=args.frame_step, max_shift=args.max_shift), cache=args.cache,
                 got10k=args.got10k,
                 settings={"epochs": args.epochs, "batch": args.batch, "lr": args.lr, "workers": args.workers},
                 init=init, progress=not args.no_progress, device=args.device,
                 augment=AugmentConfig(shift_keep=args.max_shift) if args.augment else None)
