"""Study benchmark: the whole Table 1 study (studies/table1.toml, 6 inverse designs,
~45 forward simulations at 31 × 9 nodes) serially, in 2 local processes, and on a
2-worker Dask LocalCluster, with the speed-ups. Goal (issue 14): the whole study within
3 s with 2 cores.

One run each (a median of several would take minutes): the figures carry the noise of
a single run, and of whatever else the machine runs (the load average is printed).
Each run writes a fresh record in a temporary directory. The serial run follows a
warm-up simulation in this process (numba's kernels loaded from the cache); the
process and Dask runs include starting their workers, which is part of their cost.
Never pass/fail on time.

Run: ``make bench`` (or ``.venv/bin/python bench/study.py``).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GOAL_S = 3.0


def main() -> None:
    import fourdp
    from fourdp.study import load_study, open_study, run_study

    plugins = fourdp.plugin_manager()
    spec = load_study(ROOT / "studies" / "table1.toml", plugins)
    warm = spec.task(spec.cases[0]).design_spec(plugins)
    ms = fourdp.build_model(warm.model_data, warm.model_source, plugins)
    ms.model.simulate(ms.times, ms.options)          # numba kernels: cache → memory

    runs = [("serial", dict(executor="serial")),
            ("processes (2)", dict(executor="processes", workers=2)),
            ("dask LocalCluster (2)", dict(executor="dask", workers=2))]
    print(f"Table 1 study: {len(spec.cases)} cases; {os.cpu_count()} cores; load average "
          f"before: {os.getloadavg()[0]:.2f}")
    print(f"{'executor':24s} {'wall (s)':>9s} {'speed-up':>9s} {'simulations':>12s} "
          f"{'sim. time (s)':>14s}")
    base = None
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, kw in runs:
            out = Path(tmp) / f"{name.split()[0]}.h5"
            t0 = time.perf_counter()
            result = run_study(spec, output=out, **kw)
            wall = time.perf_counter() - t0
            ds = open_study(out)
            base = base or wall
            results[name] = wall
            if name == "serial":
                per_case = ds.case_wall_time.values.ravel()
                per_sims = ds.simulations.values.ravel()
            print(f"{name:24s} {wall:9.2f} {base / wall:8.2f}× {result.simulated:12d} "
                  f"{float(ds.case_wall_time.sum()):14.2f}", flush=True)
    bound = max(per_case.sum() / 2, per_case.max())
    print(f"\nfrom the serial run's simulation times: {per_case.sum():.1f} s in all, the "
          f"longest case {per_case.max():.1f} s → no 2-core schedule beats {bound:.1f} s")
    best = min(results["processes (2)"], results["dask LocalCluster (2)"])
    print(f"goal: the whole Table 1 within {GOAL_S:g} s with 2 cores — "
          f"{'met' if best <= GOAL_S else 'NOT met'} (best {best:.1f} s); load average "
          f"after: {os.getloadavg()[0]:.2f}")
    longest = int(per_case.argmax())
    print(f"(the longest case: {dict(spec.cases[longest].coords)}, "
          f"{int(per_sims[longest])} simulations)")


if __name__ == "__main__":
    sys.exit(main())
