"""The diagnosis as a Markdown report with PNG figures (matplotlib, off-screen).

``report.md`` holds the verdict in plain words, the location tables (region, time
window, direction — before and after, against the noise), the discretisation check and
the candidate ranking (parameters ± 1σ from the least-squares Jacobian, χ², AIC, BIC,
Δ against the nominal model and the best, held-out RMS). Figures:

* ``residual_map.png`` — the deformed part (nominal model) at the frame of the largest
  residual, recorded and simulated markers, residual arrows (scaled), before and after;
* ``residual_time.png`` — RMS residual per frame, nominal and best explanation, with the
  noise level;
* ``residual_markers.png`` — residual magnitude per marker and frame (in units of the
  noise), before and after;
* ``overlay.png`` — recorded and simulated marker positions at a few frames.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.collections import PolyCollection

from ..viz.figures import pyplot, save_figure
from .residuals import residual_field, rms

plt = pyplot()

# corner (and mid-side) nodes of each family's element, in drawing order
_OUTLINE = {4: [0, 1, 3, 2], 9: [0, 1, 2, 5, 8, 7, 6, 3], 3: [0, 1, 2]}


def write_report(diagnosis, out_dir: str | Path, figures: bool = True) -> Path:
    """Write ``report.md``, ``diagnosis.json`` and (with ``figures``) the PNGs into
    ``out_dir``; returns the Markdown file's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pngs = []
    if figures:
        pngs = [plot_residual_map(diagnosis, out / "residual_map.png"),
                plot_residual_time(diagnosis, out / "residual_time.png"),
                plot_residual_markers(diagnosis, out / "residual_markers.png"),
                plot_overlay(diagnosis, out / "overlay.png")]
    (out / "diagnosis.json").write_text(json.dumps(diagnosis.to_json(), indent=1,
                                                   default=_json_default), encoding="utf-8")
    md = out / "report.md"
    md.write_text(markdown(diagnosis, [p.name for p in pngs]), encoding="utf-8")
    return md


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


# --- Markdown ------------------------------------------------------------------------------

def _f(v, digits=3) -> str:
    if v is None:
        return "—"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, str):
        return v
    if not np.isfinite(v):
        return "∞" if v > 0 else "—"
    return f"{v:.{digits}g}"


def _p(p) -> str:
    return "< 1e-300" if p == 0 else f"{p:.2g}"


def _table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _groups(before, after, names) -> str:
    rows = []
    for g in before:
        a = next((x for x in after if x.name == g.name), None) if after else None
        row = [g.name, g.n, _f(g.rms), f"{_f(g.ratio, 2)}×", _p(g.p),
               "**yes**" if g.significant else "no"]
        if after is not None:
            row += [_f(a.rms) if a else "—", f"{_f(a.ratio, 2)}×" if a else "—",
                    ("**yes**" if a.significant else "no") if a else "—"]
        rows.append(row + [g.detail])
    header = [names, "obs", "RMS (mm)", "× noise", "p", "significant"]
    if after is not None:
        header += ["RMS after", "× noise after", "significant after"]
    return _table(header + ["detail"], rows)


def _params(row: dict) -> str:
    parts = []
    for k, p in row["parameters"].items():
        unit = "" if p["unit"] in ("", "1") else f" {p['unit']}"
        err = p["error"]
        parts.append(f"{k} = {p['value']:.4g}" + (f" ± {err:.2g}" if err is not None and
                                                   np.isfinite(err) else " (unconstrained)")
                     + unit)
    return "; ".join(parts) or "—"


def markdown(d, figures: list[str] = ()) -> str:
    """The report as Markdown text."""
    rec, noise, j = d.recording, d.noise, d.to_json()
    lines = [f"# Diagnosis: {d.model_name} against {Path(rec.source).name}", ""]
    lines += ["## Verdict", "", d.verdict.text, ""]
    if not d.verdict.distinguishable and d.verdict.rivals:
        lines += [f"**The data cannot tell apart**: {d.best.name if d.best else '—'} and "
                  + ", ".join(d.verdict.rivals) + ".", ""]
    lines += [_table(["quantity", "value"], [
        ["RMS residual before (nominal model)", f"{d.rms_before:.4g} mm"],
        ["RMS residual after (best explanation)", f"{d.rms_after:.4g} mm"],
        ["noise σ (per coordinate)", f"{noise.sigma:.4g} mm — {noise.method}"],
        ["lack of fit of the nominal model", f"F = {_f(noise.F)}, p = {_p(noise.p)}"],
        ["recording", f"{rec.n_frames} frames × {rec.n_markers} markers × {rec.n_trials} "
                      f"trial(s), {d.nominal.n} coordinates"],
        ["simulations, wall time", f"{d.simulations}, {d.wall_time:.1f} s"],
    ]), ""]

    loc, after = d.location, d.after
    lines += ["## Where and when the mismatch lies", "", loc.summary + ".", "",
              f"The model reaches its steady state (every marker within 1% of its motion "
              f"from its final place) at t = {loc.steady_time:.3g} s.", ""]
    lines += ["### Along the part", "", _groups(loc.regions, after.regions if after else None,
                                                 "region"), ""]
    lines += ["### In time", "", _groups(loc.windows, after.windows if after else None,
                                          "time window"), ""]
    lines += ["### Direction", "", _groups(loc.directions, after.directions if after else None,
                                            "direction"), ""]
    lines += ["### Per marker", "", _groups(loc.markers, after.markers if after else None,
                                             "marker"), ""]

    if d.discretisation is not None:
        c = d.discretisation
        lines += ["## Discretisation check", "", c.text[0].upper() + c.text[1:] + ".", "",
                  _table(["mesh (nodes)", "RMS residual (mm)", "χ²", "lack-of-fit p",
                          "change from previous (mm)"],
                         [[f"{lv.nodes[0]} × {lv.nodes[1]}", _f(lv.rms), _f(lv.chi2, 5),
                           _p(lv.p_lack_of_fit), _f(lv.change_rms)] for lv in c.levels]), ""]
        if c.extrapolated_rms is not None:
            lines += [f"Richardson-extrapolated (order {_f(c.order) if c.order else '2, assumed'}"
                      f"): RMS residual {c.extrapolated_rms:.3g} mm (lack-of-fit p = "
                      f"{_p(c.extrapolated_p)}); the nominal mesh's own error at the markers "
                      f"≈ {c.own_error:.3g} mm.", ""]

    if d.mesh is not None and d.best is not None:
        f, m = d.best.fit, d.mesh
        nodes = d.ctx.data["mesh"]["nodes"]
        if m.get("method") == "own mesh correction":
            levels = " → ".join(f"{a} × {b}" for a, b, *_ in m["levels"])
            how = (f"{d.best.name} at its fitted values simulated on {levels} nodes (its own "
                   f"error on the nominal mesh ≈ {m['own_error_mm']:.3g} mm), then refitted on "
                   f"the nominal mesh corrected by that error (warm start)")
            column = "own correction"
        else:
            how = f"{d.best.name} refitted on {m['nodes'][0]} × {m['nodes'][1]} nodes (warm start)"
            column = f"{m['nodes'][0]} × {m['nodes'][1]}"
        lines += ["## Is the fitted explanation converged in the mesh?", "",
                  f"{how}: {'converged' if m['converged'] else '**not converged**'} (every "
                  f"value within max(2σ, 2%) of the first fit).", "",
                  _table(["parameter", f"{nodes[0]} × {nodes[1]}", column],
                         [[k, f"{v:.4g} ± {_f(f.errors.get(k), 2)}",
                           f"{m['values'][k]:.4g} ± {_f(m['errors'].get(k), 2)}"]
                          for k, v in f.values.items()]
                         + [["RMS residual (mm)", _f(f.rms), _f(m["rms_mm"])]]), ""]
    if d.ranking:
        best_bic = min(r.fit.bic for r in d.ranking)
        rows = [["—", "nominal (nothing added)", "—", _f(d.nominal.chi2, 5), _f(d.nominal.aic, 5),
                 _f(d.nominal.bic, 5), "0", _f(d.nominal.bic - best_bic, 4), _f(d.nominal.rms),
                 "—", "—", "—"]]
        for i, r in enumerate(d.ranking, 1):
            row = r.row()
            h = r.fit.heldout or {}
            ho = (f"{h['rms_mm']:.3g} / {h['rms_nominal_mm']:.3g}" if h.get("n") else "—")
            status = ("**explains**" if r.explains else "accepted" if r.accepted else
                      "evidence" if r.evidence else "no")
            if d.best is not None and r is d.best:
                status += " ← best"
            rows.append([i, r.name, _params(row), _f(r.fit.chi2, 5), _f(r.fit.aic, 5),
                         _f(r.fit.bic, 5), _f(r.delta_bic, 4), _f(r.fit.bic - best_bic, 4),
                         _f(r.fit.rms), ho, status, r.fit.simulations])
        lines += ["## Candidate physics, ranked by BIC", "",
                  "AIC = χ² + 2k, BIC = χ² + k ln n with χ² = Σ(r/σ)²; ΔBIC is the nominal "
                  "model's BIC minus the candidate's (> 10: evidence); held-out: RMS of the "
                  "observations not used in a refit on half the markers and frames, candidate "
                  "/ nominal (mm). Parameters ± 1σ from the least-squares Jacobian.", "",
                  _table(["#", "candidate", "parameters", "χ²", "AIC", "BIC",
                          "ΔBIC vs nominal", "BIC − best", "RMS (mm)", "held-out (mm)",
                          "status", "sims"], rows), ""]
        notes = [f"- {r.name}: {r.fit.note}" for r in d.ranking if r.fit.note]
        notes += [f"- {r.name}: {', '.join(r.fit.at_bound)} ended on the bound of the "
                  f"range (fits of two or more parameters are restarted once from the "
                  f"interior): the data push it there, or the range is too narrow"
                  for r in d.ranking if r.fit.at_bound]
        if notes:
            lines += ["Notes:", ""] + notes + [""]
    if d.skipped:
        lines += ["Not applicable to this model:", ""] + \
            [f"- {k}: {v}" for k, v in d.skipped.items()] + [""]
    if d.verdict.suggestion:
        lines += ["## What would tell the explanations apart", "", d.verdict.suggestion, ""]
    if d.verdict.limits:
        lines += ["## What these data can and cannot decide", ""] + \
            [f"- {text}" for text in d.verdict.limits] + [""]
    if figures:
        lines += ["## Figures", ""] + [f"![{name}]({name})" for name in figures] + [""]
    lines += ["---", f"`--json` summary: verdict = {j['verdict']!r}, distinguishable = "
              f"{j['distinguishable']}, rms_before = {j['rms_before']:.4g} mm, rms_after = "
              f"{j['rms_after']:.4g} mm, noise = {j['noise']:.4g} mm.", ""]
    return "\n".join(lines)


# --- figures -------------------------------------------------------------------------------

def _polys(X: np.ndarray, conn: np.ndarray) -> np.ndarray:
    return X[conn[:, _OUTLINE[conn.shape[1]]], :2]


def _after(d):
    return d.explanation.simulated if d.explanation is not None else None


def plot_residual_map(d, path: Path) -> Path:
    """The deformed part with recorded and simulated markers and residual arrows."""
    rec = d.recording
    sims = [("nominal model", d.nominal.simulated)]
    if _after(d) is not None:
        sims.append((f"with {d.best.name}", _after(d)))
    r0 = residual_field(rec, d.nominal.simulated.markers)
    mag = np.sqrt(np.nanmean(np.nansum(r0 ** 2, axis=-1), axis=(0, 2)))
    k = int(np.nanargmax(mag)) if np.any(np.isfinite(mag)) else rec.n_frames - 1
    fig, axes = plt.subplots(len(sims), 1, figsize=(8, 3.2 * len(sims)), squeeze=False)
    sigma = d.noise.sigma
    span = float(np.ptp(d.nominal.simulated.nodal[k], axis=0).max())
    scale = 0.15 * span / max(float(np.nanmax(np.linalg.norm(r0[:, k], axis=-1))), sigma)
    mean = rec.mean_positions()
    for ax, (title, sim) in zip(axes[:, 0], sims):
        model = sim.model
        ax.add_collection(PolyCollection(_polys(sim.nodal[k], model.mesh.conn), facecolor="C0",
                                         alpha=0.25, edgecolor="C0", linewidth=0.4))
        r = mean[k] - sim.markers[k]
        e = np.linalg.norm(r, axis=-1) / sigma
        ax.plot(sim.markers[k, :, 0], sim.markers[k, :, 1], "k+", ms=6, label="simulated")
        sc = ax.scatter(mean[k, :, 0], mean[k, :, 1], c=e, cmap="viridis", s=28,
                        vmin=0, vmax=max(3.0, float(np.nanmax(e)) if np.any(np.isfinite(e)) else 3),
                        zorder=3, label="recorded")
        ax.quiver(sim.markers[k, :, 0], sim.markers[k, :, 1], r[:, 0] * scale, r[:, 1] * scale,
                  angles="xy", scale_units="xy", scale=1, color="C3", width=0.004,
                  label=f"residual × {scale:.3g}")
        fig.colorbar(sc, ax=ax, label="|residual| / σ")
        ax.set_aspect("equal")
        ax.autoscale()
        ax.set_title(f"{title}: t = {rec.times[k]:g} s, RMS {rms(r):.3g} mm (σ = {sigma:.3g} mm)")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.legend(loc="best", fontsize=7)
    return save_figure(fig, path)


def _rms_per_frame(rec, markers) -> np.ndarray:
    r = residual_field(rec, markers)
    return np.array([rms(r[:, k]) for k in range(rec.n_frames)])


def plot_residual_time(d, path: Path) -> Path:
    """RMS residual per frame before and after, with the noise level."""
    rec = d.recording
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(rec.times, _rms_per_frame(rec, d.nominal.simulated.markers), "o-", color="C3",
            label=f"nominal (RMS {d.rms_before:.3g} mm)")
    if _after(d) is not None:
        ax.plot(rec.times, _rms_per_frame(rec, _after(d).markers), "s-", color="C0",
                label=f"with {d.best.name} (RMS {d.rms_after:.3g} mm)")
    ax.axhline(d.noise.sigma, color="0.4", ls="--", label=f"noise σ = {d.noise.sigma:.3g} mm")
    ax.axvspan(min(rec.times[0], 0.0), d.location.steady_time, color="0.9", zorder=0,
               label="transient (model)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("RMS residual (mm)")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title("residual against time")
    return save_figure(fig, path)


def plot_residual_markers(d, path: Path) -> Path:
    """|residual| / σ per marker (ordered from the constraint) and frame."""
    rec = d.recording
    order = np.argsort(d.location.distance, kind="stable")
    panels = [("nominal", d.nominal.simulated)]
    if _after(d) is not None:
        panels.append((f"with {d.best.name}", _after(d)))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 3.8), squeeze=False)
    vmax = None
    for ax, (title, sim) in zip(axes[0], panels):
        r = residual_field(rec, sim.markers)
        e = np.sqrt(np.nanmean(np.nansum(r ** 2, axis=-1), axis=0)) / d.noise.sigma  # (nt, nm)
        vmax = vmax or max(3.0, float(np.nanmax(e)))
        im = ax.imshow(e[:, order].T, aspect="auto", origin="lower", cmap="magma_r", vmin=0,
                       vmax=vmax, extent=(-0.5, rec.n_frames - 0.5, -0.5, rec.n_markers - 0.5))
        ax.set_xticks(range(rec.n_frames), [f"{t:g}" for t in rec.times], rotation=90,
                      fontsize=7)
        ax.set_yticks(range(rec.n_markers), [rec.markers[i] for i in order], fontsize=7)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"marker (by distance from {d.location.anchor})")
        ax.set_title(title)
        fig.colorbar(im, ax=ax, label="|residual| / σ")
    return save_figure(fig, path)


def plot_overlay(d, path: Path) -> Path:
    """Recorded and simulated markers at up to four frames."""
    rec = d.recording
    frames = np.unique(np.linspace(0, rec.n_frames - 1, min(4, rec.n_frames)).astype(int))
    mean = rec.mean_positions()
    fig, ax = plt.subplots(figsize=(8, 4))
    for i, k in enumerate(frames):
        c = f"C{i}"
        ax.plot(mean[k, :, 0], mean[k, :, 1], "o", color=c, ms=5, mfc="none",
                label=f"recorded, t = {rec.times[k]:g} s")
        ax.plot(d.nominal.simulated.markers[k, :, 0], d.nominal.simulated.markers[k, :, 1], "x",
                color=c, ms=5, label="nominal" if i == 0 else None)
        if _after(d) is not None:
            m = _after(d).markers
            ax.plot(m[k, :, 0], m[k, :, 1], "+", color=c, ms=7,
                    label=f"with {d.best.name}" if i == 0 else None)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.legend(fontsize=7, loc="best")
    ax.set_title("recorded (o), nominal (x) and fitted (+) markers")
    return save_figure(fig, path)
