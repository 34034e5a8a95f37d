"""Pictures of how a tracker did: the error over time beside the quality score and the tracker's state,
and the acoustic maps (the full-image stGCF over the picture, each speaker's vgGCF around it) at a few
frames. Pixels are 0-based, (u, v) = (column, row); times are seconds on the sequence's audio clock.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Patch

from avgeom import AcousticSetup, GCCStream, MapGrid, StGCFStream, image_grid
from avgeom.maps import AcousticMaps

from .atomic import atomic_path
from .baselines._audio import newest_audio_frames
from .data import Sequence as Recording
from .tracker import StreamingTracker
from .tracks import Track

STATE_COLOURS = {"track": "#d9d9d9", "update": "tab:green", "reset": "tab:red", "no-face": "tab:orange",
                 "other": "tab:purple"}
"""Colour of each tracker action / condition in the state strip; a frame's state is shown by its most
telling tag: reset, update, no-face, track, then any other ("bad-frame", "no-audio", "clamped", "lost")."""
MAP_COLOURMAP = "inferno"


def state_category(state: str) -> str:
    """The strip category of a state string such as "no-face+reset" (tags joined by "+")."""
    tags = set(state.split("+"))
    for name in ("reset", "update", "no-face", "track"):
        if name in tags:
            return name
    return "other"


def plot_errors(tracks: Sequence[Track], truth: Mapping[str, np.ndarray], path: str | Path,
                title: str = "", thresholds: tuple[float, float] | None = None) -> Path:
    """One panel per speaker: the image error (px) of its estimate against `truth` {speaker: (F, 2) px,
    NaN where unknown, rows = the camera's frames} over time, its quality q (right axis, 0-1) and a strip
    of the tracker's state (track / update / reset / no-face) under it; `thresholds` (theta1, theta2) are
    drawn on the quality axis. Writes a PNG and returns its path."""
    fig, axes = plt.subplots(len(tracks), 1, figsize=(11, 2.6 * len(tracks) + 0.6), sharex=True, squeeze=False)
    for ax, tr in zip(axes[:, 0], tracks):
        gt = truth.get(tr.speaker)
        error = np.linalg.norm(tr.uv - gt[tr.frames], axis=-1) if gt is not None else np.full(len(tr.frames), np.nan)
        ax.plot(tr.times, error, color="tab:blue", lw=1.2, label="image error (px)")
        finite = error[np.isfinite(error)]
        top = max(10.0, float(finite.max()) * 1.05) if finite.size else 10.0
        ax.set_ylim(-0.16 * top, top)  # room below 0 for the state strip
        ax.set_ylabel("error (px)", color="tab:blue")
        mean = f", mean {finite.mean():.1f} px" if finite.size else ", no ground truth"
        ax.set_title(f"{tr.speaker}{mean}", fontsize=10, loc="left")
        ax.grid(alpha=0.3)
        # the state strip: one bar per frame, below zero error
        dt = float(np.median(np.diff(tr.times))) if len(tr.times) > 1 else 0.04
        cats = [state_category(s) for s in tr.state]
        for cat, colour in STATE_COLOURS.items():
            spans = [(t - dt / 2, dt) for t, c in zip(tr.times, cats) if c == cat]
            if spans:
                ax.broken_barh(spans, (-0.14 * top, 0.1 * top), color=colour, lw=0)
        q = ax.twinx()
        q.plot(tr.times, tr.quality, color="tab:gray", lw=0.9, alpha=0.9, label="quality q")
        for theta, name, dy in zip(thresholds or (), ("θ1 update", "θ2 reset"), (2, -9)):
            q.axhline(theta, color="tab:gray", ls="--", lw=0.7)
            q.annotate(name, (tr.times[0], theta), xytext=(2, dy), textcoords="offset points", fontsize=7,
                       color="tab:gray")
        q.set_ylim(-0.16, 1.0)
        q.set_ylabel("quality q", color="tab:gray")
    legend = [plt.Line2D([], [], color="tab:blue", label="image error (px)"),
              plt.Line2D([], [], color="tab:gray", label="quality q (right axis)")]
    legend += [Patch(color=c, label=f"state: {n}") for n, c in STATE_COLOURS.items()]
    fig.legend(handles=legend, loc="lower center", ncol=len(legend), fontsize=8, frameon=False)
    axes[-1, 0].set_xlabel("time (s, audio clock)")
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return _save(fig, path)


@dataclass
class SpeakerMap:
    """One speaker's vgGCF at one frame: the mean of the chosen maps (ny, nx) on a grid whose first and last
    points are at `extent` (u0, v0, u1, v1) px, its estimate (u, v) and ground truth (u, v) (NaN if unknown)."""

    values: np.ndarray
    extent: tuple[float, float, float, float]
    estimate: tuple[float, float]
    truth: tuple[float, float] = (np.nan, np.nan)


@dataclass
class MapSnapshot:
    """The acoustic picture of one frame: the image (H, W, 3), the full-image stGCF map (ny, nx) at its
    chosen depth over the grid spanning the image, its peak (u, v) and depth (m), and each speaker's map."""

    frame: int
    time: float
    image: np.ndarray
    stgcf: np.ndarray
    peak: tuple[float, float]
    depth: float
    speakers: dict[str, SpeakerMap] = field(default_factory=dict)


def plot_acoustic_maps(snapshots: Sequence[MapSnapshot], path: str | Path, title: str = "") -> Path:
    """One row per snapshot: the frame with the stGCF heat map over it (peak marked), then one close-up per
    speaker with its vgGCF over the search box, its estimate (+) and ground truth (x). Writes a PNG."""
    if not snapshots:
        raise ValueError("snapshots: expected at least one frame to draw")
    speakers = sorted({s for snap in snapshots for s in snap.speakers})
    cols = 1 + len(speakers)
    fig, axes = plt.subplots(len(snapshots), cols, figsize=(4.2 + 2.9 * len(speakers), 3.0 * len(snapshots)),
                             squeeze=False, gridspec_kw={"width_ratios": [1.45] + [1] * len(speakers)})
    for row, snap in zip(axes, snapshots):
        h, w = snap.image.shape[:2]
        ax = row[0]
        ax.imshow(snap.image)
        ax.imshow(_unmasked(snap.stgcf), extent=_edges(snap.stgcf, (0, 0, w - 1, h - 1)), cmap=MAP_COLOURMAP,
                  alpha=0.55, interpolation="bilinear")
        ax.plot(*snap.peak, marker="o", ms=9, mfc="none", mec="cyan", mew=2)
        for name, sm in snap.speakers.items():
            ax.plot(*sm.estimate, "+", color="white", ms=9, mew=2)
            ax.annotate(name, sm.estimate, xytext=(5, -5), textcoords="offset points", color="white", fontsize=7)
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        ax.set_title(f"frame {snap.frame} ({snap.time:.2f} s): stGCF, peak at {snap.depth:.2f} m depth (o)",
                     fontsize=8)
        ax.tick_params(labelsize=7)
        for ax, name in zip(row[1:], speakers):
            sm = snap.speakers.get(name)
            if sm is None:
                ax.axis("off")
                continue
            u0, v0, u1, v1 = sm.extent
            ax.imshow(snap.image)
            ax.imshow(_unmasked(sm.values), extent=_edges(sm.values, sm.extent), cmap=MAP_COLOURMAP, alpha=0.6,
                      interpolation="bilinear")
            ax.plot(*sm.estimate, "+", color="white", ms=10, mew=2)
            if np.isfinite(sm.truth).all():
                ax.plot(*sm.truth, "x", color="lime", ms=8, mew=2)
            ax.set_xlim(u0, u1)
            ax.set_ylim(v1, v0)
            ax.set_title(f"{name}: vgGCF (+ estimate, x truth)", fontsize=8)
            ax.tick_params(labelsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def full_image_maps(sequence: Recording, cam: str, depths: Any, frames: Collection[int] | None = None
                    ) -> Iterator[AcousticMaps | None]:
    """Per video frame of `cam`, the full-image stGCF (120 x 96 grid at `depths` metres, the 15 audio frames
    ending at the frame's time), computed as the audio streams by; None before 15 audio frames exist and,
    when `frames` is given, at the frames not in it."""
    camera = sequence.rig.cameras[cam]
    setup = AcousticSetup.from_rig(sequence.rig)
    stream = GCCStream(setup)
    full = StGCFStream(stream, MapGrid(camera, image_grid(camera.width, camera.height), depths, setup))
    wanted = None if frames is None else set(frames)
    for i, newest in enumerate(newest_audio_frames(sequence, cam, stream, full.m1)):
        yield None if newest is None or (wanted is not None and i not in wanted) else full.at_audio_frame(newest)


class MapRecorder:
    """Keeps the tracker's vgGCF of each speaker at chosen video frames (all when `frames` is None), as
    `StreamingTracker`'s `on_frame` callback: `maps[frame][speaker]` = (mean of the chosen maps (ny, nx)
    float32, extent (u0, v0, u1, v1): the first and last grid points of the search box, px)."""

    def __init__(self, frames: Collection[int] | None = None) -> None:
        self.frames = None if frames is None else set(frames)
        self.maps: dict[int, dict[str, tuple[np.ndarray, tuple[float, float, float, float]]]] = {}

    def __call__(self, frame: int, tracker: StreamingTracker) -> None:
        if self.frames is None or frame in self.frames:
            self.maps[frame] = {s: (m.maps.mean(0).float().numpy(), (x, y, x + size, y + size))
                                for s, (m, (x, y, size)) in tracker.last_maps.items()}


SNAPSHOTS = 4
"""Frames shown in acoustic_maps.png."""


def snapshot_frames(first: int, last: int, count: int = SNAPSHOTS) -> list[int]:
    """`count` video frames spread evenly over frames first..last (fewer if there are fewer)."""
    return sorted({round(float(f)) for f in np.linspace(first + (last - first) / (2 * count), last, count)})


def snapshots(sequence: Recording, cam: str, tracks: Sequence[Track], depths: Any, recorder: MapRecorder,
              truth: Mapping[str, np.ndarray] | None = None) -> list[MapSnapshot]:
    """The `MapSnapshot` of each frame `recorder` kept, at most `SNAPSHOTS` spread over them (frames without
    15 audio frames left out): the
    full-image stGCF, and each speaker's recorded vgGCF with its estimate and ground truth {speaker: (F, 2)}."""
    kept = sorted(recorder.maps)
    if len(kept) > SNAPSHOTS:  # a recorder of every frame (for a video): four of them
        kept = [kept[i] for i in snapshot_frames(0, len(kept) - 1, SNAPSHOTS)]
    full = {i: m for i, m in enumerate(full_image_maps(sequence, cam, depths, kept)) if m is not None}
    out = []
    for frame in sorted(set(full) & set(kept)):
        speakers = {}
        for tr in tracks:
            rows = np.flatnonzero(tr.frames == frame)
            if tr.speaker in recorder.maps[frame] and len(rows):
                values, extent = recorder.maps[frame][tr.speaker]
                gt = (truth or {}).get(tr.speaker)
                speakers[tr.speaker] = SpeakerMap(values, extent, tuple(tr.uv[rows[0]]),
                                                  (np.nan, np.nan) if gt is None else tuple(gt[frame]))
        m = full[frame]
        out.append(MapSnapshot(frame, float(sequence.frame_times(cam)[frame]), sequence.frame(cam, frame),
                               m.maps[0].numpy(), tuple(m.peak_uv.tolist()), m.depth, speakers))
    return out


def plot_trajectories3d(tracks: Sequence[Any], rig: Any, path: str | Path,
                        truth: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None, title: str = "") -> Path:
    """The fused 3D tracks beside the 3D ground truth: left the top view of the room (x, y) with the
    cameras and microphones, right the height z over time, one colour per speaker. `tracks` have
    speaker, times (F,) s and xyz (F, 3) m (`stnet.multicam.FusedTrack`); `truth` {speaker: (times (T,)
    s, mouth (T, 3) m)}. Writes a PNG and returns its path."""
    fig, (top, height) = plt.subplots(1, 2, figsize=(13, 5.6), gridspec_kw={"width_ratios": [1, 1.3]})
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, tr in enumerate(tracks):
        c = colours[i % len(colours)]
        top.plot(tr.xyz[:, 0], tr.xyz[:, 1], "-", color=c, lw=1.2, label=f"{tr.speaker} (fused estimate)")
        height.plot(tr.times, tr.xyz[:, 2], "-", color=c, lw=1.2, label=f"{tr.speaker} (fused estimate)")
        if truth is not None and tr.speaker in truth:
            t, g = truth[tr.speaker]
            top.plot(g[:, 0], g[:, 1], ":", color=c, lw=1.4, label=f"{tr.speaker} (3D ground truth)")
            height.plot(t, g[:, 2], ":", color=c, lw=1.4, label=f"{tr.speaker} (3D ground truth)")
    lo, hi = (b.numpy() for b in rig.source_box)
    top.add_patch(plt.Rectangle(lo[:2], *(hi - lo)[:2], fill=False, ls="--", color="grey"))
    mics = rig.mics.positions.numpy()
    top.scatter(*mics[:, :2].T, s=8, c="k", label="microphones")
    for name, camera in rig.cameras.items():
        top.scatter(*camera.center.numpy()[:2], marker="^", s=70, label=name)
    shown = [tr.xyz[:, :2] for tr in tracks] + [g[:, :2] for _, g in (truth or {}).values()]
    shown += [np.stack([c.center.numpy()[:2] for c in rig.cameras.values()]), mics[:, :2]]
    xy = np.concatenate(shown)
    xy = xy[np.isfinite(xy).all(1)]
    top.set_xlim(xy[:, 0].min() - 0.5, xy[:, 0].max() + 0.5)  # the region with something in it, not the room
    top.set_ylim(xy[:, 1].min() - 0.5, xy[:, 1].max() + 0.5)
    top.set_aspect("equal")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("top view (world)")
    height.set_xlabel("time (s, audio clock)")
    height.set_ylabel("z (m, world)")
    height.set_title("height over time")
    height.grid(alpha=0.3)
    height.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    top.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def _unmasked(values: np.ndarray) -> np.ma.MaskedArray:
    """Grid points outside the source box carry exactly 0: drawn transparent."""
    return np.ma.masked_equal(np.asarray(values), 0.0)


def _edges(values: np.ndarray, extent: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """imshow's (left, right, bottom, top) for a grid (ny, nx) whose first and last points are at `extent`."""
    u0, v0, u1, v1 = extent
    du, dv = (u1 - u0) / max(values.shape[1] - 1, 1) / 2, (v1 - v0) / max(values.shape[0] - 1, 1) / 2
    return u0 - du, u1 + du, v1 + dv, v0 - dv


def _save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return path


__all__ = ["MapRecorder", "MapSnapshot", "SpeakerMap", "full_image_maps", "plot_acoustic_maps", "plot_errors",
           "plot_trajectories3d", "snapshot_frames", "snapshots", "state_category"]
