"""A thermally softening, thermally expanding gel: ``moduli(t)`` and the shared programme.

A temperature-driven material gets its temperature history from the core's one
temperature programme, :class:`fourdp.stimuli.programmes.TemperatureProgramme` (the SMP
and the thermo-responsive hydrogel use it too): points (t s, T K), linear in between and
held outside; ``from_rows(table)`` reads ``programme = [[t, T], ...]`` with one-line
errors, ``from_table(table, instead="ramps" | "ramp")`` that or a list of ramps or one
ramp, ``from_ramps(T_start, ramps)`` and ``ramp(T_start, T_end, duration)`` build others,
and ``T(t)``, ``rate(t)`` and ``T_max(t)`` evaluate it. Here the gel expands freely by
α (T − T_ref) on every axis and softens as E(T) = E e^(−s (T − T_ref)), T_ref = T(0)
(stress-free as printed), with a constant viscosity c, so its time constant c/E(T) grows
as it warms::

    [materials.gel]
    model = "thermal_softening"
    E = 0.3               # MPa at T_ref
    nu = 0.45
    viscosity = 0.03      # MPa·s
    alpha = 2.0e-3        # 1/K, free thermal strain per kelvin
    softening = 0.02      # 1/K
    programme = [[0.0, 293.15], [30.0, 333.15]]   # (s, K): 30 s from 20 °C to 60 °C
"""

from __future__ import annotations

import math

import numpy as np

import fourdp
from fourdp.stimuli.programmes import TemperatureProgramme


class ThermalSoftening(fourdp.Material):
    kind = "thermal_softening"

    def __init__(self, name, *, alpha, softening, programme, **common):
        super().__init__(name, **common)
        self.alpha, self.softening, self.programme = alpha, softening, programme
        self.T_ref = programme.T(0.0)

    def moduli(self, t: float) -> tuple[float, float, float]:
        """(E, ν, c) at time t — asked once per material and step (and output) time."""
        dT = self.programme.T(t) - self.T_ref
        return self.E * math.exp(-self.softening * dT), self.nu, self.viscosity

    def stimulus_strain(self, t: float) -> np.ndarray:
        return np.full(3, self.alpha * (self.programme.T(t) - self.T_ref))

    def stimulus_strain_rate(self, t: float) -> np.ndarray:
        """Exact, for the ``paper`` integrator (the implicit one does not use it)."""
        return np.full(3, self.alpha * self.programme.rate(t))

    @classmethod
    def from_table(cls, name, table, base_dir):
        common = cls.common_fields(table)
        obj = cls(name, alpha=table.number("alpha"),
                  softening=table.number("softening", nonnegative=True),
                  programme=TemperatureProgramme.from_rows(table), **common)
        table.finish()
        return obj


@fourdp.hookimpl
def fourdp_register_materials():
    return [ThermalSoftening]
