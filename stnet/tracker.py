"""The STNet tracker (paper Algorithm 2): one tracker per speaker on one camera, streaming or over a sequence.

Per video frame at time t (seconds, audio clock) and per speaker:

1. cut the search crop (crop_size px, mean-colour padding) centred on the last position;
2. the visual observation O_t: STNet's own visual branch, (o_t, b_lmax) or None when max F^v < theta_v, or
   an external observer's face box (`stnet.observers`, e.g. OpenCV's CSRT; the crop is then centred on it);
3. vgGCF of the m1 audio frames ending at or before t, guided by the face box (o_t, b_lmax x b_lmax), or
   by the search box itself without a face (the paper's stGCF fallback);
4. fuse: position (crop px; image position = crop origin + position) and quality q; with an external
   observer, its box centre is reported where STNet's own visual peak (the speaker's appearance)
   confirms it; where the peak is elsewhere the fused position is reported and the observer restarted at
   the peak; without a visual peak (dark, occluded) the observer's box is still reported, until
   `patience` frames in a row without a peak and with the fused position away from the box set the
   observer aside (the crop then follows the fused position until a peak appears); the 3D position
   comes from the audio along the camera ray through it, smoothed by a 3D Kalman filter (`depth="ray"`,
   `stnet.depth.DepthTrack`), or is the image position back-projected at D_kmax, the depth of the vgGCF
   peak (`depth="dkmax"`, the paper); plus ``z_offset_m``;
5. template update (q >= theta1: a new template at the estimate, of side b_lmax, or the initial scale
   without a face) or reset (q <= theta2: the initial template; the next crop is centred on o_t).

The GCC-PHAT of each audio frame is computed once (`GCCStream`) and shared by all speakers; the visual
branch and the fusion run once per frame for all speakers (one batch). See ``docs/tracker.md``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple

import numpy as np
import torch
from torch import Tensor
from tqdm import tqdm

from avgeom import VGGCF, AcousticMaps, AcousticSetup, GCCStream, Rig, Selection, vggcf
from avgeom.framing import Framing

from .appearance import ColourBins, bhattacharyya, body_box
from .crops import ImageBox, box_centre, search_crop, template
from .data import AudioSource, Sequence, default_depths
from .depth import MOUTH_OFFSET_M, DepthTrack, pooled_gcc
from .kalman import TRAINED, KalmanNoise
from .model import PAPER_THRESHOLDS, STNet
from .model.stnet import TemplateFeatures, VisualObservation
from .model.visual import VisualFeatures
from .observers import OBSERVERS, VisualObserver, make_observer
from .tracks import Track


@dataclass(frozen=True)
class TrackerConfig:
    """Switches of the tracker (the model's own, such as theta_v, stay in its `STNetConfig`).

    theta1, theta2: update the template when q >= theta1, reset it when q <= theta2 (paper AV16.3: 0.98,
    0.94; CAV3D 0.985, 0.945; reference code 0.985, 0.94; docs/decisions.md, D2). update_reset: "auto"
    applies them when more than one speaker is tracked (MOT) and not for a single one (SOT), as the
    paper; "on", "off" force it. reset_moves_output: a reset also reports o_t as the current position
    (the reference code; the paper only moves the next crop: docs/decisions.md, D14). m1: audio frames of
    history; rule, penalty, depth_rule: the vgGCF selection (`avgeom.Selection`; m2 is the model's
    gcf_maps). z_offset_m: added to the world z of every 3D estimate (the reference code's -0.1 against
    AV16.3's mouth ground truth; docs/decisions.md, D13). margin_px: positions are clamped to the image
    enlarged by this margin.
    audio_lead_s: how far audio may be pushed ahead of the video before its oldest frames are dropped.
    depth: where the 3D output's depth comes from: "ray" (the audio along the camera ray through the
    estimate, then a 3D constant-velocity Kalman filter: `stnet.depth.DepthTrack`) or "dkmax" (the depth
    plane of the highest vgGCF peak, the paper). mouth_offset_m: for "ray", the sound source's world z
    relative to the tracked face-box centre (tuned on the training split). kalman: the filter's noise
    levels (`stnet.kalman.TRAINED`).
    observer: where O_t comes from (`stnet.observers`): "stnet" (the model's visual branch), "csrt", "kcf",
    or "auto" (CSRT while several speakers are tracked, the visual branch while one is; CSRT keeps
    observing then, unused, so that it is current when a second speaker joins).
    agreement: with an external observer, its box centre is reported while STNet's own visual peak lies
    within agreement x its box side of it; a peak farther away restarts the observer there, and the fused
    position is reported (see step 4 above).
    patience: with an external observer, after this many frames in a row in which nothing confirms its
    box (no visual peak above θv, and the fused audio-visual position farther than agreement x its box
    side), the observer is set aside: the crop follows the fused position (the audio pulls it) until a
    visual peak appears, where the observer restarts ("restart"); 0 = never set aside.
    separation: identities through crossings: where two speakers' estimates come closer than separation x
    the smaller initial face side, one of them (`coast_rule`) coasts on its recent motion ("coast": no
    template update, no observer restart) until they part; 0 = off (the default 1 was chosen on unseen
    validation scenes: docs/tracker.md).
    coast_rule: which of two speakers on one person coasts: "appearance" (the one whose visual peak score
    fits its own recent scores less) or "motion" (the one whose estimate lies farther from where its own
    recent motion puts it, by more than MOTION_TIE face sides; appearance decides closer calls; the default,
    chosen on validation scenes: docs/tracker.md).
    renew_edge_template: a speaker whose initial template square leaves the image (one who starts at the
    image edge: the template is partly padding) gets a new initial template, once, on the first frame its
    tracked square lies wholly inside the image while it is not coasting ("renew"; on by default since
    stop 25, chosen on validation scenes with the CSRT observer: docs/tracker.md).
    reacquire: re-acquisition of a lost speaker: after this many frames in a row without a face (neither
    STNet's visual peak above θv nor an external observer's box: "no-face"), and again every this many
    while it lasts, the speaker's template is searched for over the whole image (search crops tiling it);
    the best peak above θv not within `separation` face sides of another tracked speaker becomes the
    estimate and the next crop's centre ("reacquire"); 0 = off (the default 5 was chosen on validation
    scenes: docs/tracker.md).
    colour_margin: identity by the colour of the clothes (`stnet.appearance`), while several speakers are
    tracked: each speaker's reference is the colour histogram of the box under its face, taken on the
    first such frame with the box inside the image and no other speaker near. Where the clothes under a
    speaker's estimate match another speaker's reference better than its own by more than this
    Bhattacharyya margin, it is on the other person ("stray", counted as lost for `reacquire`); the
    `reacquire` scan, which then also runs while the speaker coasts, takes the best peak whose clothes
    match the speaker's reference, down to COLOUR_SCORE x θv (`StreamingTracker._scan`). A speaker whose
    reference is within the margin of another's (look-alikes) is told apart by its template alone. 0 =
    off.
    """

    theta1: float = PAPER_THRESHOLDS.theta1
    theta2: float = PAPER_THRESHOLDS.theta2
    update_reset: Literal["auto", "on", "off"] = "auto"
    reset_moves_output: bool = False
    m1: int = 15
    rule: str = VGGCF.rule
    penalty: float = VGGCF.penalty
    depth_rule: str = "peak"
    z_offset_m: float = 0.0
    margin_px: float = 0.0
    audio_lead_s: float = 1.0
    depth: Literal["ray", "dkmax"] = "ray"
    mouth_offset_m: float = MOUTH_OFFSET_M
    kalman: KalmanNoise = TRAINED
    observer: str = "auto"
    agreement: float = 1.0
    patience: int = 0
    separation: float = 1.0
    coast_rule: Literal["appearance", "motion"] = "motion"
    renew_edge_template: bool = True
    reacquire: int = 5
    colour_margin: float = 0.2

    @classmethod
    def for_model(cls, model: STNet, **changes: Any) -> TrackerConfig:
        """The configuration with the weights' calibrated θ1, θ2 (`STNet.thresholds`; the paper's when the
        weights have none), then `changes`."""
        theta1, theta2 = model.thresholds or PAPER_THRESHOLDS
        return cls(**{"theta1": theta1, "theta2": theta2, **changes})

    def __post_init__(self) -> None:
        if not 0 < self.theta2 < self.theta1:
            raise ValueError(f"theta1, theta2: expected 0 < theta2 < theta1, got {self.theta1}, {self.theta2}")
        if self.update_reset not in ("auto", "on", "off"):
            raise ValueError(f"update_reset: expected 'auto', 'on' or 'off', got {self.update_reset!r}")
        if not (isinstance(self.m1, int) and self.m1 >= 1):
            raise ValueError(f"m1: expected an integer >= 1 audio frames, got {self.m1!r}")
        if not (self.margin_px >= 0 and self.audio_lead_s >= 0):
            raise ValueError(f"margin_px, audio_lead_s: expected >= 0, got {self.margin_px}, {self.audio_lead_s}")
        if self.depth not in ("ray", "dkmax"):
            raise ValueError(f"depth: expected 'ray' (audio along the camera ray) or 'dkmax' (the paper), "
                             f"got {self.depth!r}")
        if self.observer not in OBSERVERS:
            raise ValueError(f"observer: expected one of {', '.join(OBSERVERS)}, got {self.observer!r}")
        if not self.separation >= 0:
            raise ValueError(f"separation: expected a factor >= 0 of the face side (0 = off), got {self.separation}")
        if self.coast_rule not in ("appearance", "motion"):
            raise ValueError(f"coast_rule: expected 'appearance' or 'motion', got {self.coast_rule!r}")
        if not self.agreement > 0:
            raise ValueError(f"agreement: expected a factor > 0 of the observed box side, got {self.agreement}")
        if not (isinstance(self.patience, int) and self.patience >= 0):
            raise ValueError(f"patience: expected an integer >= 0 frames (0 = off), got {self.patience!r}")
        if not (isinstance(self.reacquire, int) and self.reacquire >= 0):
            raise ValueError(f"reacquire: expected an integer >= 0 frames (0 = off), got {self.reacquire!r}")
        if not 0 <= self.colour_margin < 1:
            raise ValueError(f"colour_margin: expected a Bhattacharyya margin in [0, 1) (0 = off), "
                             f"got {self.colour_margin}")


class Estimate(NamedTuple):
    """One speaker in one frame: image (u, v) px, world (x, y, z) m, quality q in (0, 1), and the state:
    tags joined by "+", the conditions "bad-frame", "no-audio", "no-face", "clamped", "no-depth" first, then the action
    "update" or "reset"; "stray" when its clothes match another speaker's better than its own
    (`TrackerConfig.colour_margin`); "restart" when an external observer was restarted at the estimate, "reacquire" when
    a lost speaker was found again elsewhere in the image (`TrackerConfig.reacquire`), "coast" when the
    estimate is the speaker's motion while another speaker holds its place, "renew" when a template cut at
    the image edge was taken again inside it, "recentre" when the crop was put where other cameras place
    the speaker (`StreamingTracker.recentre`); "track" when there is nothing to report."""

    speaker: str
    u: float
    v: float
    x: float
    y: float
    z: float
    quality: float
    state: str


def decide(quality: float, config: TrackerConfig) -> Literal["track", "update", "reset"]:
    """The template action for quality q: "update" if q >= theta1, "reset" if q <= theta2, else "track"."""
    if quality >= config.theta1:
        return "update"
    return "reset" if quality <= config.theta2 else "track"


HISTORY = 10
"""Frames of a speaker's recent positions and scores kept for its motion and appearance."""
MAX_COAST_S = 1.5
"""A coasting speaker moves on its last velocity for at most this long (s), then holds."""
MOTION_TIE = 0.5
"""coast_rule "motion": estimates' distances from their predicted motion closer than this many face sides
are a tie, which appearance decides."""
COLOUR_MATCH = 0.75
"""colour_margin: the least Bhattacharyya coefficient between a re-acquired place's clothes and the
speaker's reference."""
COLOUR_SCORE = 0.5
"""colour_margin: a re-acquired place's visual peak score is at least this fraction of θv (clothes alone
are fooled by furniture of their colour)."""
COLOUR_CLEAR = 2.0
"""colour_margin: a speaker's clothing reference is taken only with every other speaker's estimate at
least this many face sides away."""
COLOURS = ColourBins()
"""The bins of the clothing histograms."""


@dataclass
class _Speaker:
    """Per-speaker state: initial and current template features (1, C, k, k), the initial target scale
    max(w, h) px, the next crop centre (u, v) px, for the ray depth the 3D track, and the external visual
    observer with the size (w, h) px of its last box."""

    initial: Tensor
    template: Tensor
    scale: float
    centre: tuple[float, float]
    track3d: DepthTrack | None = None
    observer: VisualObserver | None = None
    size: tuple[float, float] = (0.0, 0.0)
    history: deque[tuple[float, float, float, float]] = field(default_factory=lambda: deque(maxlen=HISTORY))
    """The last frames not coasted: (t s, u px, v px, visual peak score)."""
    coast_start: float | None = None
    """t s of the first frame of the current coast (None while not coasting)."""
    recentred: bool = False
    """Whether `StreamingTracker.recentre` moved the crop since the last frame."""
    partial: bool = False
    """Whether the initial template's square left the image (and has not been renewed)."""
    unconfirmed: int = 0
    """Frames in a row in which nothing confirmed the external observer's box (`TrackerConfig.patience`)."""
    set_aside: bool = False
    """Whether the external observer is set aside (`TrackerConfig.patience`, or a coast longer than
    MAX_COAST_S) until a peak appears."""
    lost: int = 0
    """Frames in a row without a face ("no-face") or on another person ("stray"; `TrackerConfig.reacquire`)."""
    colour: np.ndarray | None = None
    """The clothing reference histogram (COLOURS.count,) (`TrackerConfig.colour_margin`), None until taken."""

    @property
    def coasting(self) -> bool:
        """Whether the speaker coasts (`TrackerConfig.separation`)."""
        return self.coast_start is not None

    @property
    def side(self) -> float:
        """max(w, h) px of the external observer's last box."""
        return max(self.size)

    def note_coast(self, coast: bool, t: float) -> bool:
        """Count the frame at `t` s, coasting or not; whether the coast has lasted longer than MAX_COAST_S."""
        if not coast:
            self.coast_start = None
            return False
        if self.coast_start is None:
            self.coast_start = t
        return t - self.coast_start > MAX_COAST_S

    def remember(self, t: float, uv: Tensor, score: float) -> None:
        self.history.append((t, float(uv[0]), float(uv[1]), score))

    def appearance(self, score: float) -> float:
        """`score` (max F^v) against the speaker's median score over its history (1 when it has none)."""
        if not self.history:
            return 1.0
        typical = float(np.median([h[3] for h in self.history]))
        return score / typical if typical > 0 else score

    def predict(self, t: float) -> Tensor:
        """The image position (2,) px at `t` by constant velocity from the history (held after
        MAX_COAST_S, and where the history is too short)."""
        if not self.history:
            return torch.tensor(self.centre, dtype=torch.float64)
        t1, u1, v1, _ = self.history[-1]
        t0, u0, v0, _ = self.history[0]
        if t1 - t0 <= 0:
            return torch.tensor((u1, v1), dtype=torch.float64)
        dt = min(t - t1, MAX_COAST_S)
        return torch.tensor((u1 + (u1 - u0) / (t1 - t0) * dt, v1 + (v1 - v0) / (t1 - t0) * dt), dtype=torch.float64)


class StreamingTracker:
    """STNet trackers for the speakers of one camera, fed with audio and video as they arrive.

    Push audio with `push_audio` (any block sizes, samples on the rig's audio clock from t = 0), then each
    video frame with `push_frame(image, t)`: its estimates use the audio frames that end at or before t.
    `depths` (D,) metres: camera-frame depth planes of the acoustic maps. `config` None:
    `TrackerConfig.for_model(model)` (the weights' calibrated thresholds). The model is put in eval mode
    (BatchNorm running statistics, no dropout) and run under ``torch.inference_mode``.
    """

    def __init__(self, model: STNet, rig: Rig, camera_name: str, depths: Any,
                 config: TrackerConfig | None = None) -> None:
        if camera_name not in rig.cameras:
            raise KeyError(f"camera_name: no camera {camera_name!r} in the rig; cameras: {', '.join(rig.cameras)}")
        self.model, self.config = model.eval(), config or TrackerConfig.for_model(model)
        self.camera, self.source_box = rig.cameras[camera_name], rig.source_box
        self.depths = torch.as_tensor(np.asarray(depths, dtype=np.float64))
        setup = AcousticSetup.from_rig(rig)
        framing = Framing.from_seconds(setup.fs)
        lead = math.ceil(self.config.audio_lead_s * setup.fs / framing.hop)
        self.audio = GCCStream(setup, framing, history=self.config.m1 + lead)
        c = model.config
        self.selection = Selection(c.gcf_maps, self.config.rule, self.config.penalty, self.config.depth_rule)
        self.grid_step = c.gcf_grid_step()
        size = c.crop_size
        self.scan_centres = [(u, v) for v in _tiles(self.camera.height, size) for u in _tiles(self.camera.width, size)]
        """Centres (u, v) px of the search crops a whole-image scan tiles the image with (`reacquire`)."""
        self.speakers: dict[str, _Speaker] = {}
        self.last_image: np.ndarray | None = None
        self.last_maps: dict[str, tuple[AcousticMaps, tuple[float, float, float]]] = {}
        """Of the last `push_frame`, per speaker: its vgGCF and search box (x, y, side) px."""
        self.last_peaks: dict[str, tuple[float, tuple[float, float]]] = {}
        """Of the last `push_frame`, per speaker: STNet's own visual peak, (max F^v, image (u, v) px), found
        or not (`stnet.calibration` measures θv on it)."""

    # --- input -------------------------------------------------------------------------------------------
    def add_speaker(self, speaker: str, image: np.ndarray, box: ImageBox) -> None:
        """Start tracking `speaker` from the face `box` (x, y, w, h) px in `image` (H, W, 3) RGB; the box may
        lie partly outside the image. The first estimate comes with the next `push_frame`."""
        if speaker in self.speakers:
            raise ValueError(f"speaker: {speaker!r} is already tracked")
        _check_image(image, self.image_shape)
        x, y, w, h = check_box(box, self.camera.width, self.camera.height)
        centre = (x + w / 2, y + h / 2)
        with _inference(self.model):
            features = self._embed([self._template_image(image, centre, max(w, h))])
        observer = make_observer(self.config.observer)
        if observer is not None:
            observer.start(image, (x, y, w, h))
        self.speakers[speaker] = _Speaker(features, features, max(w, h), centre, self._depth_track(), observer,
                                          (w, h), partial=not self._square_inside(centre, max(w, h)))
        self.last_image = image

    def recentre(self, speaker: str, uv: tuple[float, float]) -> None:
        """Put `speaker`'s next search crop at uv (u, v) px, where other evidence places it (the fused
        point of several cameras: `stnet.multicam`): its template goes back to the initial one, its recent
        motion is forgotten, a coast ends (the coast limit counts anew), an external observer restarts
        there, and its next estimate is tagged "recentre"."""
        if speaker not in self.speakers:
            raise KeyError(f"speaker: {speaker!r} is not tracked; tracked: {', '.join(self.speakers) or 'none'}")
        if not all(math.isfinite(c) for c in uv):
            raise ValueError(f"uv: expected finite pixel coordinates, got {uv}")
        state = self.speakers[speaker]
        state.centre = (float(uv[0]), float(uv[1]))
        state.template = state.initial
        state.history.clear()
        state.coast_start, state.recentred = None, True
        if self.last_image is not None:
            self._start_observer(state, self.last_image, state.centre)

    def push_audio(self, samples: Any) -> int:
        """Append audio samples (M, S) float; returns the number of audio frames they completed."""
        return self.audio.push(torch.as_tensor(samples))

    def push_frame(self, image: np.ndarray | None, t: float) -> list[Estimate]:
        """Track every speaker in the video frame `image` (H, W, 3) RGB taken at `t` seconds (audio clock).
        A missing frame (None) reuses the previous image and reports "bad-frame"."""
        if not self.speakers:
            raise RuntimeError("push_frame: no speaker to track; call add_speaker first")
        tags = []
        if image is None:
            image, tags = self.last_image, ["bad-frame"]
            assert image is not None  # add_speaker keeps its image, and a speaker is tracked
        else:
            _check_image(image, self.image_shape)
            self.last_image = image
        gcc, complete = self._gcc_window(t)
        if not complete:
            tags.append("no-audio")
        ids = list(self.speakers)
        colours = self._take_colours(image)
        seen = [self._observe(self.speakers[s], None if "bad-frame" in tags else image) for s in ids]
        with _inference(self.model):
            templates = torch.cat([self.speakers[s].template for s in ids])
            visual, observation, origins = self._look(image, [self.speakers[s].centre for s in ids], templates)
            own = [_face(observation.at(i), origins[i]) for i in range(len(ids))]
            peaks = origins + observation.center.double()
            self.last_peaks = {s: (float(observation.score[i]), (float(peaks[i, 0]), float(peaks[i, 1])))
                               for i, s in enumerate(ids)}
            faces = [own[i] if seen[i] is None else seen[i] for i in range(len(ids))]
            maps = [self._vggcf(gcc, face, origin) for face, origin in zip(faces, origins)]
            size = float(self.model.config.crop_size)
            self.last_maps = {s: (m, (float(o[0]), float(o[1]), size)) for s, m, o in zip(ids, maps, origins)}
            position, quality = self.model.fuse(visual, torch.stack([m.maps for m in maps]))
            uv = origins + position.double()
            tagged = [list(tags) for _ in ids]
            placed = [self._place(self.speakers[s], uv[i], seen[i], own[i], tagged[i]) for i, s in enumerate(ids)]
            coast = self._conflicts(ids, [p for p, _ in placed], [self.last_peaks[s][0] for s in ids], t)
            out = []
            for i, s in enumerate(ids):
                position_i, restart = placed[i]
                state = self.speakers[s]
                fit = self._colour_fit(image if colours else None, s, position_i)
                if not coast[i] and fit is not None and fit[1] - fit[0] > self.config.colour_margin:
                    tagged[i].append("stray")
                if state.note_coast(coast[i], t) and self._external(state):
                    state.set_aside = True  # its observer stayed with the speaker it met
                state.lost = state.lost + 1 if "no-face" in tagged[i] or "stray" in tagged[i] else 0
                found = None
                if self._lost_long(state, tagged[i]) and (not coast[i] or fit is not None):
                    others = [placed[j][0] for j in range(len(ids)) if j != i]
                    found = self._scan(image, s, others, colours)
                if found is not None:
                    position_i = found
                    restart = (float(found[0]), float(found[1])) if state.observer is not None else None
                    state.history.clear()  # its motion so far led away from it
                    state.coast_start, coast[i] = None, False
                    tagged[i].append("reacquire")
                elif coast[i]:
                    position_i, restart = self._clamp(state.predict(t)), None
                    tagged[i].append("coast")
                if not coast[i]:
                    state.remember(t, position_i, self.last_peaks[s][0])
                out.append(self._finish(s, image, position_i, faces[i], maps[i], float(quality[i]), tagged[i], gcc,
                                        t, restart, coast[i]))
            return out

    def _lost_long(self, state: _Speaker, tags: list[str]) -> bool:
        """Whether the speaker is to be searched for over the whole image this frame (`reacquire`)."""
        every = self.config.reacquire
        return every > 0 and state.lost > 0 and state.lost % every == 0 and "bad-frame" not in tags

    def _scan(self, image: np.ndarray, speaker: str, others: list[Tensor], colours: bool) -> Tensor | None:
        """The image position (2,) px where `speaker`'s template matches best over search crops tiling
        `image`: the highest visual peak that lies in the image and at least `separation` x the speaker's
        face side from each of `others` (other speakers' estimates, (2,) px), and that is at or above θv;
        with `colours` (`colour_margin`) and the speaker's clothing reference, instead the highest peak
        at or above COLOUR_SCORE x θv whose clothes match the reference (`_colour_fit`: at least
        COLOUR_MATCH, and by the margin better than any other speaker's). None where there is none."""
        state = self.speakers[speaker]
        centres = self.scan_centres
        _, observation, origins = self._look(image, centres, state.template.expand(len(centres), -1, -1, -1))
        peaks = origins + observation.center.double()
        apart = self.config.separation * state.scale
        by_colour = colours and self._distinct(speaker) is not None
        theta_v = self.model.config.theta_v
        floor = COLOUR_SCORE * theta_v if theta_v is not None else -math.inf
        for i in torch.argsort(observation.score, descending=True).tolist():
            if not (bool(observation.found[i]) or (by_colour and float(observation.score[i]) >= floor)):
                break
            u, v = float(peaks[i, 0]), float(peaks[i, 1])
            inside = 0 <= u < self.camera.width and 0 <= v < self.camera.height
            if not (inside and all(float(torch.linalg.vector_norm(peaks[i] - o)) >= apart for o in others)):
                continue
            fit = self._colour_fit(image, speaker, peaks[i]) if by_colour else None
            if not by_colour or (fit is not None and fit[0] >= COLOUR_MATCH
                                 and fit[0] - fit[1] >= self.config.colour_margin):
                return peaks[i]
        return None

    def _take_colours(self, image: np.ndarray) -> bool:
        """Whether clothes tell speakers apart in this frame (`colour_margin` > 0 and several speakers);
        if so, first the clothing reference of each speaker that has none yet is taken in `image`, where
        its box lies inside the image and every other speaker is at least COLOUR_CLEAR face sides away."""
        if self.config.colour_margin <= 0 or len(self.speakers) < 2:
            return False
        for speaker, state in self.speakers.items():
            if state.colour is not None:
                continue
            x, y, w, h = body_box(state.centre, state.side)
            inside = x >= 0 and y >= 0 and x + w <= self.camera.width and y + h <= self.camera.height
            clear = all(math.dist(state.centre, other.centre) >= COLOUR_CLEAR * state.scale
                        for name, other in self.speakers.items() if name != speaker)
            if inside and clear:
                state.colour = COLOURS.histogram(image, (x, y, w, h))
        return True

    def _distinct(self, speaker: str) -> np.ndarray | None:
        """`speaker`'s clothing reference where it differs from every other speaker's by the margin (a
        Bhattacharyya coefficient below 1 - `colour_margin`), else None: look-alikes are told apart by
        nothing but their template."""
        mine = self.speakers[speaker].colour
        others = [o.colour for name, o in self.speakers.items() if name != speaker and o.colour is not None]
        if mine is None or any(float(bhattacharyya(mine, o)) >= 1 - self.config.colour_margin for o in others):
            return None
        return mine

    def _colour_fit(self, image: np.ndarray | None, speaker: str, uv: Tensor) -> tuple[float, float] | None:
        """How the clothes in `image` under a face of `speaker`'s side at uv (2,) px match its own reference
        and the best of the other speakers' (Bhattacharyya coefficients; 0 where no other has one); None
        without an image, without a reference of its own that is `_distinct`, or where the box holds no
        pixel of the image."""
        state = self.speakers[speaker]
        mine = self._distinct(speaker)
        if image is None or mine is None:
            return None
        hist = COLOURS.histogram(image, body_box((float(uv[0]), float(uv[1])), state.side))
        if not hist.any():
            return None
        others = [float(bhattacharyya(hist, o.colour)) for name, o in self.speakers.items()
                  if name != speaker and o.colour is not None]
        return float(bhattacharyya(hist, mine)), max(others, default=0.0)

    def _look(self, image: np.ndarray, centres: list[tuple[float, float]],
              templates: Tensor) -> tuple[VisualFeatures, VisualObservation, Tensor]:
        """The visual branch on the search crops of `image` centred on `centres` (u, v) px, one template's
        features per crop (`templates` (B, C, k, k)): the features, O_t and the crops' integer origins
        (B, 2) px, float64."""
        cuts = [search_crop(image, c, self.model.config.crop_size) for c in centres]
        crops = torch.from_numpy(np.stack([c for c, _ in cuts])).permute(0, 3, 1, 2).float()
        visual, observation = self.model.observe(TemplateFeatures(templates), crops)
        return visual, observation, torch.tensor([o for _, o in cuts], dtype=torch.float64)

    def _conflicts(self, ids: list[str], uv: list[Tensor], scores: list[float], t: float) -> list[bool]:
        """Which speakers coast this frame at `t` s: of two estimates uv (2,) px closer than `separation` x
        the smaller initial face side (both on one person), the one `coast_rule` picks coasts on its
        motion: the one whose visual peak score is lower against its own recent scores (its appearance fits
        the place less), or for "motion" first the one farther from its predicted position."""
        coast = [False] * len(ids)
        if self.config.separation <= 0:
            return coast
        states = [self.speakers[s] for s in ids]
        fit = [st.appearance(score) for st, score in zip(states, scores)]
        stray = [float(torch.linalg.vector_norm(p - st.predict(t))) / st.scale for st, p in zip(states, uv)]
        for i in range(len(ids)):
            for j in range(i + 1, len(ids)):
                near = self.config.separation * min(states[i].scale, states[j].scale)
                if float(torch.linalg.vector_norm(uv[i] - uv[j])) >= near:
                    continue
                if self.config.coast_rule == "motion" and abs(stray[i] - stray[j]) > MOTION_TIE:
                    coast[i if stray[i] > stray[j] else j] = True
                else:
                    coast[i if fit[i] < fit[j] else j] = True
        return coast

    def _observe(self, state: _Speaker, image: np.ndarray | None) -> ImageBox | None:
        """The external observer's box in `image` (None without one, on a bad frame, while it is set aside,
        when it lost the target, or while observer "auto" follows one speaker: its CSRT then keeps up
        with the speaker unused, so that it is current when a second one joins); the next crop is centred
        on it."""
        if state.observer is None or image is None or state.set_aside:
            return None
        box = state.observer.observe(image)
        if box is not None:
            state.size = (box[2], box[3])
        if box is None or not self._external(state):
            return None
        if not state.coasting:  # a coasting speaker's crop stays on its motion, not on the one it met
            state.centre = box_centre(box)
        return box

    # --- one speaker's result ----------------------------------------------------------------------------
    def _place(self, state: _Speaker, uv: Tensor, seen: ImageBox | None, own: ImageBox | None,
               tags: list[str]) -> tuple[Tensor, tuple[float, float] | None]:
        """The speaker's image position from the fused one `uv` (2,) px and the external observer's box
        `seen` checked by STNet's own visual observation `own` (step 4), clamped; and where to restart the
        observer (None: keep it)."""
        if own is None and seen is None:
            tags.append("no-face")
        if not self._external(state) or "bad-frame" in tags:
            return self._clamped(uv, tags), None
        peak = None if own is None else box_centre(own)
        if peak is not None and not (0 <= peak[0] < self.camera.width and 0 <= peak[1] < self.camera.height):
            peak = None  # a peak on the crop's padding
        gate = self.config.agreement * state.side
        if seen is None or (peak is not None and math.dist(peak, box_centre(seen)) > gate):
            return self._clamped(uv, tags), peak  # the fused position (also while set aside); restart at the peak
        confirmed = peak is not None or math.dist((float(uv[0]), float(uv[1])), box_centre(seen)) <= gate
        state.unconfirmed = 0 if confirmed else state.unconfirmed + 1
        if 0 < self.config.patience <= state.unconfirmed:
            state.set_aside, state.unconfirmed = True, 0
            return self._clamped(uv, tags), None
        return self._clamped(torch.tensor(box_centre(seen), dtype=uv.dtype), tags), None

    def _clamped(self, uv: Tensor, tags: list[str]) -> Tensor:
        clamped = self._clamp(uv)
        if not torch.equal(clamped, uv):
            tags.append("clamped")
        return clamped

    def _finish(self, speaker: str, image: np.ndarray, uv: Tensor, face: ImageBox | None, maps: AcousticMaps,
                quality: float, tags: list[str], gcc: Tensor, t: float, restart: tuple[float, float] | None,
                coast: bool) -> Estimate:
        """The template rule (not while coasting), the observer restart, 3D: the speaker's `Estimate` at
        the image position uv (2,) px (`maps`: its vgGCF, `face`: the box that guided it, `gcc` (m1, P,
        width): the frame's audio window)."""
        state = self.speakers[speaker]
        action = decide(quality, self.config) if self._update_reset() and not coast else "track"
        state.centre = (float(uv[0]), float(uv[1]))
        if action == "update":
            side = state.scale if face is None else face[2]
            state.template = self._embed([self._template_image(image, state.centre, side)])
        elif action == "reset":
            state.template = state.initial
            if face is not None:
                state.centre = box_centre(face)
                if self.config.reset_moves_output:
                    uv = torch.tensor(state.centre, dtype=torch.float64)
        if restart is not None:  # set for a speaker with an external observer (`_place`, a re-acquisition)
            self._start_observer(state, image, restart)
            tags.append("restart")
        if (self.config.renew_edge_template and state.partial and not coast
                and self._square_inside(state.centre, state.scale)):
            state.initial = state.template = self._embed([self._template_image(image, state.centre, state.scale)])
            state.partial = False
            tags.append("renew")
        if state.recentred:
            tags.append("recentre")
            state.recentred = False
        (x, y, z), heard = self._world_point(speaker, uv, gcc, maps, t)
        if not heard:
            tags.append("no-depth")
        if action != "track":
            tags.append(action)
        return Estimate(speaker, float(uv[0]), float(uv[1]), x, y, z + self.config.z_offset_m, quality,
                        "+".join(tags) or "track")

    # --- 3D ----------------------------------------------------------------------------------------------
    def _depth_track(self) -> DepthTrack | None:
        """A new speaker's 3D track for the ray depth (None for D_kmax)."""
        if self.config.depth != "ray":
            return None
        return DepthTrack(self.camera, self.audio.setup, self.source_box, (0.0, 0.0, self.config.mouth_offset_m),
                          self.config.kalman)

    def _world_point(self, speaker: str, uv: Tensor, gcc: Tensor, maps: AcousticMaps,
                     t: float) -> tuple[list[float], bool]:
        """World point (3,) m of the image position uv (2,) px, and whether its depth was heard: the 3D
        track fed with the GCC of the vgGCF's chosen frames (ray depth; not heard below the confidence
        threshold), or the back-projection at D_kmax (always)."""
        track3d = self.speakers[speaker].track3d
        if track3d is None:
            return self.camera.backproject(uv, torch.tensor(maps.depth, dtype=torch.float64)).tolist(), True
        xyz, _, trusted = track3d.update(pooled_gcc(gcc, gcc.shape[0] - 1 - maps.t), uv.numpy(), t)
        return xyz.tolist(), trusted

    # --- helpers ------------------------------------------------------------------------------------------
    def _start_observer(self, state: _Speaker, image: np.ndarray, centre: tuple[float, float]) -> None:
        """(Re)start the speaker's external observer in `image` on a box of its last size centred at
        `centre` (u, v) px."""
        if state.observer is None:
            return
        w, h = state.size
        state.observer.start(image, (centre[0] - w / 2, centre[1] - h / 2, w, h))
        state.set_aside, state.unconfirmed = False, 0

    def _external(self, state: _Speaker) -> bool:
        """Whether the speaker's external observer is used this frame (observer "auto": only while several
        speakers are tracked)."""
        return state.observer is not None and (self.config.observer != "auto" or len(self.speakers) > 1)

    def _update_reset(self) -> bool:
        mode = self.config.update_reset
        return mode == "on" or (mode == "auto" and len(self.speakers) > 1)

    def _clamp(self, uv: Tensor) -> Tensor:
        m = self.config.margin_px
        hi = torch.tensor([self.camera.width - 1 + m, self.camera.height - 1 + m], dtype=uv.dtype)
        return torch.minimum(torch.maximum(uv, torch.full_like(uv, -m)), hi)

    def _gcc_window(self, t: float) -> tuple[Tensor, bool]:
        """GCC (m1, P, width) float64 of the m1 audio frames ending at or before t, oldest first, and whether
        all were there; missing ones (before the recording, or not pushed yet) are zero."""
        s = self.audio
        newest = s.framing.audio_frame(t, 1.0)  # t seconds = frame t at 1 frame/s
        wanted = torch.arange(newest - self.config.m1 + 1, newest + 1)
        have = (wanted >= 0) & (wanted < s.count)
        if bool((wanted[have] < s.count - s.history).any()):
            raise ValueError(f"push_audio: audio was pushed more than audio_lead_s = {self.config.audio_lead_s} s "
                             f"ahead of the video frame at t = {t:.3f} s; its audio frames are gone")
        gcc = torch.zeros(self.config.m1, s.setup.pairs.shape[0], s.setup.width, dtype=torch.float64)
        if bool(have.any()):
            gcc[have] = s.frames(wanted[have]).double()
        return gcc, bool(have.all())

    def _vggcf(self, gcc: Tensor, face: ImageBox | None, origin: Tensor) -> Any:
        size = self.model.config.crop_size
        search = (float(origin[0]), float(origin[1]), float(size), float(size))
        return vggcf(gcc, self.camera, self.audio.setup, self.depths, face, search, self.selection, self.grid_step)

    def _square_inside(self, centre: tuple[float, float], side: float) -> bool:
        """Whether the template square of a target of side `side` px at `centre` lies inside the image."""
        half = side * self.model.config.template_context / 2
        u, v = centre
        return half <= u <= self.camera.width - half and half <= v <= self.camera.height - half

    def _template_image(self, image: np.ndarray, centre: tuple[float, float], side: float) -> np.ndarray:
        """The template (T, T, 3) of a target of side `side` px at `centre`, with the model's context."""
        c = self.model.config
        s = side * c.template_context
        return template(image, (centre[0] - s / 2, centre[1] - s / 2, s, s), c.template_size)

    def _embed(self, images: list[np.ndarray]) -> Tensor:
        batch = torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).float()
        return self.model.embed_template(batch).features

    @property
    def image_shape(self) -> tuple[int, int, int]:
        """(H, W, 3) of the camera's frames."""
        return self.camera.height, self.camera.width, 3


def _check_image(image: Any, shape: tuple[int, int, int]) -> None:
    if not isinstance(image, np.ndarray) or image.shape != shape:
        raise ValueError(f"image: expected an RGB frame of shape {shape}, got {getattr(image, 'shape', type(image))}")


def _tiles(extent: int, size: int) -> list[float]:
    """Centres (px) of `size` crops over [0, extent) px, at most size / 3 apart, so that every point lies
    within size / 6 of one crop's centre (the visual peak of a face far from the centre is weak)."""
    if extent <= size:
        return [extent / 2]
    return np.linspace(size / 2, extent - size / 2, math.ceil((extent - size) / (size / 3)) + 1).tolist()


# --- the model in two stages ---------------------------------------------------------------------------


def _inference(model: STNet) -> Any:
    """`STNet.inference` if the model was switched back to training mode, else only ``torch.inference_mode``
    (switching modes walks every submodule: about 1 ms a frame)."""
    return model.inference() if model.training else torch.inference_mode()


def _face(observation: Any, origin: Tensor) -> ImageBox | None:
    """O_t as an image box (x, y, b, b) px centred on o_t, or None."""
    if observation is None:
        return None
    u, v = observation.center
    b = observation.size
    return (float(origin[0]) + u - b / 2, float(origin[1]) + v - b / 2, b, b)


# --- whole sequences -----------------------------------------------------------------------------------


def initial_boxes(sequence: Sequence, cam: str) -> dict[str, tuple[int, ImageBox]]:
    """Each person's first ground-truth face box on `cam` on a frame where the person is visible:
    {person: (frame index, (x, y, w, h))}."""
    boxes = {}
    for person, truth in sequence.truth(cam).items():
        valid = np.isfinite(truth.face_box).all(1) & (truth.face_box[:, 2] > 0) & (truth.face_box[:, 3] > 0)
        valid &= truth.visible
        if valid.any():
            i = int(np.argmax(valid))
            boxes[person] = (i, tuple(float(b) for b in truth.face_box[i]))
    if not boxes:
        raise ValueError(f"init_boxes: {sequence.name} {cam} has no ground-truth face box; pass init_boxes")
    return boxes


def track_sequence(model: STNet, sequence: Sequence, cam: str, init_boxes: Mapping[str, ImageBox] | None = None,
                   depths: Any = None, config: TrackerConfig | None = None, progress: bool = True,
                   on_frame: Callable[[int, StreamingTracker], None] | None = None) -> list[Track]:
    """Track the speakers of `sequence` on camera `cam`: one `Track` per speaker, from its first frame on.

    init_boxes: {speaker: (x, y, w, h)} on frame 0, or None for each person's first ground-truth face box.
    depths: (D,) metres, default `default_depths`. A frame that cannot be read reuses the previous one.
    on_frame(frame, tracker) is called after each tracked frame (e.g. to keep `tracker.last_maps`).
    """
    starts = start_boxes(sequence, cam, init_boxes)
    rows: dict[str, list[tuple[int, float, Estimate]]] = {s: [] for s in starts}
    for i, t, tracker, estimates in tracked_frames(model, sequence, cam, starts, depths, config, progress):
        for e in estimates:
            rows[e.speaker].append((i, t, e))
        if on_frame is not None:
            on_frame(i, tracker)
    return tracks_of(rows)


def start_boxes(sequence: Sequence, cam: str, init_boxes: Mapping[str, ImageBox] | None = None
                ) -> dict[str, tuple[int, ImageBox]]:
    """{speaker: (first frame, (x, y, w, h))}: `init_boxes` on frame 0, or `initial_boxes` when None."""
    return initial_boxes(sequence, cam) if init_boxes is None else {s: (0, b) for s, b in init_boxes.items()}


def tracked_frames(model: STNet, sequence: Sequence, cam: str, starts: Mapping[str, tuple[int, ImageBox]],
                   depths: Any = None, config: TrackerConfig | None = None, progress: bool = True
                   ) -> Iterator[tuple[int, float, StreamingTracker, list[Estimate]]]:
    """`track_sequence` one frame at a time from `starts` (`start_boxes`): (frame index, time s, the
    tracker, its estimates) for every frame with a tracked speaker, so that a caller may act on the
    tracker between frames (several cameras in step: `stnet.multicam`). Raises ValueError at the end if no
    frame could start a speaker."""
    tracker = StreamingTracker(model, sequence.rig, cam, default_depths(sequence, cam) if depths is None else depths,
                               config)
    times = sequence.frame_times(cam)
    fed, problem = 0, ""
    for i, t in enumerate(tqdm(times, desc=f"{sequence.name} {cam}", unit="frame", disable=not progress)):
        end = min(sequence.audio.num_samples, math.floor(t * tracker.audio.setup.fs + 1e-6))
        fed = _feed_audio(tracker, sequence.audio, fed, end)
        image, why = _frame_or_problem(sequence, cam, i, tracker.image_shape)
        problem = problem or (why and f"frame {i}: {why}")
        shown = image if image is not None else tracker.last_image
        for s, (first, box) in starts.items():
            if s not in tracker.speakers and first <= i and shown is not None:
                tracker.add_speaker(s, shown, box)
        if tracker.speakers:
            yield i, float(t), tracker, tracker.push_frame(image, float(t))
    if not tracker.speakers:
        raise ValueError(f"{sequence.name} {cam}: no frame to start tracking on: none of the {len(times)} frames "
                         f"from the first initial box on is an RGB image of shape {tracker.image_shape}"
                         + (f" (first problem: {problem})" if problem else ""))


def _feed_audio(tracker: StreamingTracker, audio: AudioSource, start: int, stop: int, block: int = 16000) -> int:
    """Push samples [start, stop) in blocks; returns the new start."""
    for a in range(start, stop, block):
        tracker.push_audio(audio.read(a, min(stop, a + block)))
    return max(start, stop)


def read_frame(sequence: Sequence, cam: str, index: int, shape: tuple[int, int, int]) -> np.ndarray | None:
    """Frame `index`, or None if it cannot be read or has the wrong shape (a missing or corrupt frame)."""
    return _frame_or_problem(sequence, cam, index, shape)[0]


def _frame_or_problem(sequence: Sequence, cam: str, index: int,
                      shape: tuple[int, int, int]) -> tuple[np.ndarray | None, str]:
    """(frame `index`, "") or (None, why it cannot be used)."""
    try:
        image = sequence.frame(cam, index)
        _check_image(image, shape)
    except Exception as exc:  # any decoder or file error: the tracker reuses the previous frame and says so
        return None, str(exc)
    return image, ""


def check_box(box: ImageBox, width: int, height: int) -> tuple[float, float, float, float]:
    """The box (x, y, w, h) px as floats, if it is finite, 0 < w <= width, 0 < h <= height, and it
    overlaps the width x height image (it may lie partly outside); else ValueError. The bound keeps the
    template the box asks for no larger than a few frames' worth of memory."""
    x, y, w, h = (float(b) for b in box)
    if not (math.isfinite(x) and math.isfinite(y) and 0 < w <= width and 0 < h <= height and x < width
            and y < height and x + w > 0 and y + h > 0):
        raise ValueError(f"box: expected (x, y, w, h) px with 0 < w <= {width}, 0 < h <= {height}, overlapping the "
                         f"{width}x{height} image, got {tuple(box)}")
    return x, y, w, h


def tracks_of(rows: Mapping[str, list[tuple[int, float, Estimate]]]) -> list[Track]:
    """One `Track` per speaker of {speaker: [(frame index, time s, Estimate)]}, those with rows."""
    return [_track(s, r) for s, r in rows.items() if r]


def _track(speaker: str, rows: list[tuple[int, float, Estimate]]) -> Track:
    es = [e for _, _, e in rows]
    return Track(speaker, np.array([i for i, _, _ in rows]), np.array([t for _, t, _ in rows]),
                 np.array([(e.u, e.v) for e in es]), np.array([(e.x, e.y, e.z) for e in es]),
                 np.array([e.quality for e in es]), [e.state for e in es])
