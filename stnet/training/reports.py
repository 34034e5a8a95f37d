"""What a stage reports after each epoch: the logs (CSV, JSON) and a validation figure (PNG)."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from ..atomic import atomic_path, write_text
from ..strict_json import to_json


def write_logs(out: Path, history: list[dict[str, float]]) -> None:
    keys = list(dict.fromkeys(k for row in history for k in row))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, keys)
    writer.writeheader()
    writer.writerows(history)
    write_text(out / "log.csv", buf.getvalue())
    write_text(out / "log.json", to_json(history, indent=1))


def validation_figure(path: Path, stage: str, history: list[dict[str, float]], points: np.ndarray) -> None:
    """PNG: training and validation loss per epoch, and predicted against true u and v (crop px) of the
    validation samples of the last epoch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.2))
    epochs = [r["epoch"] for r in history]
    for key, label in (("train_total", "train"), ("val_total", "validation")):
        left.plot(epochs, [r[key] for r in history], "o-", label=label)
    left.set(xlabel="epoch", ylabel="loss", title=f"{stage}: loss", yscale="log")
    left.legend()
    for (col, name), colour in zip(((0, "u"), (1, "v")), ("tab:blue", "tab:orange")):
        right.scatter(points[:, col + 2], points[:, col], s=6, c=colour, label=name, alpha=0.6)
    lim = (min(0.0, float(points.min())), max(120.0, float(points.max())))
    right.plot(lim, lim, "k--", lw=0.8)
    right.set(xlim=lim, ylim=lim, xlabel="true (crop px)", ylabel="predicted (crop px)", aspect="equal",
              title=f"epoch {epochs[-1]}: mean error {history[-1]['val_error_px']:.1f} px")
    right.legend()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=80)
    plt.close(fig)
