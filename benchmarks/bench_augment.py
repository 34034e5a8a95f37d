"""Speed of training-sample augmentation (`stnet.training.augment`), beside its baseline in the same run.

Rows: `SampleSet` items read plainly (the baseline: what training without --augment does), the same items
through `AugmentedSet` with every probability 0 (the wrapper alone), with the ``--augment`` defaults, and
with each operation alone at probability 1. Samples come from the tests' moving-face scenes at the
preset's input sizes. Time: CPU seconds of this process (robust on a shared machine) and wall seconds,
the median of ``--repeat`` passes. ``--train-step`` adds one training step of each stage (its default batch)
for scale; ``--data SEQ_DIR`` adds sample making (vgGCF included) on a real sequence. The load average is
printed with the table.

    python -m benchmarks.bench_augment [--repeat 5] [--preset lite] [--train-step] [--data SEQ_DIR]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import fields, replace

import torch
from torch.utils.data import Dataset, default_collate

from stnet.data import read_av163_sequence
from stnet.model import STNetConfig, get_preset
from stnet.training import (
    DEFAULTS,
    STAGES,
    AugmentConfig,
    AugmentedSet,
    SampleConfig,
    SampleSet,
    build_task,
    cache_sequences,
    make_shard,
)
from stnet.training.augment import OFF
from stnet.training.settings import Stage
from tests._scenes import MovingFaceSequence


def _times(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Median CPU and wall seconds of `repeat` calls of `fn` after one untimed call."""
    fn()
    cpu, wall = [], []
    for _ in range(repeat):
        c, w = time.process_time(), time.perf_counter()
        fn()
        cpu.append(time.process_time() - c)
        wall.append(time.perf_counter() - w)
    return statistics.median(cpu), statistics.median(wall)


def _read_all(data: Dataset) -> None:
    for i in range(len(data)):  # type: ignore[arg-type]
        data[i]


def augmentation_rows(samples: SampleSet, config: STNetConfig, repeat: int) -> list[tuple[str, float, float]]:
    """(name, samples/s by CPU time, samples/s by wall time) per configuration, the baseline first."""
    n = len(samples)
    probabilities = [f.name for f in fields(AugmentConfig) if f.name.endswith("_p")]
    context = config.template_context
    cases: list[tuple[str, Dataset]] = [("baseline (no augmentation)", samples),
                                        ("AugmentedSet, all p = 0", AugmentedSet(samples, OFF, context)),
                                        ("--augment defaults", AugmentedSet(samples, AugmentConfig(), context))]
    cases += [(f"{p} = 1 alone", AugmentedSet(samples, replace(OFF, **{p: 1.0}), context)) for p in probabilities]
    rows = []
    for name, data in cases:
        cpu, wall = _times(lambda d=data: _read_all(d), repeat)
        rows.append((name, n / cpu, n / wall))
    return rows


def train_step(samples: SampleSet, config: STNetConfig, stage: Stage, repeat: int) -> tuple[int, float, float]:
    """(batch, CPU s, wall s) of one step (forward, backward, optimiser) of `stage` at its default batch."""
    settings = DEFAULTS[stage]
    batch = default_collate([samples[i % len(samples)] for i in range(settings.batch)])
    task = build_task(stage, config, settings)
    task.train()
    optimizer = torch.optim.SGD(task.parameters(), lr=1e-4, momentum=0.9)

    def step() -> None:
        losses, _ = task(batch)
        optimizer.zero_grad()
        losses["total"].backward()
        optimizer.step()

    return (settings.batch, *_times(step, repeat))


def sample_making(folder: str, config: STNetConfig, count: int = 24) -> tuple[int, float, float]:
    """(samples, CPU s, wall s) of `make_shard` on about `count` frames of the first camera and person."""
    seq = read_av163_sequence(folder)
    cam = seq.cameras[0]
    person = sorted(seq.truth(cam))[0]
    step = max(1, seq.num_frames(cam) // count)
    c, w = time.process_time(), time.perf_counter()
    shard = make_shard(seq, cam, person, config, SampleConfig(frame_step=step), seed=1)
    return len(shard["frames"]), time.process_time() - c, time.perf_counter() - w


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5, help="timed passes per row (median)")
    ap.add_argument("--preset", default="lite", help="model preset giving the input sizes (default lite)")
    ap.add_argument("--train-step", action="store_true", help="also time one training step of each stage")
    ap.add_argument("--data", metavar="SEQ_DIR", help="also time sample making on this AV16.3-layout sequence")
    args = ap.parse_args()
    config = get_preset(args.preset)
    with tempfile.TemporaryDirectory() as cache:
        seqs = [MovingFaceSequence("bench-a", seed=0), MovingFaceSequence("bench-b", seed=1)]
        samples = SampleSet(cache_sequences(seqs, cache, config, seed=1))
        rows = augmentation_rows(samples, config, args.repeat)
        load = os.getloadavg()
        print(f"{len(samples)} samples ({args.preset} inputs), median of {args.repeat} passes; "
              f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}, torch threads {torch.get_num_threads()}\n")
        print("| items | samples/s (CPU) | samples/s (wall) | CPU ms per sample |")
        print("|---|---:|---:|---:|")
        for name, cpu, wall in rows:
            print(f"| {name} | {cpu:.0f} | {wall:.0f} | {1000 / cpu:.3f} |")
        if args.train_step:
            steps = {stage: train_step(samples, config, stage, max(1, min(args.repeat, 3))) for stage in STAGES}
            for stage, (b, cpu, wall) in steps.items():
                print(f"| {stage} training step, batch {b} | {b / cpu:.1f} | {b / wall:.1f} | {1000 * cpu / b:.0f} |")
            b, cpu, _ = steps["stnet"]
            extra = 1 / rows[2][1] - 1 / rows[0][1]
            share = f"\nthe --augment defaults add {100 * extra / (cpu / b):.1f} % to an stnet step's CPU s per sample"
    if args.data:
        n, cpu, wall = sample_making(args.data, config)
        print(f"| sample making (vgGCF), {n} samples of {os.path.basename(args.data.rstrip('/'))} | "
              f"{n / cpu:.1f} | {n / wall:.1f} | {1000 * cpu / n:.0f} |")
    if args.train_step:
        print(share)

if __name__ == "__main__":
    main()
