"""Mesh convergence of the bilayer curvature: the SPEC §2 non-locking requirement.

The paper's free bilayer (gel 3 mm on TPU 1 mm, L = 73.81 mm, plane strain) under a
moderate free strain u = 0.05 of the gel (a 72° arc, well into finite rotation). The
curvature of the bottom (TPU) fibre over the central third is measured by a geometric
circle fit. Reference: the Richardson extrapolation of the quad9 sequence 31 × 9,
61 × 17, 121 × 33 (h halved twice), with its observed order of convergence.
"""

from __future__ import annotations

import numpy as np
import pytest

from ._helpers import LENGTH, bilayer_model, fit_curvature, line_nodes, static_final

U = 0.05
MESHES = [("quad9", (31, 9)), ("quad9", (61, 17)), ("quad9", (121, 33)),
          ("quad4", (31, 9)), ("tri3", (31, 9))]


def _curvature(element, nodes):
    model = bilayer_model(U, nodes=nodes, element=element)
    result = static_final(model)
    central = line_nodes(model.mesh, 0.0, (LENGTH / 3, 2 * LENGTH / 3))
    kappa, _ = fit_curvature(result.final[central])
    return kappa


@pytest.fixture(scope="module")
def curvatures():
    return {mesh: _curvature(*mesh) for mesh in MESHES}


@pytest.fixture(scope="module")
def extrapolated(curvatures):
    k1, k2, k3 = (curvatures[("quad9", n)] for n in [(31, 9), (61, 17), (121, 33)])
    ratio = (k1 - k2) / (k2 - k3)
    p = np.log2(ratio)
    k_inf = k3 + (k3 - k2) / (2.0**p - 1.0)
    return k_inf, p


def test_quad9_sequence_converges(curvatures, extrapolated):
    """The quad9 sequence converges monotonically at a clear rate (observed order p > 2)."""
    k_inf, p = extrapolated
    print(f"quad9 observed order p = {p:.2f}, extrapolated curvature {k_inf:.8e} 1/mm")
    assert np.isfinite(p) and p > 2.0
    assert abs(curvatures[("quad9", (121, 33))] / k_inf - 1) < 1e-4


def test_quad9_31x9_within_2_percent(curvatures, extrapolated):
    """SPEC §2: at 31 × 9 nodes the bilayer curvature is within 2% of the converged one."""
    k_inf, _ = extrapolated
    err = curvatures[("quad9", (31, 9))] / k_inf - 1
    print(f"quad9 31x9 curvature error {err:+.3e}")
    assert abs(err) < 0.02


def test_linear_elements_lock(curvatures, extrapolated):
    """quad4 and tri3 at 31 × 9 are both further from the converged curvature than quad9
    (shear locking of linear elements in bending, the reason quad9 is the default)."""
    k_inf, _ = extrapolated
    errs = {el: curvatures[(el, (31, 9))] / k_inf - 1 for el in ("quad9", "quad4", "tri3")}
    print("31x9 curvature errors: " + ", ".join(f"{k} {v:+.3e}" for k, v in errs.items()))
    assert abs(errs["quad4"]) > abs(errs["quad9"])
    assert abs(errs["tri3"]) > abs(errs["quad9"])
    # locking makes the strip too stiff: both under-predict the curvature
    assert errs["quad4"] < 0 and errs["tri3"] < 0
