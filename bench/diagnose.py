"""The diagnosis proved on concealed effects (issue 6 item 5): `make bench-diagnose`.

One recording per candidate in the library — made from the nominal model with that one
effect switched on at a stated true value — plus a control with nothing concealed. Every
"true" sample is simulated on a finer mesh than the nominal model (121 × 33 against
31 × 9 nodes — the finest level of the diagnosis's own solution verification, 4×: a truth
on a coarser mesh carries discretisation error of its own that the verification rightly
sees as a mismatch, 0.09–0.14 mm at 61 × 17 since the clamped corner does not converge
regularly; so the recordings carry the nominal mesh's error, as a real sample would), seen by twelve dots on the faces at 40 frames over 20 s, with
Gaussian tracking noise σ = 0.04 mm. Each recording is diagnosed blind with the whole
library (`fourdp.diagnose.diagnose`, default options plus ``mesh_correction``: the
samples carry the nominal mesh's discretisation error, which is then subtracted before
candidates are fitted; ``--no-mesh-correction`` to compare), and the benchmark prints:

* the confusion table: true effect × named explanation (or verdict);
* parameter recovery: the first fit on the nominal mesh and the value of the
  explanation's own mesh check (refitted with its own mesh correction); the error
  against the truth;
* RMS residual before and after against the noise;
* the wall time and simulations per diagnosis (issue goal: a 31 × 9 model, 40 frames,
  the whole library in under 2 minutes on 2 cores).

Figures only, never pass/fail. ``--quick`` runs the same cases on the coarse model of the
tests (tests/data/diagnose_bilayer.toml, 11 × 5, truth on 41 × 17, 9 frames);
``--cases a,b`` picks cases; ``--json FILE`` writes every number.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import fourdp
from fourdp.diagnose import diagnose
from fourdp.diagnose.synthetic import ConcealedCase, concealed_recording

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "studies" / "diagnose_demo" / "model.toml"          # 31 × 9, Fig. 2(c) set-up
QUICK_MODEL = ROOT / "tests" / "data" / "diagnose_bilayer.toml"    # 11 × 5
NOISE = 0.04                       # mm per coordinate
SEED = 11
FRAMES = np.linspace(0.0, 20.0, 40)
QUICK_FRAMES = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 9.0, 14.0, 20.0])


def cases(nodes) -> list[ConcealedCase]:
    """One case per candidate of the library, true values inside their plausible ranges,
    plus the control; every truth on the mesh ``nodes``."""
    spec = [
        ("control", ()),
        ("gravity", (("gravity", {"fluid_density": 0.0}),)),
        # the spring bed of 2 N/mm this case was first made with: grip and translational
        # stiffness 2 N/mm, rotational 2 N/mm × mean |r|² (17.56 mm² on the 61 × 17 truth);
        # without a load on the part only the grip shows (the jaw does not move)
        ("clamp_compliance", (("clamp_compliance", {"stiffness": 2.0, "rotational": 35.1,
                                                     "grip": 2.0}),)),
        ("onset_delay", (("onset_delay", {"delay": 0.8}),)),
        ("second_time_constant", (("second_time_constant", {"tau1": 2.0, "tau2": 8.0,
                                                             "weight2": 0.3}),)),
        ("swelling_gradient", (("swelling_gradient", {"gradient": 0.3}),)),
        ("viscous_retardation", (("viscous_retardation", {"scale": 20.0}),)),
        # a soft floor (the old one was effectively rigid): its foundation modulus shows
        ("rigid_plane", (("rigid_plane", {"offset": 8.0, "stiffness": 0.05}),)),
        ("swelling_anisotropy", (("swelling_anisotropy", {"beta": 0.1}),)),
        ("swelling_scale", (("swelling_scale", {"scale": 1.1}),)),
        ("stiffness_scale", (("stiffness_scale", {"scale": 1.5}),)),
    ]
    return [ConcealedCase(name, effects, nodes=tuple(nodes)) for name, effects in spec]


def run_case(case: ConcealedCase, model: Path, frames, plugins, correction: bool = True) -> dict:
    rec = concealed_recording(case, model, plugins, noise=NOISE, seed=SEED, frames=frames)
    t0 = time.perf_counter()
    d = diagnose(model, rec, plugins, mesh_correction=correction)
    wall = time.perf_counter() - t0
    named = d.best.name if d.best is not None else None
    said = named or d.verdict.kind
    if case.label == "none":
        correct = d.best is None and d.verdict.kind in ("nothing_significant", "discretisation")
    else:
        correct = named is not None and set(named.split(" + ")) == set(case.label.split(" + "))
    rivals = list(d.verdict.rivals)
    recovery = {}
    if d.best is not None:
        fit = d.best.fit
        for key, true in case.truth.items():
            cand, par = key.split(".", 1)
            k = par if " + " not in fit.name else key
            if cand not in fit.name.split(" + ") or k not in fit.values:
                continue
            coarse = fit.values[k]
            adopted = d.mesh is not None and d.mesh.get("adopted", True)
            fine = d.mesh["values"].get(k) if adopted else None
            recovery[key] = {"true": true, "coarse": coarse, "error": fit.errors.get(k),
                             "refined": fine,
                             "coarse_rel": coarse / true - 1 if true else coarse,
                             "refined_rel": (fine / true - 1 if true else fine)
                             if fine is not None else None}
    return {"case": case.name, "truth": case.label, "values": case.truth, "said": said,
            "verdict": d.verdict.kind, "correct": bool(correct),
            "distinguishable": d.verdict.distinguishable, "rivals": rivals,
            "recovery": recovery, "rms_before": d.rms_before, "rms_after": d.rms_after,
            "rms_after_refined": d.mesh["rms_mm"] if d.mesh else None,
            "noise": d.noise.sigma, "noise_true": NOISE,
            "discretisation": d.discretisation.kind if d.discretisation else None,
            "simulations": d.simulations, "wall_s": wall,
            "frames": rec.n_frames, "markers": rec.n_markers,
            "nodes": d.ctx.data["mesh"]["nodes"]}


def _pct(v):
    return "—" if v is None else f"{100 * v:+.1f}%"


def report(rows: list[dict]) -> str:
    out = []
    truths = [r["truth"] for r in rows]
    said = sorted({r["said"] for r in rows}, key=lambda s: (s not in truths, s))
    out.append("Confusion table (rows: concealed effect; columns: what the diagnosis named)")
    w = max(len(t) for t in truths) + 2
    short = {s: ("+".join(part[:6] for part in s.split(" + ")) if " + " in s
                 else s.replace("_", " "))[:14] for s in said}
    out.append(" " * w + " ".join(f"{short[s]:>14s}" for s in said))
    for r in rows:
        out.append(f"{r['truth']:<{w}s}" + " ".join(f"{('■' if r['said'] == s else '·'):>14s}"
                                                   for s in said))
    n_ok = sum(r["correct"] for r in rows)
    out.append(f"correct: {n_ok} / {len(rows)}")
    out.append("")
    out.append(f"{'case':22s} {'verdict':20s} {'named':28s} ok  distinct  "
               f"{'RMS before':>10s} {'after':>7s} {'verified':>8s} {'σ est':>6s} "
               f"{'disc.':>11s} {'sims':>5s} {'wall':>7s}")
    for r in rows:
        ra = r["rms_after_refined"]
        ra = "—" if ra is None else f"{ra:.4f}"
        out.append(f"{r['case']:22s} {r['verdict']:20s} {str(r['said'])[:28]:28s} "
                   f"{'yes' if r['correct'] else 'NO ':3s} {str(r['distinguishable']):8s} "
                   f"{r['rms_before']:10.4f} {r['rms_after']:7.4f} "
                   f"{ra:>8s} {r['noise']:6.4f} "
                   f"{str(r['discretisation']):>11s} {r['simulations']:5d} "
                   f"{r['wall_s']:6.1f}s")
        if r["rivals"]:
            out.append(f"{'':22s}   cannot tell apart from: {', '.join(r['rivals'])}")
    out.append("")
    out.append("Parameter recovery (true; the first fit on the nominal mesh ± 1σ; the "
               "explanation's mesh check: refitted with its own mesh correction, or on the "
               "2× mesh with --no-mesh-correction)")
    for r in rows:
        for key, v in r["recovery"].items():
            err = "—" if v["error"] is None else f"{v['error']:.2g}"
            fine = "—" if v["refined"] is None else f"{v['refined']:.4g}"
            out.append(f"  {r['case']:22s} {key:34s} true {v['true']:<8.4g} nominal mesh "
                       f"{v['coarse']:.4g} ± {err} ({_pct(v['coarse_rel'])}); checked "
                       f"{fine} ({_pct(v['refined_rel'])})")
    walls = [r["wall_s"] for r in rows]
    out.append("")
    out.append(f"wall time per diagnosis: median {statistics.median(walls):.1f} s, max "
               f"{max(walls):.1f} s, total {sum(walls):.0f} s over {len(rows)} cases "
               f"(goal: < 120 s for a 31 × 9 model, 40 frames, whole library, 2 cores); "
               f"simulations per diagnosis: median "
               f"{statistics.median(r['simulations'] for r in rows):.0f}")
    within = [abs(v["refined_rel"] if v["refined_rel"] is not None else v["coarse_rel"]) < 0.1
              for r in rows for v in r["recovery"].values()]
    to_noise = [r["rms_after"] <= 1.5 * NOISE for r in rows if r["truth"] != "none"]
    out.append(f"parameters within 10% (the mesh check's value where made): {sum(within)} / "
               f"{len(within)}; RMS after ≤ 1.5 × noise ({1.5 * NOISE:.3g} mm): "
               f"{sum(to_noise)} / {len(to_noise)} effect cases")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="the tests' 11 × 5 model, 9 frames")
    ap.add_argument("--cases", help="comma-separated case names (default: all)")
    ap.add_argument("--json", type=Path, help="write every number to this file")
    ap.add_argument("--no-mesh-correction", action="store_true",
                    help="fit candidates without subtracting the mesh's own error")
    args = ap.parse_args(argv)
    plugins = fourdp.plugin_manager()
    model, frames, nodes = (QUICK_MODEL, QUICK_FRAMES, (41, 17)) if args.quick else \
        (MODEL, FRAMES, (121, 33))
    todo = cases(nodes)
    if args.cases:
        names = [n.strip() for n in args.cases.split(",")]
        unknown = [n for n in names if n not in {c.name for c in todo}]
        if unknown:
            print(f"unknown case(s) {', '.join(unknown)}; allowed: "
                  + ", ".join(c.name for c in todo), file=sys.stderr)
            return 2
        todo = [c for c in todo if c.name in names]
    print(f"diagnosis benchmark: {model.relative_to(ROOT)}, truth on {nodes[0]} × {nodes[1]} "
          f"nodes, {len(frames)} frames, 12 markers, σ = {NOISE} mm, seed {SEED}", flush=True)
    rows = []
    for case in todo:
        row = run_case(case, model, frames, plugins, not args.no_mesh_correction)
        rows.append(row)
        print(f"  {case.name:22s} → {row['said']} ({row['verdict']}), RMS "
              f"{row['rms_before']:.3f} → {row['rms_after']:.3f} mm, {row['simulations']} "
              f"simulations, {row['wall_s']:.1f} s", flush=True)
    print()
    print(report(rows))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=1, default=float), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
