"""The test suite. A package, so that the benchmarks import its shared helpers (`tests._signals`,
`tests._reference`, `tests._scenes`) by name, run from the repository root as `python -m benchmarks.x`."""
