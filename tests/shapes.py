"""Shapes the contact tests share: a strip curled so far that it passes through itself."""

from __future__ import annotations

import numpy as np

import fourdp
from fourdp_plugins.terms import SelfContact


def self_penetrating_curl(dim: int = 2, element: str = "quad9"):
    """A 60 × 2 mm strip (3D: 2 mm wide, hex8 31 × 3 × 2) with a self-contact term (k = 5
    N/mm) and a displacement that curls it by 1.1 turns about z, its radius shrinking
    along it, so that its end passes into its start: (term, u)."""
    if dim == 2:
        mesh = fourdp.strip_mesh(60.0, [("a", 2.0)], nodes=(61, 5), element=element)
    else:
        mesh = fourdp.strip_mesh(60.0, [("a", 2.0)], nodes=(31, 3, 2), element="hex8",
                                 width=2.0)
    model = fourdp.Model(mesh)
    model.set_subregion("a", fourdp.Material("a", E=1.0, nu=0.3))
    term = SelfContact(5.0, exclude=3.0, depth=1.0)
    model.add_term(term)
    X = mesh.X
    R0 = 60.0 / (2 * np.pi * 1.1)
    theta = X[:, 0] / R0
    r = R0 + X[:, 1] - 1.8 * X[:, 0] / 60.0
    x = np.column_stack([-r * np.sin(theta), -r * np.cos(theta), *X[:, 2:].T])
    return term, (x - X).ravel()
