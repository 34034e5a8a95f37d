"""Median stGCF peak error for speech in a reverberant AV16.3-sized room (the README / docs table).

For each camera, sources sit at random pixels *between* two of the camera's depth planes (seq24's list,
depth B + I (k + 1/2)), the worst case for the depth quantisation. Each plays a few seconds of speech,
simulated by pyroomacoustics (image sources, wall absorption from Sabine's formula for the design RT60),
with white noise at 20 dB SNR. stGCF runs as a stream, one result per video frame; the error is the
pixel distance from the peak to the source's pixel, over the video frames whose 320 ms window holds
speech (dry-signal RMS at least a tenth of the utterance's).

Speech comes from espeak-ng when it is installed; otherwise a procedural voiced / unvoiced signal
(glottal pulse trains through vowel formant filters, filtered noise for fricatives, pauses). The table
says which.

    python -m benchmarks.speech_rt60_table [--sources N] [--c-sim 340]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.io.wavfile
import scipy.signal
import torch
from pyroomacoustics.experimental import measure_rt60

import avgeom
from avgeom import AcousticSetup, GCCStream, MapGrid, StGCFStream
from avgeom.grids import image_grid
from avgeom.roomsim import simulate
from tests._signals import sources_in_view

TEXT = "Please sit down at the table. The meeting starts in five minutes, so let us begin with the budget."
RT60S = (0.0, 0.3, 0.6)


def espeak_speech(fs: int) -> np.ndarray | None:
    """espeak-ng's rendering of TEXT at `fs` Hz, or None without espeak-ng."""
    if shutil.which("espeak-ng") is None:
        return None
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "speech.wav"
        subprocess.run(["espeak-ng", "-v", "en-us", "-s", "150", "-w", str(path), TEXT], check=True)
        rate, x = scipy.io.wavfile.read(path)
    g = np.gcd(rate, fs)
    return scipy.signal.resample_poly(x.astype(np.float64), fs // g, rate // g)


def procedural_speech(fs: int, seconds: float = 6.0, seed: int = 0) -> np.ndarray:
    """Syllables of a voiced vowel (jittered glottal pulses at 100-160 Hz through three formant
    resonators) after an unvoiced onset (band-passed noise), separated by short pauses."""
    rng = np.random.default_rng(seed)
    vowels = [(730, 1090, 2440), (270, 2290, 3010), (530, 1840, 2480), (570, 840, 2410), (300, 870, 2240)]
    out = []
    while sum(map(len, out)) < seconds * fs:
        fricative = rng.standard_normal(int(rng.uniform(0.04, 0.12) * fs))
        out.append(scipy.signal.sosfilt(scipy.signal.butter(4, [2500, 6000], "bandpass", fs=fs, output="sos"),
                                        fricative) * 0.3)
        n = int(rng.uniform(0.12, 0.3) * fs)
        t = np.arange(n) / fs
        f0 = rng.uniform(100, 160) * (1 + 0.05 * np.sin(2 * np.pi * 3 * t) + 0.01 * rng.standard_normal(n))
        phase = np.cumsum(f0 / fs)
        pulses = np.diff(np.floor(phase), prepend=0.0)
        voiced = scipy.signal.lfilter([1.0], [1.0, -0.95], pulses)  # glottal roll-off
        for formant, bandwidth in zip(vowels[rng.integers(len(vowels))], (80, 100, 120)):
            r = np.exp(-np.pi * bandwidth / fs)
            voiced = scipy.signal.lfilter([1 - r], [1, -2 * r * np.cos(2 * np.pi * formant / fs), r * r], voiced)
        out.append(voiced / (np.abs(voiced).max() + 1e-12) * np.hanning(n))
        out.append(np.zeros(int(rng.uniform(0.03, 0.2) * fs)))
    return np.concatenate(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sources", type=int, default=6, help="sources per camera and RT60")
    parser.add_argument("--c-sim", type=float, default=340.0, help="speed of sound in the simulator, m/s")
    args = parser.parse_args()

    rig = avgeom.load_rig("av16.3")
    setup = AcousticSetup.from_rig(rig)
    speech = espeak_speech(rig.fs)
    kind = "espeak-ng (en-us)" if speech is not None else "procedural voiced/unvoiced"
    if speech is None:
        speech = procedural_speech(rig.fs)
    speech = speech / np.abs(speech).max()
    window = 640 * 8  # the 15-frame stGCF window at 25 fps / 16 kHz: 320 ms, 5,120 samples
    results: dict[float, dict[str, list[float]]] = {rt: {} for rt in RT60S}
    measured = {}
    t0 = time.perf_counter()
    for camera, cam in rig.cameras.items():
        depths = rig.depths("seq24", camera)
        grid = MapGrid(cam, image_grid(cam.width, cam.height), depths, setup)
        for n, (uv, _, p) in enumerate(sources_in_view(cam, depths, rig.source_box, args.sources, seed=11, margin=30,
                                                        between=True)):
            for rt60 in RT60S:
                x = simulate(speech, p, setup.mic_positions.numpy(), rig.fs, rt60=rt60, snr_db=20, seed=n,
                             c=args.c_sim)
                if rt60 > 0 and rt60 not in measured:  # the simulated room's RT60 at mic 0 (Schroeder)
                    click = np.r_[1.0, np.zeros(rig.fs * 2)]
                    h = simulate(click, p, setup.mic_positions.numpy(), rig.fs, rt60=rt60, c=args.c_sim)[0]
                    measured[rt60] = measure_rt60(h, rig.fs, decay_db=30)
                stream = GCCStream(setup)
                stgcf = StGCFStream(stream, grid)
                errors = results[rt60].setdefault(camera, [])
                rms = np.sqrt(np.mean(speech**2))
                for fr in range(1, x.shape[1] // 640):
                    stream.push(torch.from_numpy(x[:, 640 * (fr - 1): 640 * fr]))
                    dry = speech[max(0, 640 * fr - window): 640 * fr]
                    if fr >= 8 and np.sqrt(np.mean(dry**2)) >= 0.1 * rms:
                        errors.append(float(np.linalg.norm(stgcf.at_video_frame(fr, rig.fps).peak_uv.numpy() - uv)))
    elapsed = time.perf_counter() - t0
    print(f"speech: {kind}, {len(speech) / rig.fs:.1f} s; {args.sources} sources per camera between depth planes; "
          f"20 dB SNR; simulator c = {args.c_sim:g} m/s, model c = {setup.c:g} m/s; {elapsed:.0f} s\n")
    print("| RT60, Sabine design (measured) | cam1 | cam2 | cam3 | all | video frames |")
    print("|---|---|---|---|---|---|")
    for rt60, per_cam in results.items():
        pooled = np.concatenate([per_cam[c] for c in rig.cameras])
        cells = " | ".join(f"{np.median(per_cam[c]):.1f} px" for c in rig.cameras)
        rt = f"{rt60:g} s ({measured[rt60]:.2f} s)" if rt60 > 0 else "0 (anechoic)"
        print(f"| {rt} | {cells} | {np.median(pooled):.1f} px | {pooled.size} |")


if __name__ == "__main__":
    main()
