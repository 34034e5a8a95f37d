"""Several cameras, one 3D track per speaker: the per-camera STNet tracks fused by weighted triangulation
and a 3D constant-velocity Kalman filter, then projected back into every camera.

Each camera is tracked on its own (`stnet.tracker.track_sequence`); the fusion then runs over the
reference camera's frame times (the first camera given), per speaker:

1. **Observations.** Each camera's estimate at that time: image position, ray direction and its own
   3D point (`Estimate` x, y, z: the audio's depth along that camera's ray) linearly interpolated
   between its two nearest frames; quality and state of the nearest frame.
2. **Reliability.** A camera is dropped for the frame when its quality q is below `min_quality`, its
   state carries a tag of `drop_tags` (clamped at the image edge: out of view; unreadable frame; `stray`:
   on another speaker's clothes; not `no-face`: with the shipped weights' calibrated θv a walker's frames
   are mostly `no-face` while their fused estimate holds), its image position stands on another speaker
   (far from the projection of this speaker's predicted head, near another's: `rival_px`; every
   speaker's filter is predicted to the frame time first), or (consensus) its image position is farther
   than `gate_px` from the projection of the point all kept cameras triangulate. While they disagree
   and two or more remain, one camera is dropped and the rest triangulated again: the farthest from
   the point ("farthest"), or the one without which the others agree best ("leave-one-out"; by
   default only while one speaker is tracked, `consensus`).
3. **Triangulation of the head.** The cameras track the face-box centre, the centre of the head. Its
   weighted least-squares point: each kept camera's ray constrains the two directions across it with
   the pixel error hypot(`sigma_px`, e(q)) times depth / focal length, e(q) the image error the quality
   score predicts (the QAM label 2 / (exp(0.05 e) + 1) inverted: `predicted_error_px`); the audio
   enters as the median of the kept cameras' 3D points, an isotropic point of error `sigma_audio`
   (weak: all cameras hear through the same microphones, and it is the mouth, not the head centre);
   while one camera alone is kept and the filter runs, of error `sigma_audio_single`: one camera's
   depth, often its own filter's guess through a speech pause, then barely moves the fused depth along
   its ray, which the filter's motion carries (on validation scenes the full weight let a lone camera's
   depth throw the point hundreds of pixels off in the other cameras).
4. **Smoothing.** The same measurements update a constant-velocity Kalman filter of the head
   (`stnet.kalman`, motion noise `kalman`; `single_accel` on frames where one speaker is tracked and
   two or more cameras fix the point: a livelier filter that follows a walker without lag, while a lone
   camera's depth is still carried by the slower motion), kept in the rig's source box; it restarts at the
   triangulated point when two or more cameras agree on one farther than `kalman.restart_m` from it,
   and stays where it is (velocity 0, state `coast`) while no camera is kept.
5. **The mouth.** The sound, and the ground truth, come from the mouth, on the front of the head:
   `mouth_drop_m` below the head centre and `mouth_forward_m` ahead of it in the facing direction
   (both the median over the training split's scenes). The facing direction is a running mean, at
   `facing_rate` per frame, of unit vectors: from the head towards the audio point, turned towards the
   walking direction as the head's speed reaches `walk_speed` (weight `walk_weight`: people face
   where they walk). Where these cues disagree the mean is shorter than 1, and the mouth estimate
   moves towards the point below the head centre.

The fused head is projected back into every camera at that camera's own frame times (the face-box
centre, the 2D the trackers and their ground truth use): `FusedTracks.per_camera`.

`fuse` fuses tracks made before (a drifted camera is dropped while it disagrees, not corrected).
`track_cameras` tracks the cameras in step, one reference frame at a time, and fuses as it goes; with
`FusionConfig.feedback` "on" (or "single", only while one speaker is tracked), where two or more cameras fix
the point and another camera's estimate lies more than `gate_px` from its projection (inside that camera's
image), that camera's tracker is recentred there (`StreamingTracker.recentre`: the next crop at the
projection, the initial template, state tag "recentre"): a camera that lost its speaker (drifted, took another
person, or clamped at the edge while the speaker is in view) is put back by the others.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple, get_args

import numpy as np
import torch
from tqdm import tqdm

from avgeom import Camera, Rig

from .atomic import atomic_path, write_text
from .data import Sequence as Recording
from .fields import real_field
from .kalman import ConstantVelocityKalman, KalmanNoise, ray_measurement
from .model import STNet
from .schema import CLOCK, PIXELS, WORLD
from .strict_json import to_json
from .tracker import Estimate, StreamingTracker, TrackerConfig, start_boxes, tracked_frames, tracks_of
from .tracks import Track, csv_cell

FUSED_KALMAN = KalmanNoise(accel=0.1, restart_m=0.5)
"""The fused filter's noise levels (only accel, init_speed, max_speed and restart_m are used: the
measurement errors are `FusionConfig`'s); tuned on the training split (docs/tracker.md)."""
Feedback = Literal["off", "on", "single"]
FEEDBACK: tuple[str, ...] = get_args(Feedback)
"""The values of `FusionConfig.feedback`: never, always, or only while one speaker is tracked."""
Consensus = Literal["farthest", "leave-one-out", "single"]
CONSENSUS: tuple[str, ...] = get_args(Consensus)
"""The values of `FusionConfig.consensus`: which disagreeing camera is dropped (module docstring, step 2):
the farthest, the one without which the others agree best, or that only while one speaker is tracked."""


@dataclass(frozen=True)
class FusionConfig:
    """Switches of the multi-camera fusion (module docstring).

    sigma_px: pixel error of a camera's ray at q = 1, px (added in quadrature to the error q predicts;
    `quality_weights=False` uses sigma_px alone). sigma_audio: error of the cameras' audio point, m.
    sigma_audio_single: the same while one camera alone is kept (and the filter runs), m.
    min_quality: cameras with q below it are dropped. drop_tags: state tags that drop a camera.
    gate_px: a camera whose image position is farther than this from the consensus point's projection
    is dropped. max_gap_s: a camera's estimate is interpolated only between frames at most this far
    apart (s). kalman: the fused filter's motion noise and limits. mouth_drop_m, mouth_forward_m: the
    mouth below and ahead of the head centre, m. facing_rate: weight of each frame's facing cue in the
    running mean (per frame). walk_weight, walk_speed: the walking direction's weight in the facing
    cue, full from walk_speed m/s on. feedback (`FEEDBACK`): "on": `track_cameras` recentres a camera's
    tracker on the fused point where two or more other cameras fix it and the camera's own estimate lies
    more than gate_px from its projection (inside the image); "single" (the default): the same, only on
    frames where one speaker is tracked (on validation scenes recentring helps a lone walker, while with
    the CSRT observer that several speakers use it cost 6 MOTA points: docs/tracker.md); "off": never.
    rival_px: with several speakers, a camera whose estimate lies more than gate_px from the projection of
    the speaker's predicted head, and nearer than that and within rival_px of another speaker's, is
    dropped: its tracker has taken the other person (20 px, stop 30, chosen on validation scenes:
    docs/tracker.md); 0 = off. consensus (`CONSENSUS`): while the kept cameras disagree, "farthest"
    drops the camera farthest from their triangulated point, "leave-one-out" the camera without which
    the others' point has the smallest largest residual; "single" (the default): leave-one-out while
    one speaker is tracked, else farthest (stop 31: with one speaker, the others' agreement tells the
    camera on the background; with several, two cameras on the same wrong person agree too:
    docs/tracker.md). single_accel: the fused filter's motion noise (m^2/s^3, at least kalman.accel) on
    frames where one speaker is tracked and two or more cameras fix the point, instead of kalman.accel
    (1.0, stop 31: with one speaker no camera can pull the track onto someone else, so it may follow a
    walker closely; docs/tracker.md)."""

    sigma_px: float = 2.0
    quality_weights: bool = True
    sigma_audio: float = 0.3
    sigma_audio_single: float = 3.0
    min_quality: float = 0.5
    drop_tags: tuple[str, ...] = ("clamped", "bad-frame", "stray")
    gate_px: float = 10.0
    max_gap_s: float = 0.1
    kalman: KalmanNoise = FUSED_KALMAN
    mouth_drop_m: float = -0.056
    mouth_forward_m: float = 0.088
    facing_rate: float = 0.1
    walk_weight: float = 10.0
    walk_speed: float = 0.3
    feedback: Feedback = "single"
    rival_px: float = 20.0
    consensus: Consensus = "single"
    single_accel: float = 1.0

    def __post_init__(self) -> None:
        if self.feedback not in FEEDBACK:
            raise ValueError(f"FusionConfig.feedback: expected one of {', '.join(FEEDBACK)}, got {self.feedback!r}")
        if self.consensus not in CONSENSUS:
            raise ValueError(f"FusionConfig.consensus: expected one of {', '.join(CONSENSUS)}, got {self.consensus!r}")
        for name in ("sigma_px", "sigma_audio", "sigma_audio_single", "gate_px", "max_gap_s", "walk_speed",
                     "single_accel"):
            real_field(getattr(self, name), f"FusionConfig.{name}", 0.0, ends="(]")
        real_field(self.rival_px, "FusionConfig.rival_px", 0.0)
        if not self.single_accel >= self.kalman.accel:
            raise ValueError(f"FusionConfig.single_accel: expected at least kalman.accel ({self.kalman.accel:g} "
                             f"m^2/s^3), got {self.single_accel!r}")
        real_field(self.min_quality, "FusionConfig.min_quality", 0.0, 1.0)
        real_field(self.mouth_drop_m, "FusionConfig.mouth_drop_m", -0.5, 0.5)
        real_field(self.mouth_forward_m, "FusionConfig.mouth_forward_m", 0.0, 0.5)
        real_field(self.facing_rate, "FusionConfig.facing_rate", 0.0, 1.0, ends="(]")
        real_field(self.walk_weight, "FusionConfig.walk_weight", 0.0)


@dataclass
class FusedTrack:
    """One speaker's fused 3D track on the reference camera's frames: frames (F,) (that camera's indices),
    times (F,) s (audio clock), xyz (F, 3) world m (the mouth; NaN before the filter starts),
    cameras (F,) the cameras used on each frame, joined by "+" ("" for none), state (F,): "fused" (two
    or more cameras), "single" (one), "coast" (none: the filter's prediction), and residual_px (F,) the
    largest image distance between a used camera's estimate and the fused point's projection."""

    speaker: str
    frames: np.ndarray
    times: np.ndarray
    xyz: np.ndarray
    cameras: list[str] = field(default_factory=list)
    state: list[str] = field(default_factory=list)
    residual_px: np.ndarray = field(default_factory=lambda: np.empty(0))


class FusedTracks(NamedTuple):
    """The result of `fuse`: one `FusedTrack` per speaker, `reference` the camera whose frame times they
    follow, and `per_camera` {camera: [Track]}: the fused point projected into each camera at its own
    frame times (uv px, xyz m, that camera's quality q, state "fused" where the camera was used, else
    "not-used", or "coast")."""

    tracks: list[FusedTrack]
    reference: str
    per_camera: dict[str, list[Track]]


class MultiCameraResult(NamedTuple):
    """`track_cameras`: the fused tracks and each camera's own tracker output {camera: [Track]}."""

    fused: FusedTracks
    single: dict[str, list[Track]]


def predicted_error_px(quality: Any, xi: float = 2.0, kappa: float = 0.05) -> np.ndarray:
    """The image error (px) the quality score q predicts: the inverse of the QAM label
    q = xi / (exp(kappa e) + 1) (`stnet.model.losses.qam_label`), e = ln(xi / q - 1) / kappa, 0 for
    q >= 1 and infinite for q <= 0 (or NaN)."""
    q = np.asarray(quality, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.log(xi / q - 1.0) / kappa
    return np.where(q >= xi / 2, 0.0, np.where(np.isfinite(e) & (q > 0), e, np.inf))


class Ray(NamedTuple):
    """A camera's ray in world metres: point(d) = origin + d direction, d its camera depth (direction per
    metre of depth), with the pixel error sigma_px and the camera's focal length px."""

    origin: np.ndarray
    direction: np.ndarray
    sigma_px: float
    focal_px: float


def ray_rows(ray: Ray, point: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (z (2,), H (2, 3), R (2, 2)) measurement of a point on `ray`, its error taken at `point`'s depth."""
    depth = max(float((point - ray.origin) @ ray.direction / (ray.direction @ ray.direction)), 0.1)
    return ray_measurement(ray.origin, ray.direction, depth, ray.focal_px, ray.sigma_px)


def triangulate(rays: Sequence[Ray], audio: np.ndarray | None = None,
                sigma_audio: float = 0.3) -> tuple[np.ndarray, np.ndarray] | None:
    """The weighted least-squares point (3,) m of `rays` (each across its direction, error sigma_px at
    the point's depth) and the `audio` point (3,) m of isotropic error `sigma_audio`, with its covariance
    (3, 3) m^2; None when they do not fix a point (one ray and no audio, or parallel rays). The errors
    depend on the depth, so the point is solved twice: first at the audio point's depths (3 m without
    it), then at the first solution's."""
    if audio is None and len(rays) < 2:
        return None
    guess, point = audio, None
    for _ in range(2):
        info, rhs = np.zeros((3, 3)), np.zeros(3)
        for ray in rays:
            at = guess if guess is not None else ray.origin + 3.0 * ray.direction
            z, H, R = ray_rows(ray, at)
            w = np.linalg.inv(R)
            info += H.T @ w @ H
            rhs += H.T @ w @ z
        if audio is not None:
            info += np.eye(3) / sigma_audio**2
            rhs += audio / sigma_audio**2
        if np.linalg.cond(info) > 1e12:
            return None
        point = np.linalg.solve(info, rhs)
        guess = point
    assert point is not None
    return point, np.linalg.inv(info)


@dataclass
class _Camera:
    """One camera's track of one speaker, prepared for the fusion: frame times (F,), image positions
    (F, 2) px, the rays' directions (F, 3) (world displacement per metre of depth, NaN where the lens
    cannot image the pixel), the per-camera 3D points (F, 3) m (z_offset removed), quality (F,), state."""

    name: str
    camera: Camera
    times: np.ndarray
    uv: np.ndarray
    directions: np.ndarray
    xyz: np.ndarray
    quality: np.ndarray
    state: list[str]

    @classmethod
    def of(cls, name: str, camera: Camera, track: Track, shift: np.ndarray) -> _Camera:
        origin = camera.center.to(torch.float64)
        rays = camera.backproject(np.asarray(track.uv, dtype=float), np.ones(len(track.frames))) - origin.numpy()
        return cls(name, camera, track.times, track.uv, rays, track.xyz - shift, track.quality, track.state)

    def at(self, t: float, max_gap: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, str] | None:
        """(uv (2,), ray direction (3,), 3D point (3,), q, state) at time t, interpolated between the
        bracketing frames; None outside the track or where they are more than `max_gap` s apart."""
        ts = self.times
        if len(ts) == 0 or t < ts[0] - 1e-9 or t > ts[-1] + 1e-9:
            return None
        j = int(np.searchsorted(ts, t - 1e-9))
        if abs(ts[j] - t) < 1e-9:
            i = j
            a = 0.0
        else:
            i = j - 1
            if ts[j] - ts[i] > max_gap:
                return None
            a = (t - ts[i]) / (ts[j] - ts[i])
        near = i if a < 0.5 else j

        def mix(x: np.ndarray) -> np.ndarray:
            return (1 - a) * x[i] + a * x[j]
        return mix(self.uv), mix(self.directions), mix(self.xyz), float(self.quality[near]), self.state[near]


def fuse(tracks: Mapping[str, Sequence[Track]], rig: Rig, frame_times: Mapping[str, np.ndarray],
         config: FusionConfig | None = None, z_offset_m: float = 0.0) -> FusedTracks:
    """Fuse per-camera tracks {camera: [Track]} (the trackers' output, e.g. `track_sequence`'s) into one
    3D track per speaker on the first camera's frame times, and project it into every camera.

    frame_times {camera: (F,) s}: each camera's video frame times (`Sequence.frame_times`). z_offset_m:
    the trackers' `TrackerConfig.z_offset_m` (taken off their 3D points, put back on the fused ones)."""
    config = config or FusionConfig()
    if not tracks:
        raise ValueError("tracks: expected the tracks of at least one camera")
    for name in tracks:
        if name not in rig.cameras:
            raise KeyError(f"tracks: no camera {name!r} in the rig; cameras: {', '.join(rig.cameras)}")
        if name not in frame_times:
            raise KeyError(f"frame_times: no frame times for camera {name!r}")
    reference = next(iter(tracks))
    shift = np.array([0.0, 0.0, z_offset_m])
    times = np.asarray(frame_times[reference], dtype=float)
    views: dict[str, list[_Camera]] = {}
    for speaker in dict.fromkeys(t.speaker for ts in tracks.values() for t in ts):
        mine = [_Camera.of(name, rig.cameras[name], t, shift) for name, ts in tracks.items() for t in ts
                if t.speaker == speaker and len(t.frames)]
        if mine:
            views[speaker] = mine
    starts = {s: min(float(v.times[0]) for v in vs) for s, vs in views.items()}
    fusers = {s: _SpeakerFusion(rig, config) for s in views}
    steps: dict[str, list[tuple[int, float, _Step]]] = {s: [] for s in views}
    for k, t in enumerate(times):
        active = [s for s in views if float(t) >= starts[s] - 1e-9]
        for speaker, step in _fuse_frame(fusers, float(t), {s: views[s] for s in active}).items():
            steps[speaker].append((k, float(t), step))
    return _fused_result(steps, shift, rig, frame_times, tracks, reference)


class _Step(NamedTuple):
    """One reference frame of one speaker's fusion: the filtered face-box centre (3,) m and the mouth
    (3,) m (None before the filter starts), the cameras used, the state and the largest residual px."""

    head: np.ndarray | None
    xyz: np.ndarray | None
    cameras: list[str]
    state: str
    residual_px: float


class _SpeakerFusion:
    """One speaker's fusion, frame by frame (module docstring, steps 2-5)."""

    def __init__(self, rig: Rig, config: FusionConfig) -> None:
        self.config, self.kf = config, ConstantVelocityKalman(config.kalman)
        self.lo, self.hi = (b.numpy().astype(float) for b in rig.source_box)
        self.drop = np.array([0.0, 0.0, config.mouth_drop_m])
        self.facing = np.zeros(2)
        self.last: float | None = None
        self.dt = 0.0  # s since the previous predict

    def predict(self, t: float) -> np.ndarray | None:
        """Move the filter to `t` s; the predicted face-box centre (3,) m, None before the filter starts."""
        self.dt = 0.0 if self.last is None else max(0.0, t - self.last)
        if self.last is not None:
            self.kf.predict(self.dt)
        self.last = t
        return None if self.kf.x is None else self.kf.position

    def update(self, views: Sequence[_Camera], rivals: Sequence[np.ndarray] = (), alone: bool = True) -> _Step:
        """Fuse the `views`' estimates at the time of the last `predict`; `rivals`: the other speakers'
        predicted face-box centres (3,) m (`FusionConfig.rival_px`); `alone`: whether this speaker is
        the only one tracked on the frame (`FusionConfig.consensus` "single", `single_accel`)."""
        config, kf, t = self.config, self.kf, self.last
        assert t is not None, "predict first"
        candidates = []
        for v in views:
            obs = v.at(t, config.max_gap_s)
            if obs is None or not np.isfinite(obs[1]).all():
                continue
            uv, direction, own, q, state = obs
            if q < config.min_quality or set(state.split("+")) & set(config.drop_tags):
                continue
            if self._on_rival(v.camera, uv, rivals):
                continue
            candidates.append((v, uv, _ray(v, direction, q, config), own))
        leave_one_out = config.consensus == "leave-one-out" or (config.consensus == "single" and alone)
        kept, point = _consensus(candidates, self.drop, config, leave_one_out)
        used, state, residual = [], "coast", math.nan
        if kept:
            audio = np.median(np.stack([p for *_, p in kept]), axis=0)
            rows = [ray_rows(r, point if point is not None else audio - self.drop) for _, _, r, _ in kept]
            sigma = config.sigma_audio_single if kf.x is not None and len(kept) == 1 else config.sigma_audio
            rows.append((audio - self.drop, np.eye(3), np.eye(3) * sigma**2))
            if kf.x is None or (len(kept) >= 2 and point is not None
                                and np.linalg.norm(point - kf.position) > config.kalman.restart_m):
                _start(kf, rows)
            else:
                if alone and len(kept) >= 2:  # a point fixed by the cameras, no one else to be pulled onto
                    kf.diffuse(self.dt, config.single_accel - config.kalman.accel)
                for z, H, R in rows:
                    kf.update(z, H, R)
            kf.confine(self.lo, self.hi)
            self.facing = _facing(self.facing, kf, audio - self.drop, config)
            used = [v.name for v, *_ in kept]
            state = "fused" if len(kept) >= 2 else "single"
            residual = max(_pixel_distance(v.camera, kf.position, uv) for v, uv, _, _ in kept)
        elif kf.x is not None:
            kf.hold()  # seen by no camera (e.g. out of every view): stay where last seen
        if kf.x is None:
            return _Step(None, None, used, state, residual)
        head = kf.position.copy()
        return _Step(head, head + self.drop + np.array([*(config.mouth_forward_m * self.facing), 0.0]), used, state,
                     residual)

    def _on_rival(self, camera: Camera, uv: np.ndarray, rivals: Sequence[np.ndarray]) -> bool:
        """Whether the camera's estimate uv (2,) px stands on another speaker (`FusionConfig.rival_px`): more
        than gate_px from the projection of this speaker's predicted head, and nearer than that and within
        rival_px of one of `rivals`'."""
        reach = self.config.rival_px
        if reach <= 0 or not rivals or self.kf.x is None:
            return False
        own = _pixel_distance(camera, self.kf.position, uv)
        if own <= self.config.gate_px:
            return False
        return any((d := _pixel_distance(camera, r, uv)) < own and d <= reach for r in rivals)


def _fuse_frame(fusers: Mapping[str, _SpeakerFusion], t: float,
                views: Mapping[str, Sequence[_Camera]]) -> dict[str, _Step]:
    """One reference frame at `t` s: every speaker of `views` {speaker: its cameras' views} predicted to
    `t`, then fused, each against the others' predicted heads."""
    alone = len(views) == 1
    heads = {s: fusers[s].predict(t) for s in views}
    return {s: fusers[s].update(vs, [h for r, h in heads.items() if r != s and h is not None], alone)
            for s, vs in views.items()}


def _fused_result(steps: Mapping[str, Sequence[tuple[int, float, _Step]]], shift: np.ndarray, rig: Rig,
                  frame_times: Mapping[str, np.ndarray], tracks: Mapping[str, Sequence[Track]],
                  reference: str) -> FusedTracks:
    """The `FusedTracks` of each speaker's steps {speaker: [(reference frame, time s, step)]} (in that
    order; a speaker with none gets an empty track): the mouth shifted by `shift` (3,) m (the trackers'
    z offset), the head projected into every camera of `tracks` at its `frame_times`."""
    fused, heads = [], []
    for speaker, rows in steps.items():
        n = len(rows)
        xyz, head = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
        for k, (_, _, step) in enumerate(rows):
            if step.head is not None:
                head[k], xyz[k] = step.head, step.xyz + shift
        fused.append(FusedTrack(speaker, np.array([f for f, _, _ in rows], dtype=int),
                                np.array([t for _, t, _ in rows], dtype=float), xyz,
                                ["+".join(step.cameras) for _, _, step in rows], [step.state for _, _, step in rows],
                                np.array([step.residual_px for _, _, step in rows], dtype=float)))
        heads.append(head)
    per_camera = {name: [project(t, h, rig.cameras[name], frame_times[name], name, tracks[name])
                         for t, h in zip(fused, heads)] for name in tracks}
    return FusedTracks(fused, reference, per_camera)


def _facing(facing: np.ndarray, kf: ConstantVelocityKalman, audio: np.ndarray, config: FusionConfig) -> np.ndarray:
    """The smoothed horizontal facing vector (2,) (length <= 1: shorter where the cues disagree): the
    direction from the head to the audio point, and the walking direction as far as the speed reaches
    `walk_speed`, weighted `walk_weight`, averaged at rate `facing_rate` per frame."""
    assert kf.x is not None
    towards = audio[:2] - kf.x[:2]
    cue = towards / max(float(np.linalg.norm(towards)), 1e-9)
    velocity = kf.x[3:5]
    speed = float(np.linalg.norm(velocity))
    if speed > 1e-6:
        cue = cue + config.walk_weight * min(speed / config.walk_speed, 1.0) * velocity / speed
    cue = cue / max(float(np.linalg.norm(cue)), 1e-9)
    return (1 - config.facing_rate) * facing + config.facing_rate * cue


def _consensus(candidates: list, drop: np.ndarray, config: FusionConfig,
               leave_one_out: bool) -> tuple[list, np.ndarray | None]:
    """The candidates (camera, uv, ray, 3D point) that agree, and their triangulated face point: while
    two or more remain and one's image position is farther than `gate_px` from the point's projection,
    a camera is dropped: the farthest, or with `leave_one_out` (and three or more left) the one without
    which the others' point has the smallest largest residual."""
    kept = list(candidates)
    point = _triangulated(kept, drop, config) if kept else None
    while kept:
        if point is None:
            return kept, None
        if len(kept) < 2:
            return kept, point
        worst, residual = _worst(kept, point)
        if residual <= config.gate_px:
            return kept, point
        rest_point = None
        if leave_one_out and len(kept) >= 3:
            rests = [kept[:i] + kept[i + 1:] for i in range(len(kept))]
            points = [_triangulated(rest, drop, config) for rest in rests]
            spreads = [_worst(rest, p)[1] if p is not None else math.inf for rest, p in zip(rests, points)]
            if math.isfinite(min(spreads)):
                worst = int(np.argmin(spreads))
                rest_point = points[worst]  # the rest's point, triangulated already
        kept.pop(worst)
        if rest_point is None and kept:
            rest_point = _triangulated(kept, drop, config)
        point = rest_point
    return kept, None


def _triangulated(kept: list, drop: np.ndarray, config: FusionConfig) -> np.ndarray | None:
    """The face point (3,) m the candidates' rays and their median audio point triangulate (None where
    they fix no point)."""
    audio = np.median(np.stack([p for *_, p in kept]), axis=0) - drop
    solved = triangulate([r for _, _, r, _ in kept], audio, config.sigma_audio)
    return None if solved is None else solved[0]


def _worst(kept: list, point: np.ndarray) -> tuple[int, float]:
    """The index of the candidate whose image position is farthest from `point`'s projection, and that
    distance px."""
    distances = [_pixel_distance(v.camera, point, uv) for v, uv, _, _ in kept]
    worst = int(np.argmax(distances))
    return worst, distances[worst]


def _start(kf: ConstantVelocityKalman, rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> None:
    """Start the filter at the least-squares point of the measurement rows, with its covariance."""
    info = sum(H.T @ np.linalg.inv(R) @ H for _, H, R in rows)
    rhs = sum(H.T @ np.linalg.inv(R) @ z for z, H, R in rows)
    covariance = np.linalg.inv(info)
    kf.start(covariance @ rhs, covariance)


def _ray(view: _Camera, direction: np.ndarray, quality: float, config: FusionConfig) -> Ray:
    """The camera's ray with the pixel error its quality predicts."""
    sigma = config.sigma_px
    if config.quality_weights:
        sigma = math.hypot(sigma, float(predicted_error_px(quality)))
    return Ray(view.camera.center.numpy(), direction, sigma, float(view.camera.K[1, 1]))


def _pixel_distance(camera: Camera, point: np.ndarray, uv: np.ndarray) -> float:
    """Image distance (px) between the projection of the world `point` (3,) and uv (2,); inf where it does
    not project."""
    p = camera.project(point)
    d = float(np.hypot(*(p - uv)))
    return d if math.isfinite(d) else math.inf


def project(fused: FusedTrack, head: np.ndarray, camera: Camera, frame_times: np.ndarray, name: str,
            tracks: Sequence[Track]) -> Track:
    """The fused track as seen by `camera` (named `name`) at its `frame_times`, from the fused track's
    first time on: the face-box centre `head` (F, 3) m projected (uv px; NaN behind the camera) and the
    fused source xyz m, both interpolated in time; quality from the camera's own track of that speaker
    in `tracks` (NaN where it has none); state "fused" where the camera was used on the nearest fused
    frame, "not-used" where others were, "coast" where none was."""
    times = np.asarray(frame_times, dtype=float)
    ok = np.isfinite(fused.xyz).all(1)
    if not ok.any():
        return Track(fused.speaker, np.zeros(0, int), np.zeros(0), np.zeros((0, 2)))
    t_ok = fused.times[ok]
    frames = np.flatnonzero((times >= t_ok[0] - 1e-9) & (times <= t_ok[-1] + 1e-9))
    at = times[frames]

    def interpolate(x: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(at, t_ok, x[ok, a]) for a in range(3)], axis=1)
    xyz, uv = interpolate(fused.xyz), camera.project(interpolate(head))
    own = next((t for t in tracks if t.speaker == fused.speaker), None)
    quality = np.full(len(frames), np.nan)
    if own is not None:
        index = {int(f): i for i, f in enumerate(own.frames)}
        quality = np.array([own.quality[index[int(f)]] if int(f) in index else np.nan for f in frames])
    nearest = np.clip(np.searchsorted(fused.times, at - 1e-9), 0, len(fused.times) - 1)
    state = []
    for j in nearest:
        used = fused.cameras[j].split("+") if fused.cameras[j] else []
        state.append("coast" if not used else "fused" if name in used else "not-used")
    return Track(fused.speaker, frames, at, uv, xyz, quality, state)


def track_cameras(model: STNet, sequence: Recording, cameras: Sequence[str] | None = None,
                  init_boxes: Mapping[str, Mapping[str, Any]] | None = None, config: TrackerConfig | None = None,
                  fusion: FusionConfig | None = None, progress: bool = True) -> MultiCameraResult:
    """Track every speaker of `sequence` on each of `cameras` (default: all; the first is the reference of the
    fused frames) and fuse them, frame by frame: at each reference frame every camera is tracked up to that
    time (`stnet.tracker.tracked_frames`), the speakers' estimates are fused as `fuse` does, and with
    `fusion.feedback` ("on"; "single" while one speaker is tracked) a camera left out of a fused point it
    disagrees with is recentred on that point's projection (module docstring). Without feedback the result is
    `fuse` of `track_sequence`'s tracks.

    init_boxes: {camera: {speaker: (x, y, w, h)}} on frame 0 of that camera, or None (each person's first
    ground-truth face box on each camera). config None: `TrackerConfig.for_model(model)`."""
    names = list(cameras or sequence.cameras)
    missing = [c for c in names if c not in sequence.cameras]
    if missing or not names:
        raise ValueError(f"cameras: {sequence.name} has {', '.join(sequence.cameras)}, not {', '.join(missing)}")
    config, fusion = config or TrackerConfig.for_model(model), fusion or FusionConfig()
    rig, shift = sequence.rig, np.array([0.0, 0.0, config.z_offset_m])
    streams = [_Stream(c, rig.cameras[c], start_boxes(sequence, c, (init_boxes or {}).get(c)), shift)
               for c in names]
    for stream in streams:
        stream.frames = tracked_frames(model, sequence, stream.name, stream.starts, config=config, progress=False)
    reference = sequence.frame_times(names[0])
    fusers: dict[str, _SpeakerFusion] = {}
    steps: dict[str, list[tuple[int, float, _Step]]] = {}
    for k, t in enumerate(tqdm(reference, desc=f"{sequence.name} {'+'.join(names)}", unit="frame",
                               disable=not progress)):
        for stream in streams:
            stream.advance_to(float(t))
        speakers = dict.fromkeys(s for stream in streams for s in stream.started(float(t)))
        feedback = fusion.feedback == "on" or (fusion.feedback == "single" and len(speakers) == 1)
        views = {s: [v for stream in streams if (v := stream.view(s)) is not None] for s in speakers}
        for speaker in speakers:
            fusers.setdefault(speaker, _SpeakerFusion(rig, fusion))
        for speaker, step in _fuse_frame(fusers, float(t), views).items():
            steps.setdefault(speaker, []).append((k, float(t), step))
            if feedback and step.state == "fused" and step.head is not None:
                for stream in streams:
                    if stream.name not in step.cameras:
                        stream.recentre(speaker, step.head, fusion.gate_px)
    single = {stream.name: tracks_of(stream.rows) for stream in streams}
    order = dict.fromkeys(tr.speaker for ts in single.values() for tr in ts)
    fused = _fused_result({s: steps[s] for s in order if s in steps}, shift, rig,
                          {c: sequence.frame_times(c) for c in names}, single, names[0])
    return MultiCameraResult(fused, single)


class _Stream:
    """One camera's tracker advanced frame by frame for `track_cameras`: its estimates {speaker: [(frame,
    time s, Estimate)]} (the speakers of `starts` in order) and the time of its last tracked frame."""

    def __init__(self, name: str, camera: Camera, starts: Mapping[str, Any], shift: np.ndarray) -> None:
        self.name, self.camera, self.shift, self.starts = name, camera, shift, starts
        self.rows: dict[str, list[tuple[int, float, Estimate]]] = {s: [] for s in starts}
        self.frames: Iterator[tuple[int, float, StreamingTracker, list[Estimate]]] = iter(())
        self.tracker: StreamingTracker | None = None
        self.time, self.done = -math.inf, False

    def advance_to(self, t: float) -> None:
        """Track frames until the last one is at or after `t` s (or the camera has no more)."""
        while not self.done and self.time < t - 1e-9:
            try:
                i, self.time, self.tracker, estimates = next(self.frames)
            except StopIteration:
                self.done = True
                return
            for e in estimates:
                self.rows[e.speaker].append((i, self.time, e))

    def started(self, t: float) -> list[str]:
        """The speakers with an estimate at or before `t` s."""
        return [s for s, r in self.rows.items() if r and r[0][1] <= t + 1e-9]

    def view(self, speaker: str) -> _Camera | None:
        """The speaker's last estimates (enough to interpolate at the fused time) for the fusion."""
        rows = self.rows.get(speaker)
        if not rows:
            return None
        return _Camera.of(self.name, self.camera, tracks_of({speaker: rows[-3:]})[0], self.shift)

    def recentre(self, speaker: str, head: np.ndarray, gate_px: float) -> None:
        """Recentre the speaker's tracker on the projection of the fused face-box centre `head` (3,) m where
        that lies inside the image and more than `gate_px` from the camera's last estimate."""
        if self.tracker is None or speaker not in self.tracker.speakers or not self.rows[speaker]:
            return
        uv = np.asarray(self.camera.project(head), dtype=float)
        inside = np.isfinite(uv).all() and 0 <= uv[0] <= self.camera.width - 1 and 0 <= uv[1] <= self.camera.height - 1
        last = self.rows[speaker][-1][2]
        if inside and math.hypot(uv[0] - last.u, uv[1] - last.v) > gate_px:
            self.tracker.recentre(speaker, (float(uv[0]), float(uv[1])))


FUSED_COLUMNS = ["frame", "time", "speaker", "x", "y", "z", "cameras", "state", "residual_px"]
FUSED_FIELDS = [
    ("frame", "integer", "", "0-based index of the reference camera's video frames"),
    ("time", "number", "s", CLOCK),
    ("speaker", "string", "", "the tracked person (person<p>)"),
    ("x", "number", "m", "x of the fused source (mouth), " + WORLD),
    ("y", "number", "m", "y of the fused source (mouth), " + WORLD),
    ("z", "number", "m", "z of the fused source (mouth), " + WORLD),
    ("cameras", "string", "", "the cameras used on this frame, joined by '+'; empty for none"),
    ("state", "string", "", "fused (two or more cameras), single (one), coast (none: the filter's prediction)"),
    ("residual_px", "number", "px", "largest image distance between a used camera's estimate and the projection "
                                    "of the fused face-box centre"),
]
"""Columns of tracks3d.csv: (name, Table Schema type, unit, description)."""


def write_fused_csv(result: FusedTracks, path: str | Path) -> Path:
    """tracks3d.csv (`FUSED_COLUMNS`, one row per reference frame and speaker, empty cells where a value
    does not exist) and its Table Schema tracks3d.schema.json beside it."""
    path = Path(path)
    with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(FUSED_COLUMNS)
        for t in result.tracks:
            for i in range(len(t.frames)):
                w.writerow([int(t.frames[i]), f"{t.times[i]:.4f}", t.speaker, *map(csv_cell, t.xyz[i]), t.cameras[i],
                            t.state[i], csv_cell(t.residual_px[i])])
    schema = {"description": f"{path.name}: the fused 3D track of each speaker, one row per frame of the reference "
                             f"camera {result.reference}",
              "fields": [{"name": n, "type": ty, **({"unit": u} if u else {}), "description": d}
                         for n, ty, u, d in FUSED_FIELDS],
              "missingValues": [""], "primaryKey": ["frame", "speaker"]}
    write_text(path.with_name(path.stem + ".schema.json"), to_json(schema, indent=1) + "\n")
    return path


def write_fused_json(result: FusedTracks, path: str | Path, **meta: object) -> Path:
    """tracks3d.json: {"units", "meta" (with the reference camera), "tracks": [{speaker, frames, times, xyz,
    cameras, state, residual_px, uv: {camera: {frames, uv}}}]}, the per-camera uv being the fused point's
    projection at that camera's own frames; strict JSON (null where a value does not exist)."""
    units = {"frames": "0-based index of the reference camera's video frames", "times": CLOCK,
             "xyz": "the fused source (mouth), " + WORLD, "cameras": "cameras used per frame, joined by '+'",
             "state": "fused / single / coast", "residual_px": "pixels",
             "uv": "per camera: the fused face-box centre projected at that camera's frames, " + PIXELS}
    per = {name: {t.speaker: t for t in ts} for name, ts in result.per_camera.items()}
    doc = {"units": units, "meta": {**meta, "reference_camera": result.reference}, "tracks": [
        {"speaker": t.speaker, "frames": t.frames, "times": t.times, "xyz": t.xyz, "cameras": t.cameras,
         "state": t.state, "residual_px": t.residual_px,
         "uv": {name: {"frames": ts[t.speaker].frames, "uv": ts[t.speaker].uv} for name, ts in per.items()
                if t.speaker in ts}} for t in result.tracks]}
    return write_text(path, to_json(doc) + "\n")


__all__ = ["FUSED_KALMAN", "FusedTrack", "FusedTracks", "FusionConfig", "MultiCameraResult", "Ray", "fuse",
           "predicted_error_px", "project", "ray_rows", "track_cameras", "triangulate", "write_fused_csv",
           "write_fused_json"]
