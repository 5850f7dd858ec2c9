"""Which explanation the data support: information criteria, held-out prediction,
combinations, and the discretisation check that comes before blaming physics.

* **Information criteria.** With Gaussian tracking noise of known σ, −2 ln L = χ² + const,
  so AIC = χ² + 2k and BIC = χ² + k ln n (k fitted parameters, n observations). The
  nominal model is the k = 0 baseline. A candidate counts as evidence when it lowers BIC
  by :data:`EVIDENCE` (10: "very strong", Kass & Raftery 1995); two explanations are
  told apart when their BICs differ by :data:`DISTINGUISH` (6: "strong").
* **Held-out check.** The candidate is refitted (warm-started) on the even-ranked markers
  (by distance from the constraint) at the even-ranked frames and predicts every other
  observation. It passes when it predicts them significantly better than the nominal
  model (χ² lower by :data:`EVIDENCE`) and to the noise level (an F test at ALPHA).
* **Combinations.** When the best single candidate leaves a significant residual, it is
  fitted together with the few others whose effect best matches what it leaves
  (warm-started from the single fits).
* **Discretisation.** The nominal model is re-simulated on meshes refined 2× (and 4×
  when small enough and the first refinement helped). A residual that shrinks with
  refinement down to the noise (on the finest mesh, or Richardson-extrapolated) is the
  mesh's error, not missing physics. One that shrinks but not to the noise is reported
  as a caveat: a stiff coarse mesh and a missing compliance look alike in part.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from ..modelfile import build_model
from .candidates import Candidate, Combination, ModelContext
from .fitting import Fit, fit
from .recording import Recording
from .residuals import ALPHA, NoiseEstimate, Observations, Simulator, lack_of_fit, \
    mesh_key, residual_field, rms

EVIDENCE = 10.0
DISTINGUISH = 6.0
#: the 4× refinement is run when it has at most this many nodes (2D 121 × 33: ~20 s)
FINE_LIMIT = 4500
#: a mesh is converged relative to the noise when refining it moves the markers by at
#: most this fraction of σ (RMS)
CONVERGED = 0.25


def aic(chi2: float, k: int) -> float:
    return chi2 + 2 * k


def bic(chi2: float, k: int, n: int) -> float:
    return chi2 + k * math.log(max(n, 1))


# --- held-out check ---------------------------------------------------------------------

def heldout_split(rec: Recording, obs: Observations, distance: np.ndarray) -> np.ndarray:
    """Training mask over ``obs``: even-ranked markers (ordered by distance from the
    constraint) at even-ranked frames; everything else is held out. With one or two
    frames, all frames train and only markers are held out; when that holds nothing out
    (one marker in one or two frames) and there are repeated trials, the odd trials
    train and the even ones are predicted (another sample of the same part)."""
    rank = np.empty(rec.n_markers, int)
    rank[np.argsort(distance, kind="stable")] = np.arange(rec.n_markers)
    m_train = rank % 2 == 0
    f_train = np.arange(rec.n_frames) % 2 == 0 if rec.n_frames >= 3 else \
        np.ones(rec.n_frames, bool)
    train = m_train[obs.marker] & f_train[obs.frame]
    if train.all() and rec.n_trials > 1:
        train = obs.trial % 2 == 0
    return train


def heldout_check(fit_: Fit, nominal: Fit, ctx: ModelContext, simulator: Simulator,
                  obs: Observations, train: np.ndarray, noise: NoiseEstimate,
                  budget: int = 12) -> dict:
    """Refit on the training observations (warm start: the full fit), predict the rest.
    Returns the raw outcome; :func:`heldout_scores` judges it against a noise level."""
    test = ~train
    n_test = int(test.sum())
    if n_test == 0 or train.sum() <= fit_.k:
        return {"n": 0, "reason": "too few observations to hold any out"}
    part = fit(fit_.candidate, ctx, simulator, obs.subset(train), noise.sigma,
               starts=[fit_.values], budget=budget, scan=0)
    if part.simulated is None:
        return {"n": 0, "reason": "the refit on the training half did not solve"}
    r = obs.subset(test).residual(part.simulated.markers)
    r0 = obs.subset(test).residual(nominal.simulated.markers)
    return {"n": n_test, "rms_mm": rms(r), "rms_nominal_mm": rms(r0),
            "values_train": part.values, "simulations": part.simulations}


def heldout_scores(h: dict, noise: NoiseEstimate) -> dict:
    """χ² per held-out observation (candidate and nominal), the p-value of the
    candidate's under noise alone, and the verdicts: improves (χ² lower than the
    nominal's by EVIDENCE), to_noise (p ≥ ALPHA), passes (both)."""
    if not h.get("n"):
        return h | {"improves": False, "to_noise": False, "passes": False}
    n, s = h["n"], noise.sigma
    chi2, chi2_0 = n * (h["rms_mm"] / s) ** 2, n * (h["rms_nominal_mm"] / s) ** 2
    p = _p_noise(chi2, n, noise)
    improves = chi2_0 - chi2 > EVIDENCE
    return h | {"chi2_per_obs": chi2 / n, "chi2_per_obs_nominal": chi2_0 / n, "p_noise": p,
                "improves": bool(improves), "to_noise": bool(p >= ALPHA),
                "passes": bool(improves and p >= ALPHA)}


def _p_noise(chi2: float, n: int, noise: NoiseEstimate) -> float:
    """P(a residual this large | noise alone): χ²/n against F(n, dof of σ̂)."""
    from scipy import stats
    if noise.dof >= 10 ** 8:
        return float(stats.chi2.sf(chi2, n))
    return float(stats.f.sf(chi2 / n, n, noise.dof))


# --- ranking -----------------------------------------------------------------------------

@dataclass
class Ranked:
    """A fitted explanation with its scores against the nominal model."""

    fit: Fit
    delta_bic: float                       # BIC(nominal) − BIC(this): > 0 is better
    delta_aic: float
    lack_of_fit: NoiseEstimate
    evidence: bool                         # ΔBIC ≥ EVIDENCE
    accepted: bool = False                 # evidence and the held-out check improves
    explains: bool = False                 # accepted and nothing significant is left

    @property
    def name(self) -> str:
        return self.fit.name

    def row(self) -> dict:
        return self.fit.row() | {"delta_bic_vs_nominal": self.delta_bic,
                                 "delta_aic_vs_nominal": self.delta_aic,
                                 "lack_of_fit_p": self.lack_of_fit.p,
                                 "evidence": self.evidence, "accepted": self.accepted,
                                 "explains": self.explains}


def rank(fits: list[Fit], nominal: Fit, rec: Recording, noise: NoiseEstimate) -> list[Ranked]:
    """Score fits against the nominal model, best (lowest BIC) first."""
    out = []
    for f in fits:
        r = residual_field(rec, f.simulated.markers)
        lof = lack_of_fit(rec, r, noise)
        d_bic = nominal.bic - f.bic
        out.append(Ranked(f, d_bic, nominal.aic - f.aic, lof, d_bic >= EVIDENCE))
    return sorted(out, key=lambda x: x.fit.bic)


def judge(ranked: Ranked, noise: NoiseEstimate) -> None:
    """Accepted: evidence plus a held-out improvement; explains: also to the noise in the
    held-out data and no lack of fit left."""
    if ranked.fit.heldout is not None:
        ranked.fit.heldout = heldout_scores(ranked.fit.heldout, noise)
    h = ranked.fit.heldout or {}
    ranked.accepted = bool(ranked.evidence and h.get("improves"))
    ranked.explains = bool(ranked.accepted and h.get("to_noise") and
                           not ranked.lack_of_fit.significant)


def nested(a: Fit, b: Fit) -> bool:
    """True when one explanation contains the other (a combination and its part)."""
    pa, pb = set(a.name.split(" + ")), set(b.name.split(" + "))
    return pa <= pb or pb <= pa


def combinations(ranked: list[Ranked], nominal: Fit, registry_of, partners: int = 3,
                 on_top=None) -> list[tuple[Candidate, list[dict]]]:
    """Pairs worth fitting together, each with a warm start from the singles' values.

    The best single A is paired with the ``partners`` others whose effect best explains
    what A leaves: B's effect on the markers, δ_B = x_B − x_nominal at its own fit, is
    projected on A's residual r_A; (r_A·δ_B)²/|δ_B|² is the χ² a linear multiple of B's
    effect would remove. No simulation is needed to choose. Each pair gets three warm
    starts: both singles' values, and each single's with the other part at its own
    start."""
    singles = [r for r in ranked if r.delta_bic > 0 and " + " not in r.name]
    if len(singles) < 2:
        return []
    a = singles[0].fit
    r_a = a.residual
    gains = []
    inert = [r.fit for r in ranked if " + " not in r.name and r.fit is not a and
             r.delta_bic <= 0 and r.fit.candidate is not None]
    for b in singles[1:]:
        delta = b.fit.residual - nominal.residual          # = −(x_B − x_nominal)
        norm = float(delta @ delta)
        if norm > 0:
            gains.append((float(r_a @ delta) ** 2 / norm, b.fit))
    if on_top is not None:
        # a candidate that does nothing alone may act on top of A (a compliant clamp
        # moves only under a load that A adds): its effect there, δ = r_A − r_{A+B}, at
        # its own start, costs one simulation each
        for b in inert:
            r_ab = on_top(a, b)
            if r_ab is not None:
                delta = r_ab - r_a
                norm = float(delta @ delta)
                if norm > 0:
                    gains.append((float(r_a @ delta) ** 2 / norm, b))
    gains.sort(key=lambda g: -g[0])
    pairs = []
    for _, b in gains[:partners]:
        combo = Combination([registry_of(a.name), registry_of(b.name)])
        start_a = {f"{a.name}.{k}": v for k, v in a.values.items()}
        start_b = {f"{b.name}.{k}": v for k, v in b.values.items()}
        # also each single's values with its partner at the partner's own start: a part
        # whose single fit means nothing alone (a clamp that carries no load until the
        # other part adds one) must not pin the pair to its meaningless values
        pairs.append((combo, [start_a | start_b, start_a, start_b]))
    return pairs


# --- discretisation ------------------------------------------------------------------------

def refined(data: dict, factor: int) -> dict:
    """The model tables with every grid interval split ``factor`` times."""
    new = copy.deepcopy(data)
    nodes = new["mesh"]["nodes"]
    new["mesh"]["nodes"] = [factor * (n - 1) + 1 for n in nodes]
    base = new.get("geometry", {}).get("base")
    if base:
        base["intervals"] = factor * int(base.get("intervals", 4))
        base["intervals_x"] = factor * int(base.get("intervals_x", 4))
    return new


@dataclass
class Level:
    nodes: list[int]
    rms: float                 # mm, residual against the recording
    chi2: float
    p_lack_of_fit: float
    change_rms: float          # mm, RMS change of the simulated markers from the previous level


@dataclass
class DiscretisationCheck:
    """The nominal model on refined meshes against the recording."""

    nodes: list[list[int]]
    simulated: list                         # Simulated per level, coarsest first
    levels: list[Level] = field(default_factory=list)
    order: float | None = None              # observed convergence order (three levels)
    extrapolated_rms: float | None = None   # Richardson-extrapolated prediction's residual
    extrapolated_p: float | None = None
    own_error: float = float("nan")         # mm: RMS error of the nominal mesh's markers
    kind: str = "none"                      # "none" | "dominant" | "contributes"
    text: str = ""
    converged: np.ndarray | None = None     # Richardson-extrapolated nominal markers
    corrected: bool = False                 # later simulations corrected towards the reference

    @property
    def reference(self) -> np.ndarray | None:
        """The best estimate of the converged nominal markers: the Richardson
        extrapolation when three levels converge with an observed order, else the finest
        level itself (two levels, or no regular convergence: an assumed order could
        overshoot)."""
        if len(self.simulated) < 2:
            return None
        return self.converged if self.order is not None and self.converged is not None \
            else self.simulated[-1].markers

    def corrections(self) -> dict[tuple, np.ndarray]:
        """Each checked mesh's own discretisation error at the markers, reference −
        simulated (mm), keyed by :func:`~fourdp.diagnose.residuals.mesh_key`: added to
        every later simulation on that mesh (defect correction: a candidate that changes
        the model a little changes its discretisation error less than the error
        itself)."""
        ref = self.reference
        if ref is None:
            return {}
        return {mesh_key(sim.model.mesh): ref - sim.markers for sim in self.simulated}

    @property
    def reference_error(self) -> float:
        """mm: how far the reference itself may still be from the converged markers —
        the last level's change when no order was observed (a first-order bound), else
        the extrapolation's step (fine → extrapolated)."""
        if len(self.simulated) < 2:
            return float("nan")
        if self.order is not None and self.converged is not None:
            return rms(self.converged - self.simulated[-1].markers)
        return self.levels[-1].change_rms if self.levels else float("nan")

    def assess(self, rec: Recording, obs: Observations, noise: NoiseEstimate,
               order: float | None = None) -> None:
        """Score the levels against the recording at noise ``noise`` and decide;
        ``order``: the convergence order observed before (two levels then extrapolate
        with it)."""
        sigma = noise.sigma
        self.levels = []
        for k, (nodes, sim) in enumerate(zip(self.nodes, self.simulated)):
            r = obs.residual(sim.markers)
            change = rms(sim.markers - self.simulated[k - 1].markers) if k else 0.0
            self.levels.append(Level(nodes, rms(r), float(np.sum((r / sigma) ** 2)),
                                     lack_of_fit(rec, residual_field(rec, sim.markers), noise).p,
                                     change))
        self.order = order if len(self.levels) == 2 else None
        if len(self.levels) >= 3:
            d1, d2 = self.levels[1].change_rms, self.levels[2].change_rms
            # a regular convergence only, at least first order: a slower observed order is
            # not the asymptotic range (a corner singularity), and extrapolating with it
            # would amplify the last change many times (order 0.2: 6.7×)
            if d1 > 0 and d2 > 0 and d2 <= 0.5 * d1:
                self.order = math.log2(d1 / d2)
        if len(self.simulated) >= 2:
            # Richardson from the two finest levels, with the observed order (else 2)
            p = self.order if self.order is not None else 2.0
            fine, coarse = self.simulated[-1].markers, self.simulated[-2].markers
            converged = fine + (fine - coarse) / (2.0 ** p - 1.0)
            self.converged = converged
            self.extrapolated_rms = rms(obs.residual(converged))
            self.extrapolated_p = lack_of_fit(rec, residual_field(rec, converged), noise).p
            self.own_error = rms(self.simulated[0].markers - self.reference)
        self.kind, self.text = _discretisation_verdict(self, noise, obs.n)

    def to_dict(self) -> dict:
        return {"levels": [vars(lv) for lv in self.levels], "order": self.order,
                "extrapolated_rms_mm": self.extrapolated_rms,
                "extrapolated_lack_of_fit_p": self.extrapolated_p,
                "own_error_mm": self.own_error, "reference_error_mm": self.reference_error,
                "kind": self.kind, "text": self.text}


def discretisation_check(ctx: ModelContext, simulator: Simulator, rec: Recording,
                         obs: Observations, noise: NoiseEstimate, nominal: Fit,
                         levels: int | None = None) -> DiscretisationCheck:
    """Solution verification of the nominal model at the markers: re-simulate it refined
    2×, and 4× when the first refinement moved the markers by more than
    :data:`CONVERGED` σ (the nominal mesh is not converged relative to the noise) and
    the 4× mesh is affordable (:data:`FINE_LIMIT` nodes); then say whether the residual
    shrinks with refinement. The levels also give the converged reference that every
    later simulation is corrected towards (:attr:`DiscretisationCheck.reference`)."""
    check = _refine_levels(ctx.data, nominal.simulated, simulator, noise.sigma, levels)
    check.assess(rec, obs, noise)
    return check


def _affordable(data: dict) -> bool:
    """Whether the model refined 4× stays within :data:`FINE_LIMIT` nodes."""
    return math.prod(4 * (n - 1) + 1 for n in data["mesh"]["nodes"]) <= FINE_LIMIT


def _refine_levels(data: dict, first, simulator: Simulator, sigma: float,
                   levels: int | None = None, corrected: bool = True) -> DiscretisationCheck:
    """The model of ``data`` (its run on its own mesh: ``first``) refined 2× and, while
    the markers still move by more than :data:`CONVERGED` σ and it is affordable, 4×."""
    n_levels = levels or (3 if _affordable(data) else 2)
    factors = [1, 2, 4][:max(2, min(n_levels, 3))]
    check = DiscretisationCheck([list(data["mesh"]["nodes"])], [first])
    for f in factors[1:]:
        if len(check.simulated) >= 2 and levels is None and \
                rms(check.simulated[-1].markers - check.simulated[-2].markers) \
                <= CONVERGED * sigma:
            break                 # already converged relative to the noise
        data_f = refined(data, f)
        sim = simulator.run(data_f, corrected=corrected)
        if sim is None:
            break
        check.nodes.append(list(data_f["mesh"]["nodes"]))
        check.simulated.append(sim)
    return check


def _discretisation_verdict(check: DiscretisationCheck, noise: NoiseEstimate, n: int):
    sigma, levels, own = noise.sigma, check.levels, check.own_error
    excess = [max(lv.chi2 - n, 0.0) for lv in levels]
    shrinking = len(levels) > 1 and all(b < a for a, b in zip(excess, excess[1:]))
    trail = " → ".join(f"{lv.rms:.3g}" for lv in levels)
    meshes = " → ".join(f"{lv.nodes[0]}×{lv.nodes[1]}" for lv in levels)
    own_text = (f"the nominal mesh's own discretisation error at the markers is about "
                f"{own:.3g} mm ({own / sigma:.1f}× noise)") if np.isfinite(own) else ""
    if levels[0].p_lack_of_fit >= ALPHA:
        return "none", f"no significant mismatch to explain; {own_text}"
    at_noise = [lv for lv in levels if lv.p_lack_of_fit >= ALPHA]
    if shrinking and (at_noise or (check.extrapolated_p is not None and
                                   check.extrapolated_p >= ALPHA)):
        where = (f"at the noise level from {at_noise[0].nodes[0]}×{at_noise[0].nodes[1]} nodes"
                 if at_noise else f"at the noise level when extrapolated to a converged mesh "
                 f"(RMS {check.extrapolated_rms:.3g} mm)")
        return "dominant", (f"the residual shrinks with refinement ({trail} mm on {meshes} "
                            f"nodes; noise {sigma:.3g} mm) and is {where}: discretisation "
                            f"error, not missing physics — refine the mesh")
    if shrinking and excess[-1] < 0.5 * excess[0]:
        return "contributes", (f"the residual shrinks with refinement ({trail} mm on {meshes} "
                               f"nodes) but not to the noise ({sigma:.3g} mm): the mesh's own "
                               f"error ({own:.3g} mm) is part of the mismatch")
    return "none", (f"refining the mesh does not remove the mismatch ({trail} mm on {meshes} "
                    f"nodes): it is not discretisation error; {own_text}")


# --- is the fitted explanation converged in the mesh? -----------------------------------

#: defect-correction rounds of the explanation's own mesh check: each re-simulates it at
#: the latest values on the refined meshes and refits; they stop once the values hold
#: (within a tenth of a standard error or 2%). The first round refines 2× and 4× (when
#: affordable), later rounds 2× only, extrapolating with the order the first observed
#: (the 4× mesh costs the most)
OWN_CORRECTION_ROUNDS = 6
#: a verified refit whose RMS is more than this times the first fit's is not adopted
VERIFIED_WORSE = 1.25


def mesh_check(best: Fit, ctx: ModelContext, simulator: Simulator, obs: Observations,
               noise: NoiseEstimate, budget: int | None = None,
               correct: bool = True) -> dict | None:
    """Solution verification of the fitted explanation, then a refit that trusts it.

    A missing effect changes how fine a mesh the model needs (a floor that holds the
    curling tip leaves the strip a third of the free strip's discretisation error; a
    compliant clamp lets the clamped region bend), so the nominal model's correction is
    only a first estimate of the explanation's own. With ``correct`` (the default
    diagnosis) the explanation at its fitted values is simulated on its mesh refined 2×
    and 4× (as the nominal was, uncorrected), and refitted on the nominal mesh corrected
    by its own error towards their Richardson limit (a defect-correction iteration, warm
    start). Without (``--no-mesh-correction``: the mesh is taken as it is) it is refitted
    on the mesh refined 2×. ``converged`` when every value moved by less than
    max(2 standard errors, 2%); ``fit`` the verified refit that replaces the first fit
    (a :class:`Fit`, not JSON; None without correction or when not adopted). None when a
    model does not solve."""
    # simulations per refit: a finite-difference jacobian costs one per parameter, so a
    # few Gauss-Newton iterations need several times that
    budget = budget or 6 * (len(best.values) + 1)
    if correct:
        # the first round runs every level the nominal's check could (a corner singularity
        # may move the markers little from 1× to 2× and much from 2× to 4×); later rounds
        # refine 2× only when the first observed a regular order to extrapolate with
        levels = 3 if _affordable(ctx.data) else 2
        refit, values, sims, order = best, best.values, 0, None
        for rounds in range(1, OWN_CORRECTION_ROUNDS + 1):
            fitted = best.candidate.apply(copy.deepcopy(ctx.data), values, ctx)
            first = simulator.run(fitted, corrected=False)
            if first is None:
                return None
            check = _refine_levels(fitted, first, simulator, noise.sigma, levels,
                                   corrected=False)
            check.assess(ctx.recording, obs, noise, order)
            if check.reference is None:
                return None
            if order is None and check.order is not None:
                order, levels = check.order, 2
            state = simulator.correction_state()
            simulator.correct_towards(check.reference, fitted, check.corrections())
            try:
                refit = fit(best.candidate, ctx, simulator, obs, noise.sigma, starts=[values],
                            budget=budget, scan=0)
            finally:
                simulator.restore(state)
            sims += refit.simulations + len(check.simulated)
            if refit.simulated is None or _within(refit.values, values, refit.errors, 0.1):
                break
            values = refit.values
        refit.simulations = sims
        nodes = list(ctx.data["mesh"]["nodes"])
        how = {"levels": check.nodes, "own_error_mm": check.own_error,
               "method": "own mesh correction", "rounds": rounds}
    else:
        fine = refined(ctx.data, 2)
        spec = build_model(fine, ctx.source, ctx.plugins)
        ctx2 = ModelContext(fine, ctx.source, spec, ctx.plugins, ctx.active, ctx.t_start,
                            ctx.t_end, ctx.recording)
        refit = fit(best.candidate, ctx2, simulator, obs, noise.sigma, starts=[best.values],
                    budget=budget, scan=0)
        nodes = list(fine["mesh"]["nodes"])
        how = {"method": "refined mesh"}
    if refit.simulated is None:
        return None
    adopted = correct and refit.rms <= VERIFIED_WORSE * best.rms
    if correct and not adopted:
        # the verification made the fit worse: its reference is not to be trusted (a
        # mesh that does not converge regularly), so the first fit stays the reported one
        how |= {"adopted": False, "rms_first_mm": best.rms}
    return {"nodes": nodes, "values": refit.values, "errors": refit.errors,
            "rms_mm": refit.rms, "simulations": refit.simulations,
            "converged": _within(refit.values, best.values, best.errors, 2.0),
            "fit": refit if adopted else None} | how


def _within(values: dict, old: dict, errors: dict, spread: float) -> bool:
    """Every value within max(``spread`` standard errors, 2%) of ``old``."""
    for k, v in old.items():
        e = errors.get(k, 0.0)
        tol = max(spread * e if np.isfinite(e) else 0.0, 0.02 * abs(v), 1e-12)
        if abs(values[k] - v) > tol:
            return False
    return True


class BeforeAfter:
    """What every diagnosis report quotes, marker or contour: the RMS residual of the
    nominal model (``self.nominal``) and of the best explanation (``self.best``)."""

    @property
    def rms_before(self) -> float:
        return self.nominal.rms

    @property
    def rms_after(self) -> float:
        return self.best.fit.rms if self.best is not None else self.nominal.rms
