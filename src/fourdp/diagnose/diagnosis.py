"""The whole diagnosis: nominal residual → where → discretisation → candidates → verdict.

:func:`diagnose` runs the steps in order and returns a :class:`Diagnosis` that the report
and the command line render:

1. simulate the nominal model at the recording's frames; residual, noise level and the
   lack-of-fit test; where, when and in which direction the mismatch lies;
2. rule out discretisation: the nominal model on refined meshes;
3. fit every applicable candidate (FE in the loop), rank them by BIC against the
   nominal model, check the best on held-out data, combine two when one is not enough;
4. the verdict, in plain words: nothing significant / discretisation / the physics left
   out with its parameters — and whether the data can tell the best explanation from
   its rivals, and if not, which measurement would.
"""

from __future__ import annotations

import copy
import time as _time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import SolverError, UserError
from ..forked import default_workers
from ..plugins.checks import PluginError, material_at
from ..modelfile import build_model, read_model_data
from ..plugins import Plugins, plugin_manager
from .candidates import Candidate, Combination, ModelContext, candidate_parameters
from .fitting import Fit, fit, nominal_fit
from .markers import map_markers
from .ranking import CONVERGED, DISTINGUISH, EVIDENCE, BeforeAfter, DiscretisationCheck, \
    Ranked, combinations, discretisation_check, heldout_check, heldout_split, judge, mesh_check, \
    nested, rank
from .recording import Recording, read_recording
from .residuals import Location, NoiseEstimate, Observations, Simulator, estimate_noise, \
    lack_of_fit, locate, residual_field, simulation_times

#: held-out checks are run for at most this many of the best candidates
HELDOUT_LIMIT = 4
MESH_TO_NOISE = 1.2     # RMS/σ of a refitted single explanation that needs no partner
#: the share of the nominal mesh's own error that a candidate's change of the model may
#: leave uncorrected (the correction is the nominal model's error, not the candidate's)
CORRECTION_SPREAD = 0.25


@dataclass
class Verdict:
    """The conclusion in plain words, and whether the data can decide."""

    kind: str          # nothing_significant | discretisation | physics | partial | unexplained | undetermined
    text: str
    distinguishable: bool
    rivals: list[str] = field(default_factory=list)
    suggestion: str = ""
    limits: list[str] = field(default_factory=list)   # what such data cannot decide


@dataclass
class Diagnosis(BeforeAfter):
    recording: Recording
    ctx: ModelContext
    noise: NoiseEstimate
    nominal: Fit
    location: Location
    discretisation: DiscretisationCheck | None
    ranking: list[Ranked]
    skipped: dict[str, str]
    best: Ranked | None
    after: Location | None
    verdict: Verdict
    simulations: int
    wall_time: float
    model_name: str = ""
    mesh: dict | None = None            # the best explanation's own mesh check and refit
    model_error: float = 0.0            # mm: the discretisation error left in the fitted model
    #: the best explanation refitted with its own mesh correction: what the diagnosis
    #: reports (values, RMS after); the ranking keeps the fits that named it
    final: Fit | None = None

    @property
    def explanation(self) -> Fit | None:
        """The fit the diagnosis reports: the verified refit, else the ranked one."""
        if self.final is not None:
            return self.final
        return self.best.fit if self.best is not None else None

    @property
    def rms_after(self) -> float:
        f = self.explanation
        return f.rms if f is not None else self.nominal.rms

    def to_json(self) -> dict:
        """Plain JSON types only; non-finite numbers become None."""
        return _plain(self._json())

    def _json(self) -> dict:
        best = self.explanation
        return {
            "verdict": self.verdict.kind,
            "text": self.verdict.text,
            "explanation": best.name if best is not None else None,
            "parameters": ({k: {"value": v, "error": best.errors.get(k), "unit": best.units.get(k)}
                            for k, v in best.values.items()} if best is not None else {}),
            "rms_before": self.rms_before, "rms_after": self.rms_after,
            "noise": self.noise.sigma, "noise_method": self.noise.method,
            "lack_of_fit_p": self.noise.p,
            "distinguishable": self.verdict.distinguishable,
            "rivals": self.verdict.rivals, "suggestion": self.verdict.suggestion,
            "limits": self.verdict.limits,
            "ranking": [self._nominal_row()] + [r.row() for r in self.ranking],
            "skipped": self.skipped,
            "location": self.location.to_dict(),
            "location_after": self.after.to_dict() if self.after is not None else None,
            "discretisation": self.discretisation.to_dict() if self.discretisation else None,
            "mesh_check": self.mesh, "model_error_mm": self.model_error,
            "verified": self.final is not None,
            "corrected": bool(self.discretisation is not None and self.discretisation.corrected),
            "simulations": self.simulations, "wall_time_s": self.wall_time,
            "recording": {"source": self.recording.source, "frames": self.recording.n_frames,
                          "markers": self.recording.n_markers,
                          "trials": self.recording.n_trials,
                          "observations": self.nominal.n},
        }

    def _nominal_row(self) -> dict:
        return self.nominal.row() | {"delta_bic_vs_nominal": 0.0, "delta_aic_vs_nominal": 0.0,
                                     "lack_of_fit_p": self.noise.p, "evidence": False,
                                     "accepted": False, "explains": not self.noise.significant}


def _plain(o):
    if isinstance(o, dict):
        return {str(k): _plain(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_plain(v) for v in o]
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (int, np.integer)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return float(o) if np.isfinite(o) else None
    if isinstance(o, np.ndarray):
        return _plain(o.tolist())
    return o


def active_materials(spec, t_end: float) -> list[str]:
    """Materials whose stimulus strain is not zero by the end of the recording."""
    times = np.linspace(0.0, max(t_end, 1e-9), 5)[1:]
    return [m.name for m in spec.model.materials
            if any(np.any(material_at(m, t)[3] != 0) for t in times)]    # checked eigenstrain


def diagnose(model_path: str | Path, recording: str | Path | Recording,
             plugins: Plugins | None = None, *, candidates: list[str] | None = None,
             noise: float | None = None, combine: bool = True, refine: bool = True,
             budget: int = 24, mesh_correction: bool = True,
             progress=None, workers: int | None = None) -> Diagnosis:
    """Diagnose the mismatch between a model file and a recording (see module doc).

    ``mesh_correction`` (default): solution verification comes first. When the nominal
    mesh is not converged relative to the noise (refining it moves the markers by more
    than CONVERGED σ), every simulation is corrected by its mesh's own error towards
    the converged nominal markers (defect correction), so that no candidate absorbs
    discretisation error — right for a real part, whose recording never comes from
    the nominal mesh. Off: the candidates are fitted on the nominal mesh as it is.

    ``workers``: processes the independent fits of a round (the single candidates, then
    the pairs) are spread over (default: one per core; 1: all here, in order). The fits
    are the same either way."""
    t_wall = _time.perf_counter()
    say = progress or (lambda message: None)
    plugins = plugins or plugin_manager()
    rec = recording if isinstance(recording, Recording) else read_recording(recording)
    source = Path(model_path)
    data = read_model_data(source)
    spec = build_model(data, source, plugins)
    if spec.model.mesh.dim != rec.dim:
        raise UserError(f"the recording is {rec.dim}D but the model is {spec.model.mesh.dim}D",
                        file=rec.source)
    map_markers(spec.model.mesh, rec.reference, rec.markers, rec.source)   # checks them
    if noise is not None and noise <= 0:
        raise UserError(f"must be > 0, got {noise:g}", field="--noise")
    chosen = _chosen(plugins, candidates)
    ctx = ModelContext(data, source, spec, plugins, active_materials(spec, float(rec.times[-1])),
                       float(rec.times[0]), float(rec.times[-1]), rec)
    sim = Simulator(rec, source, plugins,
                    workers=default_workers() if workers is None else workers)
    obs = Observations.of(rec)

    say("simulating the nominal model")
    first = sim.run(copy.deepcopy(data))
    if first is None:
        raise UserError("the nominal model does not solve over the recording's times",
                        file=str(source))
    r0 = residual_field(rec, first.markers)
    est = estimate_noise(rec, r0, noise)
    nominal = nominal_fit(sim, ctx, obs, est.sigma, first)
    where = locate(rec, r0, first, est.sigma)

    disc = None
    if refine:
        say("checking discretisation on refined meshes")
        disc = discretisation_check(ctx, sim, rec, obs, est, nominal)
    if disc is not None and disc.kind == "dominant":
        verdict = Verdict("discretisation", disc.text + ". No physics candidate was fitted: "
                          "diagnose again on the refined mesh to look for missing physics.",
                          distinguishable=True)
        return Diagnosis(rec, ctx, est, nominal, where, disc, [], {}, None, None, verdict,
                         sim.simulations, _time.perf_counter() - t_wall, spec.name)
    # the discretisation error left in what the candidates are fitted with: the nominal
    # mesh's own when it is converged; after a correction, what the correction may miss;
    # without one (--no-mesh-correction: the mesh is taken as it is) none is allowed for
    model_error = 0.0
    if disc is not None and np.isfinite(disc.own_error) and \
            disc.own_error <= CONVERGED * est.sigma:
        model_error = disc.own_error
    if mesh_correction and disc is not None and disc.reference is not None and \
            disc.own_error > CONVERGED * est.sigma:
        # the nominal mesh is not converged relative to the noise: correct every
        # simulation by its mesh's own error, so that no candidate absorbs it
        say("correcting the simulations for the mesh's own discretisation error")
        sim.correct_towards(disc.reference, data, disc.corrections())
        disc.corrected = True
        first = replace(first, markers=first.markers + sim.correction(data, first.model))
        r0 = residual_field(rec, first.markers)
        est = estimate_noise(rec, r0, noise)
        nominal = nominal_fit(sim, ctx, obs, est.sigma, first)
        where = locate(rec, r0, first, est.sigma)
        model_error = float(np.hypot(disc.reference_error, CORRECTION_SPREAD * disc.own_error))
        reference = (f"the Richardson limit (observed order {disc.order:.2g})"
                     if disc.order is not None else
                     f"the finest level, {disc.nodes[-1][0]} × {disc.nodes[-1][1]} nodes")
        disc.text += (f". Solution verification: the nominal mesh ({disc.nodes[0][0]} × "
                      f"{disc.nodes[0][1]} nodes) is not converged relative to the noise "
                      f"(its own error at the markers ≈ {disc.own_error:.3g} mm, "
                      f"{disc.own_error / est.sigma:.1f}σ), so every simulation was "
                      f"corrected towards {reference} by its mesh's own error (defect "
                      f"correction; the reference's own error ≈ {disc.reference_error:.2g} mm); "
                      f"the nominal model so corrected leaves RMS {nominal.rms:.3g} mm")
    elif disc is not None and np.isfinite(disc.own_error):
        disc.text += (f". Solution verification: the nominal mesh's own error at the markers "
                      f"≈ {disc.own_error:.3g} mm ({disc.own_error / est.sigma:.2f}σ)"
                      + (": converged relative to the noise, fitted as it is"
                         if disc.own_error <= CONVERGED * est.sigma else
                         ": NOT converged relative to the noise and not corrected "
                         "(mesh correction is off)"))

    skipped, jobs = {}, []
    for cand in chosen:
        why = cand.applies(ctx)
        if why:
            skipped[cand.name] = why
        else:
            jobs.append((cand, dict(budget=budget)))
    say("fitting " + ", ".join(c.name for c, _ in jobs))
    fits = _fit_all(jobs, ctx, sim, obs, est.sigma, skipped)
    train = heldout_split(rec, obs, where.distance)

    def score(fits, est, floor=None):
        """Rank against the nominal model, held-out checks for the best with evidence
        (and, with ``floor``, only those beating it by EVIDENCE), judge."""
        ranking = rank(fits, nominal, rec, est)
        todo = [r for r in ranking if r.evidence and (floor is None or r.fit.bic < floor - EVIDENCE)]
        todo = [r for r in todo[:HELDOUT_LIMIT] if r.fit.heldout is None]
        if todo:
            say("held-out check of " + ", ".join(r.name for r in todo))
        checks = sim.spread(lambda r, _: heldout_check(r.fit, nominal, ctx, sim, obs, train,
                                                       est), todo)
        for r, check in zip(todo, checks):
            r.fit.heldout = check
        for r in ranking:
            judge(r, est)
        return ranking

    ranking = score(fits, est)
    singles = {c.name: c for c in chosen}
    best_single = next((r for r in ranking if r.accepted), None)
    mesh, mesh_of, final = None, None, None
    tolerance = float(np.hypot(est.sigma, model_error))     # noise and the model's own error
    if combine and best_single is not None and not best_single.explains and \
            best_single.fit.rms <= MESH_TO_NOISE * tolerance:
        # parsimony: what the best single leaves is within the model's own error, so a
        # partner would only fit that error
        combine = False
    if combine and refine and best_single is not None and not best_single.explains:
        # discretisation before physics: a single explanation that reaches the noise once
        # refitted on a refined mesh needs no partner (the partner would fit mesh error)
        say(f"checking {best_single.name}'s own mesh convergence, refitting")
        mesh = mesh_check(best_single.fit, ctx, sim, obs, est, correct=mesh_correction)
        mesh_of, final = best_single.name, (mesh or {}).pop("fit", None)
        if mesh is not None and mesh["rms_mm"] <= MESH_TO_NOISE * tolerance:
            combine = False
    if combine and (best_single is None or not best_single.explains) and \
            (est.significant or any(r.evidence for r in ranking)):
        def on_top(a: Fit, b: Fit):
            """Residual of A's fit with B added at B's own start (None: no solve)."""
            combo = Combination([singles[a.name], singles[b.name]])
            values = {f"{a.name}.{k}": v for k, v in a.values.items()} | \
                {f"{b.name}.{q.name}": q.start for q in candidate_parameters(b.candidate, ctx)}
            run = sim.run(combo.apply(copy.deepcopy(ctx.data), values, ctx))
            return None if run is None else obs.residual(run.markers)

        jobs = [(combo, dict(starts=starts, budget=budget + 8, scan=0))
                for combo, starts in combinations(ranking, nominal, singles.__getitem__,
                                                  on_top=on_top)]
        if jobs:
            say("fitting " + ", ".join(c.name for c, _ in jobs))
        combos = _fit_all(jobs, ctx, sim, obs, est.sigma, skipped)
        floor = best_single.fit.bic if best_single is not None else nominal.bic
        score(combos, est, floor)
        fits = fits + combos
        ranking = score(fits, est)
        pair = next((r for r in ranking if " + " in r.name and _clean(r, tolerance)), None)
        if pair is not None:
            fits = _refit_parts(pair, fits, singles, ctx, sim, obs, est.sigma, skipped,
                                budget, say)
            ranking = score(fits, est)
    best = _best(ranking, tolerance)

    if best is not None and noise is None:
        # σ from the nominal residual is an upper bound: a smooth field never takes up a
        # large systematic residual completely. Once an explanation removes it, its own
        # residual gives a cleaner estimate; keep the smaller, rescore everything.
        r_best = residual_field(rec, best.fit.simulated.markers)
        est2 = estimate_noise(rec, r_best)
        if est2.sigma < est.sigma:
            est = lack_of_fit(rec, r0, est2)
            est.method = est2.method + ", after removing the best explanation"
            for f in [nominal] + fits:
                f.rescore(est.sigma)
            if disc is not None:
                disc.assess(rec, obs, est)
            ranking = score(fits, est)
            tolerance = float(np.hypot(est.sigma, model_error))
            best = _best(ranking, tolerance)
    if best is not None and refine and mesh_of != best.name:
        say(f"checking {best.name}'s own mesh convergence, refitting")
        mesh = mesh_check(best.fit, ctx, sim, obs, est, correct=mesh_correction)
        final = (mesh or {}).pop("fit", None)
    elif best is None:
        mesh = final = None
    verdict = _verdict(best, ranking, nominal, est, disc, ctx, sim, mesh, model_error)
    verdict.limits = data_limits(rec, est, ranking, best)
    after = None
    if best is not None:
        shown = final if final is not None else best.fit
        after = locate(rec, residual_field(rec, shown.simulated.markers), first, est.sigma)
    where = locate(rec, r0, first, est.sigma)
    return Diagnosis(rec, ctx, est, nominal, where, disc, ranking, skipped, best, after,
                     verdict, sim.simulations, _time.perf_counter() - t_wall, spec.name, mesh,
                     model_error, final)


def _refit_parts(pair: Ranked, fits: list[Fit], singles: dict, ctx, sim, obs, sigma,
                 skipped, budget: int, say) -> list[Fit]:
    """Refit each part of a pair alone, warm-started from the pair's values: a pair may
    only have found a better optimum of one of its parts (a partner whose own parameter
    stays at its nominal value), and then that part alone is the explanation. A refit
    that fits better replaces the part's own fit."""
    out = list(fits)
    for part in pair.fit.candidate.parts:
        mine = {k.split(".", 1)[1]: v for k, v in pair.fit.values.items()
                if k.split(".", 1)[0] == part.name}
        say(f"refitting {part.name} alone from {pair.name}")
        refit = _try_fit(singles[part.name], ctx, sim, obs, sigma, skipped, starts=[mine],
                         budget=max(budget // 2, 6), scan=0)
        old = next((f for f in out if f.name == part.name), None)
        if refit is not None and (old is None or refit.chi2 < old.chi2):
            out = [refit if f is old else f for f in out] if old is not None else out + [refit]
    return out


def _fit_all(jobs: list[tuple[Candidate, dict]], ctx, sim: Simulator, obs, sigma: float,
             skipped: dict) -> list[Fit]:
    """:func:`_try_fit` of every (candidate, options) job, spread over the simulator's
    workers (:meth:`Simulator.spread`): the fits of one round do not depend on each other.
    The candidate and the best model stay here (a one-file plugin's classes do not
    pickle) and are put back."""
    def one(job, in_child: bool):
        cand, options = job
        why: dict = {}
        fitted = _try_fit(cand, ctx, sim, obs, sigma, why, **options)
        if fitted is not None and in_child:
            fitted.candidate = None
            fitted.simulated = replace(fitted.simulated, model=None)
        return fitted, why

    fits = []
    for (cand, _), (fitted, why) in zip(jobs, sim.spread(one, jobs)):
        skipped.update(why)
        if fitted is None:
            continue
        if fitted.candidate is None:
            fitted.candidate = cand
            fitted.simulated = replace(fitted.simulated, model=sim.build(fitted.data).model)
        fits.append(fitted)
    return fits


def _try_fit(cand, ctx, sim, obs, sigma, skipped, **kw) -> Fit | None:
    """Fit one candidate; a candidate whose model cannot be built (a plugin's mistake)
    or never solves is skipped with the reason, not fatal to the diagnosis."""
    try:
        result = fit(cand, ctx, sim, obs, sigma, **kw)
    except PluginError:
        raise                      # the plugin's own mistake: one line naming it
    except UserError as exc:
        skipped[cand.name] = f"its model could not be built: {exc}"
        return None
    if result.simulated is None:
        skipped[cand.name] = "the solver failed at every parameter value tried"
        return None
    return result


def _chosen(plugins: Plugins, names: list[str] | None) -> list[Candidate]:
    reg = plugins.candidates
    if not names:
        return [reg.get(n)() for n in reg.names()]
    out = []
    for n in names:
        try:
            out.append(reg.get(n)())
        except UserError as exc:
            raise UserError(exc.message, field="--candidates") from None
    return out


def _best(ranking: list[Ranked], tolerance: float) -> Ranked | None:
    """The accepted single explanation with the lowest BIC; a combination only when it
    explains the recording cleanly (to the noise, or to within ``tolerance`` mm, the
    noise and the model's own error together) where its best single does not, and beats
    it by EVIDENCE. BIC alone would name a partner for any model-form error beyond the
    noise: with a thousand observations a partner that takes 0.01 mm off wins by
    thousands."""
    accepted = [r for r in ranking if r.accepted]
    singles = [r for r in accepted if " + " not in r.name]
    best = singles[0] if singles else None
    if best is not None and _clean(best, tolerance):
        return best
    for pair in (r for r in accepted if " + " in r.name):
        if _clean(pair, tolerance) and (best is None or pair.fit.bic < best.fit.bic - EVIDENCE):
            return pair
    return best


def _clean(r: Ranked, tolerance: float) -> bool:
    """Explains the recording: nothing significant left, or an RMS within the model's
    own error."""
    return r.explains or (r.accepted and r.fit.rms <= MESH_TO_NOISE * tolerance)


def _verdict(best, ranking, nominal, est, disc, ctx, sim, mesh=None,
             model_error: float = 0.0) -> Verdict:
    sigma = est.sigma
    disc_note = ""
    if disc is not None and disc.kind == "contributes":
        disc_note = " Caveat: " + disc.text + "."
    top = ranking[0] if ranking else None
    if best is None:
        if not est.reliable:
            return Verdict("undetermined",
                           f"Undetermined: the noise level cannot be estimated from "
                           f"{ctx.recording.n_markers} markers in {ctx.recording.n_frames} "
                           f"frame(s) without repeated trials, so no mismatch can be called "
                           f"significant (RMS residual {nominal.rms:.3g} mm). Give the "
                           f"tracker's accuracy (--noise, mm) or record repeated trials.",
                           distinguishable=False)
        if not est.significant:
            tail = (f"; the best candidate, {top.name}, lowers BIC by only "
                    f"{top.delta_bic:.1f} (evidence needs {EVIDENCE:g})" if top else "")
            return Verdict("nothing_significant",
                           f"Nothing significant: the recording agrees with the model to "
                           f"within the noise (RMS residual {nominal.rms:.3g} mm, noise "
                           f"{sigma:.3g} mm, lack-of-fit p = {est.p:.2g}). No candidate "
                           f"physics is needed{tail}.", distinguishable=True)
        best_text = f"{top.name}, ΔBIC {top.delta_bic:.1f}" if top else "none applied"
        return Verdict("unexplained",
                       f"The mismatch is significant (RMS {nominal.rms:.3g} mm against noise "
                       f"{sigma:.3g} mm, p = {est.p:.2g}) but no candidate explains it and "
                       f"passes the held-out check (best: {best_text}): the missing physics "
                       f"is not in the library.{disc_note}", distinguishable=False)
    f = best.fit
    params = "; ".join(f"{k} = {_pm(v, f.errors.get(k), f.units.get(k, ''))}"
                       for k, v in f.values.items())
    kind = "physics" if best.explains else "partial"
    head = (f"Missing physics: {f.title} — {f.candidate.describe(f.values)} ({params}). "
            f"RMS residual {nominal.rms:.3g} → {f.rms:.3g} mm (noise {sigma:.3g} mm, "
            f"{f.rms / sigma:.2f}× noise); BIC lower by {best.delta_bic:.1f}; held-out RMS "
            f"{f.heldout['rms_nominal_mm']:.3g} → {f.heldout['rms_mm']:.3g} mm.")
    if not best.explains:
        left = float(np.sqrt(max(f.rms ** 2 - sigma ** 2, 0.0)))
        own = (f"; the model's own (discretisation) error is ≈ {model_error:.2g} mm"
               if model_error > 0 else "")
        head += (f" It explains most of the mismatch; {left:.2g} mm ({left / sigma:.1f}σ) "
                 f"beyond the noise remain that no candidate explains cleanly (lack-of-fit "
                 f"p = {best.lack_of_fit.p:.2g}{own}).")
    if mesh is not None and mesh.get("adopted") is False:
        head += (f" Its own mesh check (the explanation refined 2× and 4×, refitted with "
                 f"its own correction) left RMS {mesh['rms_mm']:.3g} mm, worse than the "
                 f"first fit's {mesh['rms_first_mm']:.3g} mm: the refined meshes do not "
                 f"converge regularly here, so the first fit is reported and its values "
                 f"carry the mesh's error.")
    elif mesh is not None and mesh.get("method") == "own mesh correction":
        fine = "; ".join(f"{k} = {_pm(v, mesh['errors'].get(k), f.units.get(k, ''))}"
                         for k, v in mesh["values"].items())
        levels = " → ".join(f"{a} × {b}" for a, b, *_ in mesh["levels"])
        head += (f" Verified on its own refined meshes ({levels} nodes: its own "
                 f"discretisation error on the nominal mesh ≈ {mesh['own_error_mm']:.2g} mm) "
                 f"and refitted with that error corrected: {fine}, RMS {mesh['rms_mm']:.3g} mm"
                 + (" — the values reported." if mesh["converged"] else
                    f" — the values reported; they moved from the first fit ({params}) by "
                    f"more than its uncertainty: the effect changes the mesh the model needs."))
    elif mesh is not None:
        nodes = ctx.data["mesh"]["nodes"]
        fine = "; ".join(f"{k} = {_pm(v, mesh['errors'].get(k), f.units.get(k, ''))}"
                         for k, v in mesh["values"].items())
        if mesh["converged"]:
            head += (f" Refitted on {mesh['nodes'][0]} × {mesh['nodes'][1]} nodes: {fine} — "
                     f"converged in the mesh.")
        else:
            head += (f" Refitted on {mesh['nodes'][0]} × {mesh['nodes'][1]} nodes the values "
                     f"move ({fine}; {nodes[0]} × {nodes[1]}: {params}): the fitted "
                     f"parameters are not converged in the mesh — the finer mesh's values are "
                     f"the better estimate; refine further before trusting them.")
    rivals = [r for r in ranking if r is not best and r.evidence and
              not nested(r.fit, best.fit) and r.fit.bic - f.bic < DISTINGUISH]
    if not rivals:
        runner = next((r for r in ranking if r is not best and not nested(r.fit, best.fit)), None)
        tail = (f" The data tell it apart from the next explanation, {runner.name} "
                f"(BIC higher by {runner.fit.bic - f.bic:.1f}).") if runner else ""
        return Verdict(kind, head + tail + disc_note, True)
    names = [r.name for r in rivals]
    suggestion = "\n".join(f"- {best.name} vs {r.name}: "
                           + separating_measurement(best, r, ctx, sim, sigma) for r in rivals[:3])
    text = (head + f" But the data cannot tell it apart from {', '.join(names)} (BIC within "
            f"{DISTINGUISH:g}: {', '.join(f'{r.name} {r.fit.bic - f.bic:+.1f}' for r in rivals)}"
            f"): they fit the recording equally well, and which one is right needs another "
            f"measurement (listed under 'what would tell them apart')." + disc_note)
    return Verdict(kind, text, False, names, suggestion)


#: candidates whose effect is on the time course (the final state is reached anyway)
TRANSIENT = ("onset_delay", "viscous_retardation", "second_time_constant")


def data_limits(rec: Recording, est: NoiseEstimate, ranking: list[Ranked],
                best: Ranked | None) -> list[str]:
    """Plain sentences on what a sparse recording (one frame, few markers, repeated
    trials) can and cannot decide — empty for a rich one."""
    out = []
    cells = rec.n_frames * rec.n_markers * rec.dim
    fitting = [r.name for r in ranking if r.explains and " + " not in r.name]
    if rec.n_frames == 1:
        t = rec.times[0]
        out.append(f"One frame (t = {t:g} s): the data hold the final state only, no time "
                   f"course. An effect on the transient (a delayed onset, viscous "
                   f"retardation, a second time constant) shows only through how far it "
                   f"leaves the part from its steady state at t = {t:g} s, so it competes "
                   f"with every effect that scales the final state (a strain scale error, "
                   f"the stiffness ratio, a compliant clamp, a floor) on equal terms.")
    if rec.n_markers * rec.dim <= 4:
        out.append(f"{rec.n_markers} marker(s) × {rec.dim} coordinates = "
                   f"{rec.n_markers * rec.dim} numbers per frame ({cells} in all, the "
                   f"trial means): any one-parameter candidate that moves "
                   f"{'this marker' if rec.n_markers == 1 else 'these markers'} the right way "
                   f"fits them, so BIC cannot rank such candidates by physics — here "
                   + (", ".join(fitting) if fitting else "none") + " fit to the noise.")
        moved = [r.name for r in ranking if r.name in TRANSIENT and r.explains]
        if moved:
            out.append("Among them " + ", ".join(moved) + (" acts" if len(moved) == 1 else
                       " act") + " on the time course only: a "
                       "recording of the transient (a few frames from the stimulus onset "
                       "on) would separate them from the final-state explanations.")
    if rec.n_trials > 1 and "repeated trials" in est.method:
        out.append(f"The noise level is the scatter of the {rec.n_trials} trials about their "
                   f"mean (σ = {est.sigma:.3g} mm per coordinate). When the trials are "
                   f"different samples (parts made alike), that is sample-to-sample "
                   f"variation, not tracking error: the significance says the mean of the "
                   f"samples differs from the model by more than their spread explains, and "
                   f"a fitted parameter describes the average sample.")
    return out


def _pm(v: float, e: float | None, unit: str) -> str:
    unit = "" if unit in ("", "1") else f" {unit}"
    if e is None or not np.isfinite(e):
        return f"{v:.4g}{unit} (unconstrained)"
    return f"{v:.4g} ± {e:.2g}{unit}"


def separating_measurement(a: Ranked, b: Ranked, ctx: ModelContext, sim: Simulator,
                           sigma: float) -> str:
    """Where and when the two fitted models differ most (at every node of the nominal
    mesh, over the whole run): the measurement that would tell them apart."""
    points = ctx.model.mesh.X
    times = np.unique(np.concatenate([np.linspace(0.0, ctx.t_end, 41), ctx.recording.times]))
    tracks = []
    for r in (a, b):
        spec = build_model(r.fit.data, ctx.source, ctx.plugins)
        try:
            result = spec.model.simulate(simulation_times(spec.model, times), spec.options)
        except SolverError:         # a model that fitted the frames may fail elsewhere
            return "(the fitted models could not be compared beyond the recorded frames)."
        tracks.append(map_markers(spec.model.mesh, points).positions(result.positions[1:]))
    diff = np.linalg.norm(tracks[0] - tracks[1], axis=-1)        # (nt, nn)
    k, n = np.unravel_index(int(np.argmax(diff)), diff.shape)
    d = float(diff[k, n])
    where = ", ".join(f"{v:.3g}" for v in points[n])
    if d >= 3.0 * sigma:
        return (f"a marker at ({where}) mm tracked around t = {times[k]:.3g} s would tell "
                f"them apart (the fitted models differ there by {d:.3g} mm, "
                f"{d / sigma:.1f}× the noise).")
    ma = a.fit.candidate.measurement if a.fit.candidate else ""
    mb = b.fit.candidate.measurement if b.fit.candidate else ""
    return (f"no marker on this part separates them (the fitted models differ by at most "
            f"{d:.3g} mm anywhere over the run, {d / sigma:.1f}× the noise); an independent "
            f"test would: {ma} Or: {mb}")
