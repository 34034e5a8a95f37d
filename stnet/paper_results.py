"""The STNet paper's published numbers on the real corpora, for printing beside ours.

Copied from the paper's result tables (Li, Liu, Yang, "STNet: Deep Audio-Visual Fusion Network for
Robust Speaker Tracking", IEEE TMM): AV16.3 single-speaker tracking (seq08, seq11, seq12 x cams 1-3; 2D
MAE px, 3D MAE m), AV16.3 multi-speaker tracking (seq24, seq25, seq30 x cams 1-3; MAE px, MOTA %, MOTP px),
its sound-source-localisation table (the "GCF" row) and CAV3D (subset averages only). Where the paper
prints only an average, there is no per-row value. "STNet*" on CAV3D used an extra detector to re-start
lost speakers.

`PUBLISHED[protocol][kind]` (kind "SOT" or "MOT") = {"rows": {(short sequence, camera): {tracker:
{metric: value}}}, "average": {tracker: {metric: value}}}, metrics named as in our score rows (`mae_px`, `mae_3d_m`,
`mota`, `motp_px`). The averages are the paper's printed ones (its MOT STNet MOTA, 84.10, is not the
mean of its rows, 84.54).
"""

from __future__ import annotations

CAMERAS = ("cam1", "cam2", "cam3")

OUR_COUNTERPART = {"stnet": "STNet", "ao": "AO", "vo": "VO", "gcf": "GCF"}
"""Our method -> the paper's tracker of the same definition (stGCF peak = AO; visual branch = VO)."""

OTHER_TRACKERS = ("MPT", "VK15", "VK15*", "VK16", "Q18", "AV3T", "IGCF", "Q22", "STNet*")
"""Published trackers without a counterpart here, named as in the paper (MPT: the authors' earlier
tracker; AV3T: Qian et al.'s 3D particle filter; STNet*: STNet with an extra detector, CAV3D only)."""


def _rows(sequences: tuple[str, ...], columns: dict[str, dict[str, tuple[float, ...]]]) -> dict:
    """{(seq, cam): {tracker: {metric: value}}} from per-tracker, per-metric values in row order
    (each sequence's cam1, cam2, cam3)."""
    keys = [(s, c) for s in sequences for c in CAMERAS]
    out: dict = {k: {} for k in keys}
    for tracker, metrics in columns.items():
        for metric, values in metrics.items():
            if len(values) != len(keys):
                raise ValueError(f"{tracker} {metric}: {len(values)} values for {len(keys)} rows")
            for k, v in zip(keys, values):
                out[k].setdefault(tracker, {})[metric] = v
    return out


PUBLISHED: dict[str, dict] = {
    "av16.3-sot": {"SOT": {
        "rows": _rows(("seq08", "seq11", "seq12"), {
            "AO": {"mae_px": (25.82, 14.09, 21.09, 22.28, 19.42, 21.81, 35.99, 21.48, 30.14),
                   "mae_3d_m": (0.18, 0.21, 0.19, 0.25, 0.24, 0.26, 0.57, 0.46, 0.53)},
            "VO": {"mae_px": (15.85, 10.55, 9.48, 11.81, 10.98, 12.55, 17.06, 38.50, 57.36)},
            "STNet": {"mae_px": (3.33, 3.23, 3.86, 4.30, 3.30, 3.39, 3.74, 3.61, 3.00),
                      "mae_3d_m": (0.12, 0.13, 0.13, 0.16, 0.10, 0.11, 0.19, 0.17, 0.21)},
            "MPT": {"mae_px": (3.51, 3.69, 4.13, 6.12, 4.25, 5.84, 5.65, 4.89, 3.38)},
            "VK15": {"mae_px": (10.68, 8.12, 9.63, 16.51, 15.16, 15.45, 12.63, 10.48, 15.21)},
            "Q18": {"mae_px": (4.31, 4.66, 5.34, 8.15, 7.48, 6.64, 6.86, 10.67, 9.71),
                    "mae_3d_m": (0.12, 0.11, 0.09, 0.33, 0.14, 0.12, 0.26, 0.17, 0.20)},
            "AV3T": {"mae_px": (4.22, 6.32, 6.32, 9.27, 9.79, 7.72, 10.24, 19.21, 16.01),
                     "mae_3d_m": (0.16, 0.14, 0.10, 0.23, 0.12, 0.14, 0.21, 0.29, 0.32)},
        }),
        "average": {
            "AO": {"mae_px": 23.57, "mae_3d_m": 0.32}, "VO": {"mae_px": 20.46}, "GCF": {"mae_px": 74.28},
            "VK15": {"mae_px": 12.65}, "Q18": {"mae_px": 7.09, "mae_3d_m": 0.17},
            "AV3T": {"mae_px": 9.90, "mae_3d_m": 0.19}, "MPT": {"mae_px": 4.61},
            "STNet": {"mae_px": 3.53, "mae_3d_m": 0.14},
        },
    }},
    "av16.3-mot": {"MOT": {
        "rows": _rows(("seq24", "seq25", "seq30"), {
            "STNet": {"mae_px": (4.26, 5.02, 25.49, 20.79, 6.51, 10.16, 16.33, 4.85, 4.72),
                      "mota": (97.85, 94.16, 61.36, 64.91, 90.49, 82.72, 70.45, 99.53, 99.42),
                      "motp_px": (4.16, 4.24, 4.93, 6.25, 5.13, 6.11, 6.18, 4.63, 4.72)},
            "AO": {"mae_px": (51.36, 42.25, 48.22, 78.74, 37.27, 53.93, 45.83, 86.12, 79.38),
                   "mota": (48.96, 61.65, 46.34, 41.83, 63.68, 48.98, 53.69, 35.60, 39.12),
                   "motp_px": (11.64, 9.28, 10.26, 19.08, 8.12, 15.32, 12.27, 19.04, 15.16)},
            "VO": {"mae_px": (30.24, 28.64, 30.52, 25.23, 31.12, 41.43, 52.62, 32.11, 42.37),
                   "mota": (88.17, 64.15, 65.04, 58.02, 75.70, 56.28, 45.74, 48.58, 58.65),
                   "motp_px": (7.56, 6.84, 9.66, 10.87, 8.82, 9.85, 11.22, 8.99, 6.90)},
        }),
        "average": {
            "AO": {"mae_px": 58.12, "mota": 48.87, "motp_px": 13.35},
            "VO": {"mae_px": 34.92, "mota": 62.26, "motp_px": 8.97},
            "VK15*": {"mae_px": 12.48, "mota": 76.69, "motp_px": 10.79},
            "VK16": {"mae_px": 14.68, "mota": 73.31, "motp_px": 11.12},
            "AV3T": {"mae_px": 14.10, "mota": 82.27, "motp_px": 6.85},
            "IGCF": {"mae_px": 11.51}, "Q22": {"mota": 81.28},
            "STNet": {"mae_px": 10.90, "mota": 84.10, "motp_px": 5.15},
        },
    }},
    "cav3d": {
        "SOT": {"rows": {}, "average": {  # the SOT2 subset, seq14-seq19
            "AO": {"mae_px": 22.47}, "VO": {"mae_px": 9.88}, "MPT": {"mae_px": 9.38}, "AV3T": {"mae_px": 7.70},
            "STNet*": {"mae_px": 7.26}}},
        "MOT": {"rows": {}, "average": {  # seq22-seq26
            "AO": {"mae_px": 46.54}, "VO": {"mae_px": 20.2}, "AV3T": {"mae_px": 10.10}, "STNet*": {"mae_px": 12.38}}},
    },
}
