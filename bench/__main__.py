import sys

from . import corba, dwa, framework, scip, system

BENCHES = {"framework": framework.run, "scip": scip.run, "dwa": dwa.run, "system": system.run, "corba": corba.run}

chosen = sys.argv[1:] or list(BENCHES)
for name in chosen:
    if name not in BENCHES:
        sys.exit(f"unknown benchmark {name!r}; benchmarks: {', '.join(BENCHES)}")
for name in chosen:
    BENCHES[name]()
    print()
