"""Exact large rotations: the paper's free bilayer curls into a ring and beyond.

Gel 3 mm on TPU 1 mm, L = 73.81 mm, E 0.3 / 12 MPa, ν 0.45 / 0.3, plane strain, swelling
in x and y, first-order kinetics u(t) = u∞(1 − e^(−t/2 s)) run to 20 s (as the paper's
Fig. 2(b)). References: the SPEC §4 cross-code computation (an independent plane-strain
code closes the ring at u∞ ≈ 0.307 on 31 × 9 nodes and 0.3015 on 121 × 25) and the
geometry of a ring (a closed circle of perimeter P has curvature 2π/P).
"""

from __future__ import annotations

import numpy as np
import pytest

import fourdp
from fourdp_plugins.hydrogel import Hydrogel

from ._helpers import (E_GEL, E_TPU, LAYERS, LENGTH, NU_GEL, NU_TPU, fit_curvature,
                       line_nodes, polyline_length, sorted_set, turning_angle)


def _curl(u_inf, nodes):
    mesh = fourdp.strip_mesh(LENGTH, list(LAYERS), nodes=nodes, element="quad9")
    model = fourdp.Model(mesh)
    model.set_subregion("tpu", fourdp.Material("tpu", E=E_TPU, nu=NU_TPU))
    model.set_subregion("gel", Hydrogel("gel", E=E_GEL, nu=NU_GEL, viscosity=0.03,
                                        u_inf=[u_inf] * 3, tau=2.0))
    result = model.simulate(np.linspace(0.0, 20.0, 11))
    assert np.all(np.isfinite(result.positions))
    return mesh, result


def _chord(mesh, x):
    b, t = sorted_set(mesh, "bottom"), sorted_set(mesh, "top")
    return 0.5 * (np.linalg.norm(x[b[-1]] - x[b[0]]) + np.linalg.norm(x[t[-1]] - x[t[0]]))


@pytest.mark.parametrize("u_inf, nodes", [(0.307, (31, 9)), (0.3015, (121, 25))],
                         ids=["31x9", "121x25"])
def test_ring_closes(u_inf, nodes):
    """At the cross-code u∞ the strip closes into a ring: chord l_d < 1 mm (of 73.81 mm), the
    bottom edge turns by nearly a full circle, and the ring is round: the bottom fibre's
    fitted curvature (central third) times its deformed length is 2π within 2%."""
    mesh, result = _curl(u_inf, nodes)
    x = result.final
    chord = _chord(mesh, x)
    bottom = sorted_set(mesh, "bottom")
    turn = np.degrees(abs(turning_angle(x[bottom])))
    kappa, _ = fit_curvature(x[line_nodes(mesh, 0.0, (LENGTH / 3, 2 * LENGTH / 3))])
    perimeter = polyline_length(x[bottom])
    roundness = kappa * perimeter / (2 * np.pi)
    print(f"ring {nodes}: chord {chord:.3f} mm, bottom turning {turn:.1f} deg, "
          f"kappa*P/2pi {roundness:.4f}, bottom length change {perimeter / LENGTH - 1:+.4f}")
    assert chord < 1.0
    # the first-to-last segment turning of a closed N-segment polygon is 360(1 − 1/N)
    n_seg = bottom.size - 1
    assert 360 * (1 - 1 / n_seg) - 15 < turn < 360 + 5
    assert abs(roundness - 1) < 0.02
    # and at the start of the swelling it was nowhere near closed
    assert _chord(mesh, result.positions[1]) > 0.3 * LENGTH


def test_curls_past_full_ring():
    """u∞ = 0.45 curls the strip past a full ring (the model has no contact, so it passes
    through itself): the bottom edge turns by more than 360°, Newton copes (a finite result),
    the stiff TPU bottom edge changes length by less than 5% while the gel's top edge, the
    outer fibre, stretches by more than the gel's free strain."""
    u_inf = 0.45
    mesh, result = _curl(u_inf, (31, 9))
    x = result.final
    bottom, top = sorted_set(mesh, "bottom"), sorted_set(mesh, "top")
    turn = np.degrees(abs(turning_angle(x[bottom])))
    d_bottom = polyline_length(x[bottom]) / LENGTH - 1
    d_top = polyline_length(x[top]) / LENGTH - 1
    print(f"past ring: bottom turning {turn:.1f} deg, bottom length {d_bottom:+.4f}, "
          f"top length {d_top:+.4f}, steps {result.stats['steps']}")
    assert turn > 360.0
    assert abs(d_bottom) < 0.05
    assert d_top > (1 + u_inf) * (1 - np.exp(-10.0)) - 1
    # the turning grows monotonically through the run (no snap-back)
    turns = [abs(turning_angle(p[bottom])) for p in result.positions]
    assert np.all(np.diff(turns) > -1e-9)
