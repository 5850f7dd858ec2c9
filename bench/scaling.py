"""How the forward cost grows with the mesh, and which sparse solver to use (issue 7).

Prints figures; never passes or fails on time.

1. **Solver choice.** Tangents taken from real runs (the 2nd Newton matrix of the Fig. 2(b)
   strip in 2D, of the gripper finger in 3D) are solved by every strategy of
   ``fourdp.fe.linsolve`` and by the Krylov methods that were tried and not adopted
   (CG + pyamg smoothed aggregation with rigid-body modes; GMRES + ILU), when installed.
   CPU seconds for one factorisation + solve, and the residual. ``linsolve.AUTO`` encodes
   the winners.
2. **2D scaling**: the Fig. 2(b) bilayer (quad9) from 31 × 9 to 481 × 129 nodes over a
   shortened window, t = 0 … 0.5 s (29 steps and 80 Newton iterations at 31 × 9: the
   start of the swelling, where the steps are smallest; the whole 0–20 s run is 48 steps
   and ~200 iterations), so that the largest size stays at about a minute.
3. **3D scaling**: the gripper finger (studies/gripper3d_model.toml, hex27 and hex8) from
   2·10³ to 10⁵ unknowns over a shortened window, t = 0 … 30 s starting from a 10 s step
   (``dt_initial``; the error control makes it 6–7 steps).
4. **The 3D goal run**: the whole gripper forward run (0–90 s) at ~10⁵ unknowns (hex27,
   65 × 41 × 13 nodes), with the factorisation kept over Newton iterations and steps
   (modified Newton, the default from ``linsolve.REUSE`` unknowns) and, as the baseline
   measured in the same run, with full Newton (a new tangent every iteration): the ratio
   and the difference of the final shapes are printed.
5. **Exponents**: least squares of log(cost) on log(unknowns).

Each case runs in a fresh child process, so its **peak memory** is its own: the resident
set high-water mark ``resource.getrusage(RUSAGE_SELF).ru_maxrss`` of that process (the
interpreter, numba and the model included), not tracemalloc (which misses memory that
SuperLU, MKL and numba allocate outside Python). **Time**: wall (``perf_counter``) and CPU
(``process_time``: every thread of the process, so MKL's two threads count twice). The
machine may be shared with other work; CPU seconds do not depend on that, wall seconds do.

Run: ``make bench`` or ``.venv/bin/python bench/scaling.py [--quick]``.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIG2B = ROOT / "studies" / "fig2b_forward.toml"
GRIPPER = ROOT / "studies" / "gripper3d_model.toml"

SIZES_2D = [(31, 9), (61, 17), (121, 33), (241, 65), (481, 129)]
SIZES_3D = [(13, 11, 5), (25, 21, 9), (41, 31, 11), (65, 41, 13)]
GOAL_3D = (65, 41, 13)


# --- building the cases ----------------------------------------------------------------------

def _spec(kind: str, nodes, element=None):
    from fourdp.design import paths
    from fourdp.modelfile import build_model, read_model_data
    path = FIG2B if kind == "2d" else GRIPPER
    values = {"mesh.nodes": list(nodes)}
    if element:
        values["mesh.element"] = element
    return build_model(paths.with_values(read_model_data(path), values, numbers_only=False),
                       path)


def _window(kind: str, spec, full: bool):
    import dataclasses
    if full:
        return spec.times, spec.options
    if kind == "2d":
        return np.array([0.0, 0.5]), spec.options
    return np.array([0.0, 30.0]), dataclasses.replace(spec.options, dt_initial=10.0)


def run_case(kind: str, nodes, element=None, full=False, solver="auto",
             newton="auto") -> dict:
    """One forward run; the figures of one row of the tables. ``newton="full"``: a new
    tangent every iteration (no factorisation reuse)."""
    import dataclasses
    from fourdp.fe import linsolve
    if newton == "full":
        linsolve.REUSE = {}
    spec = _spec(kind, nodes, element)
    times, opts = _window(kind, spec, full)
    opts = dataclasses.replace(opts, linear_solver=solver)
    c0, t0 = time.process_time(), time.perf_counter()
    result = spec.model.simulate(times, opts)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    st = result.stats
    out = dict(kind=kind, nodes=list(nodes), element=spec.model.mesh.family.name,
               unknowns=st["unknowns"], steps=st["steps"], newton=st["newton_iterations"],
               factorizations=st["factorizations"],
               solver=st["linear_solver"], wall=wall, cpu=cpu,
               assembly=st["time_assembly_s"], linear=st["time_linear_solve_s"],
               rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    out["newton_mode"] = newton
    if kind == "3d":
        from fourdp.plugins import plugin_manager
        d = plugin_manager().metrics.get("displacement")()
        out["d_mm"] = float(d.final(result.positions, spec.model))
        out["final"] = result.final.tolist()
    return out


# --- 1. solver comparison ----------------------------------------------------------------------

class _Captured(Exception):
    pass


def capture_tangent(kind: str, nodes, k: int = 2):
    """The k-th factorised Newton matrix of a run (natural dof order), its element dofs
    and the mesh."""
    from fourdp.fe import linsolve

    store = {}

    class Capture(linsolve.Pardiso if linsolve.available("pardiso") else
                  linsolve.SuperLUMinimumDegree):
        name = "capture"

        def numbering(self, edofs, n):
            store["edofs"] = edofs.copy()
            return None

        def factorize(self, J, symmetric=True):
            store["count"] = store.get("count", 0) + 1
            if store["count"] == k:
                store["J"] = J.copy()
                raise _Captured
            return super().factorize(J, symmetric)

    linsolve.LINEAR_SOLVERS["capture"] = Capture
    try:
        spec = _spec(kind, nodes)
        import dataclasses
        opts = dataclasses.replace(spec.options, linear_solver="capture")
        try:
            spec.model.simulate(_window(kind, spec, False)[0], opts)
        except _Captured:
            pass
    finally:
        del linsolve.LINEAR_SOLVERS["capture"]
    return store["J"].tocsc(), store["edofs"], spec.model


def _rigid_modes(X):
    dim = X.shape[1]
    X = X - X.mean(axis=0)
    nn = len(X)
    if dim == 2:
        B = np.zeros((nn * 2, 3))
        B[0::2, 0] = B[1::2, 1] = 1.0
        B[0::2, 2], B[1::2, 2] = -X[:, 1], X[:, 0]
    else:
        B = np.zeros((nn * 3, 6))
        for i in range(3):
            B[i::3, i] = 1.0
        x, y, z = X.T
        B[0::3, 3], B[1::3, 3] = -y, x
        B[1::3, 4], B[2::3, 4] = -z, y
        B[0::3, 5], B[2::3, 5] = z, -x
    return B


def time_solvers(kind: str, nodes, methods) -> list[dict]:
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla
    from fourdp.fe import linsolve

    J, edofs, model = capture_tangent(kind, nodes)
    n = J.shape[0]
    b = np.random.default_rng(0).standard_normal(n)
    rows = []
    for method in methods:
        c0, w0 = time.process_time(), time.perf_counter()
        info = ""
        try:
            if method in linsolve.LINEAR_SOLVERS:
                s = linsolve.make(method, n, model.mesh.dim)
                A, rhs = J, b
                order = s.numbering(edofs, n)
                if order is not None:
                    P = sp.csr_matrix((np.ones(n), (order, np.arange(n))), shape=(n, n))
                    A, rhs = (P @ J @ P.T).tocsc(), P @ b
                # the best of a few repeats: what one Newton iteration costs once the
                # process is warm and (PARDISO) the pattern's analysis is done
                repeats = 5 if n < 10_000 else 3 if n < 60_000 else 2
                best = best_wall = np.inf
                for _ in range(repeats):
                    c0, w0 = time.process_time(), time.perf_counter()
                    x = s.solve(A, rhs)
                    best = min(best, time.process_time() - c0)
                    best_wall = min(best_wall, time.perf_counter() - w0)
                c0, w0 = time.process_time() - best, time.perf_counter() - best_wall
                res = np.linalg.norm(A @ x - rhs) / np.linalg.norm(rhs)
            elif method == "amg_cg":
                import pyamg
                ndof = model.mesh.n_dofs
                mask = edofs >= 0                 # captured rows: free dofs, natural order
                keep = np.zeros(n, np.int64)
                keep[edofs[mask]] = model.edofs[mask]
                held = np.setdiff1d(np.arange(ndof), keep)
                E = sp.csr_matrix((np.ones(n), (keep, np.arange(n))), shape=(ndof, n))
                D = J.diagonal().mean()
                Af = (E @ J @ E.T).tocsr() + sp.csr_matrix(
                    (np.full(held.size, D), (held, held)), shape=(ndof, ndof))
                Bm = _rigid_modes(model.mesh.X)
                Bm[held] = 0.0
                dim = model.mesh.dim
                ml = pyamg.smoothed_aggregation_solver(Af.tobsr(blocksize=(dim, dim)), B=Bm,
                                                       smooth="energy")
                its = [0]
                xf, flag = spla.cg(Af, E @ b, rtol=1e-10, M=ml.aspreconditioner(),
                                   maxiter=1000, callback=lambda _: its.__setitem__(0, its[0] + 1))
                x = E.T @ xf
                res = np.linalg.norm(J @ x - b) / np.linalg.norm(b)
                info = f"{its[0]} CG iterations"
            elif method == "ilu_gmres":
                ilu = spla.spilu(J, drop_tol=1e-4, fill_factor=10)
                its = [0]
                x, flag = spla.gmres(J, b, rtol=1e-10, restart=100, maxiter=10,
                                     M=spla.LinearOperator(J.shape, ilu.solve),
                                     callback=lambda _: its.__setitem__(0, its[0] + 1),
                                     callback_type="pr_norm")
                res = np.linalg.norm(J @ x - b) / np.linalg.norm(b)
                info = f"{its[0]} GMRES iterations" + ("" if flag == 0 else " (no convergence)")
            cpu, wall = time.process_time() - c0, time.perf_counter() - w0
            rows.append(dict(method=method, unknowns=n, cpu=cpu, wall=wall, residual=res,
                             info=info))
        except Exception as exc:                       # report, do not stop the bench
            rows.append(dict(method=method, unknowns=n, cpu=float("nan"), wall=float("nan"),
                             residual=float("nan"),
                             info=f"failed: {type(exc).__name__}: {str(exc)[:60]}"))
    return rows


# --- child process entry -----------------------------------------------------------------------

def child(argv) -> None:
    job = json.loads(argv[0])
    if job["what"] == "run":
        out = run_case(job["kind"], job["nodes"], job.get("element"), job.get("full", False),
                       job.get("solver", "auto"), job.get("newton", "auto"))
    else:
        out = time_solvers(job["kind"], job["nodes"], job["methods"])
    print("RESULT " + json.dumps(out))


def in_child(**job):
    proc = subprocess.run([sys.executable, __file__, "--child", json.dumps(job)],
                          capture_output=True, text=True)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"child failed: {job}\n{proc.stderr[-2000:]}")


# --- printing ----------------------------------------------------------------------------------

def fit_exponent(n, cost) -> float:
    """Slope of log(cost) against log(n), least squares."""
    return float(np.polyfit(np.log(np.asarray(n, float)), np.log(np.asarray(cost, float)), 1)[0])


def print_runs(title, rows):
    print(f"\n{title}")
    print(f"  {'nodes':>14s} {'el':>5s} {'unknowns':>8s} {'solver':>11s} {'steps':>5s} "
          f"{'Newton':>6s} {'factor':>6s} {'wall s':>8s} {'cpu s':>8s} {'asm s':>7s} "
          f"{'lin s':>7s} {'ms/it':>8s} {'peak MB':>8s}")
    for r in rows:
        print(f"  {'×'.join(map(str, r['nodes'])):>14s} {r['element']:>5s} {r['unknowns']:8d} "
              f"{r['solver']:>11s} {r['steps']:5d} {r['newton']:6d} {r['factorizations']:6d} "
              f"{r['wall']:8.2f} "
              f"{r['cpu']:8.2f} {r['assembly']:7.2f} {r['linear']:7.2f} "
              f"{1e3 * r['wall'] / r['newton']:8.1f} {r['rss_mb']:8.0f}"
              + (f"   d = {r['d_mm']:.3f} mm" if 'd_mm' in r else ""))


def print_exponents(label, rows):
    n = [r["unknowns"] for r in rows]
    parts = []
    for key, name in (("wall", "wall"), ("cpu", "cpu")):
        total = [r[key] for r in rows]
        per_it = [r[key] / r["newton"] for r in rows]
        parts.append(f"{name} {fit_exponent(n, total):.2f} (per iteration "
                     f"{fit_exponent(n, per_it):.2f})")
        if len(rows) >= 4:
            parts.append(f"largest three: {name} {fit_exponent(n[-3:], total[-3:]):.2f}")
    lin = fit_exponent(n, [r["linear"] / r["newton"] for r in rows])
    asm = fit_exponent(n, [r["assembly"] / r["newton"] for r in rows])
    print(f"  {label}: cost ∝ unknowns^p: " + "; ".join(parts)
          + f"; per iteration assembly {asm:.2f}, linear solve {lin:.2f}")


def main(quick: bool = False) -> None:
    from fourdp.fe import linsolve

    have_pardiso = linsolve.available("pardiso")
    try:
        import pyamg  # noqa: F401
        have_amg = True
    except ImportError:
        have_amg = False
    print(f"PARDISO (MKL) installed: {have_pardiso}; pyamg installed: {have_amg}")

    # 1. solver choice
    print("\n1. Solver choice: one factorisation + solve of a real tangent, best of a few: "
          "wall s / CPU s [relative residual]\n   (CPU counts every thread: MKL's idle "
          "threads spin, so PARDISO's CPU exceeds its wall time at small sizes)")
    cases = [("2d", (31, 9)), ("2d", (61, 17)), ("2d", (121, 33)), ("2d", (241, 65)),
             ("2d", (481, 129)), ("3d", (13, 11, 5)), ("3d", (25, 21, 9)),
             ("3d", (41, 31, 11)), ("3d", GOAL_3D)]
    if quick:
        cases = cases[:3] + cases[5:7]
    for kind, nodes in cases:
        methods = ["superlu_rcm", "superlu", "lu"] + (["pardiso"] if have_pardiso else [])
        size = int(np.prod(nodes)) * len(nodes)
        if kind == "3d" and size > 60_000:
            methods = [m for m in methods if m in ("pardiso",)] or ["superlu"]
        if kind == "2d" and size > 100_000:
            methods = [m for m in methods if m != "superlu_rcm" and m != "lu"]
        if have_amg and size <= 60_000:
            methods.append("amg_cg")
        if size <= 12_000:
            methods.append("ilu_gmres")
        rows = in_child(what="solvers", kind=kind, nodes=list(nodes), methods=methods)
        best = min((r for r in rows if np.isfinite(r["wall"])), key=lambda r: r["wall"])
        n = rows[0]["unknowns"]
        cells = "  ".join(f"{r['method']} {r['wall']:.4f}/{r['cpu']:.4f}"
                          + (f" ({r['info']})" if r["info"] else "")
                          + ("" if not np.isfinite(r["residual"]) else f" [{r['residual']:.0e}]")
                          for r in rows)
        print(f"  {kind} {'×'.join(map(str, nodes)):>10s} n={n:7d}: {cells}")
        print(f"  {'':>13s} fastest (wall): {best['method']};  auto picks: "
              f"{linsolve.choose(n, 2 if kind == '2d' else 3)}")

    # 2. 2D scaling
    sizes2 = SIZES_2D[:3] if quick else SIZES_2D
    rows2 = [in_child(what="run", kind="2d", nodes=list(s)) for s in sizes2]
    print_runs("2. 2D scaling: Fig. 2(b) bilayer, quad9, t = 0 … 0.5 s (shortened window)",
               rows2)
    print_exponents("2D", rows2)
    p2 = fit_exponent([r["unknowns"] for r in rows2], [r["cpu"] for r in rows2])
    full = in_child(what="run", kind="2d", nodes=[31, 9], full=True)
    print(f"  (the whole 0–20 s run at 31 × 9: {full['wall']:.2f} s wall, {full['steps']} steps, "
          f"{full['newton']} Newton iterations)")

    # 3. 3D scaling
    sizes3 = SIZES_3D[:2] if quick else SIZES_3D
    rows3 = [in_child(what="run", kind="3d", nodes=list(s), element=el)
             for el in ("hex27", "hex8") for s in sizes3]
    print_runs("3. 3D scaling: gripper finger 25 × 10 × 5 mm, t = 0 … 30 s from a 10 s "
               "first step (shortened window)", rows3)
    for el in ("hex27", "hex8"):
        print_exponents(f"3D {el}", [r for r in rows3 if r["element"] == el])

    # 4. the goal run, and full Newton as the baseline of the same run
    goal = None
    if not quick:
        goal = in_child(what="run", kind="3d", nodes=list(GOAL_3D), full=True)
        base = in_child(what="run", kind="3d", nodes=list(GOAL_3D), full=True, newton="full")
        print_runs("4. The 3D goal run: the whole gripper forward run (0–90 s), hex27; "
                   "modified Newton (default), then full Newton", [goal, base])
        shift = np.abs(np.array(goal["final"]) - np.array(base["final"])).max()
        print(f"  full / modified Newton: wall {base['wall'] / goal['wall']:.2f}×, CPU "
              f"{base['cpu'] / goal['cpu']:.2f}×, factorisations {base['factorizations']} → "
              f"{goal['factorizations']}; final shapes differ by {shift:.1e} mm")

    # 5. goals
    print("\n5. Goals (issue 7)")
    print(f"  2D cost ∝ unknowns^{p2:.2f} (CPU, all sizes)  goal ≤ ~1.3: "
          f"{'met' if p2 <= 1.35 else 'NOT met'}")
    if goal:
        ok_t, ok_m = goal["wall"] < 120.0, goal["rss_mb"] < 4096.0
        print(f"  3D {goal['unknowns']} unknowns: {goal['wall']:.0f} s wall ({goal['cpu']:.0f} "
              f"CPU s), peak {goal['rss_mb']:.0f} MB  goal < 120 s: "
              f"{'met' if ok_t else 'NOT met'}; < 4 GB: {'met' if ok_m else 'NOT met'}"
              + ("" if have_pardiso else "  (without MKL: install fourdp[pardiso])"))
    print("  faster than scikit-fem: bench/peer_skfem.py prints the ratio")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2:])
    else:
        main(quick="--quick" in sys.argv)
