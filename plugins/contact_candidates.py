"""Contact as candidate missing physics for ``studyctl diagnose``.

==========================  ==============================================================
candidate                   what it adds (parameters)
==========================  ==============================================================
``self_contact``            ``[[terms]] kind = "self_contact"``: the part's boundary stops
                            at itself (a curling strip meets its own end, or the block it
                            was printed on) — contact stiffness K (N/mm per node, log)
==========================  ==============================================================

It is tried only when the recording shows two parts of the strip that were far apart
as printed coming close — otherwise self-contact cannot act and fitting it would only
spend simulations.
"""

from __future__ import annotations

import numpy as np

import fourdp
from fourdp.diagnose import Candidate, Parameter
from fourdp_plugins.candidates import tables


def _closest_approach(rec, far: float) -> float:
    """The smallest distance (mm), over frames and trials, between two recorded markers
    that were more than ``far`` mm apart as printed (inf if no such pair)."""
    ref = rec.reference
    d_ref = np.linalg.norm(ref[:, None] - ref[None], axis=-1)
    i, j = np.nonzero(np.triu(d_ref > far))
    if i.size == 0:
        return np.inf
    x = rec.positions.reshape(-1, *rec.positions.shape[-2:])         # (frames, markers, dim)
    d = np.linalg.norm(x[:, i] - x[:, j], axis=-1)
    return float(np.nanmin(d)) if np.isfinite(d).any() else np.inf


class SelfContact(Candidate):
    name = "self_contact"
    title = "self-contact (the part stops at itself)"
    explanation = ("The part meets itself — a curling strip's end reaches its other end or "
                   "the block it was printed on — and stops there; the model lets it pass "
                   "through.")
    measurement = ("Film the part from the side where it closes; a shorter strip that does "
                   "not reach itself must then agree with the model without contact.")

    def _thickness(self, ctx) -> float:
        return float(np.ptp(ctx.model.mesh.X[:, 1]))

    def applies(self, ctx):
        if ctx.model.mesh.dim != 2:
            return "self-contact is implemented for 2D models only"
        if any(t.kind == "self_contact" for t in ctx.model.terms):
            return "the model already has self-contact"
        h = self._thickness(ctx)
        if ctx.recording is not None and _closest_approach(ctx.recording, 3.0 * h) > 1.5 * h:
            return ("no two parts of the recorded part that were far apart as printed "
                    "come close: it cannot have touched itself")
        return None

    def parameters(self, ctx):
        k = ctx.stiffness_scale()
        return [Parameter("stiffness", "N/mm", 1e-3 * k, 10.0 * k, k, log=True, nominal=None,
                          description="contact stiffness per boundary node (soft: a "
                                      "compliant surface; no contact in the limit 0)")]

    def apply(self, data, values, ctx):
        data["terms"] = tables(data, "terms") + [{"kind": "self_contact",
                                                   "stiffness": values["stiffness"]}]
        return data

    def describe(self, values):
        return f"self-contact, stiffness {values['stiffness']:.3g} N/mm per node"


@fourdp.hookimpl
def fourdp_register_candidates():
    return [SelfContact]
