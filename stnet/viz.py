"""Pictures: the rig in the room (top view and a 3D view), with the cameras' depth planes."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from avgeom import Rig, image_grid

CAMERA_COLOURS = {"cam1": "tab:red", "cam2": "tab:green", "cam3": "tab:blue"}


def plane_outline(rig: Rig, cam: str, depth: float) -> np.ndarray:
    """World points (N, 3) along the border of `cam`'s image back-projected at `depth` metres."""
    c = rig.cameras[cam]
    g = image_grid(c.width, c.height).numpy()
    border = np.concatenate([g[0, :], g[:, -1], g[-1, ::-1], g[::-1, 0]])
    return c.backproject(border, np.full(len(border), depth))


def plot_rig(rig: Rig, depths: Mapping[str, Sequence[float]], path: str | Path, title: str = "") -> Path:
    """Top view (x, y) and 3D view of the room box, the mic arrays, each camera's centre and its depth
    planes (image border back-projected at each depth). Writes a PNG and returns its path."""
    fig = plt.figure(figsize=(13, 6))
    top = fig.add_subplot(1, 2, 1)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    lo, hi = (b.numpy() for b in rig.room)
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


def plot_tracks(image: np.ndarray, tracks: Sequence, rig: Rig, cam: str, path: str | Path,
                truth: Mapping[str, np.ndarray] | None = None, title: str = "") -> Path:
    """Trajectories: image overlay on `image` (H, W, 3) and top view of the room with cameras and arrays.

    tracks: `stnet.tracks.Track` objects (uv px, xyz m); truth: optional {speaker: mouth2d (F, 2)}."""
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
    lo, hi = (b.numpy() for b in rig.room)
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


def _save(fig: plt.Figure, path: str | Path, title: str) -> Path:
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
