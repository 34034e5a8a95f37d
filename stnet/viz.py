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

from avgeom import AcousticMaps, Rig, image_grid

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
                truth: Mapping[str, np.ndarray] | None = None, title: str = "",
                truth3d: Mapping[str, np.ndarray] | None = None) -> Path:
    """Trajectories: image overlay on `image` (H, W, 3) and top view of the room with cameras and arrays.

    tracks: uv px, xyz m; truth: optional {speaker: 2D ground truth (F, 2) px}; truth3d: optional
    {speaker: 3D ground truth (F, 3) world m}, drawn on the top view. The legends sit outside the plots."""
    fig, (ax_img, ax_top) = plt.subplots(1, 2, figsize=(13, 6.2))
    ax_img.imshow(image)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, tr in enumerate(tracks):
        c = colours[i % len(colours)]
        ax_img.plot(tr.uv[:, 0], tr.uv[:, 1], "-", color=c, lw=1.2, label=f"{tr.speaker} (estimate)")
        if truth is not None and tr.speaker in truth:
            g = truth[tr.speaker]
            ax_img.plot(g[:, 0], g[:, 1], ":", color=c, lw=1.0, label=f"{tr.speaker} (ground truth)")
        ax_top.plot(tr.xyz[:, 0], tr.xyz[:, 1], ".", ms=2, color=c, label=f"{tr.speaker} (estimate)")
        if truth3d is not None and tr.speaker in truth3d:
            g = truth3d[tr.speaker]
            ax_top.plot(g[:, 0], g[:, 1], "-", color=c, lw=1.0, alpha=0.8, label=f"{tr.speaker} (3D ground truth)")
    ax_img.set_xlim(-0.5, image.shape[1] - 0.5)
    ax_img.set_ylim(image.shape[0] - 0.5, -0.5)
    ax_img.set_title(f"{cam}: image trajectories")
    ax_img.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2, frameon=False)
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
    ax_top.set_title("top view (world): 3D estimates and ground truth")
    ax_top.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    return _save(fig, path, title)


Extent = tuple[float, float, float, float]
"""(u0, v0, u1, v1) px: the first and last points of a map's pixel grid."""


def write_overlay(sequence: Sequence, cam: str, tracks: list[Track], path: Path,
                  maps: Mapping[int, Mapping[str, tuple[np.ndarray, Extent]]] | None = None,
                  full: Iterable[AcousticMaps | None] | None = None) -> Path:
    """MP4 (mp4v) of the camera's frames with each speaker's estimate and quality drawn on; a frame that
    cannot be read shows the previous one (grey before the first). With `full`, one full-image stGCF (or
    None) per frame (`stnet.plots.full_image_maps`), its heat map is blended over the frame; with `maps`
    {frame: {speaker: (vgGCF (ny, nx), its `Extent`)}} (`stnet.plots.MapRecorder`) each speaker's map over
    its search box."""
    camera = sequence.rig.cameras[cam]
    fps = float(sequence.rig.fps)
    colours = [(0, 0, 255), (0, 200, 0), (255, 0, 0), (0, 200, 200)]
    by_frame = [{int(f): i for i, f in enumerate(t.frames)} for t in tracks]
    shown = grey_frame(sequence, cam)
    full_maps = iter(full or ())
    with atomic_path(path) as tmp:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (camera.width, camera.height))
        if not writer.isOpened():
            raise RuntimeError(f"{path}: OpenCV cannot write MP4 (mp4v) here")
        try:
            for frame, image in enumerate(readable_frames(sequence, cam, range(sequence.num_frames(cam)))):
                shown = shown if image is None else image  # an unreadable frame shows the previous one
                img = cv2.cvtColor(shown, cv2.COLOR_RGB2BGR)
                stgcf = next(full_maps, None)
                if stgcf is not None:
                    _blend(img, stgcf.maps[0].numpy(), (0, 0, camera.width - 1, camera.height - 1), 0.45)
                for values, extent in (maps or {}).get(frame, {}).values():
                    _blend(img, values, extent, 0.55)
                    cv2.rectangle(img, (round(extent[0]), round(extent[1])), (round(extent[2]), round(extent[3])),
                                  (255, 255, 255), 1)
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


def _blend(img: np.ndarray, values: np.ndarray, extent: Extent, alpha: float) -> None:
    """Blend the map `values` (ny, nx) >= 0, scaled to its maximum, as an inferno heat map over the part of
    `img` (H, W, 3) BGR its grid covers (first and last points at `extent` px); zeros stay transparent."""
    peak = float(np.max(values))
    u0, v0, u1, v1 = (round(e) for e in extent)
    x0, y0, x1, y1 = max(u0, 0), max(v0, 0), min(u1, img.shape[1] - 1), min(v1, img.shape[0] - 1)
    if peak <= 0 or x1 < x0 or y1 < y0:
        return
    scaled = cv2.resize((np.asarray(values, np.float32) / peak), (u1 - u0 + 1, v1 - v0 + 1))
    part = scaled[y0 - v0:y1 - v0 + 1, x0 - u0:x1 - u0 + 1]
    colour = cv2.applyColorMap(np.uint8(np.clip(part, 0, 1) * 255), cv2.COLORMAP_INFERNO)
    region = img[y0:y1 + 1, x0:x1 + 1]
    weight = (alpha * (part > 0))[..., None]
    region[:] = np.uint8(region * (1 - weight) + colour * weight)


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
        fig.savefig(tmp, dpi=110, bbox_inches="tight")  # keeps the legends placed outside the axes
    plt.close(fig)
    return path
