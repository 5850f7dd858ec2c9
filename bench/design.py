"""Inverse-design benchmark: the paper's Fig. 2(b) and 2(c) end to end, printed figures.

For each design: simulations used and wall time (median of several runs), for the
paper's optimiser (bounded_scalar = fminbnd), bracket_root and newton_scalar (exact
derivatives: each simulation carries the direct sensitivities, ~2.6× a plain one); then l* of Fig. 2(c)
over the length of the fixed part, which the paper does not give (the honest answer is
this table). Goals (issue 14): Fig. 2(b) ≤ 1 s, Fig. 2(c) ≤ 0.5 s (the paper: under 2 hours).

Run: ``make bench`` (or ``.venv/bin/python bench/design.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import median_time  # noqa: E402


def main() -> None:
    import fourdp
    from fourdp.design import paths
    from fourdp.design.designfile import load_design
    from fourdp.design.loop import run_design

    plugins = fourdp.plugin_manager()
    print(f"{'design':12s} {'optimizer':15s} {'l* (mm)':>10s} {'metric':>10s} "
          f"{'sims':>5s} {'wall (s)':>9s}  paper")
    paper = {"fig2_free": "73.81 mm", "fig2_fixed": "34.87 mm"}
    for name in ("fig2_free", "fig2_fixed"):
        for opt in ("bounded_scalar", "bracket_root", "newton_scalar"):
            spec = load_design(ROOT / "studies" / f"{name}.toml", plugins)
            spec.optimizer = plugins.optimizers.get(opt)()
            run_design(spec, plugins)                      # warm-up (numba cache, imports)
            med, _, out = median_time(lambda: run_design(spec, plugins), 3)
            print(f"{name:12s} {opt:15s} {out.x[0]:10.4f} {out.metric:10.4f} "
                  f"{out.simulations:5d} {med:9.2f}  {paper[name]}")

    print("\nFig. 2(c): l* for θ = 60° against the fixed part's share of the bottom edge")
    print(f"{'fixed':>6s} {'l* (mm)':>9s}  reference (independent plane-strain check)")
    refs = {0.3: "31.96", 0.4: "34.87 (= paper)"}
    for frac in (0.2, 0.3, 0.4, 0.5):
        spec = load_design(ROOT / "studies" / "fig2_fixed.toml", plugins)
        spec.model_data = paths.with_values(
            spec.model_data, {"constraints[0].nodes.fraction[1][0]": frac})
        out = run_design(spec, plugins)
        print(f"{frac:6.0%} {out.x[0]:9.3f}  {refs.get(frac, '')}")


if __name__ == "__main__":
    main()
