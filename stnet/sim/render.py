"""Render a scene through a calibrated camera, lens distortion included, by casting one ray per pixel.

Each pixel's ray is its back-projection by `avgeom.Camera` (distortion undone exactly), computed once
per camera: a straight edge in the room therefore bends in the image exactly as the real lens bends it.
The static room (walls, decorations, table, chairs) is cast once per camera into a background of depth,
albedo and per-light shading; per frame only the people's ellipsoids are cast, each inside the pixel
rectangle its outline projects to, and z-tested against the background and each other. Lighting
changes over time (ambient and point lights); motion blur smears each person along their image motion
during the exposure; sensor noise (read + shot) is added before quantisation.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from avgeom import Camera

from .body import PARTS
from .geometry import (
    bounding_points,
    box_extent,
    ellipsoid_hits,
    pixel_rects,
    ray_box,
    ray_room,
    silhouette,
)
from .scene import Appearance, FlatBox, OrientedBox, Room
from .textures import EMISSIVE, FURNITURE_COLORS, person_albedo, surface_albedo

LIGHT_RANGE = 2.5
"""Distance (m) at which a point light's irradiance has fallen to half: 1 / (1 + (r / LIGHT_RANGE)^2)."""

EMISSIVE_GAIN = 1.8
"""Brightness of emissive surfaces (windows) relative to the ambient level."""

Rect = tuple[slice, slice]
"""An image rectangle: (rows, columns)."""

OUTLINE_POINTS = 24
"""Points on each ellipsoid's contour projected to find its pixel rectangle. The polygon they make
reaches at least cos(pi / 24) = 99.1 % of the outline's extent, so rectangles grow by 2 % and 2 px."""


@dataclass(frozen=True)
class PersonState:
    """One person at one instant: body ellipsoids `center` (P, 3), `axes` (P, 3, 3), looks, mouth
    opening, and how far each part's centre moves during the exposure, `motion` (P, 3) metres."""

    center: np.ndarray
    axes: np.ndarray
    look: Appearance
    mouth_open: float
    motion: np.ndarray | None = None


@dataclass(frozen=True)
class Exposure:
    """Light of one frame: ambient RGB (3,) and per-light RGB intensities (L, 3)."""

    ambient: np.ndarray
    lights: np.ndarray

    def scaled(self, level: float) -> Exposure:
        """The same light at `level` times its strength (a dimmer on every lamp and the daylight)."""
        return Exposure(self.ambient * level, self.lights * level)

    def coefficients(self) -> np.ndarray:
        """(1 + L, 3) float32: ambient first, then each light."""
        return np.concatenate([self.ambient[None], self.lights]).astype(np.float32)


class CameraRenderer:
    """Draws scenes seen by one camera. `gain` (3,) is the camera's colour response; `noise` is
    (read-noise standard deviation in 8-bit levels, shot-noise variance per level).

    Images are held planar, (3, H, W), inside: numpy is several times faster on long rows than on a
    trailing axis of 3.
    """

    def __init__(self, camera: Camera, room: Room, gain: Sequence[float] = (1.0, 1.0, 1.0),
                 noise: tuple[float, float] = (1.5, 0.06)) -> None:
        self.camera = camera
        self.width, self.height = camera.width, camera.height
        self.origin = camera.center.detach().numpy().astype(np.float64)
        self.rays = pixel_rays(camera)
        self.lights = np.stack([light.position for light in room.lights]) if room.lights else np.zeros((0, 3))
        self.gain = np.asarray(gain, dtype=np.float32)
        self.noise = noise
        self.depth, self.albedo, self.shading = _background(self, room)

    def draw(self, people: Sequence[PersonState], exposure: Exposure,
             boxes: Sequence[FlatBox] = ()) -> tuple[np.ndarray, np.ndarray]:
        """Linear RGB image (H, W, 3) float32 of the people and `boxes` in the room (no blur, no noise),
        and the id buffer (H, W) int16: -1 for the room and boxes, else person_index * len(PARTS) + part."""
        depth, background = self._with_boxes(boxes, exposure, self._lit_background(exposure))
        rects, _ = self._layout(people)
        image, ids, _ = self._draw(people, rects, exposure.coefficients(), background, depth)
        return image.transpose(1, 2, 0), ids

    def frame(self, people: Sequence[PersonState], exposure: Exposure, rng: np.random.Generator,
              boxes: Sequence[FlatBox] = (), shake: np.ndarray | None = None,
              blur: np.ndarray | None = None) -> np.ndarray:
        """One video frame (H, W, 3) uint8 RGB: the render (people and `boxes`), blurred along each
        person's motion during the exposure, then by the camera's own motion `blur` (du, dv) px if given,
        seen by the camera turned by `shake` (3, 3) (a rotation of its own frame) if given, through the
        camera's colour gain, with sensor noise drawn from `rng`."""
        depth, background = self._with_boxes(boxes, exposure, self._lit_background(exposure))
        rects, motion = self._layout(people)
        image, ids, drawn = self._draw(people, rects, exposure.coefficients(), background, depth)
        for i, v in motion.items():
            if i in drawn:
                self._motion_blur(image, background, ids, i, v, drawn[i])
        if blur is not None and np.hypot(*blur) >= 0.5:
            kernel = line_kernel(np.asarray(blur, dtype=float))
            for c in range(3):
                image[c] = cv2.filter2D(image[c], -1, kernel, borderType=cv2.BORDER_REPLICATE)
        if shake is not None:
            image = self._turned(image, shake)
        image *= (self.gain * 255.0)[:, None, None]
        np.clip(image, 0, 255, out=image)
        read, shot = self.noise
        sigma = np.sqrt(read * read + shot * image)
        image += sigma * unit_noise(rng, image.shape)
        np.clip(np.rint(image, out=image), 0, 255, out=image)
        return np.ascontiguousarray(image.astype(np.uint8).transpose(1, 2, 0))

    def _turned(self, image: np.ndarray, shake: np.ndarray) -> np.ndarray:
        """`image` (3, H, W) as the camera sees it when turned by `shake` (3, 3) about its centre: each
        output pixel shows the nominal pixel of its turned ray (bilinear; the border repeats)."""
        rotation = self.camera.extrinsic[:, :3].detach().numpy()
        rays = self.rays.reshape(-1, 3).astype(np.float64) @ (rotation.T @ shake @ rotation)  # R^T S^T R d
        with single_threaded():
            source = self.camera.project(self.origin + rays).reshape(self.height, self.width, 2).astype(np.float32)
        source = np.nan_to_num(source, nan=-1.0)
        return np.stack([cv2.remap(image[c], source[..., 0], source[..., 1], cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_REPLICATE) for c in range(3)])

    def _lit_background(self, exposure: Exposure) -> np.ndarray:
        """The room alone under `exposure`: (3, H, W) float32."""
        light = np.einsum("kc,kn->cn", exposure.coefficients(), self.shading)
        return (self.albedo * light).reshape(3, self.height, self.width)

    def _with_boxes(self, boxes: Sequence[FlatBox], exposure: Exposure,
                    background: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The room's depth (H, W) and lit image (3, H, W) with flat-coloured `boxes` cast into them."""
        if not boxes:
            return self.depth, background
        depth, background = self.depth.copy(), background.copy()
        coeffs = exposure.coefficients()
        for box in boxes:
            uv = self.camera.project(torch.from_numpy(bounding_points(box.center, box_extent(box.rotation, box.half))))
            rect = pixel_rects(uv.numpy()[None], self.width, self.height).get(0)
            if rect is None:
                continue
            s, face = ray_box(self.origin, self.rays[rect], box.center, box.rotation, box.half)
            closer = s < depth[rect]
            if not closer.any():
                continue
            axis, plus = face[closer] // 2, face[closer] % 2 == 1
            normal = box.rotation[:, axis].T * np.where(plus, 1.0, -1.0)[:, None]
            points = self.origin + s[closer][:, None] * self.rays[rect][closer]
            weights = np.concatenate([np.ones((1, len(points)), np.float32), _diffuse(points, normal, self.lights)])
            color = np.asarray(box.color, np.float32) * np.einsum("kn,kc->nc", weights, coeffs)
            depth[rect] = np.where(closer, s, depth[rect])
            background[:, rect[0], rect[1]][:, closer] = color.T
        return depth, background

    def _draw(self, people: Sequence[PersonState], rects: dict[tuple[int, int], Rect], coeffs: np.ndarray,
              background: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[int, Rect]]:
        """Cast every part (inside its rectangle) into z, id, sphere-coordinate and normal buffers, then
        shade each person over `background` (3, H, W) of `depth` (H, W): image (3, H, W), ids (H, W), and
        each drawn person's pixel rectangle."""
        zbuf = depth.copy()
        ids = np.full((self.height, self.width), -1, dtype=np.int16)
        ubuf = np.empty((self.height, self.width, 3), np.float32)  # read only where ids says a part is
        nbuf = np.empty((self.height, self.width, 3), np.float32)
        for (i, j), rect in rects.items():
            W = np.linalg.inv(people[i].axes[j])
            s, o, d = ellipsoid_hits(self.origin, self.rays[rect], people[i].center[j], W)
            closer = s < zbuf[rect]
            if not closer.any():
                continue
            u = o + np.where(closer, s, 0)[..., None] * d
            np.copyto(zbuf[rect], s, where=closer)
            ids[rect][closer] = i * len(PARTS) + j
            np.copyto(ubuf[rect], u, where=closer[..., None])
            np.copyto(nbuf[rect], u @ W.astype(np.float32), where=closer[..., None])  # W^T u, the gradient
        image = background.copy()
        drawn = {}
        for i, p in enumerate(people):
            own = [rect for (k, _), rect in rects.items() if k == i]
            if own:
                drawn[i] = _union(own)
                self._shade(image, (zbuf, ids, ubuf, nbuf), i, p, drawn[i], coeffs)
        return image, ids, drawn

    def _motion_blur(self, image: np.ndarray, background: np.ndarray, ids: np.ndarray, i: int, v: np.ndarray,
                     rect: Rect) -> None:
        """Smear person `i` (drawn inside `rect`) by their image motion `v` (2,) pixels: image =
        under (1 - K * mask) + K * (image mask), K the line kernel, `under` the room where the person
        was (exact for a rigid translation over the room)."""
        kernel = line_kernel(v)
        r = kernel.shape[0] // 2 + 1
        rows = slice(max(rect[0].start - r, 0), min(rect[0].stop + r, self.height))
        cols = slice(max(rect[1].start - r, 0), min(rect[1].stop + r, self.width))
        part = ids[rows, cols]
        mask = ((part >= i * len(PARTS)) & (part < (i + 1) * len(PARTS))).astype(np.float32)
        cover = cv2.filter2D(mask, -1, kernel, borderType=cv2.BORDER_REPLICATE)
        for c in range(3):
            here = image[c, rows, cols]
            smeared = cv2.filter2D(here * mask, -1, kernel, borderType=cv2.BORDER_REPLICATE)
            under = np.where(mask > 0, background[c, rows, cols], here)
            image[c, rows, cols] = under * (1 - cover) + smeared

    def _shade(self, image: np.ndarray, buffers: tuple[np.ndarray, ...], i: int, p: PersonState,
               rect: Rect, coeffs: np.ndarray) -> None:
        """Colour the pixels of person `i` inside `rect` of `image` (3, H, W) from the cast buffers."""
        zbuf, ids, ubuf, nbuf = (b[rect] for b in buffers)
        part = ids.astype(np.int64) - i * len(PARTS)
        mask = (part >= 0) & (part < len(PARTS))
        if not mask.any():
            return
        normal = nbuf[mask]
        normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
        points = self.origin + zbuf[mask][:, None] * self.rays[rect][mask]
        weights = np.concatenate([np.ones((1, len(points)), np.float32), _diffuse(points, normal, self.lights)])
        color = person_albedo(part[mask], ubuf[mask], p.look, p.mouth_open) * np.einsum("kn,kc->nc", weights, coeffs)
        image[:, rect[0], rect[1]][:, mask] = color.T

    def _layout(self, people: Sequence[PersonState]) -> tuple[dict[tuple[int, int], Rect], dict[int, np.ndarray]]:
        """With one projection: the pixel rectangle of each (person, part) that can appear in the image,
        and each moving person's mean image motion (du, dv) during the exposure (head, torso and hips),
        for those that move half a pixel or more."""
        if not people:
            return {}, {}
        outline = silhouette(self.origin, np.stack([p.center for p in people]), np.stack([p.axes for p in people]),
                             OUTLINE_POINTS)  # (N, P, n, 3); NaN where the camera is inside a part
        inside = np.isnan(outline).any(axis=(-2, -1))
        key = [PARTS.index(n) for n in ("head", "torso", "hips")]
        moves = [p.motion if p.motion is not None else np.zeros_like(p.center) for p in people]
        ends = np.stack([[p.center[key] + sign * m[key] / 2 for p, m in zip(people, moves)] for sign in (-1, 1)])
        points = np.concatenate([np.nan_to_num(outline).reshape(-1, 3), ends.reshape(-1, 3)])
        uv = self.camera.project(torch.from_numpy(points)).numpy()
        n_outline = outline[..., 0].size
        rects = pixel_rects(uv[:n_outline].reshape(-1, OUTLINE_POINTS, 2), self.width, self.height, pad=2.0, grow=0.02)
        whole = (slice(0, self.height), slice(0, self.width))
        rects = {divmod(k, len(PARTS)): whole if inside.reshape(-1)[k] else rect for k, rect in rects.items()}
        shift = np.diff(uv[n_outline:].reshape(2, len(people), len(key), 2), axis=0)[0].mean(axis=1)  # (N, 2)
        motion = {i: v for i, (p, v) in enumerate(zip(people, shift))
                  if p.motion is not None and np.isfinite(v).all() and np.hypot(*v) >= 0.5}
        return rects, motion


def line_kernel(v: np.ndarray) -> np.ndarray:
    """A normalised (k, k) kernel of the segment from -v/2 to +v/2 (pixels, (du, dv)), anti-aliased by
    splatting points along it bilinearly: the blur of a uniform motion by v."""
    half = int(np.ceil(np.abs(v).max() / 2)) + 1
    kernel = np.zeros((2 * half + 1, 2 * half + 1), np.float32)
    steps = np.linspace(-0.5, 0.5, 4 * int(np.ceil(np.hypot(*v))) + 1)
    x, y = half + steps * v[0], half + steps * v[1]
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    for dx, dy, w in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        np.add.at(kernel, (y0 + dy, x0 + dx), w)
    return kernel / kernel.sum()


@contextmanager
def single_threaded() -> Iterator[None]:
    """Run torch on one thread inside the block. On a busy machine torch's intra-op threads can wait on
    each other for seconds (a 100k-pixel back-projection took 3 s on two threads, 0.06 s on one)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def pixel_rays(camera: Camera) -> np.ndarray:
    """World direction (H, W, 3) float32 of every pixel's ray, scaled to camera-frame depth 1."""
    v, u = np.mgrid[0:camera.height, 0:camera.width].astype(np.float64)
    uv = np.stack([u, v], -1)
    with single_threaded():
        points = camera.backproject(uv, np.ones(uv.shape[:2]))
    rays = points - camera.center.detach().numpy()
    if not np.isfinite(rays).all():
        raise ValueError(f"camera {camera.name}: some pixels have no ray (outside the lens model's range)")
    return rays.astype(np.float32)


def unit_noise(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Zero-mean, unit-variance noise (shape) float32: the sum of two uniform bytes (a triangular law,
    close to Gaussian), several times faster than `standard_normal`."""
    n = int(np.prod(shape))
    b = np.frombuffer(rng.bytes(2 * n), dtype=np.uint8).reshape(2, n)
    total = b[0].astype(np.float32) + b[1]
    return ((total - 255.0) * np.float32(1 / np.sqrt(2 * (256**2 - 1) / 12))).reshape(shape)


def _union(rects: list[Rect]) -> Rect:
    return (slice(min(r[0].start for r in rects), max(r[0].stop for r in rects)),
            slice(min(r[1].start for r in rects), max(r[1].stop for r in rects)))


def _diffuse(points: np.ndarray, normals: np.ndarray, lights: np.ndarray) -> np.ndarray:
    """Lambert factor (L, N) of point lights (L, 3) at surface points (N, 3) with unit normals (N, 3)."""
    to_light = lights[:, None, :] - points[None]  # (L, N, 3)
    r = np.linalg.norm(to_light, axis=-1)
    cosine = np.maximum(np.einsum("lnk,nk->ln", to_light, normals) / r, 0)
    return (cosine / (1 + (r / LIGHT_RANGE) ** 2)).astype(np.float32)


@dataclass
class _Surfaces:
    """What each pixel's ray hits first in the static room (flattened pixels N): ray parameter (N,),
    unit normal (N, 3), 2D surface coordinates (N, 2), and a material group (N,) indexing `materials`
    (name, colour, texture salt)."""

    depth: np.ndarray
    normal: np.ndarray
    coords: np.ndarray
    group: np.ndarray
    materials: list[tuple[str, tuple, int]]

    def add(self, pixels: np.ndarray, material: str, color: tuple, salt: int) -> None:
        """Assign `pixels` (indices or mask) to a new material group."""
        self.group[pixels] = len(self.materials)
        self.materials.append((material, color, salt))


def _background(view: CameraRenderer, room: Room) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Depth (H, W), albedo (3, H * W) and shading weights (1 + L, H * W) (ambient, then each light),
    float32, of the static room seen by `view`."""
    h, w = view.height, view.width
    rays = view.rays.reshape(-1, 3)
    hits = _walls(view.origin, rays, room)
    index = np.arange(h * w).reshape(h, w)
    for k, box in enumerate(room.boxes):
        uv = view.camera.project(torch.from_numpy(bounding_points(box.center, box_extent(box.rotation, box.half))))
        rect = pixel_rects(uv.numpy()[None], w, h).get(0)
        if rect is not None:
            _furniture(view.origin, rays, index[rect].reshape(-1), box, hits, salt=100 + k)
    albedo = np.zeros((h * w, 3))
    emissive = np.zeros(h * w, bool)
    for g, (material, color, salt) in enumerate(hits.materials):
        on = hits.group == g
        if on.any():
            albedo[on] = surface_albedo(material, hits.coords[on], color, room.texture_seed + salt)
            emissive[on] = material in EMISSIVE
    points = view.origin + hits.depth[:, None] * rays
    shading = np.concatenate([np.ones((1, h * w), np.float32), _diffuse(points, hits.normal, view.lights)])
    shading[:, emissive] = 0.0
    shading[0, emissive] = EMISSIVE_GAIN
    return hits.depth.reshape(h, w).astype(np.float32), np.ascontiguousarray(albedo.T, np.float32), shading


def _walls(origin: np.ndarray, rays: np.ndarray, room: Room) -> _Surfaces:
    """Where rays (N, 3) from `origin` inside the room meet its walls, floor, ceiling and decorations."""
    depth, face = ray_room(origin, rays, room.lo, room.hi)
    axis = face // 2
    normal = np.zeros((len(rays), 3))
    np.put_along_axis(normal, axis[:, None], np.where(face % 2 == 1, -1.0, 1.0)[:, None], axis=1)
    coords = _plane_coords(origin + depth[:, None] * rays, axis)
    group = np.where(axis == 2, np.where(face == 4, 0, 1), 2)
    hits = _Surfaces(depth, normal, coords, group, [("floor", room.floor_color, 0), ("ceiling", (1.0, 1.0, 1.0), 0),
                                                   ("wall", room.wall_color, 0)])
    for k, dec in enumerate(room.decorations):
        a0, a1, b0, b1 = dec.rect
        on = (face == 2 * dec.axis + dec.side) & (coords[:, 0] >= a0) & (coords[:, 0] <= a1) \
            & (coords[:, 1] >= b0) & (coords[:, 1] <= b1)
        coords[on] = (coords[on] - [a0, b0]) / [a1 - a0, b1 - b0]
        hits.add(on, dec.material, dec.color, k + 1)
    return hits


def _furniture(origin: np.ndarray, rays: np.ndarray, pixels: np.ndarray, box: OrientedBox, hits: _Surfaces,
               salt: int) -> None:
    """Let `box` take the `pixels` (indices into rays (N, 3)) whose rays meet it before what they hit."""
    s, face = ray_box(origin, rays[pixels], box.center, box.rotation, box.half)
    closer = s < hits.depth[pixels]
    pixels, s, axis, plus = pixels[closer], s[closer], face[closer] // 2, face[closer] % 2 == 1
    hits.depth[pixels] = s
    hits.normal[pixels] = box.rotation[:, axis].T * np.where(plus, 1.0, -1.0)[:, None]
    hits.coords[pixels] = _plane_coords((origin + s[:, None] * rays[pixels] - box.center) @ box.rotation, axis)
    hits.add(pixels, box.material, FURNITURE_COLORS[box.material], salt)


def _plane_coords(points: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The two coordinates (N, 2) of points (N, 3) other than their `axis` (N,), in increasing order."""
    others = np.array([[1, 2], [0, 2], [0, 1]])[axis]
    return np.take_along_axis(points, others, axis=1)


def exposure_at(room: Room, t: float) -> Exposure:
    """The room's light at time `t` (s): the ambient level (white) and each lamp's level times its colour."""
    ambient = float(room.ambient(t)[0]) * np.ones(3)
    lights = np.array([float(light.intensity(t)[0]) * np.asarray(light.color) for light in room.lights]).reshape(-1, 3)
    return Exposure(ambient, lights)
