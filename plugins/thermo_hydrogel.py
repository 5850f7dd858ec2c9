"""Temperature-driven hydrogel (PNIPAM and the like): free strain as a function of T.

A thermo-responsive gel swells below its lower critical solution temperature (LCST,
about 32 °C for PNIPAM) and expels water above it. Its free (unconstrained) engineering
strain is a function of temperature, f(T), given either

* ``law = "logistic"`` — a smooth swelling law around the transition::

      f(T) = u_high + (u_low − u_high) / (1 + exp((T − T_c)/w))

  u_low at T ≪ T_c (swollen), u_high at T ≫ T_c (collapsed), midpoint T_c, width w (K);
* ``law = "table"`` — measured or calibrated points ``table = [[T, u], ...]`` (K, −),
  interpolated linearly and held constant outside the table.

The stimulus is a temperature programme T(t) — a linear ramp from ``T_start`` to
``T_end`` over ``ramp`` seconds (then held), or ``programme = [[t, T], ...]`` (s, K),
interpolated linearly and held after its last point. The part is **stress-free as
prepared, at the programme's start temperature**, so the free strain the core turns into
the eigenstrain ε⁴ᴰ = u + ½u² is counted from there::

      u(t) = f(T(t)) − f(T(0))          the same on all three local axes (isotropic)

An equilibrium state at temperature T therefore needs only the final temperature: any
programme that ends at T gives the same quasi-static shape (the gel has no memory here).

Optionally the modulus follows the transition as well (a collapsed gel is stiffer than a
swollen one): with ``E_high`` given, E(T) = E_high + (E − E_high)/(1 + exp((T − T_c)/w)),
so ``E`` is the swollen-state modulus; this needs ``T_c`` and ``width`` (also with the
table law, where they describe only the modulus).

    [materials.pnipam]
    model = "thermo_hydrogel"
    E = 0.1             # MPa (swollen state)
    nu = 0.4
    law = "logistic"
    u_low = 0.05        # free strain well below T_c (relative to any fixed reference)
    u_high = -0.05      # free strain well above T_c
    T_c = 305.15        # K (32 °C)
    width = 2.0         # K
    T_start = 318.15    # K: preparation temperature (stress-free, as printed)
    T_end = 293.15      # K: the final temperature
    ramp = 1.0          # s
"""

from __future__ import annotations

import numpy as np

import fourdp
from fourdp.stimuli.programmes import TemperatureProgramme
from fourdp.errors import UserError


# --- the laws: pure functions -----------------------------------------------------------

def logistic_strain(T, u_low: float, u_high: float, T_c: float, width: float):
    """f(T) = u_high + (u_low − u_high)/(1 + e^((T − T_c)/w)); u_low as T → −∞."""
    x = np.clip((np.asarray(T, float) - T_c) / width, -700.0, 700.0)
    return u_high + (u_low - u_high) / (1.0 + np.exp(x))


def logistic_slope(T, u_low: float, u_high: float, T_c: float, width: float):
    """df/dT of :func:`logistic_strain`."""
    x = np.clip((np.asarray(T, float) - T_c) / width, -700.0, 700.0)
    e = np.exp(-np.abs(x))            # symmetric, overflow-free form of e^x/(1 + e^x)²
    return -(u_low - u_high) / width * e / (1.0 + e) ** 2


def table_strain(T, temperatures, strains):
    """Linear interpolation through (T_k, u_k), held constant outside."""
    return np.interp(T, temperatures, strains)


def table_slope(T, temperatures, strains) -> float:
    """df/dT of :func:`table_strain` (0 outside; the right-hand slope at a knot)."""
    t = np.asarray(temperatures, float)
    if T < t[0] or T >= t[-1]:
        return 0.0
    k = int(np.clip(np.searchsorted(t, T, side="right") - 1, 0, len(t) - 2))
    return float((strains[k + 1] - strains[k]) / (t[k + 1] - t[k]))


# --- the temperature programme ----------------------------------------------------------

# --- the material -----------------------------------------------------------------------

class ThermoHydrogel(fourdp.Material):
    """A gel whose free strain follows the temperature (module docstring)."""

    kind = "thermo_hydrogel"

    def __init__(self, name, *, programme: TemperatureProgramme, law: str = "logistic",
                 u_low: float = 0.0, u_high: float = 0.0, T_c: float | None = None,
                 width: float | None = None, table=None, E_high: float | None = None,
                 **common):
        super().__init__(name, **common)
        if law not in ("logistic", "table"):
            raise UserError(f"unknown law {law!r}; allowed: logistic, table")
        self.law = law
        self.programme = programme
        self.u_low, self.u_high = float(u_low), float(u_high)
        self.T_c = None if T_c is None else float(T_c)
        self.width = None if width is None else float(width)
        if law == "logistic" or E_high is not None:
            if self.T_c is None or self.width is None:
                raise UserError("the logistic law (and E_high) needs T_c and width (K)")
            if self.T_c <= 0 or self.width <= 0:
                raise UserError("T_c and width are in K and must be > 0")
        if law == "table":
            data = np.asarray(table, float)
            if data.ndim != 2 or data.shape[1] != 2 or len(data) < 2:
                raise UserError("table must be at least two [T, u] pairs")
            if np.any(np.diff(data[:, 0]) <= 0):
                raise UserError("table temperatures must be strictly increasing")
            if np.any(data[:, 1] <= -1.0):
                raise UserError("table strains must be > -1")
            self.temperatures, self.strains = data[:, 0].copy(), data[:, 1].copy()
        self.E_high = None if E_high is None else float(E_high)
        if self.E_high is not None and self.E_high <= 0:
            raise UserError(f"E_high must be > 0 MPa, got {self.E_high:g}")
        self.T_ref = programme.T(0.0)
        self.f_ref = self.free_strain_at(self.T_ref)

    # the law in T
    def free_strain_at(self, T) -> np.ndarray | float:
        """f(T): the law itself (not counted from the start of the programme)."""
        if self.law == "logistic":
            return logistic_strain(T, self.u_low, self.u_high, self.T_c, self.width)
        return table_strain(T, self.temperatures, self.strains)

    def _slope(self, T: float) -> float:
        if self.law == "logistic":
            return float(logistic_slope(T, self.u_low, self.u_high, self.T_c, self.width))
        return table_slope(T, self.temperatures, self.strains)

    def temperature(self, t: float) -> float:
        return self.programme.T(t)

    # what the core asks
    def stimulus_strain(self, t: float) -> np.ndarray:
        u = float(self.free_strain_at(self.programme.T(t))) - float(self.f_ref)
        return np.full(3, u)

    def stimulus_strain_rate(self, t: float) -> np.ndarray:
        T = self.programme.T(t)
        return np.full(3, self._slope(T) * self.programme.rate(t))

    def moduli(self, t: float) -> tuple[float, float, float]:
        if self.E_high is None:
            return self.E, self.nu, self.viscosity
        E = float(logistic_strain(self.programme.T(t), self.E, self.E_high, self.T_c,
                                  self.width))
        return E, self.nu, self.viscosity

    @classmethod
    def from_table(cls, name, table, base_dir):
        common = cls.common_fields(table)
        law = table.string("law", "logistic", choices=("logistic", "table"))
        kw: dict = dict(law=law)
        kw["T_c"] = table.number("T_c", None, positive=True)
        kw["width"] = table.number("width", None, positive=True)
        kw["E_high"] = table.number("E_high", None, positive=True)
        if law == "logistic":
            for key in ("T_c", "width"):
                if kw[key] is None:
                    raise table.error(key, "is required by law = \"logistic\" (K)")
            kw["u_low"] = table.number("u_low", above=-1.0)
            kw["u_high"] = table.number("u_high", above=-1.0)
        else:
            rows = table.raw("table")
            if not (isinstance(rows, list) and len(rows) >= 2 and all(
                    isinstance(r, list) and len(r) == 2 and all(
                        isinstance(v, (int, float)) and not isinstance(v, bool) for v in r)
                    for r in rows)):
                raise table.error("table", "must be at least two [temperature K, strain] "
                                  "pairs")
            data = np.array(rows, float)
            if np.any(np.diff(data[:, 0]) <= 0):
                raise table.error("table", "temperatures (first column) must be strictly "
                                  "increasing")
            if np.any(data[:, 1] <= -1.0):
                raise table.error("table", "strains (second column) must be > -1")
            kw["table"] = data
        if kw["E_high"] is not None:
            for key in ("T_c", "width"):
                if kw[key] is None:
                    raise table.error(key, "is required with E_high (the modulus follows "
                                      "the transition)")
        prog = TemperatureProgramme.from_table(table, instead="ramp")
        try:
            obj = cls(name, programme=prog, **kw, **common)
        except UserError as exc:
            raise table.error(None, exc.message) from None
        table.finish()
        return obj

    def describe(self) -> dict:
        d = super().describe()
        d.update(law=self.law, T_start_K=self.T_ref,
                 T_end_K=float(self.programme.temperatures[-1]))
        if self.law == "logistic":
            d.update(u_low=self.u_low, u_high=self.u_high, T_c_K=self.T_c,
                     width_K=self.width)
        else:
            d.update(table=[[float(T), float(u)] for T, u in zip(self.temperatures,
                                                                   self.strains)])
        if self.E_high is not None:
            d.update(E_high_MPa=self.E_high, T_c_K=self.T_c, width_K=self.width)
        return d


@fourdp.hookimpl
def fourdp_register_materials():
    return [ThermoHydrogel]
