"""A classical audio-visual peer: a particle filter in 3D world coordinates (method `pf` of `stnet eval`).

One filter per speaker. Each particle is a mouth position (3,) m and a velocity (3,) m/s in the rig's
world frame, kept inside the rig's source box. Per video frame:

1. predict: damped constant velocity with random acceleration (and a small position jitter);
2. visual likelihood: the face box a particle implies (its mouth raised by `face_above_mouth`, projected
   into the camera, the initial box scaled by initial depth / particle depth) is compared with the
   initial face box by the Bhattacharyya coefficient rho of their HSV colour histograms (Pérez et al.,
   ECCV 2002): log L_v = -visual_sharpness (1 - rho);
3. audio likelihood: the GCF of the last `audio_frames` GCC-PHAT frames at the particle's exact
   delays (`avgeom.gcf_at`, no grid, no depth planes), relative to the room's: a = GCF / max(
   audio_reference, the GCF's peak over a `room_step` lattice of the whole source box), so that about 1
   is the loudest talker's own position whatever the room and the signal; log L_a = audio_sharpness a;
4. adaptive fusion: each modality's reliability is how well its best particle stands out, for vision
   r_v = (max rho - rho_frame) / (1 - rho_frame), rho_frame being the whole frame's match (0 when the
   face matches no better than the frame at large), for audio r_a = min(1, max a) (low when the cloud
   holds no talker, or when the loudest talker is elsewhere, as for a silent speaker's filter);
   the weights are w *= L_v^a_v L_a^a_a with a_m = r_m / (r_v + r_a), so a modality that tells nothing
   (the light is off, the face is hidden, the talker is silent) hands the filter to the other one;
5. estimate: the weighted mean (3D mouth; 2D = the face centre it implies, projected);
6. systematic resampling when the effective sample size falls below `resample_below` N.

It follows Kılıç et al., "Audio assisted robust visual tracking with adaptive particle filtering" (IEEE
TMM 2015), and Qian et al., "3D audio-visual speaker tracking with an adaptive particle filter" (ICASSP
2017) and AV3T ("Multi-speaker tracking from an audio-visual sensing device", IEEE TMM 2019); the
differences are listed in docs/peers.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch

from avgeom import AcousticSetup, Camera, GCCStream, GCFOperator, gcf_at, room_grid

from ..appearance import ColourBins, bhattacharyya, box_histograms
from ..crops import ImageBox
from ..data.sequence import Sequence
from ..fields import integer_field, real_field
from ..sim.render import single_threaded
from ..tracks import Track


@dataclass(frozen=True)
class PFConfig:
    """Parameters of the particle filter; units are metres, seconds and pixels.

    particles: per speaker. face_height: a head's height, for the first depth guess from the initial
    face box. depth_spread: log-normal spread of that guess. face_above_mouth: height of the face
    (head) centre above the mouth. damping: velocity kept per second (0.2: 20 %). acceleration: random
    acceleration, m/s^2 (per sqrt(s)). jitter: position noise, m per sqrt(s). hue_bins, sat_bins, val_bins:
    the HSV histogram; pixels below min_saturation or min_value (0-1) go to the value bins.
    visual_sharpness, audio_sharpness: the likelihood exponents. audio_frames: GCC frames averaged (20 ms
    apart). audio_reference: the least GCF taken for a talker (below it the room is deemed silent).
    room_step: the lattice (m) on which the room's GCF peak is found. resample_below:
    resample when the effective sample size < this share of the particles. seed: of the random draws.
    """

    particles: int = 300
    face_height: float = 0.23
    depth_spread: float = 0.25
    face_above_mouth: float = 0.05
    damping: float = 0.2
    acceleration: float = 1.5
    jitter: float = 0.05
    hue_bins: int = 10
    sat_bins: int = 10
    val_bins: int = 10
    min_saturation: float = 0.1
    min_value: float = 0.2
    visual_sharpness: float = 40.0
    audio_sharpness: float = 20.0
    audio_frames: int = 4
    audio_reference: float = 0.15
    room_step: float = 0.2
    resample_below: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("face_height", "depth_spread", "acceleration", "visual_sharpness", "audio_sharpness",
                     "audio_reference", "room_step"):
            real_field(getattr(self, name), f"PFConfig.{name}", 0.0, ends="(]")
        for name in ("particles", "hue_bins", "sat_bins", "val_bins", "audio_frames"):
            integer_field(getattr(self, name), f"PFConfig.{name}", 1)
        for name in ("damping", "min_saturation", "min_value", "resample_below"):
            real_field(getattr(self, name), f"PFConfig.{name}", 0.0, 1.0)
        real_field(self.jitter, "PFConfig.jitter", 0.0)

    @property
    def bins(self) -> ColourBins:
        """The colour histogram's bins."""
        return ColourBins(self.hue_bins, self.sat_bins, self.val_bins, self.min_saturation, self.min_value)


# --- pieces -----------------------------------------------------------------------------------------------


def colour_bins(frame: np.ndarray, config: PFConfig) -> np.ndarray:
    """Histogram bin of every pixel of an RGB frame (H, W, 3) uint8 -> (H, W) int64, with the filter's
    bins."""
    return config.bins.of(frame)


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices (N,) drawn by systematic resampling of normalised `weights` (N,): one uniform offset,
    N evenly spaced pointers into the cumulative weights (the lowest-variance standard scheme)."""
    n = len(weights)
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0
    return np.searchsorted(cumulative, (rng.random() + np.arange(n)) / n)


def modality_weights(visual_reliability: float, audio_reliability: float) -> tuple[float, float]:
    """The fusion exponents (a_v, a_a) of two reliabilities in [0, 1]: their shares of the sum (0, 0 when
    neither modality is reliable at all)."""
    total = visual_reliability + audio_reliability
    return (0.0, 0.0) if total <= 1e-6 else (visual_reliability / total, audio_reliability / total)


# --- one speaker ------------------------------------------------------------------------------------------


class ParticleFilter:
    """The filter of one speaker on one camera, started from a face box (x, y, w, h) px on `frame` (RGB).

    `step(bins, audio, dt)` advances it by one video frame (`colour_bins` of it) and returns the estimate;
    `audio` is the mean of the last GCC-PHAT frames (1, P, L) of `setup` with the room's GCF peak, or
    None where there is no audio yet.
    """

    def __init__(self, camera: Camera, setup: AcousticSetup, source_box: tuple, frame: np.ndarray,
                 init_box: ImageBox, config: PFConfig, rng: np.random.Generator) -> None:
        x, y, w, h = (float(b) for b in init_box)
        if not (np.isfinite([x, y, w, h]).all() and w >= 1 and h >= 1):
            raise ValueError(f"init_box: expected a finite (x, y, w, h) with w, h >= 1 px, got {init_box}")
        self.camera, self.setup, self.config, self.rng = camera, setup, config, rng
        self.lo, self.hi = (np.asarray(b, dtype=float) for b in source_box)
        self.up = np.array([0.0, 0.0, config.face_above_mouth])
        self.size = np.array([w, h])
        self.n_bins = config.bins.count
        centre = np.array([x + w / 2, y + h / 2])
        self.reference = box_histograms(colour_bins(frame, config), np.array([[x, y, w, h]]), self.n_bins)[0]
        if not self.reference.any():
            raise ValueError(f"init_box: {init_box} holds no pixel of the {frame.shape[1]}x{frame.shape[0]} frame")
        # first depth guess: the depth at which a head of face_height metres is h pixels tall
        ends = camera.backproject(np.array([[centre[0], y], [centre[0], y + h]]), np.ones(2))
        self.depth0 = config.face_height / float(np.linalg.norm(ends[1] - ends[0]))
        n = config.particles
        uv = centre + rng.normal(size=(n, 2)) * self.size / 6
        depth = self.depth0 * np.exp(config.depth_spread * rng.normal(size=n))
        self.position = self._inside(np.asarray(camera.backproject(uv, depth)) - self.up)
        self.velocity = np.zeros((n, 3))
        self.log_weight = np.full(n, -np.log(n))

    def _inside(self, points: np.ndarray) -> np.ndarray:
        return np.clip(points, self.lo + 1e-3, self.hi - 1e-3)

    def predict(self, dt: float) -> None:
        """Move the particles by `dt` seconds of the motion model; a particle that reaches the source
        box's wall stops there (its velocity across the wall is zeroed)."""
        c, n = self.config, self.config.particles
        self.velocity = c.damping**dt * self.velocity + c.acceleration * np.sqrt(dt) * self.rng.normal(size=(n, 3))
        moved = self.position + self.velocity * dt + c.jitter * np.sqrt(dt) * self.rng.normal(size=(n, 3))
        self.position = self._inside(moved)
        self.velocity[self.position != moved] = 0.0

    def face_boxes(self, positions: np.ndarray) -> np.ndarray:
        """The face boxes (N, 4) px the mouth positions (N, 3) imply: NaN for those the camera cannot image."""
        face = positions + self.up
        uv = np.asarray(self.camera.project(face))
        depth = np.asarray(self.camera.depth(face))
        with np.errstate(divide="ignore", invalid="ignore"):
            size = self.size * (self.depth0 / np.where(depth > 0, depth, np.nan))[:, None]
        return np.concatenate([uv - size / 2, size], axis=1)

    def visual_scores(self, bins: np.ndarray) -> tuple[np.ndarray, float]:
        """Bhattacharyya coefficient (N,) of each particle's face box with the initial one (0 off-image),
        and the reliability r_v in [0, 1] of the best against the whole frame's coefficient."""
        rho = bhattacharyya(box_histograms(bins, self.face_boxes(self.position), self.n_bins), self.reference)
        frame = float(bhattacharyya(np.bincount(bins.ravel(), minlength=self.n_bins) / bins.size, self.reference))
        return rho, float(np.clip((rho.max() - frame) / max(1.0 - frame, 1e-9), 0.0, 1.0))

    def audio_scores(self, gcc: torch.Tensor) -> np.ndarray:
        """GCF (N,) at each particle's mouth of one GCC frame (1, P, L)."""
        s = self.setup
        return gcf_at(gcc, torch.from_numpy(self.position), s.mic_positions, s.lag_rate, s.pairs, s.c)[0].numpy()

    def step(self, bins: np.ndarray, audio: tuple[torch.Tensor, float] | None,
             dt: float) -> tuple[np.ndarray, np.ndarray, str]:
        """One video frame: predict by `dt` s, weigh, estimate, resample. Returns the mouth (3,) m, the
        face centre (2,) px and which modalities led ("av", "video", "audio" or "coast": neither)."""
        c = self.config
        self.predict(dt)
        rho, r_v = self.visual_scores(bins)
        log_l = -c.visual_sharpness * (1 - rho)
        if audio is not None:
            a = self.audio_scores(audio[0]) / max(c.audio_reference, audio[1])
            r_a = float(np.clip(a.max(), 0.0, 1.0))
        else:
            a, r_a = np.zeros_like(rho), 0.0
        a_v, a_a = modality_weights(r_v, r_a)
        self.log_weight = self.log_weight + a_v * log_l + a_a * c.audio_sharpness * a
        self.log_weight -= self.log_weight.max()
        w = np.exp(self.log_weight)
        w /= w.sum()
        mouth = w @ self.position
        uv = np.asarray(self.camera.project(mouth + self.up))
        if 1.0 / np.square(w).sum() < c.resample_below * c.particles:
            keep = systematic_resample(w, self.rng)
            self.position, self.velocity = self.position[keep], self.velocity[keep]
            self.log_weight = np.full(c.particles, -np.log(c.particles))
        else:
            self.log_weight = np.log(w)
        state = "coast" if a_v + a_a == 0 else "video" if a_v > 0.75 else "audio" if a_a > 0.75 else "av"
        return mouth, uv, state


# --- a sequence ---------------------------------------------------------------------------------------------


def track_pf(sequence: Sequence, cam: str, init_boxes: Mapping[str, tuple[int, ImageBox]],
             config: PFConfig | None = None) -> list[Track]:
    """Track each speaker of `init_boxes` {speaker: (first frame, (x, y, w, h))} on camera `cam` with its
    own particle filter, from its first frame on; one `Track` per speaker with 2D (the face centre) and
    3D (the mouth) estimates. The GCC-PHAT of each audio frame is computed once for every filter."""
    with single_threaded():  # small tensors: torch's intra-op threads only wait on each other
        return _track(sequence, cam, init_boxes, config or PFConfig())


def _track(sequence: Sequence, cam: str, init_boxes: Mapping[str, tuple[int, ImageBox]],
           config: PFConfig) -> list[Track]:
    camera = sequence.rig.cameras[cam]
    setup = AcousticSetup.from_rig(sequence.rig)
    stream = GCCStream(setup, history=config.audio_frames)
    framing, fed = stream.framing, 0
    room = room_grid(*sequence.rig.source_box, config.room_step)
    room_gcf = GCFOperator(setup.lag_index(room), setup.width)
    times = sequence.frame_times(cam)
    filters: dict[str, ParticleFilter] = {}
    rows: dict[str, list] = {speaker: [] for speaker in init_boxes}
    for i, t in enumerate(times):
        starting = [s for s, (first, _) in init_boxes.items() if first == i]
        running = [s for s in filters]
        if not starting and not running:
            continue
        frame = sequence.frame(cam, i)
        for k, speaker in enumerate(init_boxes):
            if speaker in starting:
                rng = np.random.default_rng([config.seed, k])
                filters[speaker] = ParticleFilter(camera, setup, sequence.rig.source_box, frame,
                                                  init_boxes[speaker][1], config, rng)
                box = np.asarray(init_boxes[speaker][1])
                rows[speaker].append((i, t, box[:2] + box[2:] / 2, filters[speaker].position.mean(0), "init"))
        if not running:
            continue
        newest = framing.audio_frame(t, 1.0)  # t seconds = frame t at 1 frame/s
        need = newest * framing.hop + framing.length
        audio = None
        if newest >= config.audio_frames - 1 and need <= sequence.audio.num_samples:
            if need > fed:
                stream.push(torch.from_numpy(sequence.audio.read(fed, need)))
                fed = need
            gcc = torch.as_tensor(stream.window(newest, config.audio_frames)).mean(0, keepdim=True)  # GCF is linear
            audio = gcc, float(room_gcf(gcc).max())
        bins = colour_bins(frame, config)
        dt = float(t - times[i - 1])
        for speaker in running:
            mouth, uv, state = filters[speaker].step(bins, audio, dt)
            rows[speaker].append((i, t, uv, mouth, state))
    tracks = []
    for speaker, r in rows.items():
        if r:
            frames, ts, uv, xyz, states = zip(*r)
            tracks.append(Track(speaker, np.array(frames), np.array(ts), np.array(uv), np.array(xyz),
                                state=list(states)))
    return tracks
