"""Curvature along the strip: the photo's profile κ(s) against the simulated one.

A shape says more than its distance to the model: where the curvature is not uniform,
where it differs from the model's most, and which causes have a signature along the strip
that fits the difference — a uniform change (a strain or stiffness error, a
through-thickness gradient: all fitted with the FE), a trend from one end to the other (a
thickness or strain varying along the strip), excess at both free ends (free-edge effects
beyond the model's, or the tracer's end artefacts), a bump where the ends touch (contact).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...contours import geometry
from .contact import Contact
from .stations import ContourSimulated

#: samples of the curvature profiles along the strip
PROFILE_SAMPLES = 41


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


def _signatures(u: np.ndarray, ell: float,
                contact_at: tuple[float, float] | None) -> dict:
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

