"""Passive elastomer (TPU, PDMS): elastic and viscous, with no stimulus strain.

    [materials.tpu]
    model = "elastomer"
    E = 12.0          # MPa, a soft printed TPU
    nu = 0.3
    viscosity = 0.0   # MPa·s
    density = 1.2e-9  # tonne/mm³
"""

from __future__ import annotations

import fourdp


class Elastomer(fourdp.Material):
    kind = "elastomer"


@fourdp.hookimpl
def fourdp_register_materials():
    return [Elastomer]
