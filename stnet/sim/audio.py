"""Room acoustics: the 16 microphones' signals of moving talkers, by pyroomacoustics' image sources.

Moving sources. pyroomacoustics 0.10 simulates static sources only, so each talker's dry speech is cut
into overlapping pieces, each played by a static source at the mouth's position at the piece's centre:

    x(t) = sum_k w_k(t) x(t),   w_k = raised-cosine cross-fades between breakpoints b_k (sum to 1),

with a breakpoint wherever the mouth has moved `step` (5 cm) since the last one (or, for a directional
mouth, turned by `turn`, 10 degrees), and at least every `max_hop` seconds. A piece's mouth position is
exact at its centre and off by at most `step` within it, and consecutive pieces cross-fade smoothly.
Silent pieces are skipped, so a silent person costs nothing. No Doppler (negligible at walking speed).

Mouth directivity. Mouths are omnidirectional by default. With `directivity` p < 1 every talker radiates
the cardioid-family pattern g(theta) = p + (1 - p) cos(theta) about the face direction, frequency
independent (pyroomacoustics' `CardioidFamily`, applied to each image source in the direction it leaves
the mouth), and the diffuse tail carries the pattern's mean power over the sphere, p^2 + (1 - p)^2 / 3,
since the reverberant field is fed by all that the mouth radiates. Human talkers are about 8-10 dB
quieter behind than in front over the whole band and 15-20 dB at 4-8 kHz (Chu and Warnock, NRC
Canada 2002; Monson, Hunter and Story, JASA 2012); p = 0.6 (4.4 dB down at the side, 14 dB behind)
lies between the two, since GCC-PHAT weighs every frequency alike. A talker facing away from the
arrays then reaches them mostly through the room, which is what strong reverberation means for a
localiser.

Reverberation. The early part of each room impulse response (RIR) comes from the image-source model
(ISM) up to `max_order` reflections (default 10), which is complete up to t_c = max_order * L_min / c
after emission (L_min the room's smallest dimension: 70 ms for AV16.3's 2.4 m). Beyond t_c, over a
10 ms cross-fade, the RIR is a diffuse late tail: a spatially coherent field of 64 plane waves of
independent noise whose energy decays at the requested RT60 with the level statistical room acoustics
gives in pyroomacoustics' 1/r amplitude convention, 4 pi c / (V fs) exp(-13.8 t / RT60) per sample
(matching the full ISM at t_c to within about 10 %). The tail does not depend on where the talker is,
so it is drawn once per talker and convolved with the whole dry signal. The full ISM order that
`pra.inverse_sabine` asks for (68 for AV16.3 at 0.4 s) costs 2.6 s per source and position; order 10
costs 20 ms. With `rt60 = 0` the room is anechoic (direct path only).

Noise. Independent white Gaussian noise per microphone at `snr_db` below the mean power of the
reverberant speech at the microphones over the samples where someone speaks (below SPEECH_RMS^2 when
nobody does). Finally the 16 channels
are scaled together to a peak of 0.5 (16-bit files keep 6 dB of headroom).

Clock. pyroomacoustics delays every RIR by its 40-sample fractional-delay filter; that delay is removed,
so sound leaves the mouth at time t and reaches a microphone at t + |mouth - mic| / c exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pyroomacoustics as pra
from pyroomacoustics.directivities import CardioidFamily, DirectionVector
from scipy.fft import irfft, next_fast_len, rfft
from scipy.signal import butter, fftconvolve, sosfilt

from avgeom.tdoa import SPEED_OF_SOUND

from .motion import fade_window
from .voice import SPEECH_RMS

CROSSFADE = 0.010
"""Seconds over which the image-source RIR hands over to the diffuse tail."""

PLANE_WAVES = 64
"""Plane waves making up the diffuse tail."""

BATCH = 32
"""Source positions per pyroomacoustics room (bounds memory; the unit of parallel work)."""


@dataclass(frozen=True)
class Acoustics:
    """Acoustic settings: reverberation time (s, 0 = anechoic), SNR (dB), ISM order, the largest mouth
    displacement between sub-sources (m) and the longest sub-source hop (s), and the speed of sound."""

    rt60: float = 0.4
    snr_db: float = 30.0
    max_order: int = 10
    step: float = 0.05
    max_hop: float = 0.5
    c: float = SPEED_OF_SOUND  # m/s, the project's default
    directivity: float = 1.0
    turn: float = math.radians(10.0)

    def __post_init__(self) -> None:
        if not (self.rt60 >= 0 and math.isfinite(self.rt60)):
            raise ValueError(f"rt60: expected a reverberation time >= 0 s, got {self.rt60}")
        if not 0.5 <= self.directivity <= 1.0:
            raise ValueError(f"directivity: expected a cardioid-family p in [0.5, 1] (1 = omnidirectional), got "
                             f"{self.directivity}")
        if not 0 < self.turn <= math.pi:
            raise ValueError(f"turn: expected a face turn in (0, pi] radians between sub-sources, got {self.turn}")
        if self.max_order < 0 or self.step <= 0 or self.max_hop <= 0:
            raise ValueError("max_order, step, max_hop: expected max_order >= 0, step > 0 m, max_hop > 0 s")

    @property
    def directional(self) -> bool:
        return self.directivity < 1.0

    def tail_gain(self) -> float:
        """Amplitude of the diffuse tail relative to an omnidirectional mouth's: the root of the mouth
        pattern's mean power over the sphere (1 for p = 1)."""
        p = self.directivity
        return math.sqrt(p * p + (1 - p) ** 2 / 3)


class Talker(NamedTuple):
    """A talker for `simulate_audio`: dry speech (N,), mouth track (times (T,) s -> (T, 3) world metres),
    speaking mask (N,) bool, and face direction track (times (T,) -> unit vectors (T, 3)), needed when the
    mouths are directional."""

    dry: np.ndarray
    mouth_at: Callable[[np.ndarray], np.ndarray]
    active: np.ndarray
    facing_at: Callable[[np.ndarray], np.ndarray] | None = None


@dataclass(frozen=True)
class RoomModel:
    """What pyroomacoustics needs, in its coordinates (the room's lo corner at the origin): box size (3,),
    microphones (3, M), rate, wall energy absorption, ISM order, and the RIR samples kept (None: all)."""

    size: np.ndarray
    mics: np.ndarray
    fs: int
    absorption: float
    order: int
    keep: int | None
    c: float


@dataclass(frozen=True)
class SubSource:
    """A static piece of a talker's speech: position (3,) metres (in the frame of the mouth track it was
    cut along), first sample, signal (n,) float32, and the face direction (3,) when it was given."""

    position: np.ndarray
    start: int
    signal: np.ndarray
    facing: np.ndarray | None = None


def room_model(lo: np.ndarray, hi: np.ndarray, mics: np.ndarray, fs: int, acoustics: Acoustics) -> RoomModel:
    """The pyroomacoustics model of the box [lo, hi] (world metres) with microphones (M, 3)."""
    size = np.asarray(hi, float) - np.asarray(lo, float)
    inside = (mics > lo) & (mics < hi)
    if not inside.all():
        raise ValueError(f"mics: microphone {int(np.argmin(inside.all(1)))} lies outside the room {lo} .. {hi}")
    if acoustics.rt60 == 0:
        return RoomModel(size, (mics - lo).T, fs, 1.0, 0, None, acoustics.c)
    try:
        absorption, full_order = pra.inverse_sabine(acoustics.rt60, size, c=acoustics.c)
    except ValueError as exc:
        raise ValueError(f"rt60: {acoustics.rt60} s is not reachable in a {size.round(2)} m room ({exc})") from None
    order = min(acoustics.max_order, full_order)
    keep = None if order == full_order else _early_samples(size, order, fs, acoustics.c)
    return RoomModel(size, (mics - lo).T, fs, float(absorption), int(order), keep, acoustics.c)


def early_rirs(model: RoomModel, positions: np.ndarray, facings: np.ndarray | None = None,
               directivity: float = 1.0) -> list[np.ndarray]:
    """Image-source RIRs (M, L) float32 of sources at `positions` (K, 3) (pyroomacoustics coordinates)
    to every microphone; with `facings` (K, 3) and `directivity` p < 1, each source radiates the
    cardioid-family pattern p about its facing (module docstring). Sample j is (j - 40) / fs after
    emission: pyroomacoustics' fractional-delay filters reach 40 samples back. With `model.keep`, the
    first `keep` samples, faded out over the last CROSSFADE seconds."""
    room = pra.ShoeBox(model.size, fs=model.fs, materials=pra.Material(model.absorption), max_order=model.order)
    room.c = model.c
    room.add_microphone_array(pra.MicrophoneArray(model.mics, model.fs))
    for k, p in enumerate(positions):
        room.add_source(p, directivity=None if facings is None or directivity >= 1 else
                        _mouth_pattern(facings[k], directivity))
    room.compute_rir()
    out = []
    for k in range(len(positions)):
        rirs = [np.asarray(room.rir[m][k]) for m in range(model.mics.shape[1])]
        length = model.keep or max(len(r) for r in rirs)
        block = np.zeros((len(rirs), length), np.float32)
        for m, r in enumerate(rirs):
            block[m, :min(len(r), length)] = r[:length]
        if model.keep:
            block *= fade_window(length, int(CROSSFADE * model.fs), rising=False)
        out.append(block)
    return out


def diffuse_tail(model: RoomModel, rt60: float, rng: np.random.Generator) -> tuple[int, np.ndarray]:
    """The late reverberation shared by all positions: (first sample after emission, tail (M, L)
    float32). A sum of PLANE_WAVES plane waves of white noise from random directions (so the tail's
    coherence between microphones is that of a diffuse field), faded in over CROSSFADE, with energy
    4 pi c / (V fs) exp(-13.8 t / rt60) per sample."""
    fs = model.fs
    start = model.keep - _lead() - int(CROSSFADE * fs)
    length = int(1.1 * rt60 * fs)
    tail = plane_wave_noise(model.mics.T, length, fs, model.c, rng)
    t = (start + np.arange(length)) / fs
    volume = float(np.prod(model.size))
    tail *= np.sqrt(4 * np.pi * model.c / (volume * fs) * np.exp(-13.82 * t / rt60))
    tail *= fade_window(length, int(CROSSFADE * fs), rising=True)
    return start, tail.astype(np.float32)


def plane_wave_noise(mics: np.ndarray, length: int, fs: int, c: float, rng: np.random.Generator,
                     waves: int = PLANE_WAVES) -> np.ndarray:
    """A diffuse noise field at microphones `mics` (M, 3) metres: (M, length) float64, the sum of
    `waves` plane waves of independent white noise from random directions, unit power per channel."""
    u = rng.standard_normal((waves, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    delay = -(u @ mics.T) / c  # (K, M) arrival time of each wave at each mic, seconds
    n = next_fast_len(length + 2 * int(np.ceil(np.abs(delay).max() * fs)) + 1)
    f = np.fft.rfftfreq(n, 1 / fs)
    field = np.zeros((len(mics), len(f)), np.complex128)
    for k in range(waves):
        field += rfft(rng.standard_normal(n)) * np.exp(-2j * np.pi * f * delay[k][:, None])
    return irfft(field, n)[:, :length] / np.sqrt(waves)


def sub_sources(signal: np.ndarray, fs: int, mouth_at: Callable[[np.ndarray], np.ndarray], step: float,
                max_hop: float, grid: float = 0.01, facing_at: Callable[[np.ndarray], np.ndarray] | None = None,
                turn: float = math.pi) -> list[SubSource]:
    """Cut a talker's dry `signal` (N,) into cross-faded static pieces (module docstring); `mouth_at`
    maps times (T,) s to mouth positions (T, 3), `facing_at` (optional) to face directions (T, 3), which
    then also cut a piece where they turn by more than `turn` radians. Silent pieces are left out."""
    n = len(signal)
    times = np.arange(0.0, n / fs, grid)
    path = mouth_at(times)
    faces = None if facing_at is None else facing_at(times)
    faces = None if faces is None else faces / np.linalg.norm(faces, axis=1, keepdims=True)
    min_cos = math.cos(turn)
    marks = [0]
    for k in range(1, len(times)):
        turned = faces is not None and float(faces[k] @ faces[marks[-1]]) < min_cos
        if turned or np.linalg.norm(path[k] - path[marks[-1]]) > step:  # the last grid time within limits
            marks.append(max(k - 1, marks[-1] + 1))
        elif times[k] - times[marks[-1]] >= max_hop - 1e-9:
            marks.append(k)
    edges = np.rint(times[marks] * fs).astype(int)
    pieces = []
    for k, centre in enumerate(edges):
        lo = edges[k - 1] if k > 0 else 0
        hi = edges[k + 1] if k + 1 < len(edges) else n
        window = np.ones(hi - lo)
        if k > 0:
            window[:centre - lo] = fade_window(centre - lo, centre - lo, rising=True)
        if k + 1 < len(edges):
            window[centre - lo:] = fade_window(hi - centre, hi - centre, rising=False)
        piece = signal[lo:hi] * window
        if np.any(piece):
            pieces.append(SubSource(path[marks[k]], lo, piece.astype(np.float32),
                                    None if faces is None else faces[marks[k]]))
    return pieces


def simulate_audio(
    people: Iterable[Talker | tuple],
    lo: np.ndarray,
    hi: np.ndarray,
    mics: np.ndarray,
    fs: int,
    acoustics: Acoustics,
    rng: np.random.Generator,
    map_fn: Callable = map,
    progress: Callable[[int], None] | None = None,
    sources: Sequence[tuple[np.ndarray, np.ndarray, np.random.Generator]] = (),
    diffuse: tuple[np.ndarray, float, np.random.Generator] | None = None,
) -> np.ndarray:
    """Microphone signals (M, N) float32 of talkers in the box [lo, hi] (world metres).

    `people`: `Talker`s (or tuples of their fields); each needs its `facing_at` when
    `acoustics.directivity` < 1. `mics` (M, 3) world metres. `map_fn(function, iterable)` runs the RIR batches (e.g.
    an executor's map); `progress(k)` is told when k more sub-sources are done. `sources`: static
    sources that are not speech (dry signal (N,), position (3,) world metres, generator of their late
    tail), heard through the same room but left out of the speech level the noise is set against.
    `diffuse`: (envelope (N,) in [0, 1], SNR dB, generator): a diffuse noise field (pinkish, 80 Hz-8
    kHz) whose power at the microphones is the speech level less the SNR, times the envelope squared.
    """
    people = [Talker(*p) for p in people]
    if acoustics.directional and any(p.facing_at is None for p in people):
        raise ValueError("people: every talker needs its facing_at track when the mouths are directional")
    model = room_model(lo, hi, mics, fs, acoustics)
    n = len(people[0].dry) if people else 0
    lead = _lead()
    out = np.zeros((len(mics), n + lead), np.float32)  # index i is time (i - lead) / fs
    speaking = np.zeros(n, dtype=bool)
    for dry, mouth_at, active, facing_at in people:
        speaking |= active
        _hear(out, model, dry, lambda t, m=mouth_at: m(t) - lo, acoustics, rng, map_fn, progress,
              facing_at if acoustics.directional else None)
    power = np.mean(out[:, lead:][:, speaking] ** 2, dtype=np.float64) if speaking.any() else SPEECH_RMS**2
    for signal, position, source_rng in sources:
        here = np.asarray(position, dtype=float) - lo
        _hear(out, model, signal, lambda t, p=here: np.broadcast_to(p, (len(t), 3)), acoustics, source_rng, map_fn,
              progress, None)
    out = out[:, lead:]
    if diffuse is not None:
        envelope, snr_db, noise_rng = diffuse
        field = plane_wave_noise(mics, n, fs, acoustics.c, noise_rng, waves=PLANE_WAVES // 2)
        field = sosfilt(butter(1, [80, min(8000, 0.45 * fs)], btype="band", fs=fs, output="sos"), field, axis=1)
        field *= np.sqrt(power * 10 ** (-snr_db / 10) / np.mean(field**2)) * envelope
        out += field.astype(np.float32)
    sigma = np.float32(np.sqrt(power * 10 ** (-acoustics.snr_db / 10)))
    for channel in out:
        channel += sigma * rng.standard_normal(n, dtype=np.float32)
    peak = float(np.abs(out).max())
    return out * np.float32(0.5 / peak if peak > 0 else 1.0)


def _hear(out: np.ndarray, model: RoomModel, dry: np.ndarray, mouth_at: Callable[[np.ndarray], np.ndarray],
          acoustics: Acoustics, rng: np.random.Generator, map_fn: Callable,
          progress: Callable[[int], None] | None, facing_at: Callable[[np.ndarray], np.ndarray] | None) -> None:
    """Add to `out` (M, N + lead) what the microphones hear of `dry` (N,) played along `mouth_at`
    (pyroomacoustics coordinates), from a directional mouth facing `facing_at` if given (an
    omnidirectional source if None): the image-source pieces, then the late tail drawn from `rng`."""
    pieces = sub_sources(dry, model.fs, mouth_at, acoustics.step, acoustics.max_hop, facing_at=facing_at,
                         turn=acoustics.turn)
    batches = [pieces[i:i + BATCH] for i in range(0, len(pieces), BATCH)]
    positions = [np.stack([p.position for p in b]) for b in batches]
    facings = [None if facing_at is None else np.stack([p.facing for p in b]) for b in batches]
    pattern = [acoustics.directivity] * len(batches)
    for batch, rirs in zip(batches, map_fn(early_rirs, [model] * len(batches), positions, facings, pattern)):
        for piece, rir in zip(batch, rirs):
            _add(out, fftconvolve(piece.signal[None], rir, axes=1), piece.start)
        if progress:
            progress(len(batch))
    if model.keep and np.any(dry):
        start, tail = diffuse_tail(model, acoustics.rt60, rng)
        if facing_at is not None:
            tail *= np.float32(acoustics.tail_gain())
        _add(out, fftconvolve(dry[None], tail, axes=1), start + _lead())


def _mouth_pattern(facing: np.ndarray, p: float) -> CardioidFamily:
    """pyroomacoustics' cardioid-family pattern p about the unit direction `facing` (3,)."""
    azimuth = math.atan2(facing[1], facing[0])
    colatitude = math.acos(max(-1.0, min(1.0, float(facing[2]) / float(np.linalg.norm(facing)))))
    return CardioidFamily(orientation=DirectionVector(azimuth=azimuth, colatitude=colatitude, degrees=False), p=p)


def _lead() -> int:
    """Samples by which pyroomacoustics' RIRs start before the emission (half its fractional-delay filter)."""
    return pra.constants.get("frac_delay_length") // 2


def _add(out: np.ndarray, piece: np.ndarray, start: int) -> None:
    """out[:, start:start + len] += piece, clipped to out's length (start may run past it)."""
    stop = min(start + piece.shape[1], out.shape[1])
    if stop > start:
        out[:, start:stop] += piece[:, :stop - start]


def _early_samples(size: np.ndarray, order: int, fs: int, c: float) -> int:
    """RIR samples to keep: the filter lead, the time the ISM of `order` covers completely, the cross-fade."""
    return _lead() + math.ceil((order * float(np.min(size)) / c + CROSSFADE) * fs)
