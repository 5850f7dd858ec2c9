"""What every material supplies, whatever drives it.

A material plugin subclasses :class:`Material` and fills in ``stimulus_strain``: the free
engineering strain u_i(t) along the material's local axes that a calibration experiment
measures. The core turns it into the paper's eigenstrain ε⁴ᴰ_i = u_i + ½u_i² (eqs. 7–9),
rotates it from the local (print) axes into the model frame, and never needs to know what
the stimulus physically is.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ..config import Table


class Material:
    """Elastic moduli, viscosity and density, plus a stimulus strain history.

    Units: E and viscosity c in MPa and MPa·s, density in tonne/mm³ (water 1e-9).
    ``orientation_deg`` rotates the local axes (print direction) about z. ``delay`` (s,
    ≥ 0) shifts the stimulus onset: the eigenstrain at time t is the one measured at
    t − delay, held at its onset value before it (the stimulus clock starts at 0).
    """

    kind: ClassVar[str] = ""
    #: what the plugin is, in the one-line errors of :mod:`fourdp.plugins.checks`
    plugin_role: ClassVar[str] = "material"

    def __init__(self, name: str, E: float, nu: float, viscosity: float = 0.0,
                 density: float = 1e-9, orientation_deg: float = 0.0, delay: float = 0.0):
        self.name = name
        self.E = float(E)
        self.nu = float(nu)
        self.viscosity = float(viscosity)
        self.density = float(density)
        self.orientation_deg = float(orientation_deg)
        if delay < 0:
            raise ValueError(f"delay must be >= 0, got {delay:g}")
        self.delay = float(delay)

    # -- what the core asks ---------------------------------------------------------------
    def moduli(self, t: float) -> tuple[float, float, float]:
        """(E, ν, c) at time t. Constant by default; thermal materials override it."""
        return self.E, self.nu, self.viscosity

    def stimulus_strain(self, t: float) -> np.ndarray:
        """Free engineering strain (u_x, u_y, u_z) along the local axes at time t."""
        return np.zeros(3)

    def stimulus_strain_rate(self, t: float) -> np.ndarray:
        """d/dt of :meth:`stimulus_strain`; a central difference unless overridden."""
        h = 1e-6 * max(1.0, abs(t))
        return (np.asarray(self.stimulus_strain(t + h), float)
                - np.asarray(self.stimulus_strain(max(t - h, 0.0)), float)) \
            / (t + h - max(t - h, 0.0))

    def eigenstrain(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Green eigenstrain ε⁴ᴰ = u + ½u² along local axes, and its rate (1 + u) u̇,
        with u the free strain at t − delay (held at its onset value u(0) before it)."""
        if self.delay:
            t = t - self.delay
            if t < 0.0:
                u = np.asarray(self.stimulus_strain(0.0), float)
                return u + 0.5 * u * u, np.zeros_like(u)
        u = np.asarray(self.stimulus_strain(t), float)
        du = np.asarray(self.stimulus_strain_rate(t), float)
        return u + 0.5 * u * u, (1.0 + u) * du

    # -- reading from a model file --------------------------------------------------------
    @classmethod
    def from_table(cls, name: str, table: Table, base_dir) -> "Material":
        """Build from a ``[materials.NAME]`` table; subclasses read their extra fields and
        call :meth:`common_fields`, then ``table.finish()`` rejects unknown fields."""
        obj = cls(name, **cls.common_fields(table))
        table.finish()
        return obj

    @staticmethod
    def common_fields(table: Table) -> dict:
        """E > 0, −1 < ν < 0.5, c ≥ 0, ρ > 0, orientation, delay ≥ 0 (s): checked with
        clear errors."""
        return dict(
            E=table.number("E", positive=True),
            nu=table.number("nu", below=0.5, above=-1.0),
            viscosity=table.number("viscosity", 0.0, nonnegative=True),
            density=table.number("density", 1e-9, positive=True),
            orientation_deg=table.number("orientation_deg", 0.0),
            delay=table.number("delay", 0.0, nonnegative=True),
        )

    def describe(self) -> dict:
        d = {"kind": self.kind, "E_MPa": self.E, "nu": self.nu,
             "viscosity_MPa_s": self.viscosity, "density_t_per_mm3": self.density}
        if self.delay:
            d["delay_s"] = self.delay
        return d

