"""Wall-clock timing shared by the benchmark scripts (run each from the repository root as a module:
`python -m benchmarks.bench_x`)."""

from __future__ import annotations

import time
from collections.abc import Callable


def run_times(fn: Callable[[], object], repeat: int, warmup: int = 1,
              sync: Callable[[], object] | None = None) -> list[float]:
    """Seconds taken by each of `repeat` calls of `fn`, after `warmup` untimed calls. `sync` (e.g.
    ``torch.cuda.synchronize``) runs before the clock starts and inside each timed call, so that
    asynchronous work is counted where it was launched."""
    for _ in range(warmup):
        fn()
    if sync is not None:
        sync()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        if sync is not None:
            sync()
        times.append(time.perf_counter() - t0)
    return times
