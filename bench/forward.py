"""Forward-simulation benchmark: prints figures, never passes or fails on time.

1. numba compile time, measured apart: the same run in two fresh processes sharing an
   empty cache directory — the first compiles and writes the cache, the second loads it
   (that a second CLI start compiles nothing is what the second figure shows).
2. The paper's Fig. 2(b) forward problem (studies/fig2b_forward.toml) with the implicit
   integrator, on every path of :data:`PATHS` (the old one and each change of issue 14 in
   turn) in the same run: median wall and CPU time, steps, Newton iterations, each path's
   speed-up over the old path and over the path before it, and its distance from the old
   path's shapes. Then where its time goes: the element passes (residual and tangent),
   the linear solves (LDLᵀ, solve, update) and the rest (Python per step).
3. Physics terms on the band engine (a term that declares its couplings): the diagnosis
   benchmark's nominal strip (31 × 9, 51 frames) with a rigid jaw on a compliant mount
   under its weight, and with a soft floor its tip curls onto — default (band) against
   the sparse path it used before, interleaved, medians.
4. Larger problems on the sparse path, where only the cubic Newton start applies:
   Fig. 2(b) at 61 × 17 nodes (2071 unknowns, SuperLU minimum degree) and the 3D gripper
   finger at 13 × 11 × 5 hex27 nodes (2145 unknowns), old start against new, one run each
   (``--no-large`` skips them).
5. Both integrators on a time-scaled Fig. 2(b) — density × 1e6, TPU viscosity 0.1 MPa·s,
   on the paper's own triangles — that explicit RK23 can finish (SPEC §2: at physical
   density it needs microsecond steps): wall times, their ratio, steps, and how far the
   two tip trajectories are apart (same equations of motion, so they should coincide),
   and each one's distance to a tightly converged reference (RK23 at RelTol 1e-6, AbsTol
   1e-9; checked against the implicit one at rtol 1e-7): which integrator carries the gap.

Run: ``make bench`` (or ``.venv/bin/python bench/forward.py [--no-large]``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import median_time, peak_rss_mb  # noqa: E402

STUDY = ROOT / "studies" / "fig2b_forward.toml"


def compile_times() -> tuple[float, float]:
    """Seconds for a cold (compiling) and a warm (cache-loading) process doing one run."""
    code = ("import time; t0 = time.perf_counter(); from fourdp.modelfile import load_model; "
            f"s = load_model({str(STUDY)!r}); s.model.simulate(s.times, s.options); "
            "print(time.perf_counter() - t0)")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = []
        for _ in range(2):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", code], env=env, check=True,
                           capture_output=True, text=True)
            out.append(time.perf_counter() - t0)
    return out[0], out[1]


#: the Fig. 2(b) paths compared in one run, oldest first: each adds one change to the one
#: before it (SolverOptions fields; the first is the path before issue 14; the last, with
#: modified Newton on the band engine, is opt-in: see integrators.MODIFIED_NEWTON_BAND) and
#: fourdp.fe.integrators flags (the band engine's static condensation and modified Newton)
PATHS = [
    ("sparse superlu_rcm, predictor start (old)",
     dict(linear_solver="superlu_rcm", newton_start="predictor"),
     dict(CONDENSE=False, MODIFIED_NEWTON_BAND=False)),
    ("band engine, predictor start", dict(linear_solver="auto", newton_start="predictor"),
     dict(CONDENSE=False, MODIFIED_NEWTON_BAND=False)),
    ("band engine, cubic Newton start", dict(linear_solver="auto", newton_start="cubic"),
     dict(CONDENSE=False, MODIFIED_NEWTON_BAND=False)),
    ("band engine + condensation (default)",
     dict(linear_solver="auto", newton_start="cubic"),
     dict(CONDENSE=True, MODIFIED_NEWTON_BAND=False)),
    ("  + modified Newton (opt-in)", dict(linear_solver="auto", newton_start="cubic"),
     dict(CONDENSE=True, MODIFIED_NEWTON_BAND=True)),
]
DEFAULT = 3                                  # the row of the default path


def fig2b_paths(spec, repeats: int = 9) -> None:
    """Every path of :data:`PATHS` on Fig. 2(b), interleaved run by run (a shared machine's
    load then falls on all alike): median wall and CPU time, Newton counts, each path's
    ratio to the old one and to the path before it, and how far its shapes are from the
    old path's (every output frame; the final one)."""
    import dataclasses

    from fourdp.fe import integrators
    opts = [dataclasses.replace(spec.options, **kw) for _, kw, _ in PATHS]
    saved = {name: getattr(integrators, name) for _, _, flags in PATHS for name in flags}

    def run(k):
        for name, value in PATHS[k][2].items():
            setattr(integrators, name, value)
        return spec.model.simulate(spec.times, opts[k])
    try:
        for k in range(len(opts)):                           # warm-up (compiles)
            run(k)
        wall = [[] for _ in opts]
        cpu = [[] for _ in opts]
        res = [None] * len(opts)
        split = ([], [], [])                 # the default's assembly, linear, integrator
        for _ in range(repeats):
            for k in range(len(opts)):
                w0, c0 = time.perf_counter(), time.process_time()
                res[k] = run(k)
                cpu[k].append(time.process_time() - c0)
                wall[k].append(time.perf_counter() - w0)
            st = res[DEFAULT].stats
            for lst, key in zip(split, ("time_assembly_s", "time_linear_solve_s",
                                        "wall_time_s")):
                lst.append(st[key])
    finally:
        for name, value in saved.items():
            setattr(integrators, name, value)
    med = [float(np.median(w)) for w in wall]
    mcpu = [float(np.median(c)) for c in cpu]
    print(f"\nFig. 2(b) forward, implicit (31 × 9 nodes, quad9, 0–20 s), medians of {repeats} "
          "interleaved runs                       goal ≤ 50 ms")
    print(f"  {'path':44s} {'wall ms':>8s} {'CPU ms':>7s} {'×old':>6s} {'×prev':>6s} "
          f"{'steps':>5s} {'rej':>4s} {'Newton':>6s} {'fact':>5s}  shapes vs old: frames / final")
    for k, (label, _, _) in enumerate(PATHS):
        st = res[k].stats
        d_all = np.abs(res[k].positions - res[0].positions).max()
        d_fin = np.abs(res[k].final - res[0].final).max()
        prev = med[k - 1] / med[k] if k else 1.0
        print(f"  {label:44s} {med[k] * 1e3:8.1f} {mcpu[k] * 1e3:7.1f} {med[0] / med[k]:6.2f} "
              f"{prev:6.2f} {st['steps']:5d} {st['rejected_error'] + st['rejected_newton']:4d} "
              f"{st['newton_iterations']:6d} {st['factorizations']:5d}  "
              f"{d_all:.1e} / {d_fin:.1e} mm")
    st = res[DEFAULT].stats
    asm = float(np.median(split[0]))
    lin = float(np.median(split[1]))
    tot = float(np.median(split[2]))
    d = DEFAULT
    print(f"  default: {med[d] * 1e3:.1f} ms wall median (min {min(wall[d]) * 1e3:.1f}), "
          f"{med[d] / max(st['newton_iterations'], 1) * 1e3:.3f} ms per Newton iteration; "
          f"of the integrator's {tot * 1e3:.1f} ms (medians): element passes "
          f"{asm * 1e3:.1f}, linear solves {lin * 1e3:.1f}, the rest (Python per step) "
          f"{(tot - asm - lin) * 1e3:.1f}")
    print(f"  peak memory of this process so far {peak_rss_mb():.0f} MB")


def terms_on_band(repeats: int = 5) -> None:
    """A jaw and a floor model, band engine (default) against the sparse path."""
    import dataclasses

    from fourdp.modelfile import build_model, read_model_data
    base = ROOT / "studies" / "diagnose_independent"
    cases = [("jaw on a mount, weight", base / "model_with_weight.toml",
              {"kind": "rigid_jaw", "nodes": "left", "stiffness": 0.03, "rotational": 2.0}),
             ("soft floor under the tip", base / "model.toml",
              {"kind": "rigid_plane", "point": [0.0, -4.0], "normal": [0.0, 1.0],
               "foundation": 0.03})]
    print(f"\nPhysics terms on the band engine (31 × 9, 51 frames), medians of {repeats} "
          "interleaved runs")
    for label, path, term in cases:
        data = read_model_data(path)
        if term["kind"] == "rigid_jaw":          # the jaw holds the end face instead
            data["constraints"] = []
        data["terms"] = list(data.get("terms", [])) + [term]
        spec = build_model(data, path)
        opts = {"band (default)": spec.options,
                "sparse (before)": dataclasses.replace(spec.options,
                                                       linear_solver="superlu_rcm")}
        wall = {k: [] for k in opts}
        res = {}
        for k, o in opts.items():                            # warm-up
            spec.model.simulate(spec.times, o)
        for _ in range(repeats):
            for k, o in opts.items():
                w0 = time.perf_counter()
                res[k] = spec.model.simulate(spec.times, o)
                wall[k].append(time.perf_counter() - w0)
        band, sparse = (float(np.median(wall[k])) for k in opts)
        a, b = res.values()
        print(f"  {label:28s} band {band * 1e3:7.1f} ms ({a.stats['linear_solver']}), sparse "
              f"{sparse * 1e3:7.1f} ms ({b.stats['linear_solver']}): ×{sparse / band:.2f}; "
              f"Newton {a.stats['newton_iterations']} / {b.stats['newton_iterations']}, "
              f"shapes {np.abs(a.positions - b.positions).max():.1e} mm apart")


def larger_problems() -> None:
    """Larger 2D strips on the band engine (``auto``) against the sparse path ``auto``
    took before (SuperLU: RCM band below 2 k unknowns, minimum degree above), and the
    old Newton start against the new on a 3D model (sparse path)."""
    import dataclasses

    from fourdp.design import paths
    from fourdp.modelfile import build_model, read_model_data
    strip = ROOT / "studies" / "diagnose_independent" / "model.toml"
    print("\nLarger 2D strips (the diagnosis benchmark's, refined; 51 frames), one run each")
    for nodes in ([61, 17], [121, 33]):
        spec = build_model(paths.with_values(read_model_data(strip), {"mesh.nodes": nodes},
                                             numbers_only=False), strip)
        out = {}
        for name in ("auto", "superlu"):
            o = dataclasses.replace(spec.options, linear_solver=name)
            spec.model.simulate(spec.times, o)                 # warm-up
            c0 = time.process_time()
            r = spec.model.simulate(spec.times, o)
            out[name] = (time.process_time() - c0, r)
        (c_b, r_b), (c_s, r_s) = out["auto"], out["superlu"]
        print(f"  {nodes[0]} × {nodes[1]} {r_b.stats['unknowns']:6d} unknowns: band engine "
              f"CPU {c_b:.3f} s, sparse superlu {c_s:.3f} s (×{c_s / c_b:.2f}); Newton "
              f"{r_b.stats['newton_iterations']} / {r_s.stats['newton_iterations']}, final "
              f"shapes {np.abs(r_b.final - r_s.final).max():.1e} mm apart")
    path = ROOT / "studies" / "gripper3d_model.toml"
    spec = build_model(paths.with_values(read_model_data(path), {"mesh.nodes": [13, 11, 5]},
                                         numbers_only=False), path)
    out = {}
    for start in ("predictor", "cubic"):
        o = dataclasses.replace(spec.options, newton_start=start)
        c0 = time.process_time()
        r = spec.model.simulate(spec.times, o)
        out[start] = (time.process_time() - c0, r)
    (c_old, r_old), (c_new, r_new) = out["predictor"], out["cubic"]
    st_o, st_n = r_old.stats, r_new.stats
    print(f"  gripper 13 × 11 × 5 hex27 (3D) {st_n['unknowns']:6d} unknowns, "
          f"{st_n['linear_solver']}, Newton start predictor → cubic: CPU {c_old:.2f} -> "
          f"{c_new:.2f} s ({c_old / c_new:.2f}×), steps {st_o['steps']} -> {st_n['steps']}, "
          f"Newton {st_o['newton_iterations']} -> {st_n['newton_iterations']}; final shapes "
          f"{np.abs(r_new.final - r_old.final).max():.1e} mm apart")


def main() -> None:
    from fourdp import SolverOptions
    from fourdp.design import paths
    from fourdp.modelfile import build_model, load_model, read_model_data

    cold, warm = compile_times()
    print("numba compile (fresh cache, whole process incl. imports)")
    print(f"  first process  {cold:7.2f} s   (compiles and writes the cache)")
    print(f"  second process {warm:7.2f} s   (loads the cache)  → compile ≈ {cold - warm:.2f} s")

    spec = load_model(STUDY)
    fig2b_paths(spec)
    terms_on_band()
    if "--no-large" not in sys.argv[1:]:
        larger_problems()

    # time-scaled problem both integrators can run
    scaled_data = paths.with_values(read_model_data(STUDY), {
        "mesh.element": "tri3", "materials.tpu.viscosity": 0.1,
        "materials.tpu.density": 1.2e-3, "materials.gel.density": 1.1e-3}, numbers_only=False)
    scaled_spec = build_model(scaled_data, STUDY)
    scaled, tri = scaled_spec.model, scaled_spec.model.mesh
    times = np.linspace(0.0, 20.0, 41)
    tip = tri.node_sets["right_top"][0]
    rows = {}
    for label, opts in (("implicit, inertia", SolverOptions(integrator="implicit", inertia=True)),
                        ("paper RK23", SolverOptions(integrator="paper"))):
        reps = 3 if label.startswith("implicit") else 1
        t, _, r = median_time(lambda: scaled.simulate(times, opts), reps)
        rows[label] = (t, r)
    print("\nTime-scaled Fig. 2(b) (tri3 31 × 9, density × 1e6, TPU c = 0.1 MPa·s, 0–20 s)")
    for label, (t, r) in rows.items():
        extra = (f"rhs evaluations {r.stats['rhs_evaluations']}" if "rhs_evaluations" in r.stats
                 else f"Newton iterations {r.stats['newton_iterations']}")
        print(f"  {label:18s} {t:8.3f} s   steps {r.stats['steps']:6d}   {extra}")
    (ti, ri), (tp, rp) = rows["implicit, inertia"], rows["paper RK23"]
    gap = np.linalg.norm(ri.positions[:, tip] - rp.positions[:, tip], axis=-1)
    print(f"  paper / implicit wall-time ratio {tp / ti:.0f}×")
    print(f"  tip trajectories apart: max {gap.max():.3f} mm, final {gap[-1]:.3f} mm "
          f"({100 * gap[-1] / 73.81:.2f}% of the length)")
    # converged reference: the time error of each integrator at its defaults
    tight = {"paper RK23, RelTol 1e-6": SolverOptions(integrator="paper", rtol=1e-6, atol=1e-9),
             "implicit, rtol 1e-7": SolverOptions(integrator="implicit", inertia=True,
                                                  rtol=1e-7, atol=1e-10)}
    ref = {k: scaled.simulate(times, o) for k, o in tight.items()}
    (kr, rr), (ki, rit) = ref.items()
    apart = lambda a, b: np.linalg.norm(a.positions[:, tip] - b.positions[:, tip], axis=-1)
    print(f"  converged reference: {kr} ({rr.stats['steps']} steps) vs {ki} "
          f"({rit.stats['steps']} steps): tips apart max {apart(rr, rit).max():.1e} mm")
    for label, (_, r) in rows.items():
        d = apart(r, rr)
        print(f"  {label:18s} at defaults, to the reference: max {d.max():.2e} mm, "
              f"final {d[-1]:.2e} mm")
    print(f"  peak memory of this process {peak_rss_mb():.0f} MB")


if __name__ == "__main__":
    main()
