"""STNet forward cost per tracking step: time, parameters and multiply-accumulates per preset.

One step = one speaker, batch 1, template features cached, all branches (three search scales, audio,
cross-modal attention, heads), in eval mode under torch.inference_mode. Time: the median (and the
fastest) of ``--runs`` steps after ``--warmup`` steps. MACs: counted by forward hooks on every Conv2d
and Linear, the depthwise correlations and the attention cores (2 N_q N_k d per direction); the
template embedding is counted separately ("+ template" is comparable with the reference's 35.4 GMAC at
300/400/500 and 38.2 at 300/402/550, which recompute the template every step).

    python -m benchmarks.bench_model [--presets lite paper reference] [--threads 2] [--runs 50]
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Iterator
from contextlib import contextmanager

import torch
from torch import nn

from benchmarks._timing import run_times
from stnet.model import STNet
from stnet.model.fusion import ScaledDotProductAttention
from stnet.model.visual import DepthwiseXCorr, resize_image


def _macs(module: nn.Module, args: tuple, out: torch.Tensor) -> int:
    if isinstance(module, nn.Conv2d):
        return out.numel() * module.in_channels // module.groups * module.kernel_size[0] * module.kernel_size[1]
    if isinstance(module, nn.Linear):
        return out.numel() * module.in_features
    if isinstance(module, DepthwiseXCorr):
        z = args[0]
        return out.numel() * z.shape[-2] * z.shape[-1]
    q, k, v = args  # ScaledDotProductAttention: (B, h, N, d_k)
    return q.shape[0] * q.shape[1] * q.shape[2] * k.shape[2] * (q.shape[3] + v.shape[3])


@contextmanager
def count_macs(model: nn.Module) -> Iterator[list[int]]:
    """Accumulate the MACs of every counted layer called inside the block into ``total[0]``."""
    total = [0]
    kinds = (nn.Conv2d, nn.Linear, DepthwiseXCorr, ScaledDotProductAttention)

    def hook(module: nn.Module, args: tuple, out: torch.Tensor) -> None:
        total[0] += _macs(module, args, out)

    handles = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, kinds)]
    try:
        yield total
    finally:
        for h in handles:
            h.remove()


def bench(preset: str, device: torch.device, runs: int, warmup: int) -> dict[str, float | int | str]:
    """Parameters, MACs per part and step times of one preset (keys: `COLUMNS`)."""
    torch.manual_seed(0)
    model = STNet(preset).to(device)
    c = model.config
    template = torch.randint(0, 256, (1, 3, c.template_size, c.template_size), dtype=torch.uint8, device=device)
    crop = torch.randint(0, 256, (1, 3, c.crop_size, c.crop_size), dtype=torch.uint8, device=device)
    gcf = torch.rand(1, c.gcf_maps, c.gcf_size, c.gcf_size, device=device) * 0.51 - 0.01
    with model.inference():
        with count_macs(model) as template_macs:
            features = model.embed_template(template)
        with count_macs(model) as step_macs:
            model(features, crop, gcf)
        with count_macs(model) as visual_macs:
            visual = model.visual(features.features, crop)
        scale_macs = []
        for size in c.search_sizes:
            with count_macs(model) as macs:
                model.visual.backbone(resize_image(crop.float(), size))
            scale_macs.append(macs[0])
        with count_macs(model) as audio_macs:
            audio = model.audio(gcf)
        with count_macs(model) as cma_macs:
            model.fusion(visual.fused, audio)
        sync = (lambda: torch.cuda.synchronize(device)) if device.type == "cuda" else None
        times = run_times(lambda: model(features, crop, gcf), runs, warmup, sync)
    return {
        "preset": preset,
        "runs": runs,
        "sizes": f"{c.template_size} / {'/'.join(map(str, c.search_sizes))} / {c.audio_size}",
        "params": sum(p.numel() for p in model.parameters()),
        "median_ms": statistics.median(times) * 1e3,
        "min_ms": min(times) * 1e3,
        "gmac_template": template_macs[0] / 1e9,
        "gmac_scales": "/".join(f"{m / 1e9:.2f}" for m in scale_macs),
        "gmac_corr": (visual_macs[0] - sum(scale_macs)) / 1e9,
        "gmac_audio": audio_macs[0] / 1e9,
        "gmac_cma": cma_macs[0] / 1e9,
        "gmac_heads": (step_macs[0] - visual_macs[0] - audio_macs[0] - cma_macs[0]) / 1e9,
        "gmac_step": step_macs[0] / 1e9,
        "gmac_with_template": (step_macs[0] + template_macs[0]) / 1e9,
    }


COLUMNS = [  # (header, key, format)
    ("preset", "preset", "{}"),
    ("template / search / audio px", "sizes", "{}"),
    ("parameters", "params", "{:,}"),
    ("median ms", "median_ms", "{:.1f}"),
    ("fastest ms", "min_ms", "{:.1f}"),
    ("runs", "runs", "{}"),
    ("GMAC template", "gmac_template", "{:.3f}"),
    ("GMAC search backbones", "gmac_scales", "{}"),
    ("GMAC correlations", "gmac_corr", "{:.4f}"),
    ("GMAC audio", "gmac_audio", "{:.3f}"),
    ("GMAC CMA", "gmac_cma", "{:.3f}"),
    ("GMAC heads", "gmac_heads", "{:.4f}"),
    ("GMAC step", "gmac_step", "{:.3f}"),
    ("GMAC + template", "gmac_with_template", "{:.3f}"),
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presets", nargs="+", default=["lite", "paper", "reference"])
    parser.add_argument("--threads", type=int, default=2, help="CPU threads (default 2)")
    parser.add_argument("--runs", type=int, default=50, help="timed steps per preset (paper/reference: a fifth)")
    parser.add_argument("--warmup", type=int, default=10)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    where = torch.cuda.get_device_name(device) if device.type == "cuda" else f"CPU, {args.threads} threads"
    print(f"STNet forward per tracking step ({where}, batch 1, template cached, torch {torch.__version__})\n")
    print("| " + " | ".join(header for header, _, _ in COLUMNS) + " |")
    print("|---|---|" + "---:|" * (len(COLUMNS) - 2))
    for preset in args.presets:
        runs = args.runs if preset == "lite" else max(3, args.runs // 5)
        row = bench(preset, device, runs, args.warmup if preset == "lite" else 2)
        print("| " + " | ".join(fmt.format(row[key]) for _, key, fmt in COLUMNS) + " |", flush=True)

if __name__ == "__main__":
    main()
