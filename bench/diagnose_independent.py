"""The diagnosis on recordings another code made (issue 13): `make bench-diagnose`.

The benchmark that counts (SPEC §5, "proof without the inverse crime"): every recording
is made along another code path than the diagnosis's candidates
(``bench/independent_truth.py``: a hex27 plane-strain slab 3× finer each way than the
nominal quad9 model, each effect implemented from its physics, parameters drawn at random
within physical ranges, σ drawn in [0.03, 0.05] mm), 7 effects × 2 seeds = 14 cases
against the nominal of ``studies/diagnose_independent/`` (31 × 9, 13 markers, 51 frames
over an hour of swelling). Each is diagnosed blind with the whole library and the DEFAULT
options (``fourdp.diagnose.diagnose(model, recording, plugins)``), and the benchmark prints:

* the confusion table: truth effect × what the diagnosis named (or its verdict);
* per case: the parameters the expected candidate has, fitted against the truth (relative
  error; a fluid density's error is taken relative to the gel's density, since air is 0);
* RMS before and after in units of the recording's true σ, simulations, wall time;
* the summary the issue's acceptance asks: named alone (the control: nothing significant
  or discretisation), parameters within 10%, RMS after ≤ 1.5σ, the largest wall time.

A case is correct when the named explanation's set of candidates equals the expected set
exactly. Figures only, never pass/fail. Truths are cached under ``runs/independent/``
(the first run makes them: ~1 min each on 2 cores). ``--quick``: the 11 × 5 nominal
(``quick.toml``), 12 frames; ``--cases jaw,two_mode_2`` picks effects or cases; by default one
case at a time, each diagnosis with its default workers (one per core); ``--jobs 2``
runs 2 cases at once, each diagnosis then on one core; ``--json FILE`` writes every
number.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import statistics
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import independent_truth as it  # noqa: E402

QUICK_FRAMES = 12


def _frames(nominal: Path, quick: bool):
    nom = it.Nominal.read(nominal)
    if not quick:
        return nom.frames
    return np.linspace(float(nom.frames[0]), float(nom.frames[-1]), QUICK_FRAMES)


def make_truth(task) -> dict:
    """Phase 1 (a worker): the clean truth of one case (cached), its timings."""
    case, nominal, refine, frames, cache = task
    t0 = time.perf_counter()
    d = it.clean_truth(case, nominal, refine=refine, frames=frames, cache_dir=cache)
    return {"case": case.name + (" (weight)" if case.weight else ""), "effect": case.effect,
            "info": d["info"], "elapsed_s": time.perf_counter() - t0}


def run_case(task) -> dict:
    """Phase 2 (a worker): the recording of one case, diagnosed with the defaults."""
    case, nominal, refine, frames, cache, workers = task
    import fourdp
    from fourdp.diagnose import diagnose
    row = {"case": case.name, "effect": case.effect, "seed": case.seed,
           "expected": case.expected, "truth": dict(case.params), "noise_true": case.noise,
           "nominal": str(it.nominal_for(case, nominal).relative_to(it.ROOT))}
    try:
        rec = it.make_recording(case, nominal, refine=refine, frames=frames, cache_dir=cache)
        t0 = time.perf_counter()
        d = diagnose(it.nominal_for(case, nominal), rec, fourdp.plugin_manager(),
                     workers=workers)
        wall = time.perf_counter() - t0
    except Exception as exc:                 # one failing case must not stop the others
        row.update(error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc())
        return row
    j = d.to_json()
    named = j["explanation"]
    verdict = j["verdict"]
    if case.expected is None:
        correct = named is None and verdict in ("nothing_significant", "discretisation")
    else:
        correct = named is not None and \
            set(named.split(" + ")) == set(case.expected.split(" + "))
    # the reported values (verified with the explanation's own mesh correction) and the
    # first fit that named it (the ranking's, on the nominal correction)
    values = {k: v["value"] for k, v in j["parameters"].items()}
    errors = {k: v["error"] for k, v in j["parameters"].items()}
    mesh = d.mesh or {}
    ranked = next((row for row in j["ranking"] if row.get("candidate") == named), None)
    first = {k: v["value"] for k, v in (ranked or {}).get("parameters", {}).items()}
    parts = named.split(" + ") if named else []
    recovery = {}
    scale = it._nominal_constants(it.nominal_for(case, nominal))["rho_gel"]
    for name, true in case.params.items():
        cand, par = it.PARAMETERS[case.effect][name]
        if cand not in parts:
            recovery[name] = {"true": true, "fitted": None, "first": None}
            continue
        key = f"{cand}.{par}" if len(parts) > 1 else par
        fit = values.get(key)
        early = first.get(key)
        ref = scale if name == "fluid_density" else true

        def rel(v):
            return None if v is None or ref == 0 else (v - true) / ref

        err = errors.get(key)
        recovery[name] = {"key": key, "true": true, "fitted": fit, "error": err,
                          "first": early, "rel": rel(fit), "rel_first": rel(early),
                          "within_error": None not in (err, fit) and abs(fit - true) <= err,
                          "relative_to": "rho_gel" if name == "fluid_density" else "truth"}
    sigma = case.noise
    row.update(named=named, verdict=verdict, said=named or verdict, correct=bool(correct),
               distinguishable=j["distinguishable"], rivals=j["rivals"],
               recovery=recovery, fitted=values,
               rms_before=j["rms_before"], rms_after=j["rms_after"],
               rms_before_sigma=j["rms_before"] / sigma, rms_after_sigma=j["rms_after"] / sigma,
               rms_after_first=(ranked or {}).get("rms_mm"), verified=j["verified"],
               noise_estimated=j["noise"],
               mesh_check={k: v for k, v in mesh.items() if k != "values"} if mesh else None,
               simulations=j["simulations"], wall_s=wall,
               frames=rec.n_frames, markers=rec.n_markers)
    return row


def _fmt(v, spec=".4g"):
    return "—" if v is None else format(v, spec)


def _pct(v):
    return "—" if v is None else f"{100 * v:+.1f}%"


def report(rows: list[dict], sizes: dict, truths: dict) -> str:
    out = []
    ok_rows = [r for r in rows if "error" not in r]
    expected = [r["expected"] or "none" for r in ok_rows]
    said = sorted({r["said"] for r in ok_rows}, key=lambda s: (s not in expected, s))
    short = {s: ("+".join(p[:7] for p in s.split(" + ")) if " + " in s
                 else s.replace("_", " "))[:15] for s in said}
    w = max([len(r["case"]) for r in rows] + [10]) + 2
    out.append("Confusion table (rows: truth case (expected); columns: what the diagnosis "
               "named, or its verdict)")
    out.append(" " * (w + 28) + " ".join(f"{short[s]:>15s}" for s in said))
    for r in ok_rows:
        head = f"{r['case']:<{w}s}{(r['expected'] or 'none')[:27]:<28s}"
        out.append(head + " ".join(f"{('■' if r['said'] == s else '·'):>15s}" for s in said))
    for r in rows:
        if "error" in r:
            out.append(f"{r['case']:<{w}s}FAILED: {r['error']}")
    out.append("")
    out.append(f"{'case':{w}s} {'named / verdict':34s} ok   {'effect':>7s} {'σ':>6s} "
               f"{'RMS before':>10s} {'first':>6s} {'after':>6s} {'sims':>5s} {'wall':>7s}  "
               f"{'truth':>7s}")
    for r in ok_rows:
        size = sizes.get(r["case"], {})
        tw = truths.get(r["case"], {}).get("wall_s")
        ra = r["rms_after_first"]
        ra = "—" if ra is None else f"{ra / r['noise_true']:.2f}σ"
        out.append(f"{r['case']:{w}s} {str(r['said'])[:34]:34s} {'yes' if r['correct'] else 'NO ':3s}  "
                   f"{_fmt(size.get('peak_sigma'), '6.1f')}σ {r['noise_true']:6.4f} "
                   f"{r['rms_before_sigma']:9.2f}σ {ra:>6s} {r['rms_after_sigma']:5.2f}σ "
                   f"{r['simulations']:5d} {r['wall_s']:6.1f}s  {_fmt(tw, '6.1f')}s")
        if r["rivals"]:
            out.append(f"{'':{w}s}   cannot tell apart from: {', '.join(r['rivals'])}")
    out.append("(effect: the truth's largest marker displacement from its baseline — the "
               "control, or for jaw the weight alone — in σ of the case; truth: wall time of "
               "the truth's simulation when it was made)")
    out.append("")
    out.append("Parameters of the expected candidate (truth; the first fit, on the nominal "
               "correction; the reported value ± 1 standard error, verified with the "
               "explanation's own mesh correction)")
    for r in ok_rows:
        for name, v in r["recovery"].items():
            unit = it.unit(r["effect"], name)
            if v.get("fitted") is None:
                out.append(f"  {r['case']:{w}s} {name:14s} true {v['true']:<10.4g} {unit:10s} "
                           f"not fitted (named: {r['said']})")
                continue
            tag = " (error relative to ρ_gel)" if v["relative_to"] == "rho_gel" else ""
            out.append(f"  {r['case']:{w}s} {name:14s} true {v['true']:<10.4g} {unit:10s} "
                       f"first {_fmt(v['first'])} ({_pct(v['rel_first'])}); reported "
                       f"{v['fitted']:.4g} ± {_fmt(v['error'], '.2g')} ({_pct(v['rel'])})"
                       f"{tag}")
    out.append("")
    n = len(rows)
    n_ok = sum(r.get("correct", False) for r in rows)
    fitted = [v for r in ok_rows for v in r["recovery"].values()]
    within = [v for v in fitted if v.get("rel") is not None and abs(v["rel"]) <= 0.1]
    within_err = [v for v in fitted if v.get("rel") is not None and
                  (abs(v["rel"]) <= 0.1 or v["within_error"])]
    effect_rows = [r for r in ok_rows if r["expected"] is not None]
    to_noise = [r for r in effect_rows if r["rms_after_sigma"] <= 1.5]
    walls = [r["wall_s"] for r in ok_rows]
    out.append(f"named alone (the control: nothing significant or discretisation): {n_ok} of "
               f"{n} ({100.0 * n_ok / max(n, 1):.0f}%; goal ≥ 90%)")
    out.append(f"parameters within 10% of the truth (the reported values): "
               f"{len(within)} of {len(fitted)} truth parameters "
               f"({sum(v.get('fitted') is None for v in fitted)} not fitted: the expected "
               f"candidate was not named); within 10% or one standard error: "
               f"{len(within_err)}")
    out.append(f"RMS after ≤ 1.5σ (true σ): {len(to_noise)} of {len(effect_rows)} effect cases")
    if walls:
        out.append(f"wall time per diagnosis: median {statistics.median(walls):.1f} s, max "
                   f"{max(walls):.1f} s (issue 14's goal ≤ 20 s on 2 cores); simulations: median "
                   f"{statistics.median(r['simulations'] for r in ok_rows):.0f}")
    failed = [r["case"] for r in rows if "error" in r]
    if failed:
        out.append(f"failed to run: {', '.join(failed)}")
    return "\n".join(out)


def truth_table(cases, sizes: dict, info: dict) -> str:
    """The truths: parameters, σ, effect size (peak and RMS marker displacement from the
    baseline, in mm and σ), when the peak is, the truth's cost and checks."""
    out = ["", f"{'case':20s} {'σ mm':>6s} {'peak mm':>8s} {'peak σ':>7s} {'RMS mm':>7s} "
               f"{'at t (s)':>8s} {'make s':>7s} {'steps':>5s} {'det F min':>9s}  parameters"]
    for c in cases:
        size = sizes.get(c.name, {})
        i = info[c.name]
        extra = ""
        if "first_contact_s" in i:
            extra = (f"; floor touched from t = {i['first_contact_s']:.0f} s, sinks "
                     f"{i['max_penetration_mm']:.3f} mm")
        params = ", ".join(f"{k} {v:.4g}" for k, v in c.params.items()) or "—"
        t_peak = size.get("time")
        out.append(f"{c.name:20s} {c.noise:6.4f} {_fmt(size.get('peak_mm'), '8.3f')} "
                   f"{_fmt(size.get('peak_sigma'), '7.1f')} {_fmt(size.get('rms_mm'), '7.3f')} "
                   f"{_fmt(t_peak, '8.0f')} {i['wall_s']:7.1f} {i['steps']:5d} "
                   f"{i['min_detF']:9.3f}  {params}{extra}")
    return "\n".join(out)


def convergence(nominal: Path, refine: int, frames, cache) -> str:
    """The control truth against the nominal 2D quad9 model itself (the diagnosis's code
    path) on its own mesh and refined 2× and 4×: how far the truth is from the converged
    model, and how far the nominal mesh is (largest and RMS marker distance)."""
    import fourdp
    from fourdp.diagnose.markers import map_markers
    from fourdp.modelfile import build_model, read_model_data
    ctrl = it.TruthCase("control", 0, {}, 0.04)
    truth = it.clean_truth(ctrl, nominal, refine=refine, frames=frames, cache_dir=cache)
    nom = it.Nominal.read(nominal)
    out = ["", f"control truth (hex27, refine {refine}) against the 2D nominal quad9 model:"]
    runs = {}
    for k in (1, 2, 4):
        nodes = (k * (nom.nodes[0] - 1) + 1, k * (nom.nodes[1] - 1) + 1)
        data = read_model_data(nominal)
        data["mesh"]["nodes"] = list(nodes)
        spec = build_model(data, nominal)
        span = float(frames[-1] - frames[0])
        t0 = time.perf_counter()
        res = spec.model.simulate(np.concatenate([[-1e-3 * span], frames]),
                                  fourdp.SolverOptions(rtol=it.TRUTH_RTOL))
        wall = time.perf_counter() - t0
        pos = map_markers(spec.model.mesh, truth["reference"]).positions(res.positions[1:])
        runs[k] = pos
        d = np.linalg.norm(pos - truth["positions"], axis=-1)
        out.append(f"  {nodes[0]:4d} × {nodes[1]:<3d} max {d.max():.4f} mm, RMS "
                   f"{np.sqrt(np.mean(d ** 2)):.4f} mm from the truth ({wall:.1f} s)")
    d = np.linalg.norm(runs[4] - runs[2], axis=-1)
    out.append(f"  2D 2× → 4×: max {d.max():.4f} mm, RMS {np.sqrt(np.mean(d ** 2)):.4f} mm")
    return "\n".join(out)


def _select(names: str | None) -> list:
    cases = list(it.CASES)
    if not names:
        return cases
    wanted = [n.strip() for n in names.split(",") if n.strip()]
    known = {c.name for c in cases} | set(it.EFFECTS)
    unknown = [n for n in wanted if n not in known]
    if unknown:
        raise SystemExit(f"unknown case(s) {', '.join(unknown)}; allowed: effects "
                         f"{', '.join(it.EFFECTS)} or cases {', '.join(c.name for c in cases)}")
    return [c for c in cases if c.name in wanted or c.effect in wanted]


def _one_thread():
    """A worker's numba kernels on one thread: the processes share the cores."""
    import numba
    numba.set_num_threads(1)


def _map(fn, tasks, jobs):
    if jobs <= 1:
        for t in tasks:
            yield fn(t)
        return
    with ProcessPoolExecutor(max_workers=jobs, initializer=_one_thread,
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        yield from pool.map(fn, tasks)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="the 11 × 5 nominal (quick.toml), 12 frames")
    ap.add_argument("--cases", help="comma-separated effects or case names (default: all 14)")
    ap.add_argument("--json", type=Path, help="write every number to this file")
    ap.add_argument("--jobs", type=int, default=1, help="cases run in this many processes")
    ap.add_argument("--refine", type=int, default=3, help="truth mesh refinement (default 3)")
    ap.add_argument("--truths-only", action="store_true",
                    help="make (or load) the truths, print their effect sizes, stop")
    ap.add_argument("--convergence", action="store_true",
                    help="also compare the control truth with the 2D nominal refined 1×, 2×, 4×")
    ap.add_argument("--cache", type=Path, default=it.CACHE,
                    help=f"truth cache (default {it.CACHE.relative_to(it.ROOT)})")
    args = ap.parse_args(argv)
    nominal = it.QUICK_MODEL if args.quick else it.MODEL
    frames = _frames(nominal, args.quick)
    todo = _select(args.cases)
    nom = it.Nominal.read(nominal)
    print(f"independent-truth diagnosis benchmark: {nominal.relative_to(it.ROOT)} "
          f"({nom.nodes[0]} × {nom.nodes[1]} quad9), truths hex27 "
          f"{args.refine * (nom.nodes[0] - 1) + 1} × {args.refine * (nom.nodes[1] - 1) + 1} × 3, "
          f"{frames.size} frames, {it.MARKERS} markers, {len(todo)} cases, "
          f"{args.jobs} process(es)", flush=True)

    # phase 1: the truths (and the baselines the effect sizes are measured from)
    base = {it.baseline_case(c).weight: it.baseline_case(c) for c in todo}
    unique = {}
    for c in todo + list(base.values()):       # one truth per physics (seeds share it)
        unique.setdefault((c.effect, json.dumps(c.params, sort_keys=True), c.weight), c)
    t_tasks = [(c, nominal, args.refine, frames, args.cache) for c in unique.values()]
    t0 = time.perf_counter()
    truths = {}
    for res in _map(make_truth, t_tasks, max(args.jobs, os.cpu_count() or 1)):  # 1 core each
        truths[res["case"]] = res
        print(f"  truth {res['case']:20s} {'×'.join(map(str, res['info']['nodes']))} nodes, "
              f"{res['info']['wall_s']:.1f} s to make ({res['elapsed_s']:.1f} s now)", flush=True)
    print(f"truths ready in {time.perf_counter() - t0:.0f} s", flush=True)
    sizes = {c.name: it.effect_size(c, nominal, refine=args.refine, frames=frames,
                                    cache_dir=args.cache) for c in todo if c.effect != "control"}
    truth_info = {c.name: it.clean_truth(c, nominal, refine=args.refine, frames=frames,
                                         cache_dir=args.cache)["info"] for c in todo}
    print(truth_table(todo, sizes, truth_info), flush=True)
    if args.convergence:
        print(convergence(nominal, args.refine, frames, args.cache), flush=True)
    if args.truths_only:
        return 0

    # phase 2: the diagnoses
    rows = []
    workers = max(1, (os.cpu_count() or 1) // max(args.jobs, 1))   # the cores, shared
    tasks = [(c, nominal, args.refine, frames, args.cache, workers) for c in todo]
    for row in _map(run_case, tasks, args.jobs):
        rows.append(row)
        if "error" in row:
            print(f"  {row['case']:20s} FAILED: {row['error']}", flush=True)
            continue
        print(f"  {row['case']:20s} → {row['said']} ({'correct' if row['correct'] else 'wrong'}), "
              f"RMS {row['rms_before_sigma']:.1f}σ → {row['rms_after_sigma']:.2f}σ, "
              f"{row['simulations']} simulations, {row['wall_s']:.1f} s", flush=True)
    print()
    print(report(rows, sizes, truth_info))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        for r in rows:
            r["effect_size"] = sizes.get(r["case"])
            r["truth_info"] = truth_info.get(r["case"])
        args.json.write_text(json.dumps(rows, indent=1, default=float), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
