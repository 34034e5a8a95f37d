"""Pictures and videos: the rig in the room with the cameras' depth planes, tracks over an image and a top
view, and an MP4 overlay of the tracks on a sequence's frames."""

from __future__ import annotations

from collections.abc import Collection, Iterable, Iterator, Mapping
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from avgeom import Rig, image_grid

from .atomic import atomic_path
from .data import Sequence
from .tracker import read_frame
from .tracks import Track

CAMERA_COLOURS = {"cam1": "tab:red", "cam2": "tab:green", "cam3": "tab:blue"}


def plane_outline(rig: Rig, cam: str, depth: float) -> np.ndarray:
    """World points (N, 3) along the border of `cam`'s image back-projected at `depth` metres."""
    c = rig.cameras[cam]
    g = image_grid(c.width, c.height).numpy()
    border = np.concatenate([g[0, :], g[:, -1], g[-1, ::-1], g[::-1, 0]])
    return c.backproject(border, np.full(len(border), depth))


def plot_rig(rig: Rig, depths: Mapping[str, Collection[float]], path: str | Path, title: str = "") -> Path:
    """Top view (x, y) and 3D view of the room box, the mic arrays, each camera's centre and its depth
    planes (image border back-projected at each depth). Writes a PNG and returns its path."""
    fig = plt.figure(figsize=(13, 6))
    top = fig.add_subplot(1, 2, 1)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    lo, hi = (b.numpy() for b in rig.source_box)
    top.add_patch(plt.Rectangle(lo[:2], *(hi - lo)[:2], fill=False, ls="--", color="grey", label="room box"))
    mics = rig.mics.positions.numpy()
    for ax in (top, ax3):
        ax.scatter(*mics[:, :2].T, *(() if ax is top else (mics[:, 2],)), s=12, c="k", label="microphones")
    for name, cam in rig.cameras.items():
        colour = CAMERA_COLOURS.get(name, "tab:purple")
        centre = cam.center.numpy()
        top.scatter(*centre[:2], marker="^", s=90, color=colour, label=name)
        ax3.scatter(*centre, marker="^", s=60, color=colour)
        for d in depths.get(name, []):
            ring = plane_outline(rig, name, d)
            top.plot(ring[:, 0], ring[:, 1], color=colour, lw=0.6, alpha=0.7)
            ax3.plot(*ring.T, color=colour, lw=0.5, alpha=0.6)
        if depths.get(name):
            far = plane_outline(rig, name, max(depths[name]))
            for corner in far[:: max(1, len(far) // 4)]:
                ax3.plot(*np.stack([centre, corner]).T, color=colour, lw=0.4, alpha=0.4)
    top.set_aspect("equal")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("top view: cameras, arrays, depth planes")
    top.legend(loc="upper right", fontsize=8)
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_title("3D view (z = 0 is the table plane)")
    ax3.set_box_aspect(np.ptp(np.array([ax3.get_xlim(), ax3.get_ylim(), ax3.get_zlim()]), axis=1))
    return _save(fig, path, title)


def plot_tracks(image: np.ndarray, tracks: Iterable[Track], rig: Rig, cam: str, path: str | Path,
                truth: Mapping[str, np.ndarray] | None = None, title: str = "") -> Path:
    """Trajectories: image overlay on `image` (H, W, 3) and top view of the room with cameras and arrays.

    tracks: uv px, xyz m; truth: optional {speaker: mouth2d (F, 2)}."""
    fig, (ax_img, ax_top) = plt.subplots(1, 2, figsize=(13, 5.2))
    ax_img.imshow(image)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, tr in enumerate(tracks):
        c = colours[i % len(colours)]
        ax_img.plot(tr.uv[:, 0], tr.uv[:, 1], "-", color=c, lw=1.2, label=f"{tr.speaker} (estimate)")
        if truth is not None and tr.speaker in truth:
            g = truth[tr.speaker]
            ax_img.plot(g[:, 0], g[:, 1], ":", color=c, lw=1.0, label=f"{tr.speaker} (ground truth)")
        ax_top.plot(tr.xyz[:, 0], tr.xyz[:, 1], ".", ms=2, color=c, label=tr.speaker)
    ax_img.set_xlim(-0.5, image.shape[1] - 0.5)
    ax_img.set_ylim(image.shape[0] - 0.5, -0.5)
    ax_img.set_title(f"{cam}: image trajectories")
    ax_img.legend(fontsize=7, loc="lower right")
    lo, hi = (b.numpy() for b in rig.source_box)
    ax_top.add_patch(plt.Rectangle(lo[:2], *(hi - lo)[:2], fill=False, ls="--", color="grey"))
    mics = rig.mics.positions.numpy()
    ax_top.scatter(*mics[:, :2].T, s=8, c="k", label="microphones")
    for name, camera in rig.cameras.items():
        centre = camera.center.numpy()
        ax_top.scatter(*centre[:2], marker="^", s=70, color=CAMERA_COLOURS.get(name, "tab:purple"), label=name)
    ax_top.set_aspect("equal")
    ax_top.set_xlabel("x (m)")
    ax_top.set_ylabel("y (m)")
    ax_top.set_title("top view: 3D estimates (world)")
    ax_top.legend(fontsize=7, loc="upper right")
    return _save(fig, path, title)


def write_overlay(sequence: Sequence, cam: str, tracks: list[Track], path: Path) -> Path:
    """MP4 (mp4v) of the camera's frames with each speaker's estimate and quality drawn on; a frame that
    cannot be read shows the previous one (grey before the first)."""
    camera = sequence.rig.cameras[cam]
    fps = float(sequence.rig.fps)
    colours = [(0, 0, 255), (0, 200, 0), (255, 0, 0), (0, 200, 200)]
    by_frame = [{int(f): i for i, f in enumerate(t.frames)} for t in tracks]
    shown = grey_frame(sequence, cam)
    with atomic_path(path) as tmp:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (camera.width, camera.height))
        if not writer.isOpened():
            raise RuntimeError(f"{path}: OpenCV cannot write MP4 (mp4v) here")
        try:
            for frame, image in enumerate(readable_frames(sequence, cam, range(sequence.num_frames(cam)))):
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


def readable_frames(sequence: Sequence, cam: str, indices: range) -> Iterator[np.ndarray | None]:
    """The frames `indices` of `cam` (RGB uint8), None for those that cannot be read."""
    camera = sequence.rig.cameras[cam]
    return (read_frame(sequence, cam, i, (camera.height, camera.width, 3)) for i in indices)


def grey_frame(sequence: Sequence, cam: str) -> np.ndarray:
    """A mid-grey (H, W, 3) uint8 image of `cam`'s size (what is shown before any frame could be read)."""
    camera = sequence.rig.cameras[cam]
    return np.full((camera.height, camera.width, 3), 128, np.uint8)


def _save(fig: plt.Figure, path: str | Path, title: str) -> Path:
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return path
