"""Sensitivities, gradient and population optimisers: printed figures, no pass/fail.

1. ``fd``   — direct sensitivities against central differences of whole simulations
   (Fig. 2(c) model at the paper's 31 × 9: length, hydrogel thickness, u∞, E_gel).
2. ``cost`` — a forward run against the same run with sensitivities for n parameters
   (median of several runs): what one parameter adds.
3. ``a``    — studies/design_two_metrics.toml (length + hydrogel thickness → chord AND
   angle) from several starting points: simulations until both targets are first within
   their tolerances, simulations to the optimiser's own stop, wall time; gradient methods
   against nelder_mead, medians and ratios measured in this run.
4. ``b``    — studies/material_distribution*.toml (8 segment fractions → a two-hinge
   shape): L-BFGS-B and least_squares (Gauss–Newton on the per-point signed distances)
   against CMA-ES (its generations on the process executor).

Run: ``.venv/bin/python bench/sensitivities.py [fd,cost,a,b]`` (default: all).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import median_time  # noqa: E402

STUDIES = ROOT / "studies"


def _builder(plugins, source, variables, overrides=None):
    from fourdp.design import paths
    from fourdp.modelfile import build_model, read_model_data
    data = read_model_data(source)
    if overrides:
        data = paths.with_values(data, overrides, numbers_only=False)

    def at(x):
        return build_model(paths.with_values(data, {p: s * v for (p, s), v in
                                                    zip(variables, x)}), source, plugins)
    return at


def bench_fd(plugins) -> None:
    from fourdp.design.sensitivity import (finite_difference_check, metric_sensitivity,
                                           simulate_with_sensitivities)
    names = ["length", "gel thickness", "u_inf", "E_gel"]
    variables = [("geometry.length", 1), ("geometry.layers[1].thickness", 1),
                 ("materials.gel.u_inf", 1), ("materials.gel.E", 1)]
    at = _builder(plugins, STUDIES / "fig2c_forward.toml", variables)
    x = np.array([34.87, 3.0, 0.30729739, 0.3])
    ms = at(x)
    metrics = [plugins.metrics.get("bending_angle")(), plugins.metrics.get("chord_fixed")()]
    sens = simulate_with_sensitivities(lambda z: at(z).model, x, ms.times, ms.options)
    print("1. direct sensitivities vs central differences of whole runs (Fig. 2(c), 31 × 9)")
    print(f"   {'variable':14s} {'dθ/dp':>12s} {'dl_c/dp':>12s} {'rel. err (same steps)':>22s} "
          f"{'rel. err (adaptive)':>20s}")
    for k, name in enumerate(names):
        d = np.array([metric_sensitivity(m, sens)[k] for m in metrics])
        same = finite_difference_check(lambda z: at(z).model, x, ms.times, ms.options, metrics,
                                       k, schedule=sens.schedule)
        free = finite_difference_check(lambda z: at(z).model, x, ms.times, ms.options, metrics, k)
        e1 = np.max(np.abs(d - same) / np.abs(same))
        e2 = np.max(np.abs(d - free) / np.abs(free))
        print(f"   {name:14s} {d[0]:12.6g} {d[1]:12.6g} {e1:22.1e} {e2:20.1e}")


def bench_cost(plugins) -> None:
    from fourdp.design.sensitivity import simulate_with_sensitivities
    print("\n2. cost of a run with sensitivities (median of 3)")
    print(f"   {'model':34s} {'n':>3s} {'forward (s)':>12s} {'with sens. (s)':>15s} "
          f"{'ratio':>6s} {'per parameter':>14s}")
    cases = [("Fig. 2(c) 31 × 9", STUDIES / "fig2c_forward.toml",
              [("geometry.length", 1), ("geometry.layers[1].thickness", 1)],
              np.array([34.87, 3.0]))]
    seg = [(f"materials.seg{k}.u_inf", 0.30729739) for k in range(8)]
    for n in (1, 4, 8):
        cases.append((f"material distribution 33 × 5", STUDIES / "material_distribution_model.toml",
                      seg[:n], np.full(n, 0.5)))
    for label, source, variables, x in cases:
        at = _builder(plugins, source, variables)
        ms = at(x)
        ms.model.simulate(ms.times, ms.options)               # warm-up
        t_fwd, _, _ = median_time(lambda: at(x).model.simulate(ms.times, ms.options), 3)
        t_sens, _, _ = median_time(lambda: simulate_with_sensitivities(
            lambda z: at(z).model, x, ms.times, ms.options), 3)
        n = len(variables)
        print(f"   {label:34s} {n:3d} {t_fwd:12.3f} {t_sens:15.3f} {t_sens / t_fwd:6.2f} "
              f"{(t_sens - t_fwd) / n / t_fwd:13.0%}")


def _first_reached(problem, tolerances) -> int | None:
    for i, ev in enumerate(problem.history):
        if problem.reached(ev, tolerances):
            return i + 1
    return None


def _run(spec, plugins, optimizer, x0=None):
    from fourdp.design.loop import run_design
    from fourdp.design.problem import Variable
    spec.optimizer = plugins.optimizers.get(optimizer)()
    spec.optimizer_name = optimizer
    if x0 is not None:
        spec.variables = [Variable(v.path, v.lower, v.upper, xi, v.unit, v.also, v.scale)
                          for v, xi in zip(spec.variables, x0)]
    t0 = time.perf_counter()
    out = run_design(spec, plugins)
    wall = time.perf_counter() - t0
    tol = [o.tolerance for o in spec.objectives]
    return out, _first_reached(out.problem, tol), wall


def bench_a(plugins) -> None:
    from fourdp.design.designfile import load_design
    starts = [(40.0, 3.0), (30.0, 1.5), (48.0, 1.2)]
    methods = ["nelder_mead", "lbfgsb", "slsqp", "least_squares"]
    print("\n3. study (a): length + gel thickness → l_c = 16.5 mm and θ = 72° (31 × 9), "
          f"{len(starts)} starting points")
    print(f"   {'optimizer':14s} {'start':>12s} {'to tol.':>8s} {'to stop':>8s} "
          f"{'wall (s)':>9s} {'|Δl_c| (mm)':>12s} {'|Δθ| (°)':>10s}")
    rows = {m: [] for m in methods}
    for m in methods:
        for x0 in starts:
            spec = load_design(STUDIES / "design_two_metrics.toml", plugins)
            out, first, wall = _run(spec, plugins, m, x0)
            err = np.abs(out.best.metrics - [o.target for o in spec.objectives])
            rows[m].append((first, out.simulations, wall))
            print(f"   {m:14s} {str(x0):>12s} {str(first):>8s} {out.simulations:8d} "
                  f"{wall:9.1f} {err[0]:12.2e} {err[1]:10.2e}")
    print(f"   medians (ratios: nelder_mead / method, measured in this run)")
    nm = rows["nelder_mead"]
    nm_first = statistics.median(r[0] or np.inf for r in nm)
    nm_stop = statistics.median(r[1] for r in nm)
    nm_wall = statistics.median(r[2] for r in nm)
    for m in methods:
        first = statistics.median(r[0] or np.inf for r in rows[m])
        stop = statistics.median(r[1] for r in rows[m])
        wall = statistics.median(r[2] for r in rows[m])
        print(f"   {m:14s} to tolerance {first:5.1f} sims ({nm_first / first:4.1f}×), "
              f"to stop {stop:5.1f} ({nm_stop / stop:4.1f}×), wall {wall:6.1f} s "
              f"({nm_wall / wall:4.1f}×)")


def bench_b(plugins) -> None:
    from fourdp.design.designfile import load_design
    from fourdp.design.loop import run_design
    print("\n4. study (b): 8 segment fractions → a two-hinge target shape (33 × 5)")
    print(f"   {'optimizer':26s} {'to tol.':>8s} {'sims':>6s} {'misfit (mm)':>12s} "
          f"{'wall (s)':>9s}  largest |φ − φ*|")
    phi_star = np.array([0.0, 0.9, 0.0, 0.0, 0.0, 0.6, 0.6, 0.0])
    for name, optimizer in (("material_distribution", None),
                            ("material_distribution", "least_squares"),
                            ("material_distribution_cmaes", None)):
        spec = load_design(STUDIES / f"{name}.toml", plugins)
        if optimizer:
            spec.optimizer = plugins.optimizers.get(optimizer)()
            spec.optimizer_name = optimizer
        t0 = time.perf_counter()
        out = run_design(spec, plugins)
        wall = time.perf_counter() - t0
        first = _first_reached(out.problem, [o.tolerance for o in spec.objectives])
        label = spec.optimizer_name + (f" ({spec.optimizer.executor})"
                                       if hasattr(spec.optimizer, "executor") else "")
        print(f"   {label:26s} {str(first):>8s} {out.simulations:6d} {out.metric:12.2e} "
              f"{wall:9.1f}  {np.abs(out.x - phi_star).max():.3f}")


def main() -> None:
    import fourdp
    parts = sys.argv[1].split(",") if len(sys.argv) > 1 else ["fd", "cost", "a", "b"]
    plugins = fourdp.plugin_manager()
    for part, fn in (("fd", bench_fd), ("cost", bench_cost), ("a", bench_a), ("b", bench_b)):
        if part in parts:
            fn(plugins)
            sys.stdout.flush()


if __name__ == "__main__":
    main()
