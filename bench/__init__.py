"""Benchmarks. `python -m bench [framework|scip|dwa|system]` (all by default), or `make bench`.

Each prints ours and a reference measured side by side in the same run, and their ratio: the machines are
shared and noisy, so absolute times are only indicative; the ratios are what to compare."""
