"""A light-driven contracting material, as a one-file fourdp plugin.

A photo-responsive liquid-crystal elastomer (or a spiropyran hydrogel) contracts along
its director while it is lit and relaxes when the light goes off. First-order kinetics
toward an intensity-dependent equilibrium strain:

    u_eq(I) = u_sat · I / (I + I_half)                (u_sat < 0: contraction)
    lit,   t_on ≤ t ≤ t_off:  u(t) = u_eq (1 − e^(−(t − t_on)/τ))
    dark,  t > t_off:         u(t) = u(t_off) e^(−(t − t_off)/τ_back)

The strain acts along the local x axis (the print direction / director, turned with
``orientation_deg``); y and z stay free of stimulus strain. Units: s, mW/cm², MPa.

    [materials.lce]
    model = "light_contraction"
    E = 1.5               # MPa
    nu = 0.45
    u_sat = -0.2          # saturation strain along the director (< 0: contraction)
    intensity = 100.0     # mW/cm²
    I_half = 50.0         # mW/cm²: half of u_sat at this intensity
    tau = 5.0             # s, while lit
    tau_back = 20.0       # s, in the dark (optional, default tau)
    t_on = 0.0            # s (optional)
    t_off = 30.0          # s (optional, default: never off)

Load it with ``studyctl --plugins DIR ...`` (DIR holds this file), the
``FOURDP_PLUGINS`` path list, or ``plugins = ["light_contraction.py"]`` in a study file.
"""

from __future__ import annotations

import math

import numpy as np

import fourdp


class LightContraction(fourdp.Material):
    kind = "light_contraction"          # the name a model file's `model = "..."` uses

    def __init__(self, name, *, u_sat, intensity, I_half, tau, tau_back=None, t_on=0.0,
                 t_off=math.inf, **common):
        super().__init__(name, **common)
        self.u_eq = u_sat * intensity / (intensity + I_half)
        self.tau, self.tau_back = tau, tau if tau_back is None else tau_back
        self.t_on, self.t_off = t_on, t_off

    def _u(self, t: float) -> tuple[float, float]:
        """(u, du/dt) along the director at time t."""
        if t <= self.t_on:
            return 0.0, 0.0
        if t <= self.t_off:
            e = math.exp(-(t - self.t_on) / self.tau)
            return self.u_eq * (1.0 - e), self.u_eq * e / self.tau
        u_off = self.u_eq * (1.0 - math.exp(-(self.t_off - self.t_on) / self.tau))
        e = math.exp(-(t - self.t_off) / self.tau_back)
        return u_off * e, -u_off * e / self.tau_back

    def stimulus_strain(self, t: float) -> np.ndarray:
        return np.array([self._u(t)[0], 0.0, 0.0])

    def stimulus_strain_rate(self, t: float) -> np.ndarray:
        return np.array([self._u(t)[1], 0.0, 0.0])

    @classmethod
    def from_table(cls, name, table, base_dir):
        """Every field checked with a one-line error naming it (``table.number``)."""
        common = cls.common_fields(table)
        u_sat = table.number("u_sat", below=0.0)
        kw = dict(u_sat=u_sat, intensity=table.number("intensity", nonnegative=True),
                  I_half=table.number("I_half", positive=True),
                  tau=table.number("tau", positive=True),
                  tau_back=table.number("tau_back", None, positive=True),
                  t_on=table.number("t_on", 0.0, nonnegative=True),
                  t_off=table.number("t_off", None))
        if kw["t_off"] is None:
            kw["t_off"] = math.inf                  # the light stays on
        if u_sat <= -1.0:
            raise table.error("u_sat", f"must be > -1 (a strain of -1 is zero length), "
                              f"got {u_sat:g}")
        if kw["t_off"] <= kw["t_on"]:
            raise table.error("t_off", f"must be after t_on = {kw['t_on']:g} s, got "
                              f"{kw['t_off']:g}")
        table.finish()
        return cls(name, **kw, **common)

    def describe(self) -> dict:
        return super().describe() | {"u_eq": self.u_eq, "tau_s": self.tau,
                                     "tau_back_s": self.tau_back}


@fourdp.hookimpl
def fourdp_register_materials():
    return [LightContraction]
