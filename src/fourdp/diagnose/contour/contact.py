"""Contact the model leaves out, as a shape shows it (a marker track cannot).

Whether the photographed strip's ends touch another part of it, and whether the simulated
strip passes through itself: a real strip stops where its faces meet, the model lets them
pass, so near a contact the simulated shape — and any parameter fitted to it — is not to
be trusted, and the diagnosis says so.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...contours import geometry
from .stations import ContourSimulated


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

