"""Diagnosis on traced contours: one photo per state, no marker identity (issue 9 item 4).

A traced contour (a Kappa export or an ``x,y`` CSV, :mod:`fourdp.contours.io`) says
where the strip lies in one photo, but not which material point is where. So the
residual is not "marker minus simulated marker" but the **signed point-to-curve
distance** from the contour to the simulated traced line (a face or the mid-line of the
deformed strip, :func:`fourdp.contours.strip_line`) after the rigid registration that
fits best (mirror image allowed: which face is active is not in a photo), located by
the **arc length along the contour**. It is evaluated at stations equally spaced along
the contour — they belong to the photo, not to the model, so nothing needs an identity.
Each simulation is registered afresh (the mirror choice of the nominal model is kept so
that the residual is a smooth function of the parameters).

The workflow reuses the marker diagnosis piece by piece: the stations form a one-frame
pseudo-recording whose "reference coordinate" is the arc length, so the candidate fits
(FE in the loop), BIC ranking, held-out check (every other station) and lack-of-fit test
(a smooth field in s) are the same code. On top, what a shape can say and a marker track
cannot:

* **contact**: whether the photographed strip's ends touch another part of it, and
  whether the simulated strip passes through itself (contact the model leaves out);
* **curvature along the strip**: the photo's curvature profile κ(s) against the
  simulated one — where it is not uniform, where it differs most, and a ranking of
  the causes whose signature along the strip fits the difference (a uniform change: a
  strain or stiffness error or a through-thickness gradient, all fitted with the FE; a
  trend from one end to the other: a thickness or strain varying along the strip;
  excess at both free ends: free-edge effects beyond the model's or the tracer's end
  artefacts; a bump where the ends touch: contact);
* **what one photo per state cannot decide**, in plain words.

The noise level is the tracing accuracy σ (mm or image units): a Kappa curve is a smooth
spline fit, so its points' scatter is not the tracing error; σ must be given (it is an
assumption and the report says so).

``studyctl contours diagnose studies/diagnose_pnipam/diagnose.toml`` diagnoses the
PNIPAM/PDMS states (model and calibrated values from the calibration study) and writes a
report per state; ``studyctl diagnose MODEL.toml CONTOUR.csv --scale S --noise σ`` one
contour against one model file.
"""

from __future__ import annotations

import copy
import json
import math
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..contours import geometry
from ..contours.io import Contour
from ..contours.simulated import strip_line
from ..errors import SolverError, UserError
from ..modelfile import build_model
from ..plugins import plugin_manager
from ..viz.figures import pyplot, save_figure
from .candidates import ModelContext
from .fitting import Fit, fit, nominal_fit
from .ranking import DISTINGUISH, EVIDENCE, BeforeAfter, Ranked, heldout_check, \
    heldout_split, judge, \
    nested, rank
from .recording import Recording
from .residuals import Group, NoiseEstimate, _group, estimate_noise, rms

#: stations along the contour at which the distance is evaluated
STATIONS = 40
#: samples of the curvature profiles along the strip
PROFILE_SAMPLES = 41
#: candidates acting on the time course only: nothing to fit on an equilibrium photo
TIME_COURSE = ("onset_delay", "viscous_retardation", "second_time_constant")
_MIRROR = np.diag([1.0, -1.0])


def is_contour_file(path: str | Path) -> bool:
    """True for a Kappa export or an ``x,y`` CSV (no ``time``/``marker`` columns)."""
    try:
        with open(path, encoding="utf-8-sig") as fh:
            for line in fh:
                text = line.strip()
                if not text or text.startswith("#"):
                    continue
                cells = [c.strip().lower() for c in text.split(",")]
                if any(c.startswith("x-coordinate") for c in cells):
                    return True
                return "x" in cells and "y" in cells and "time" not in cells \
                    and "marker" not in cells
    except (OSError, UnicodeDecodeError):
        return False
    return False


# --- stations and the simulated traced line ---------------------------------------------

def contour_stations(contour: Contour, n: int = STATIONS, t: float = 0.0):
    """(pseudo-recording, arc lengths, points) of ``n`` stations equally spaced along the
    contour. The pseudo-recording has one frame at ``t``, one "marker" per station with
    the arc length as its reference x, and the distance as its only observed coordinate."""
    P = geometry.resample(contour.points, n)
    s = geometry.arclength(P)
    reference = np.column_stack([s, np.zeros(n)])
    positions = np.full((1, 1, n, 2), np.nan)
    positions[..., 0] = 0.0                     # the distance to the line: observed 0
    rec = Recording(np.array([t]), [f"s={v:.3g}" for v in s], reference, positions,
                    ["1"], {"contour": contour.source}, contour.source or "<contour>")
    return rec, s, P


@dataclass
class ContourSimulated:
    """One forward run seen through the contour: distances at the stations and the
    registered photo in the simulation's frame."""

    markers: np.ndarray           # (1, n, 2): [0, i, 0] = −distance (so residual = distance)
    distance: np.ndarray          # (n,) signed distance of each station to the line
    line: np.ndarray              # the simulated traced line (m, 2)
    mid: np.ndarray               # the simulated mid-thickness line
    registered: np.ndarray        # the whole contour in the simulation's frame
    stations: np.ndarray          # the stations in the simulation's frame
    reversed: bool                # the contour runs against the line's direction
    positions: np.ndarray         # final nodal positions
    model: object
    stats: dict


class ContourSimulator:
    """Model tables → distances from the contour's stations to the simulated line."""

    def __init__(self, contour: Contour, stations: np.ndarray, source, plugins,
                 line="convex", reflection: bool = True, length_path: str | None = None,
                 tolerance: float = 0.0):
        self.contour, self.stations = contour, stations
        self.source, self.plugins, self.line = source, plugins, line
        self.reflection = reflection
        self.length_path, self.tolerance = length_path, tolerance
        self.mirrored: bool | None = None       # fixed by the first (nominal) run
        self.simulations = self.failures = 0
        self.wall_time = 0.0

    def _simulate(self, data):
        spec = build_model(data, self.source, self.plugins)
        t0 = _time.perf_counter()
        self.simulations += 1
        try:
            result = spec.model.simulate(spec.times, spec.options)
        except SolverError:
            self.failures += 1
            return None, None, None
        finally:
            self.wall_time += _time.perf_counter() - t0
        return spec, result, strip_line(result.final, spec.model, self.line)

    def run(self, data) -> ContourSimulated | None:
        """Simulate; with ``length_path``, once more at the length that makes the traced
        line as long as the contour (a change of the physics changes the line's stretch;
        the stretch barely depends on the length, so one correction suffices)."""
        spec, result, line = self._simulate(data)
        if spec is None:
            return None
        if self.length_path:
            from ..design import paths
            L0 = paths.get_number(data, self.length_path)
            if abs(geometry.length(line) - self.contour.length) > self.tolerance:
                L1 = self.contour.length * L0 / geometry.length(line)
                spec, result, line = self._simulate(paths.with_values(data,
                                                                      {self.length_path: L1}))
                if spec is None:
                    return None
        P = result.final
        mid = strip_line(P, spec.model, "mid")
        M, S = self.contour.points, self.stations
        if self.mirrored is None:
            reg = geometry.register(M, line, reflection=self.reflection)
            self.mirrored = reg.reflected
        else:
            if self.mirrored:
                M, S = M @ _MIRROR, S @ _MIRROR
            reg = geometry.register(M, line, reflection=False)
        X, full = reg.apply(S), reg.apply(M)
        d = geometry.point_to_curve(X, line).signed
        markers = np.zeros((1, len(d), 2))
        markers[0, :, 0] = -d
        return ContourSimulated(markers, d, line, mid, full, X, bool(reg.reversed_start), P,
                                spec.model, result.stats)


# --- contact and curvature along the strip ----------------------------------------------

def _end_gaps(P: np.ndarray, thickness: float) -> list[tuple[str, float, float]]:
    """For each end of polyline P: (which end, the smallest distance from it to a part of
    the curve farther than max(3 thicknesses, 10% of the length) along it, the arc
    length fraction where that closest part lies)."""
    s = geometry.arclength(P)
    L = s[-1]
    out = []
    for name, end, along in (("first end", P[0], s), ("last end", P[-1], L - s)):
        far = along > max(3 * thickness, 0.1 * L)
        if not np.any(far):
            continue
        dist = np.linalg.norm(P[far] - end, axis=1)
        k = int(np.argmin(dist))
        out.append((name, float(dist[k]), float(s[far][k] / L)))
    return out


def self_crossings(P: np.ndarray) -> list[tuple[float, float]]:
    """Arc-length fractions (s_i/L, s_j/L) of the pairs of non-adjacent segments of
    polyline P that cross each other."""
    P = np.asarray(P, float)
    s = geometry.arclength(P)
    a, b = P[:-1], P[1:]
    out = []
    for i in range(len(a) - 2):
        p, r = a[i], b[i] - a[i]
        q, sv = a[i + 2:], b[i + 2:] - a[i + 2:]
        den = r[0] * sv[:, 1] - r[1] * sv[:, 0]
        ok = np.abs(den) > 1e-15
        qp = q - p
        t = np.where(ok, (qp[:, 0] * sv[:, 1] - qp[:, 1] * sv[:, 0]) / np.where(ok, den, 1), -1)
        u = np.where(ok, (qp[:, 0] * r[1] - qp[:, 1] * r[0]) / np.where(ok, den, 1), -1)
        hit = ok & (t >= 0) & (t < 1) & (u >= 0) & (u < 1)      # half-open: a vertex once
        for j in np.flatnonzero(hit):
            out.append((float(s[i] / s[-1]), float(s[i + 2 + j] / s[-1])))
    return out


@dataclass
class Contact:
    """Contact the model leaves out: the photo's ends touch, the simulation self-crosses."""

    measured_touch: bool
    measured_gap: float                     # smallest end gap in the photo
    measured_where: float                   # s/L of the part an end touches
    measured_end: float                     # s/L of that end (0 or 1)
    simulated_cross: bool                   # the simulated strip passes through itself
    simulated_gap: float                    # smallest end-to-strip distance (mid-line)
    crossings: list = field(default_factory=list)
    thickness: float = 0.0

    @property
    def missing(self) -> bool:
        return self.measured_touch or self.simulated_cross

    def text(self) -> str:
        h = self.thickness
        parts = []
        if self.measured_touch:
            parts.append(f"in the photo an end of the strip touches another part of it (gap "
                         f"{self.measured_gap:.3g} against a strip {h:.3g} thick, at s/L ≈ "
                         f"{self.measured_where:.2f})")
        if self.simulated_cross:
            where = (f" (the mid-line crosses itself at s/L ≈ {self.crossings[0][0]:.2f} and "
                     f"{self.crossings[0][1]:.2f})" if self.crossings else
                     f" (an end lies {self.simulated_gap:.3g} from the mid-line, inside the "
                     f"strip's thickness {h:.3g})")
            parts.append("the simulated strip passes through itself" + where)
        if not parts:
            return ("no contact: the photographed strip's ends stay clear of the rest of it "
                    f"(closest {self.measured_gap:.3g}, strip {h:.3g} thick) and the "
                    "simulated strip does not pass through itself")
        return ("Contact left out of the model: " + "; ".join(parts) + ". A real strip "
                "stops where its faces meet; the model lets them pass, so near the contact "
                "its shape — and any parameter fitted to it — is not to be trusted.")


def contact_check(measured: np.ndarray, sim: ContourSimulated, thickness: float) -> Contact:
    """Touching ends in the photo (within two thicknesses: the trace follows one face,
    so touching faces are a thickness apart, plus tracing error) and self-penetration
    of the simulated strip (its mid-line crosses itself, or an end comes within one
    thickness of the mid-line elsewhere)."""
    gaps = _end_gaps(measured, thickness)
    g = min(gaps, key=lambda x: x[1]) if gaps else ("", float("inf"), float("nan"))
    sgaps = _end_gaps(sim.mid, thickness)
    sg = min((x[1] for x in sgaps), default=float("inf"))
    cross = self_crossings(sim.mid)
    return Contact(g[1] < 2.0 * thickness, g[1], g[2], 0.0 if g[0] == "first end" else 1.0,
                   bool(cross) or sg < thickness, sg, cross, thickness)


def _profile(P: np.ndarray, samples: int = PROFILE_SAMPLES):
    kappa, s = geometry.curvature_profile(P, samples)
    return kappa, s / s[-1]


@dataclass
class Signature:
    """A shape of curvature difference along the strip and the causes that give it."""

    name: str
    causes: str
    explained: float                        # fraction of Σ Δκ² it removes alone
    amplitude: float                        # its least-squares amplitude (1/length)
    z: float = 0.0                          # amplitude / its standard error (tracing)
    detail: str = ""


def _signatures(u: np.ndarray, ell: float, contact_at: float | None) -> dict:
    """Unit shapes along the strip (u = s/L in [0, 1]); ``ell`` is the decay length of an
    end effect as a fraction of the length."""
    ends = np.exp(-u / ell) + np.exp(-(1 - u) / ell)
    shapes = {
        "uniform": (np.ones_like(u), "a uniform change of curvature: a free-strain or "
                    "stiffness scale error, a through-thickness swelling gradient (fitted "
                    "with the FE above)"),
        "trend from one end to the other": (u - 0.5, "a thickness or free strain varying "
                                            "along the strip (a tapered cast, a temperature "
                                            "or cross-linking gradient along it)"),
        "middle against both ends": (np.cos(2 * np.pi * u), "a thickness bulge or dip in the "
                                     "middle of the strip (meniscus at casting)"),
        "both free ends": (ends, "free-end effects beyond the model's own (peeling layers, "
                           "end curl) or the tracer's end artefacts"),
        "one end only": (np.exp(-u / ell) - np.exp(-(1 - u) / ell),
                         "a damaged or cut end, or a tracer artefact at one end"),
    }
    if contact_at is not None:
        at, end = contact_at
        shapes["near the contact"] = (np.exp(-0.5 * ((u - at) / (2 * ell)) ** 2)
                                      + np.exp(-0.5 * ((u - end) / (2 * ell)) ** 2),
                                      "contact between the touching parts (left out of the "
                                      "model)")
    return shapes


@dataclass
class CurvatureAnalysis:
    """The photo's curvature along the strip against the simulation's."""

    u: np.ndarray                           # s/L stations
    measured: np.ndarray                    # κ (1/length), in the simulation's frame
    nominal: np.ndarray
    best: np.ndarray | None
    spread_measured: float                  # std of κ along the strip
    spread_simulated: float
    mean_measured: float
    thirds: list[tuple[str, float, float]]  # (part, measured mean κ, simulated mean κ)
    peak: tuple[float, float]               # (s/L, Δκ) of the largest difference
    signatures: list[Signature]
    uniform: bool                           # the photo's κ is uniform within its noise

    def text(self) -> str:
        m = self.mean_measured
        parts = ", ".join(f"{n} {a:.3g} (model {b:.3g})" for n, a, b in self.thirds)
        if self.uniform:
            head = (f"The photographed curvature is uniform along the strip to within the "
                    f"tracing accuracy (no shape along it beyond 3σ; spread "
                    f"{self.spread_measured:.3g} about a mean of {m:.3g} 1/unit).")
        else:
            ratio = self.spread_measured / max(abs(m), 1e-12)
            head = (f"The photographed curvature is not uniform along the strip: spread "
                    f"{self.spread_measured:.3g} about a mean of {m:.3g} 1/unit "
                    f"({100 * ratio:.0f}%; the model's own spread is "
                    f"{self.spread_simulated:.3g}, from its free ends). Mean curvature by "
                    f"third: {parts}. The largest difference from the "
                    f"{'fitted' if self.best is not None else 'nominal'} model is at s/L ≈ "
                    f"{self.peak[0]:.2f} (Δκ = {self.peak[1]:+.3g}).")
        if self.uniform:
            head += (f" What differs from the model's curvature is largest at s/L ≈ "
                     f"{self.peak[0]:.2f} (Δκ = {self.peak[1]:+.3g}).")
        top = [sg for sg in self.signatures if sg.explained >= 0.2 and sg.z >= 3.0]
        if not top:
            return head + (" No single shape along the strip explains 20% of the "
                           "difference beyond the tracing noise (3σ): it is scattered "
                           "(tracing, or several causes).")
        ranked = "; ".join(f"({i}) {sg.name} — {100 * sg.explained:.0f}%, {sg.z:.1f}σ: {sg.causes}"
                           + (f" [{sg.detail}]" if sg.detail else "")
                           for i, sg in enumerate(top[:4], 1))
        return head + f" Causes of the difference, ranked by how much of it their " \
            f"signature along the strip explains: {ranked}."


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    """Uncentred correlation of two shapes (a constant is a shape too)."""
    return float(a @ b / math.sqrt(max(float(a @ a) * float(b @ b), 1e-300)))


def curvature_analysis(sim_nominal: ContourSimulated, sim_best: ContourSimulated | None,
                       contact: Contact, thickness: float, sigma: float) -> CurvatureAnalysis:
    """Compare κ(s/L) of the registered photo with the simulated traced lines and fit the
    signatures of :func:`_signatures` to the difference, one at a time."""
    ref = sim_best or sim_nominal
    P = ref.registered[::-1] if ref.reversed else ref.registered
    km, u = _profile(P)
    kn, _ = _profile(sim_nominal.line)
    kb = _profile(sim_best.line)[0] if sim_best is not None else None
    diff = km - (kb if kb is not None else kn)
    L = geometry.length(P)
    # a trace accurate to σ resolves curvature to about σ/ℓ² over a band ℓ = 2 thicknesses
    ell = max(2.0 * thickness / L, 0.02)
    kappa_noise = sigma / (2.0 * thickness) ** 2
    shapes = _signatures(u, ell, (contact.measured_where, contact.measured_end)
                         if contact.measured_touch else None)
    total = float(diff @ diff)
    # tracing noise of κ at a station and the number of independent ones (a band ℓ each)
    n_eff = max(1.0 / (2.0 * ell), 1.0)

    def amplitude(shape, y):
        a = float(shape @ y / (shape @ shape))
        return a, abs(a) / (kappa_noise / math.sqrt(n_eff * float(np.mean(shape ** 2))))

    sigs = []
    for name, (shape, causes) in shapes.items():
        a, z = amplitude(shape, diff)
        gain = a * a * float(shape @ shape)
        sigs.append(Signature(name, causes, gain / total if total > 0 else 0.0, a, z))
    sigs.sort(key=lambda sg: -sg.explained)
    # is the photo's own curvature uniform? no non-constant shape significant in it
    uniform = all(amplitude(shape, km - km.mean())[1] < 3.0
                  for name, (shape, _) in shapes.items() if name != "uniform")
    for sg in sigs:               # shapes this photo cannot tell apart along the strip
        alike = [o.name for o in sigs if o is not sg and
                 abs(_corr(shapes[sg.name][0], shapes[o.name][0])) > 0.8]
        if alike:
            sg.detail = "its shape along this strip is nearly that of " + ", ".join(alike) \
                + ": the photo cannot tell them apart"
    thirds = []
    for name, lo, hi in (("first third", 0, 1 / 3), ("middle third", 1 / 3, 2 / 3),
                         ("last third", 2 / 3, 1.0001)):
        sel = (u >= lo) & (u < hi)
        thirds.append((name, float(km[sel].mean()),
                       float((kb if kb is not None else kn)[sel].mean())))
    k = int(np.argmax(np.abs(diff)))
    core = (u > ell) & (u < 1 - ell)             # away from the ends' spline artefacts
    spread = float(np.std(km[core])) if core.sum() > 3 else float(np.std(km))
    return CurvatureAnalysis(u, km, kn, kb, spread, float(np.std((kb if kb is not None
                                                                  else kn)[core])),
                             float(np.mean(km)), thirds, (float(u[k]), float(diff[k])), sigs,
                             uniform)


# --- the contour diagnosis ----------------------------------------------------------------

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
        from .diagnosis import _plain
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


def match_length(data: dict, contour: Contour, source, plugins, line, path: str,
                 passes: int = 2) -> dict:
    """The model tables with the strip length at ``path`` set so that the simulated
    traced line is as long as the contour (the line stretches as the strip deforms)."""
    from ..design import paths
    data = copy.deepcopy(data)
    target = contour.length
    L0 = paths.get_number(data, path)
    for _ in range(passes):
        spec = build_model(data, source, plugins)
        try:
            result = spec.model.simulate(spec.times, spec.options)
        except SolverError as exc:
            raise UserError(f"the nominal model does not solve ({exc})", file=str(source)) \
                from None
        stretch = geometry.length(strip_line(result.final, spec.model, line)) / L0
        L0 = target / stretch
        data = paths.with_values(data, {path: L0})
    return data


def diagnose_contour(data: dict, source, contour: Contour, plugins=None, *, sigma: float,
                     line="convex", candidates: list[str] | None = None,
                     exclude: dict[str, str] | None = None, budget: int = 16,
                     length_path: str | None = "geometry.length", name: str = "",
                     progress=None) -> ContourDiagnosis:
    """Diagnose model tables ``data`` (file ``source``) against a traced ``contour``
    with tracing accuracy ``sigma`` (see the module docstring). ``exclude`` names
    candidates left out with the reason (e.g. gravity normal to the photo plane)."""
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
    from .diagnosis import active_materials
    from .residuals import Observations, residual_field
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
    limits = _limits(contour, contact, curv, best, ranking)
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


def _limits(contour, contact, curv, best, ranking) -> list[str]:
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


# --- report -------------------------------------------------------------------------------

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
    from .report import _f, _groups, _p, _params, _table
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
    from .report import _polys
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


# --- the PNIPAM/PDMS states: a study-like command -------------------------------------------

@dataclass
class ContourStudy:
    source: Path
    study: object                  # fourdp.contours.study.StudySpec
    values: dict                   # calibrated model path → value
    states: list[str]
    sigma: float                   # image units, assumed
    sigma_fraction: float | None   # or a fraction of each strip's thickness
    candidates: list[str] | None
    exclude: dict[str, str]
    budget: int
    out: Path


def load_contour_study(path: str | Path) -> ContourStudy:
    """Read a ``[diagnose]`` file: the calibration study, its calibrated values, the
    states to diagnose, the assumed tracing accuracy and the candidates."""
    from ..config import load_toml
    from ..contours.study import load_study
    path = Path(path)
    top = load_toml(path)
    t = top.table("diagnose")
    here = path.parent
    study_file = here / t.string("study")
    if not study_file.is_file():
        raise t.error("study", f"study file {study_file} not found")
    cal_file = here / t.string("calibration")
    if not cal_file.is_file():
        raise t.error("calibration", f"calibration file {cal_file} not found (write it with "
                      "--write-calibration from the study's JSON result)")
    values = {str(k): float(v) for k, v in load_toml(cal_file).table("values").data.items()}
    states = t.raw("states")
    if not isinstance(states, list) or not states or not all(isinstance(s, str) for s in states):
        raise t.error("states", "must be a list of state names, e.g. [\"c_20C\", \"e_60C\"]")
    sigma = t.number("trace_sigma", None, positive=True)
    frac = t.number("trace_sigma_fraction", None, positive=True)
    if (sigma is None) == (frac is None):
        raise t.error("trace_sigma", "give exactly one of trace_sigma (image units) and "
                      "trace_sigma_fraction (of the strip's thickness)")
    cands = t.raw("candidates", None)
    exclude = {str(k): str(v) for k, v in t.raw("exclude", {}).items()}
    spec = ContourStudy(path, load_study(study_file), values, states, sigma or 0.0, frac,
                        cands, exclude, t.integer("budget", 16, minimum=4),
                        (here / t.string("out", "../../runs/diagnose_pnipam")).resolve())
    t.finish()
    top.finish()
    return spec


def study_states(cs: ContourStudy):
    """(StateData, model tables) of every named state, from the study's data folders."""
    from ..contours.study import Simulator, read_states
    spec = cs.study
    found = {sd.state.name: sd for sd in read_states(spec.train + spec.test, spec.scale)}
    missing = [n for n in cs.states if n not in found]
    if missing:
        raise UserError(f"no state {', '.join(missing)} in the study's folders; allowed: "
                        + ", ".join(sorted(found)), file=str(cs.source), field="states")
    sim = Simulator(spec, plugin_manager())
    return [(found[n], sim.model_data(found[n], cs.values, found[n].length)) for n in cs.states]


def run_contour_study(cs: ContourStudy, plugins=None, progress=None) -> list[ContourDiagnosis]:
    plugins = plugins or plugin_manager()
    out = []
    for sd, data in study_states(cs):
        if progress:
            progress(f"{sd.key}")
        contour = Contour(sd.points, str(sd.state.path), sd.state.name,
                          meta={"ratio": sd.state.ratio, "temperature_C": sd.state.temperature_C})
        thickness = sum(layer["thickness"] for layer in data["geometry"]["layers"])
        sigma = cs.sigma or cs.sigma_fraction * thickness
        d = diagnose_contour(data, cs.study.model_source, contour, plugins, sigma=sigma,
                             line=cs.study.line, candidates=cs.candidates, exclude=cs.exclude,
                             budget=cs.budget, length_path=cs.study.length_path,
                             name=f"{sd.state.name} (ratio {sd.state.ratio:g}:1, "
                                  f"{sd.state.temperature_C:g} °C)")
        write_contour_report(d, cs.out / sd.state.name)
        out.append(d)
    return out


def summary_markdown(results: list[ContourDiagnosis]) -> str:
    rows = ["| state | RMS distance nominal → best | best explanation | contact left out | "
            "curvature uniform | top signature along the strip |",
            "|---|---|---|---|---|---|"]
    for d in results:
        sg = d.curvature.signatures[0]
        rows.append(f"| {d.name} | {d.rms_before:.3g} → {d.rms_after:.3g} | "
                    f"{d.best.name if d.best else '—'} | "
                    f"{'**yes**' if d.contact.missing else 'no'} | "
                    f"{'yes' if d.curvature.uniform else 'no'} | {sg.name} "
                    f"({100 * sg.explained:.0f}%) |")
    return "\n".join(rows) + "\n"


def write_calibration(json_path: str | Path, toml_path: str | Path) -> Path:
    """Write a calibration study's fitted values (its JSON result) as a ``[values]`` table
    of model paths, the form ``[diagnose] calibration`` reads."""
    d = json.loads(Path(json_path).read_text(encoding="utf-8"))
    lines = [f"# Calibrated values of study {d['study']!r}, written by `studyctl contours "
             f"diagnose --write-calibration` from its JSON result.",
             "# Fitted on the train states only; see studies/pnipam_pdms_results.md.", "",
             "[values]"]
    for name, p in d["parameters"].items():
        lines.append(f'"{p["path"]}" = {p["value"]!r}    # {name}')
    path = Path(toml_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
