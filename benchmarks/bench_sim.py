"""Speed of the scene generator: `python -m benchmarks.bench_sim [--full]`.

Prints CPU time (robust on a shared machine, unlike wall time) per camera frame and per second of
audio, and with --full the end-to-end time of the issue's target scene (20 s, 2 people walking,
3 cameras) with 2 worker processes: wall time and the CPU time of all processes together.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time

import numpy as np

from stnet.sim.audio import Acoustics
from stnet.sim.pipeline import _audio, _dry_speech, _video_job, simulate
from stnet.sim.render import single_threaded
from stnet.sim.scenarios import make_scene


def render_speed(scenario: str, frames: int = 50) -> dict[str, float]:
    """CPU ms per frame of each camera (and renderer set-up s) for `scenario`, seed 1, frames 100 on."""
    scene = make_scene(scenario, 1, 12.0)
    dry = _dry_speech(scene, "procedural")
    start = time.process_time()
    with single_threaded():
        job = _video_job(scene, list(scene.rig.cameras), dry, 300, 0.02)
    out = {"setup_s_per_camera": (time.process_time() - start) / len(scene.rig.cameras)}
    for cam in scene.rig.cameras:
        start = time.process_time()
        with single_threaded():
            job.frames(cam, list(range(100, 100 + frames)))
        out[f"{cam}_ms"] = 1000 * (time.process_time() - start) / frames
    return out


def audio_speed(scenario: str, rt60: float, duration: float = 10.0) -> float:
    """CPU seconds of audio simulation per second of scene (one process)."""
    scene = make_scene(scenario, 1, duration)
    dry = _dry_speech(scene, "procedural")
    start = time.process_time()
    _audio(scene, dry, Acoustics(rt60=rt60), None, lambda k: None)
    return (time.process_time() - start) / duration


def end_to_end(workers: int = 2) -> tuple[float, float]:
    """(wall s, CPU s of this process and its workers) for mot-cross, 20 s, 3 cameras."""
    cpu = _cpu()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        simulate("mot-cross", 1, out, 20.0, workers=workers, progress=False)
    return time.perf_counter() - start, _cpu() - cpu


def _cpu() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="also the 20 s end-to-end run (about a minute)")
    args = parser.parse_args()
    print("render, CPU ms per frame (fps = 1000 / ms), 360x288, motion blur on")
    for scenario in ("sot-sit", "mot-cross", "mot-three"):
        r = render_speed(scenario)
        cams = "  ".join(f"{k[:-3]} {v:5.1f} ms ({1000 / v:4.0f} fps)" for k, v in r.items() if k.endswith("_ms"))
        print(f"  {scenario:10s} set-up {r['setup_s_per_camera']:.2f} s/camera  {cams}")
    print("audio, CPU s per second of scene (one process)")
    for scenario in ("sot-sit", "mot-cross"):
        line = "  ".join(f"RT60 {rt60:.1f} s: {audio_speed(scenario, rt60):.2f}" for rt60 in (0.0, 0.4))
        print(f"  {scenario:10s} {line}")
    if args.full:
        wall, cpu = end_to_end()
        print(f"end to end, mot-cross 20 s, 3 cameras, 2 workers: wall {wall:.1f} s, CPU {cpu:.1f} s "
              f"(an idle 2-core machine needs about {cpu / 2:.0f} s)")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
