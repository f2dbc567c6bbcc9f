"""Benchmarks. `python -m bench [framework|scip|dwa|budget|system|legacy]` (all by default), or `make bench`.

Each prints ours and a reference measured side by side in the same run, and their ratio: the machines are
shared and noisy, so absolute times are only indicative; the ratios are what to compare. At the end, the
summary table of issue 13's figures (bench/targets.py): now, reference and target of each one measured."""

import sys

from . import budget, corba, dwa, framework, legacy, scip, system, targets

BENCHES = {
    "framework": framework.run,
    "scip": scip.run,
    "dwa": dwa.run,
    "budget": budget.run,
    "system": system.run,
    "legacy": legacy.run,
    "corba": corba.run,
}

chosen = sys.argv[1:] or list(BENCHES)
for name in chosen:
    if name not in BENCHES:
        sys.exit(f"unknown benchmark {name!r}; benchmarks: {', '.join(BENCHES)}")
figures: dict[str, float] = {}
for name in chosen:
    figures.update(BENCHES[name]() or {})
    print()
targets.summary(figures)
