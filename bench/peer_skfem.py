"""A peer: the Fig. 2(b) forward problem written with scikit-fem, timed beside fourdp.

The problem (studies/fig2b_forward.toml): a free 73.81 mm strip, TPU 1 mm (E = 12 MPa,
ν = 0.3) under hydrogel 3 mm (E = 0.3 MPa, ν = 0.45), the gel's free swelling
u(t) = u∞(1 − e^(−t/2 s)) with u∞ from studies/calibrated.toml, plane strain, total
Lagrangian St. Venant–Kirchhoff with the Green eigenstrain ε⁴ᴰ = u + u²/2 on xx and yy.
fourdp runs it as it always does (viscous transient, implicit BDF2, 0–20 s). The
scikit-fem version solves the quasi-static equilibrium at the final stimulus u(20 s):
Kelvin–Voigt viscosity only delays the approach to that equilibrium (at 20 s = 10 τ the
remaining viscous stress is ~e⁻¹⁰ of the elastic one), so a load-stepped static solve
is a fair peer. It is written here from scikit-fem's documented API (Basis, BilinearForm,
LinearForm, condense, solve; ElementQuad2 = 9-node biquadratic Lagrange, the same element
and 3 × 3 Gauss rule as fourdp's quad9 on the same 31 × 9 node grid), Newton on the
consistent tangent, the stimulus applied in 20 equal increments of u (the fewest tried
that follow the path: with 5 Newton diverges on the way to the ring, with 10 it converges
to another equilibrium, 2.4 mm away — St. Venant–Kirchhoff is not polyconvex and large
increments can jump branches), the same isostatic support (two nodes, three dofs) as
fourdp's free-body support.

Printed: both wall times (each the median of several runs in this process, after a
warm-up, so numba compilation and imports are not counted), their ratio, and the two
final shapes compared — chord length l_d, the tip positions, and the largest nodal
distance after the best rigid fit.

Run: ``make bench`` or ``.venv/bin/python bench/peer_skfem.py`` (needs
``pip install 'fourdp[bench]'``: scikit-fem).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "fig2b_forward.toml"


def fourdp_run(spec):
    return spec.model.simulate(spec.times, spec.options)


def skfem_solve(spec, u_final: float, n_increments: int = 20, tol: float = 1e-9,
                max_newton: int = 25):
    """Load-stepped static SVK solve with scikit-fem; returns (positions at fourdp's nodes,
    Newton iterations)."""
    import scipy.sparse.linalg as spla
    from skfem import (Basis, BilinearForm, ElementQuad2, ElementVector, LinearForm,
                       MeshQuad, asm, condense)
    from skfem.helpers import ddot, eye, grad, mul, trace, transpose

    model = spec.model
    mesh4 = model.mesh
    X = mesh4.X
    xs, ys = np.unique(X[:, 0]), np.unique(X[:, 1])
    # element corners are every other grid line (quadratic elements span two intervals)
    mesh = MeshQuad.init_tensor(xs[::2], ys[::2])
    basis = Basis(mesh, ElementVector(ElementQuad2()), intorder=5)      # 3 × 3 Gauss
    gel_bottom = 1.0                                                     # mm: TPU below
    mats = {m.name: m for m in model.materials}

    def lame(E, nu):
        return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))

    lt, mt = lame(mats["tpu"].E, mats["tpu"].nu)
    lg, mg = lame(mats["gel"].E, mats["gel"].nu)

    def material(w):
        gel = w.x[1] > gel_bottom
        return np.where(gel, lg, lt), np.where(gel, mg, mt), gel

    state = {"e4": 0.0}                               # the stimulus of the current increment

    def kinematics(w):
        e4 = state["e4"]
        one = np.ones(w.x.shape[1:])
        F = eye(one, 2) + grad(w["prev"])
        E = 0.5 * (mul(transpose(F), F) - eye(one, 2))
        lam, mu, gel = material(w)
        eve = E - eye(np.where(gel, e4, 0.0), 2)      # ε⁴ᴰ on xx and yy of the gel
        S = lam * eye(trace(eve), 2) + 2.0 * mu * eve
        return F, S, lam, mu

    @LinearForm
    def residual(v, w):
        F, S, _, _ = kinematics(w)
        return ddot(mul(F, S), grad(v))

    @BilinearForm
    def tangent(du, v, w):
        F, S, lam, mu = kinematics(w)
        dE = 0.5 * (mul(transpose(grad(du)), F) + mul(transpose(F), grad(du)))
        vE = 0.5 * (mul(transpose(grad(v)), F) + mul(transpose(F), grad(v)))
        dS = lam * eye(trace(dE), 2) + 2.0 * mu * dE
        return ddot(dS, vE) + ddot(mul(grad(du), S), grad(v))

    # fourdp's node k ↔ scikit-fem dofs (x, y) at the same place
    ix, iy = basis.split_indices()
    locs = basis.doflocs[:, ix].T

    def lookup(P):
        key = np.round(P / 1e-9).astype(np.int64)
        table = {tuple(k): i for i, k in enumerate(np.round(locs / 1e-9).astype(np.int64))}
        return np.array([table[tuple(k)] for k in key])

    node_of = lookup(X)
    dof_x, dof_y = ix[node_of], iy[node_of]
    # the same isostatic support as fourdp's free-body support
    held = []
    for g in model.rigid_body_supports().groups:
        for d in g.dofs.ravel():
            node, axis = divmod(int(d), 2)
            held.append((dof_x if axis == 0 else dof_y)[node])
    held = np.array(held)
    u = basis.zeros()
    its = 0
    for k in range(1, n_increments + 1):
        us = u_final * k / n_increments
        state["e4"] = us + 0.5 * us * us
        for _ in range(max_newton):
            prev = basis.interpolate(u)
            K = asm(tangent, basis, prev=prev)
            r = asm(residual, basis, prev=prev)
            Kc, rc, _, I = condense(K, -r, D=held)
            du = np.zeros_like(u)
            du[I] = spla.spsolve(Kc, rc)
            u += du
            its += 1
            if np.abs(du).max() < tol * 73.81:
                break
        else:
            raise RuntimeError(f"scikit-fem Newton did not converge at u = {us:.4f}")
    pos = X + np.column_stack([u[dof_x], u[dof_y]])
    return pos, its


def median_run(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main(repeats: int = 5) -> None:
    try:
        import skfem
    except ImportError:
        print("scikit-fem is not installed: pip install 'fourdp[bench]'")
        sys.exit(1)
    sys.path.insert(0, str(ROOT / "tests"))
    from fourdp.modelfile import load_model
    from fourdp.plugins import plugin_manager
    from verification._helpers import rigid_fit

    spec = load_model(STUDY)
    gel = next(m for m in spec.model.materials if m.name == "gel")
    t_end = float(spec.times[-1])
    u_final = float(gel.stimulus_strain(t_end)[0])

    fourdp_run(spec)                                  # warm-up (numba, caches)
    skfem_solve(spec, u_final)
    t4, res4 = median_run(lambda: fourdp_run(spec), repeats)
    ts, (pos_s, its_s) = median_run(lambda: skfem_solve(spec, u_final), max(3, repeats // 2))

    chord = plugin_manager().metrics.get("chord_length")()
    pos4 = res4.final
    l4 = chord.final(res4.positions, spec.model)
    ls = chord.final(pos_s[None], spec.model)
    mesh = spec.model.mesh
    tips = {name: mesh.node_set(name)[0] for name in ("right_bottom", "right_top")}
    _, _, dist = rigid_fit(pos_s, pos4)
    print(f"Fig. 2(b) forward, 31 × 9 nodes quad9 / ElementQuad2, u(20 s) = {u_final:.6f}")
    print(f"  fourdp      {t4 * 1e3:8.1f} ms  (median of {repeats}; implicit BDF2 0–20 s, "
          f"{res4.stats['steps']} steps, {res4.stats['newton_iterations']} Newton iterations, "
          f"solver {res4.stats['linear_solver']})")
    print(f"  scikit-fem  {ts * 1e3:8.1f} ms  (median of {max(3, repeats // 2)}; static, "
          f"20 load increments, {its_s} Newton iterations; skfem {skfem.__version__})")
    print(f"  speed ratio scikit-fem / fourdp = {ts / t4:.1f}×  "
          f"(per Newton iteration: {ts / its_s * 1e3:.2f} vs "
          f"{t4 / res4.stats['newton_iterations'] * 1e3:.2f} ms)")
    print(f"  chord length l_d: fourdp {l4:.4f} mm, scikit-fem {ls:.4f} mm "
          f"(difference {l4 - ls:+.4f} mm)")
    for name, k in tips.items():
        print(f"  tip {name:12s}: fourdp ({pos4[k, 0]:8.4f}, {pos4[k, 1]:8.4f}), "
              f"scikit-fem ({pos_s[k, 0]:8.4f}, {pos_s[k, 1]:8.4f}) mm, "
              f"apart {np.linalg.norm(pos4[k] - pos_s[k]):.2e} mm")
    print(f"  largest nodal distance after a rigid fit: {dist:.2e} mm "
          f"({dist / 73.81:.1e} of the length)")


if __name__ == "__main__":
    main()
