"""The report of a contour diagnosis: Markdown, JSON and figures.

``report.md`` says what was found and what one photo cannot decide; the figures show the
photo's contour over the simulated strip, the curvature along the strip and the distance
along the contour. matplotlib is loaded only when a report is written.
"""

from __future__ import annotations

import json
from pathlib import Path

from ...viz.figures import pyplot, save_figure
from ..ranking import EVIDENCE
from ..residuals import rms
from .diagnosis import ContourDiagnosis
from .stations import STATIONS


def write_contour_report(d: ContourDiagnosis, out_dir: str | Path) -> Path:
    """``report.md``, ``diagnosis.json``, ``overlay.png`` (photo contour over the
    simulated strip), ``curvature.png`` and ``distance.png`` in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = [_plot_overlay(d, out / "overlay.png"), _plot_curvature(d, out / "curvature.png"),
            _plot_distance(d, out / "distance.png")]
    (out / "diagnosis.json").write_text(json.dumps(d.to_json(), indent=1), encoding="utf-8")
    md = out / "report.md"
    md.write_text(contour_markdown(d, [p.name for p in figs]), encoding="utf-8")
    return md


def contour_markdown(d: ContourDiagnosis, figures=()) -> str:
    from ..report import _f, _groups, _p, _params, _table
    c = d.contour
    lines = [f"# Contour diagnosis: {d.name}", "",
             f"Contour `{Path(c.source).name}` ({len(c.points)} points, traced length "
             f"{c.length:.3g}); {STATIONS} stations along its arc length; tracing accuracy "
             f"σ = {d.sigma:.3g} (assumed); strip {d.thickness:.3g} thick.", "",
             "## Verdict", "", d.verdict, "",
             _table(["quantity", "value"], [
                 ["RMS distance, nominal model", f"{d.rms_before:.4g}"],
                 ["RMS distance, best explanation", f"{d.rms_after:.4g}"],
                 ["lack of fit of the nominal model", f"F = {_f(d.noise.F)}, p = {_p(d.noise.p)}"],
                 ["contact left out", "**yes**" if d.contact.missing else "no"],
                 ["simulations, wall time", f"{d.simulations}, {d.wall_time:.1f} s"]]), "",
             "## Where along the strip", "",
             "Signed distance from the photo's contour to the simulated traced line after "
             "rigid registration, by arc length along the contour.", "",
             _groups(d.regions, None, "part of the strip"), "",
             "## Curvature along the strip", "", d.curvature.text(), "",
             _table(["signature along the strip", "share of Δκ² explained", "amplitude",
                     "× its tracing error", "causes"],
                    [[sg.name, f"{100 * sg.explained:.0f}%", f"{sg.amplitude:+.3g}",
                      f"{sg.z:.1f}", sg.causes + (f" ({sg.detail})" if sg.detail else "")]
                     for sg in d.curvature.signatures]), "",
             "The curvature difference is the photo's κ(s) minus the "
             + ("fitted" if d.best is not None else "nominal") + " model's, in the model's "
             "frame; each signature is fitted alone; its tracing error assumes the trace's "
             "error σ is independent over bands two strip thicknesses long.", ""]
    if d.ranking:
        rows = [["—", "nominal", "—", _f(d.nominal.bic, 5), "0", _f(d.nominal.rms), "—", "—"]]
        for i, r in enumerate(d.ranking, 1):
            h = r.fit.heldout or {}
            rows.append([i, r.name, _params(r.row()), _f(r.fit.bic, 5), _f(r.delta_bic, 4),
                         _f(r.fit.rms), f"{h['rms_mm']:.3g} / {h['rms_nominal_mm']:.3g}"
                         if h.get("n") else "—",
                         "**explains**" if r.explains else "accepted" if r.accepted else
                         "evidence" if r.evidence else "no"])
        lines += ["## Candidate physics fitted to the shape (FE in the loop)", "",
                  f"ΔBIC against the nominal model (> {EVIDENCE:g}: evidence); held-out: RMS at "
                  "every other station after a refit on the rest, candidate / nominal.", "",
                  _table(["#", "candidate", "parameters", "BIC", "ΔBIC", "RMS", "held-out",
                          "status"], rows), ""]
    if d.skipped:
        lines += ["Not fitted:", ""] + [f"- {k}: {v}" for k, v in d.skipped.items()] + [""]
    lines += ["## What one photo per state cannot decide", ""] + \
        [f"- {t}" for t in d.limits] + [""]
    lines += ["## Figures", ""] + [f"![{n}]({n})" for n in figures] + [""]
    return "\n".join(lines)


def _plot_overlay(d: ContourDiagnosis, path: Path) -> Path:
    """The simulated strip (mesh outline, traced line) with the registered photo contour
    coloured by its distance to the line."""
    plt = pyplot()
    from matplotlib.collections import PolyCollection
    from ..report import _polys
    sims = [("nominal model", d.nominal.simulated)]
    if d.best is not None:
        sims.append((f"with {d.best.name}", d.best.fit.simulated))
    fig, axes = plt.subplots(1, len(sims), figsize=(5.2 * len(sims), 4.8), squeeze=False)
    for ax, (title, sim) in zip(axes[0], sims):
        ax.add_collection(PolyCollection(_polys(sim.positions, sim.model.mesh.conn),
                                         facecolor="C0", alpha=0.2, edgecolor="C0",
                                         linewidth=0.3))
        ax.plot(sim.line[:, 0], sim.line[:, 1], "-", color="C0", lw=1.5,
                label="simulated traced line")
        ax.plot(sim.registered[:, 0], sim.registered[:, 1], "--", color="0.3", lw=1,
                label="photo contour (registered)")
        sc = ax.scatter(sim.stations[:, 0], sim.stations[:, 1], c=sim.distance / d.sigma,
                        cmap="coolwarm", vmin=-5, vmax=5, s=16, zorder=3)
        fig.colorbar(sc, ax=ax, label="distance / σ", shrink=0.8)
        ax.set_aspect("equal")
        ax.autoscale()
        ax.set_title(f"{d.name}: {title}\nRMS distance {rms(sim.distance):.3g}", fontsize=9)
        ax.legend(fontsize=7, loc="best")
    if d.contact.missing:
        axes[0, 0].text(0.02, 0.02, "contact left out of the model", transform=axes[0, 0].transAxes,
                        fontsize=8, color="C3")
    return save_figure(fig, path)


def _plot_curvature(d: ContourDiagnosis, path: Path) -> Path:
    plt = pyplot()
    k = d.curvature
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(k.u, k.measured, "o-", ms=3, color="0.2", label="photo")
    ax.plot(k.u, k.nominal, "-", color="C3", label="nominal model")
    if k.best is not None:
        ax.plot(k.u, k.best, "-", color="C0", label=f"with {d.best.name}")
    ax.axhline(k.mean_measured, color="0.6", ls=":", label="photo mean")
    ax.set_xlabel("s / L along the strip")
    ax.set_ylabel("curvature κ (1/unit)")
    ax.set_title(f"{d.name}: curvature along the strip", fontsize=9)
    ax.legend(fontsize=7)
    return save_figure(fig, path)


def _plot_distance(d: ContourDiagnosis, path: Path) -> Path:
    plt = pyplot()
    u = d.s / d.s[-1]
    fig, ax = plt.subplots(figsize=(7, 3.4))
    ax.plot(u, d.nominal.simulated.distance, "o-", ms=3, color="C3", label="nominal")
    if d.best is not None:
        ax.plot(u, d.best.fit.simulated.distance, "s-", ms=3, color="C0",
                label=f"with {d.best.name}")
    ax.axhspan(-d.sigma, d.sigma, color="0.9", label=f"± σ = {d.sigma:.3g}")
    ax.set_xlabel("s / L along the contour")
    ax.set_ylabel("signed distance to the simulated line")
    ax.legend(fontsize=7)
    return save_figure(fig, path)

