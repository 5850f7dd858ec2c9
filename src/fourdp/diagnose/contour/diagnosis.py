"""The diagnosis of one traced contour against a model: the marker workflow, piece by piece.

The stations (:mod:`.stations`) form a one-frame pseudo-recording, so the candidate fits
(FE in the loop), BIC ranking, held-out check (every other station) and lack-of-fit test
(a smooth field in s) are the marker diagnosis's code; on top come the contact check
(:mod:`.contact`), the curvature along the strip (:mod:`.curvature`) and what one photo
per state cannot decide, in plain words.

The noise level is the tracing accuracy σ (mm or image units): a Kappa curve is a smooth
spline fit, so its points' scatter is not the tracing error; σ must be given (it is an
assumption and the report says so).
"""

from __future__ import annotations

import copy
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...contours.io import Contour
from ...errors import UserError
from ...modelfile import build_model
from ...plugins import plugin_manager
from ..candidates import ModelContext
from ..fitting import Fit, fit, nominal_fit
from ..ranking import DISTINGUISH, BeforeAfter, Ranked, heldout_check, heldout_split, judge, \
    nested, rank
from ..recording import Recording
from ..residuals import Group, NoiseEstimate, Observations, _group, estimate_noise, \
    residual_field
from .contact import Contact, contact_check
from .curvature import CurvatureAnalysis, curvature_analysis
from .stations import STATIONS, ContourSimulator, contour_stations, match_length

#: candidates acting on the time course only: nothing to fit on an equilibrium photo
TIME_COURSE = ("onset_delay", "viscous_retardation", "second_time_constant")


@dataclass
class ContourDiagnosis(BeforeAfter):
    name: str
    contour: Contour
    recording: Recording
    s: np.ndarray
    sigma: float
    noise: NoiseEstimate
    nominal: Fit
    regions: list[Group]
    contact: Contact
    curvature: CurvatureAnalysis
    ranking: list[Ranked]
    skipped: dict[str, str]
    best: Ranked | None
    verdict: str
    limits: list[str]
    simulations: int
    wall_time: float
    thickness: float
    data: dict

    def to_json(self) -> dict:
        from ..diagnosis import _plain
        c, k = self.contact, self.curvature
        best = self.best.fit if self.best is not None else None
        return _plain({
            "state": self.name, "contour": self.contour.source, "verdict": self.verdict,
            "explanation": best.name if best else None,
            "parameters": ({n: {"value": v, "error": best.errors.get(n), "unit": best.units.get(n)}
                            for n, v in best.values.items()} if best else {}),
            "rms_before": self.rms_before, "rms_after": self.rms_after, "noise": self.sigma,
            "noise_method": self.noise.method, "lack_of_fit_p": self.noise.p,
            "contact": {"missing": c.missing, "measured_touch": c.measured_touch,
                        "measured_gap": c.measured_gap, "simulated_cross": c.simulated_cross,
                        "simulated_gap": c.simulated_gap, "crossings": c.crossings},
            "curvature": {"uniform": k.uniform, "spread_measured": k.spread_measured,
                          "spread_simulated": k.spread_simulated, "mean": k.mean_measured,
                          "peak_s_over_L": k.peak[0], "peak_difference": k.peak[1],
                          "thirds": k.thirds,
                          "signatures": [vars(sg) for sg in k.signatures]},
            "regions": [g.row() for g in self.regions],
            "ranking": [self.nominal.row()] + [r.row() for r in self.ranking],
            "skipped": self.skipped, "limits": self.limits,
            "simulations": self.simulations, "wall_time_s": self.wall_time})


def _regions(s: np.ndarray, r: np.ndarray, sigma: float) -> list[Group]:
    u = s / s[-1]
    out = []
    for name, lo, hi in (("first end (s/L 0–⅓)", 0, 1 / 3), ("middle (s/L ⅓–⅔)", 1 / 3, 2 / 3),
                         ("last end (s/L ⅔–1)", 2 / 3, 1.0001)):
        sel = (u >= lo) & (u < hi)
        k = int(np.argmax(np.abs(np.where(sel, r, 0))))
        out.append(_group(name, r[sel], sigma, f"largest {r[k]:+.3g} at s/L = {u[k]:.2f}"))
    return out


def diagnose_contour(data: dict, source, contour: Contour, plugins=None, *, sigma: float,
                     line="convex", candidates: list[str] | None = None,
                     exclude: dict[str, str] | None = None, budget: int = 16,
                     length_path: str | None = "geometry.length", name: str = "",
                     progress=None) -> ContourDiagnosis:
    """Diagnose model tables ``data`` (file ``source``) against a traced ``contour``
    with tracing accuracy ``sigma`` (see :mod:`fourdp.diagnose.contour`). ``exclude``
    names candidates left out with the reason (e.g. gravity normal to the photo plane)."""
    t_wall = _time.perf_counter()
    say = progress or (lambda m: None)
    plugins = plugins or plugin_manager()
    if not sigma or sigma <= 0:
        raise UserError("a contour needs the tracing accuracy σ > 0 (its points come from a "
                        "smoothed trace: their scatter is not the noise)", field="--noise")
    if length_path:
        say("matching the strip's length to the contour")
        data = match_length(data, contour, source, plugins, line, length_path)
    spec = build_model(data, source, plugins)
    thickness = float(np.ptp(spec.model.mesh.X[:, 1]))
    t_end = float(spec.times[-1])
    rec, s, stations = contour_stations(contour, STATIONS, t_end)
    sim = ContourSimulator(contour, stations, source, plugins, line,
                           length_path=length_path, tolerance=0.1 * sigma)
    say("simulating the nominal model")
    first = sim.run(copy.deepcopy(data))
    if first is None:
        raise UserError("the nominal model does not solve", file=str(source))
    from ..diagnosis import active_materials
    obs = Observations.of(rec)
    r0 = residual_field(rec, first.markers)
    est = estimate_noise(rec, r0, sigma)
    est.method = "given: the tracing accuracy (an assumption, not measured)"
    # what candidates may peek at (a floor's height, whether the part touches itself):
    # the stations where the nominal registration puts them, as markers placed along the
    # strip's reference length in proportion to their arc length
    L_model = float(np.ptp(spec.model.mesh.X[:, 0]))
    seen = Recording(rec.times, rec.markers, np.column_stack([s / s[-1] * L_model,
                                                              np.zeros_like(s)]),
                     first.stations[None, None], ["1"], rec.metadata, rec.source)
    ctx = ModelContext(data, source, spec, plugins, active_materials(spec, t_end), t_end,
                       t_end, seen)
    nominal = nominal_fit(sim, ctx, obs, sigma, first)
    regions = _regions(s, first.distance, sigma)
    contact = contact_check(contour.points, first, thickness)

    reg = plugins.candidates
    names = candidates or reg.names()
    skipped = dict(exclude or {})
    fits = []
    for n in names:
        if n in skipped:
            continue
        cand = reg.get(n)()
        if n in TIME_COURSE:
            skipped[n] = "acts on the time course only; one photo shows the equilibrium"
            continue
        why = cand.applies(ctx)
        if why:
            skipped[n] = why
            continue
        say(f"fitting {n}")
        try:
            f = fit(cand, ctx, sim, obs, sigma, budget=budget)
        except UserError as exc:
            skipped[n] = f"its model could not be built: {exc}"
            continue
        if f.simulated is None:
            skipped[n] = "the solver failed at every value tried"
            continue
        fits.append(f)
    ranking = rank(fits, nominal, rec, est)
    train = heldout_split(rec, obs, s)
    for r in [r for r in ranking if r.evidence][:3]:
        say(f"held-out check of {r.name}")
        r.fit.heldout = heldout_check(r.fit, nominal, ctx, sim, obs, train, est, budget=8)
    for r in ranking:
        judge(r, est)
    accepted = [r for r in ranking if r.accepted]
    best = accepted[0] if accepted else None
    curv = curvature_analysis(first, best.fit.simulated if best else None, contact,
                              thickness, sigma)
    verdict = _verdict(est, nominal, best, ranking, contact, curv, sigma)
    limits = _limits(contact)
    return ContourDiagnosis(name or Path(contour.source).stem, contour, rec, s, sigma, est,
                            nominal, regions, contact, curv, ranking, skipped, best, verdict,
                            limits, sim.simulations, _time.perf_counter() - t_wall,
                            thickness, data)


def _verdict(est, nominal, best, ranking, contact, curv, sigma) -> str:
    parts = []
    if not est.significant:
        parts.append(f"Nothing significant in the distance: the photo's contour lies within "
                     f"the tracing accuracy of the simulated strip (RMS {nominal.rms:.3g} "
                     f"against σ = {sigma:.3g}, lack-of-fit p = {est.p:.2g}).")
    elif best is None:
        top = ranking[0] if ranking else None
        parts.append(f"The shape differs significantly (RMS distance {nominal.rms:.3g} against "
                     f"σ = {sigma:.3g}, p = {est.p:.2g}) and no fitted candidate explains it "
                     f"and passes the held-out check"
                     + (f" (best: {top.name}, ΔBIC {top.delta_bic:.1f})" if top else "") + ".")
    else:
        f = best.fit
        vals = "; ".join(f"{k} = {v:.4g} ± {f.errors.get(k, float('nan')):.2g}"
                         for k, v in f.values.items())
        rivals = [r.name for r in ranking if r is not best and r.evidence and
                  not nested(r.fit, f) and r.fit.bic - f.bic < DISTINGUISH]
        left = " — a significant residual is left" if not best.explains else \
            " — to the tracing accuracy"
        parts.append(f"Best explanation of the shape: {f.title} — "
                     f"{f.candidate.describe(f.values)} ({vals}); RMS distance "
                     f"{nominal.rms:.3g} → {f.rms:.3g} (σ = {sigma:.3g}){left}."
                     + (f" The photo cannot tell it apart from {', '.join(rivals)} (BIC "
                        f"within {DISTINGUISH:g})." if rivals else ""))
    parts.append(contact.text()[0].upper() + contact.text()[1:] + ("" if contact.text()
                                                                   .endswith(".") else "."))
    parts.append(curv.text())
    return " ".join(parts)


def _limits(contact) -> list[str]:
    """What one traced photo cannot tell, whatever the fit found."""
    out = ["One photo per state: no time course (transient effects cannot be seen), no "
           "second sample (sample-to-sample scatter — a strip cut longer, a thicker cast — "
           "is indistinguishable from a model error), and no marker identity (the material "
           "point at each place of the contour is not known, so a strain along the strip is "
           "seen only through the curvature it causes).",
           "A uniform change of curvature has several causes that one shape cannot separate: "
           "a free-strain scale, the stiffness ratio and a through-thickness gradient all "
           "act through the bilayer's curvature alone (a free strip with no load); measuring "
           "the free swelling of the gel alone, or the layers' moduli, would.",
           "A curvature trend along the strip could be a tapered thickness or a strain "
           "varying along it; a thickness profile measured along the strip (or a second "
           "photo of the same strip at another temperature: a taper scales with the "
           "curvature, a strain gradient need not) would separate them.",
           "Which face is the active layer is not in the photo: the registration allows a "
           "mirror image, and the curvature's sign is taken from the model."]
    if contact.missing:
        out.append("Where the strip touches itself the contact forces are not in the model, "
                   "so the shape near the contact, and a fit to it, is biased; a model with "
                   "self-contact would remove that bias, but the photo alone cannot say how "
                   "hard the ends press.")
    return out

