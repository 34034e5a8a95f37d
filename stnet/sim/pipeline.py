"""Simulate a scene end to end and store it in the AV16.3 layout: `simulate` and `simulate_split`.

Work is spread over `workers` processes (default: the CPU count, at most 4): first the audio's
image-source batches, then the video in chunks of one second per camera, which are handed to the
writer in order as they finish (a few chunks ahead at most, so memory stays bounded). Results do not
depend on the number of workers: every random draw comes from a generator seeded by (seed, stream,
camera, frame) or by the scene's own draws.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from tqdm import tqdm

from stnet.data.av163 import write_av163_sequence

from ..atomic import plain_name
from ..strict_json import to_json
from .audio import Acoustics, Talker, simulate_audio
from .body import Body, body, face_direction, mouth
from .conditions import condition_labels
from .effects import boxes_at, camera_blur, light_level, shake_rotation
from .labels import SUFFIX as CONDITIONS_SUFFIX
from .labels import format_conditions
from .motion import fade_edges
from .render import CameraRenderer, PersonState, exposure_at, single_threaded
from .scenarios import make_scene
from .scene import Scene, in_windows
from .sounds import interferer_signal
from .splits import scene_name, split_entries
from .truth import ground_truth
from .voice import mouth_opening, speech

SHUTTER = 0.02
"""Exposure time of a frame, seconds (half the 25 fps frame period)."""

CHUNK = 25
"""Frames per video task."""

AUDIO_STREAM, VIDEO_STREAM, CAMERA_STREAM, NOISE_STREAM = 1, 2, 3, 7
"""Random streams: default_rng([seed, stream, ...]) (4-6: the conditions' and effects')."""


@dataclass(frozen=True)
class VideoJob:
    """What a worker needs to render frames: the scene, one renderer per camera, each person's body at
    every frame number and its motion during the exposure (None without motion blur), each person's
    mouth opening at every frame (P, F) in [0, 1], and the noise seed."""

    scene: Scene
    renderers: Mapping[str, CameraRenderer]
    bodies: Sequence[Body]
    motion: Sequence[np.ndarray | None]
    openings: np.ndarray
    seed: int

    @classmethod
    def build(cls, scene: Scene, cams: Sequence[str], openings: np.ndarray, shutter: float) -> VideoJob:
        """Renderers for `cams`, and each person's body and exposure motion at every frame number
        0 .. F - 1 (once for all cameras); `openings` (P, F), `shutter` the exposure in s (0: no blur)."""
        renderers = {cam: CameraRenderer(scene.rig.cameras[cam], scene.room, _camera_gain(scene.seed, i))
                     for i, cam in enumerate(scene.rig.cameras) if cam in cams}
        times = np.arange(openings.shape[1]) / scene.fps
        floor = scene.room.floor_z
        bodies = [body(p, times, floor) for p in scene.people]
        motion = [body(p, times + shutter / 2, floor).center - body(p, times - shutter / 2, floor).center
                  if shutter > 0 else None for p in scene.people]
        return cls(scene, renderers, bodies, motion, openings, scene.seed)

    def frames(self, cam: str, numbers: Sequence[int]) -> list[np.ndarray]:
        """Video frames (H, W, 3) uint8 of camera `cam` at frame numbers `numbers` (frame n at n / fps s)."""
        scene, renderer = self.scene, self.renderers[cam]
        rows = np.asarray(numbers)
        t = rows / scene.fps
        cam_index = list(scene.rig.cameras).index(cam)
        out = []
        for k, n in enumerate(numbers):
            people = [PersonState(b.center[n], b.axes[n], p.appearance, float(o[n]), None if m is None else m[n])
                      for p, b, o, m in zip(scene.people, self.bodies, self.openings, self.motion)]
            rng = np.random.default_rng([self.seed, VIDEO_STREAM, cam_index, int(n)])
            exposure = exposure_at(scene.room, t[k])
            if scene.effects.light:
                exposure = exposure.scaled(float(light_level(scene, t[k])))
            out.append(renderer.frame(people, exposure, rng, boxes_at(scene, t[k]), shake_rotation(scene, cam_index, n),
                                      camera_blur(scene, cam_index, n)))
        return out


def simulate(
    scenario: str,
    seed: int,
    out_dir: str | Path,
    duration: float | None = None,
    *,
    rt60: float = 0.4,
    snr_db: float = 30.0,
    cameras: Sequence[str] | None = None,
    voice: str = "procedural",
    video: str = "jpg",
    rig: str | Path = "av16.3",
    name: str | None = None,
    shutter: float = SHUTTER,
    max_order: int = 10,
    video_offsets: Mapping[str, int] | None = None,
    workers: int | None = None,
    progress: bool = True,
    overwrite: bool = False,
    conditions: Sequence[str] | str | None = None,
) -> Path:
    """Simulate `scenario` with `seed` and write it to `out_dir/<name>/` (AV16.3 layout); returns that folder.

    duration: seconds (the scenario's default when None). rt60: reverberation time in s (0 = anechoic).
    snr_db: microphone noise, dB below the speech. cameras: subset of the rig's (all by default).
    voice: "procedural", "espeak", or wav file(s) of real speech, comma-separated (person k gets file
    k mod n). video: "jpg" frame folders or "avi". rig: "av16.3" or a calibration folder. shutter:
    exposure time in s for the motion blur (0: none). max_order: image-source order (see `audio`).
    video_offsets: per camera, whole frames by which its video starts after the audio (default 0: frame
    n at n / fps s on the audio clock); a known offset for testing synchronisation. conditions: names
    of `stnet.sim.conditions.CONDITIONS` or presets (list or comma-separated), which may set the RT60.
    name: one plain folder name (default `<scenario>-s<seed>`); overwrite: replace an existing folder
    of that name only if this simulator wrote it (it holds `<name>_simulation.json`).

    A sidecar `<name>_simulation.json` records the scene (scenario, seed, settings, conditions, each
    person's talk spurts); `<name>_conditions.csv` holds the conditions' per-frame labels (`labels`).
    """
    if video not in ("jpg", "avi"):
        raise ValueError(f"video: expected 'jpg' or 'avi', got {video!r}")
    name = plain_name(scene_name(scenario, seed) if name is None else name, "name")
    scene = make_scene(scenario, seed, duration, rig, conditions)
    rt60 = scene.effects.rt60 if scene.effects.rt60 is not None else rt60
    acoustics = Acoustics(rt60=rt60, snr_db=snr_db, max_order=max_order,
                          directivity=1.0 if scene.effects.directivity is None else scene.effects.directivity)
    unknown = [c for c in cameras or () if c not in scene.rig.cameras]
    if unknown:
        raise ValueError(f"cameras: {unknown} not in the rig's {list(scene.rig.cameras)}")
    cams = [c for c in scene.rig.cameras if not cameras or c in cameras]
    n_frames = int(np.floor(scene.duration * scene.fps + 1e-9))
    offsets = {cam: int((video_offsets or {}).get(cam, 0)) for cam in cams}
    if any(not 0 <= o < n_frames for o in offsets.values()) or set(video_offsets or {}) - set(cams):
        raise ValueError(f"video_offsets: expected whole frames in [0, {n_frames}) for cameras {cams}, "
                         f"got {video_offsets}")
    frames = {cam: np.arange(offsets[cam], n_frames) for cam in cams}
    target = _checked_target(Path(out_dir), name, overwrite)
    dry = _dry_speech(scene, voice)
    workers = _default_workers() if workers is None else max(1, int(workers))
    settings = {"rt60_s": rt60, "snr_db": snr_db, "voice": voice, "shutter_s": shutter, "max_order": max_order,
                "video_offsets_frames": offsets}
    if acoustics.directional:
        settings["mouth_directivity_p"] = acoustics.directivity
    sidecar = to_json(describe(scene, settings), indent=2, sort_keys=True) + "\n"
    truth = ground_truth(scene, frames)
    extra = {f"{name}_simulation.json": sidecar,
             f"{name}{CONDITIONS_SUFFIX}": format_conditions(condition_labels(scene, frames, truth))}
    if scene.effects.shake:
        extra[f"{name}_shake.csv"] = shake_table(scene, frames)
    made = not Path(out_dir).exists()
    try:
        _write(scene, name, rig, cams, frames, dry, acoustics, shutter, workers, progress, video, truth,
               overwrite, out_dir, extra)
    except BaseException:
        if made and Path(out_dir).is_dir() and not any(Path(out_dir).iterdir()):
            Path(out_dir).rmdir()  # the run made it and left nothing in it
        raise
    return target


def _write(scene: Scene, name: str, rig: str | Path, cams: list[str], frames: Mapping[str, np.ndarray],
           dry: list[np.ndarray], acoustics: Acoustics, shutter: float, workers: int, progress: bool, video: str,
           truth: Mapping, overwrite: bool, out_dir: str | Path, extra_files: Mapping[str, str]) -> Path:
    """Render and hear `scene` and write it with `write_av163_sequence` to `out_dir/name`."""
    n_frames = max(int(f[-1]) + 1 for f in frames.values())
    with single_threaded():  # the parallelism is the worker processes'
        job = _video_job(scene, cams, dry, n_frames, shutter)
        with _Pool(workers, job) as pool:
            with tqdm(desc=f"{name} audio", unit="piece", disable=not progress, file=sys.stderr) as bar:
                audio = _audio(scene, dry, acoustics, pool, bar.update)
            total = sum(len(f) for f in frames.values())
            with tqdm(total=total, desc=f"{name} video", unit="frame", disable=not progress, file=sys.stderr) as bar:
                streams = {cam: _frame_stream(job, cam, frames[cam], pool, bar) for cam in cams}
                times = {c: f / scene.fps for c, f in frames.items()}
                return write_av163_sequence(out_dir, name, rig, streams, times, audio, scene.fs, truth, video,
                                            overwrite=overwrite, extra_files=extra_files)


def _checked_target(out_dir: Path, name: str, overwrite: bool) -> Path:
    """The sequence folder `out_dir/name`, checked before any work: inside `out_dir`, and if it exists,
    a folder this simulator wrote and `overwrite` given."""
    target = out_dir / name
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"out_dir: {out_dir} is not a folder")
    if target.resolve().parent != out_dir.resolve():
        raise ValueError(f"name: {name!r} leads outside {out_dir}")
    if target.exists() or target.is_symlink():
        if not overwrite:
            raise FileExistsError(f"{target}: already exists (pass overwrite=True, --overwrite, to replace it)")
        if target.is_symlink() or not target.is_dir() or not (target / f"{name}_simulation.json").is_file():
            raise ValueError(f"{target}: not a sequence written by the simulator (no {name}_simulation.json); "
                             "not replacing it")
    return target


def simulate_split(split: str, out_dir: str | Path, **options) -> list[Path]:
    """Simulate every scene of a benchmark split (a `splits.SPLITS` name, or "av16.3-sim" for its train
    and test parts) into `out_dir/<part>/<scenario>-s<seed>/`; `options` go to `simulate`."""
    paths = []
    for part, entries in split_entries(split).items():
        for spec in entries:
            paths.append(simulate(spec.scenario, spec.seed, Path(out_dir) / part.split(":")[1], spec.duration,
                                  conditions=spec.conditions, **options))
    return paths


def shake_table(scene: Scene, frames: Mapping[str, np.ndarray]) -> str:
    """CSV of every shaken frame: `frame,camera,rx_rad,ry_rad,rz_rad`, the rotation vector of the camera's
    own frame (x_cam' = R(r) x_cam, r in radians) by which that frame was seen; frame is the index among
    the camera's frames. The calibration files stay nominal."""
    lines = ["frame,camera,rx_rad,ry_rad,rz_rad"]
    for cam, numbers in frames.items():
        index = list(scene.rig.cameras).index(cam)
        for k, n in enumerate(numbers):
            turn = shake_rotation(scene, index, int(n))
            if turn is not None:
                r = cv2.Rodrigues(turn)[0].ravel()
                lines.append(f"{k},{cam}," + ",".join(repr(float(v)) for v in r))
    return "\n".join(lines) + "\n"


def describe(scene: Scene, settings: Mapping) -> dict:
    """A JSON-ready description of the scene: scenario, seed, duration, settings, conditions with their
    windows (seconds), and per person the height, voice pitch and talk spurts."""
    fx = scene.effects
    effects = {key: [list(w) for w in getattr(fx, key)] for key in ("light", "flicker", "shake", "blur", "noise")
               if getattr(fx, key)}
    if fx.interferer is not None:
        effects["interferer"] = {"kind": fx.interferer.kind, "position_m": fx.interferer.position.tolist(),
                                 "windows_s_db": [list(w) for w in fx.interferer.windows]}
    if fx.occluders:
        effects["occluders_s"] = [list(box.span) for box in fx.occluders]
    return {"scenario": scene.scenario, "seed": scene.seed, "duration_s": scene.duration, "settings": dict(settings),
            "conditions": list(scene.conditions), "effects": effects,
            "people": {p.id: {"height_m": p.height, "f0_hz": p.f0, "talk_spurts_s": p.speech.intervals.tolist()}
                       for p in scene.people}}


def _dry_speech(scene: Scene, voice: str) -> list[np.ndarray]:
    """Each person's dry speech (N,) float32; a comma-separated list of wav files is shared round-robin."""
    choices = voice.split(",") if voice not in ("procedural", "espeak") else [voice]
    return [speech(p.speech, scene.duration, scene.fs, p.f0, np.random.default_rng(p.voice_seed),
                   choices[k % len(choices)]) for k, p in enumerate(scene.people)]


def _video_job(scene: Scene, cams: list[str], dry: list[np.ndarray], n_frames: int, shutter: float) -> VideoJob:
    """The video job of `cams`, with each person's mouth opening at every frame from their dry speech."""
    times = np.arange(n_frames) / scene.fps
    openings = np.array([mouth_opening(d, scene.fs, times) for d in dry]).reshape(-1, n_frames)
    return VideoJob.build(scene, cams, openings, shutter)


def _audio(scene: Scene, dry: list[np.ndarray], acoustics: Acoustics, pool: Executor | None,
           progress: Callable[[int], object]) -> np.ndarray:
    def track(person) -> Callable[[np.ndarray], np.ndarray]:
        return lambda t: mouth(body(person, t, scene.room.floor_z))

    def facing(person) -> Callable[[np.ndarray], np.ndarray]:
        return lambda t: face_direction(body(person, t, scene.room.floor_z))
    n = len(dry[0]) if dry else round(scene.duration * scene.fs)
    t = np.arange(n) / scene.fs
    talkers = [Talker(d, track(p), p.speech.active(t), facing(p)) for p, d in zip(scene.people, dry)]
    sources, diffuse, source = [], None, scene.effects.interferer
    if source is not None:
        rng = np.random.default_rng(source.seed)
        sources.append((interferer_signal(source.kind, source.windows, n, scene.fs, rng), source.position, rng))
    if scene.effects.noise:
        envelope = fade_edges(in_windows(scene.effects.noise, t), int(0.1 * scene.fs))
        diffuse = (envelope, scene.effects.noise[0][2], np.random.default_rng([scene.seed, NOISE_STREAM]))
    return simulate_audio(talkers, scene.room.lo, scene.room.hi, scene.rig.mics.positions.numpy(), scene.fs,
                          acoustics, np.random.default_rng([scene.seed, AUDIO_STREAM]),
                          map_fn=pool.map if pool else map, progress=progress, sources=sources, diffuse=diffuse)


def _frame_stream(job: VideoJob, cam: str, numbers: np.ndarray, pool: Executor | None, bar: tqdm,
                  ahead: int = 4) -> Iterator[np.ndarray]:
    """The frames of `cam`, rendered in chunks by `pool` (at most `ahead` chunks queued) or in process."""
    chunks = [numbers[i:i + CHUNK].tolist() for i in range(0, len(numbers), CHUNK)]
    if pool is None:
        for chunk in chunks:
            for image in job.frames(cam, chunk):
                bar.update(1)
                yield image
        return
    queued: deque = deque()
    for chunk in chunks:
        queued.append(pool.submit(_render, cam, chunk))
        if len(queued) > ahead:
            yield from _drain(queued.popleft(), bar)
    while queued:
        yield from _drain(queued.popleft(), bar)


def _drain(future, bar: tqdm) -> Iterator[np.ndarray]:
    for image in future.result():
        bar.update(1)
        yield image


_JOB: VideoJob | None = None
"""The video job of a worker process, set once when the pool starts."""


def _render(cam: str, chunk: list[int]) -> list[np.ndarray]:
    assert _JOB is not None, "worker started without its video job"
    return _JOB.frames(cam, chunk)


def _camera_gain(seed: int, index: int) -> np.ndarray:
    """A camera's colour response (3,): each channel within ±6 % (cameras of a rig never quite agree)."""
    return 1 + np.random.default_rng([seed, CAMERA_STREAM, index]).uniform(-0.06, 0.06, 3)


def _default_workers() -> int:
    return max(1, min(4, os.cpu_count() or 1))


class _Pool:
    """A process pool of `workers` that each hold `job` (None for 1 worker: all runs in this process)."""

    def __init__(self, workers: int, job: VideoJob) -> None:
        self.workers, self.job = workers, job
        self.executor: ProcessPoolExecutor | None = None

    def __enter__(self) -> ProcessPoolExecutor | None:
        if self.workers > 1:
            method = "fork" if sys.platform.startswith("linux") else "spawn"
            self.executor = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context(method),
                                                initializer=_start_worker, initargs=(self.job,))
        return self.executor

    def __exit__(self, *exc) -> None:
        if self.executor is not None:
            self.executor.shutdown(cancel_futures=True)


def _start_worker(job: VideoJob) -> None:
    """Worker set-up: keep the video job; one torch thread (the parallelism is the processes')."""
    global _JOB
    _JOB = job
    torch.set_num_threads(1)


DATA_ROOT_ENV = "STNET_DATA"


def split_sequences(split: str, root: str | Path | None = None, **options) -> list:
    """The sequences of a benchmark split, read from `root/<split name>/<part>/<scenario>-s<seed>/` and
    simulated there first where missing (deterministic: the same bytes every time).

    root: default `$STNET_DATA`, else `./data`. `options` go to `simulate` for missing scenes.
    """
    from stnet.data.av163 import read_av163_sequence

    base = Path(root or os.environ.get(DATA_ROOT_ENV, "data")) / split.split(":")[0]
    sequences = []
    for part, entries in split_entries(split).items():
        for spec in entries:
            folder = base / part.split(":")[1] / scene_name(spec.scenario, spec.seed)
            if not folder.is_dir():
                simulate(spec.scenario, spec.seed, folder.parent, spec.duration, conditions=spec.conditions, **options)
            sequences.append(read_av163_sequence(folder))
    return sequences
