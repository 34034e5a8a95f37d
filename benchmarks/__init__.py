"""Benchmark scripts that print timing tables beside a baseline measured in the same run. Run each from the
repository root as a module: `python -m benchmarks.bench_camera` (`make bench` runs them all)."""
