"""Shape-memory polymer (SMP) under a thermal programme: frozen-fraction phase model.

The paper's discussion proposes an SMP block whose E, ν and free strains under a thermal
stimulus feed the same framework; this plugin gives those strains and the modulus from a
temperature programme, with the phase-evolution picture of Liu et al. (2006, Int. J.
Plasticity 22, 279–313) that later models of printed SMPs build on: the polymer is a
mixture of a *frozen* (glassy) phase, which holds the strain stored when the part was
programmed, and an *active* (rubbery) phase. The temperature T(t) is uniform in the part
(no heat conduction) and follows the programme. With T_0 = T(0):

frozen fraction (a smooth step around T_g of width w; Liu et al. fit the power law
1 − 1/(1 + c_f (T_h − T)^n) instead, which needs the programming temperature T_h)::

    φ_f(T) = ½ [1 − tanh((T − T_g)/w)]                1 (glassy) … 0 (rubbery)

modulus: the two phases in series (Liu et al.'s ε = φ_f ε_f + (1 − φ_f) ε_a)::

    1/E(T) = φ_f(T)/E_g + (1 − φ_f(T))/E_r             E_g at T ≪ T_g, E_r at T ≫ T_g

stored strain: the programmed strain ε_pre (along the local axes) is held by the frozen
phase and released as it melts; a released strain is not stored again on cooling
without load, so the stored fraction follows the highest temperature reached so far::

    ε_s(t) = ε_pre · φ_f(T_max(t)) / φ_f(T_0),          T_max(t) = max_{s ≤ t} T(s)

thermal expansion, α mixed like the phases (closed form of the integral)::

    ε_th(t) = ∫_{T_0}^{T(t)} [φ_f α_g + (1 − φ_f) α_r] dT'
            = α_r (T − T_0) + (α_g − α_r) [Φ(T) − Φ(T_0)],  Φ(T) = ½[T − w ln cosh((T − T_g)/w)]

free strain (the part's reference configuration is the programmed, as-printed shape;
full recovery returns each axis to 1/(1 + ε_pre) of it)::

    1 + u_i(t) = (1 + ε_th(t)) (1 + ε_s,i(t)) / (1 + ε_pre,i)

``moduli(t)`` returns (E(T(t)), ν, c); the core turns u_i into the eigenstrain
u + ½u² as for every material. The material is a pure function of the programme: state in
(t), state out (E, u) — the only memory, T_max, is a function of the programme itself.

    [materials.smp]
    model = "smp"
    E_glassy = 1000.0         # MPa, T ≪ T_g
    E_rubbery = 5.0           # MPa, T ≫ T_g
    nu = 0.4
    viscosity = 0.5           # MPa·s (constant c: τ = c/E grows on heating)
    density = 1.15e-9         # tonne/mm³
    T_g = 333.15              # K, glass transition (the frozen fraction's midpoint)
    transition_width = 6.0    # K, w
    alpha_glassy = 1.0e-4     # 1/K
    alpha_rubbery = 2.5e-4    # 1/K
    pre_strain = [0.2, -0.087, -0.087]   # programmed engineering strain (x, y, z), or one number
    programme = [[0.0, 298.15], [10.0, 298.15], [70.0, 358.15], [130.0, 358.15]]  # (s, K)
    # or: T_start = 298.15 and ramps = [{ hold = 10.0 }, { to = 358.15, rate = 1.0 }, { hold = 60.0 }]

The programme is interpolated linearly and held after its last point.
"""

from __future__ import annotations

import numpy as np

import fourdp
from fourdp.stimuli.programmes import TemperatureProgramme as Programme
from fourdp.errors import UserError


# --- the law: pure functions ------------------------------------------------------------

def frozen_fraction(T, T_g: float, width: float):
    """φ_f(T) = ½[1 − tanh((T − T_g)/w)]."""
    return 0.5 * (1.0 - np.tanh((np.asarray(T, float) - T_g) / width))


def modulus(T, E_glassy: float, E_rubbery: float, T_g: float, width: float):
    """E(T) of the frozen and active phases in series (Reuss)."""
    phi = frozen_fraction(T, T_g, width)
    return 1.0 / (phi / E_glassy + (1.0 - phi) / E_rubbery)


def _log_cosh(x):
    x = np.abs(np.asarray(x, float))
    return x + np.log1p(np.exp(-2.0 * x)) - np.log(2.0)


def thermal_strain(T, T0: float, alpha_glassy: float, alpha_rubbery: float, T_g: float,
                   width: float):
    """ε_th = ∫_{T0}^{T} [φ_f α_g + (1 − φ_f) α_r] dT' (closed form)."""
    def Phi(x):
        return 0.5 * (np.asarray(x, float) - width * _log_cosh((np.asarray(x, float) - T_g)
                                                                / width))
    return alpha_rubbery * (np.asarray(T, float) - T0) + \
        (alpha_glassy - alpha_rubbery) * (Phi(T) - Phi(T0))


def free_strain(T, T_max, T0: float, pre_strain, *, T_g: float, width: float,
                alpha_glassy: float, alpha_rubbery: float) -> np.ndarray:
    """u_i = (1 + ε_th)(1 + ε_pre,i φ_f(T_max)/φ_f(T0))/(1 + ε_pre,i) − 1 (module docstring)."""
    pre = np.asarray(pre_strain, float)
    stored = pre * frozen_fraction(T_max, T_g, width) / frozen_fraction(T0, T_g, width)
    eth = thermal_strain(T, T0, alpha_glassy, alpha_rubbery, T_g, width)
    return (1.0 + eth) * (1.0 + stored) / (1.0 + pre) - 1.0


# --- the temperature programme ----------------------------------------------------------

# --- the material -----------------------------------------------------------------------

class ShapeMemoryPolymer(fourdp.Material):
    """A programmed SMP heated (or cooled) along a temperature programme (module docstring)."""

    kind = "smp"

    def __init__(self, name, *, E_glassy, E_rubbery, nu, T_g, transition_width,
                 programme: Programme, pre_strain=(0.0, 0.0, 0.0), alpha_glassy=0.0,
                 alpha_rubbery=0.0, viscosity=0.0, density=1e-9, orientation_deg=0.0):
        super().__init__(name, E=E_glassy, nu=nu, viscosity=viscosity, density=density,
                         orientation_deg=orientation_deg)
        if not E_glassy >= E_rubbery > 0:
            raise UserError(f"need E_glassy >= E_rubbery > 0, got {E_glassy:g} and "
                            f"{E_rubbery:g} MPa")
        if transition_width <= 0:
            raise UserError(f"transition_width must be > 0 K, got {transition_width:g}")
        lo, hi = programme.temperatures.min(), programme.temperatures.max()
        if not lo <= T_g <= hi:
            raise UserError(f"T_g = {T_g:g} K lies outside the programme's temperatures "
                            f"[{lo:g}, {hi:g}] K: the part never crosses its transition")
        self.E_glassy, self.E_rubbery = float(E_glassy), float(E_rubbery)
        self.T_g, self.width = float(T_g), float(transition_width)
        self.alpha_glassy, self.alpha_rubbery = float(alpha_glassy), float(alpha_rubbery)
        self.pre_strain = np.broadcast_to(np.asarray(pre_strain, float), (3,)).copy()
        if np.any(self.pre_strain <= -1):
            raise UserError("pre_strain must be > -1 on every axis")
        self.programme = programme
        self.T0 = programme.T(0.0)

    def temperature(self, t: float) -> float:
        return self.programme.T(t)

    def frozen_fraction(self, t: float) -> float:
        return float(frozen_fraction(self.temperature(t), self.T_g, self.width))

    def moduli(self, t: float) -> tuple[float, float, float]:
        E = float(modulus(self.temperature(t), self.E_glassy, self.E_rubbery, self.T_g,
                          self.width))
        return E, self.nu, self.viscosity

    def stimulus_strain(self, t: float) -> np.ndarray:
        return free_strain(self.programme.T(t), self.programme.T_max(t), self.T0,
                           self.pre_strain, T_g=self.T_g, width=self.width,
                           alpha_glassy=self.alpha_glassy, alpha_rubbery=self.alpha_rubbery)

    @classmethod
    def from_table(cls, name, table, base_dir):
        kw = dict(
            E_glassy=table.number("E_glassy", positive=True),
            E_rubbery=table.number("E_rubbery", positive=True),
            nu=table.number("nu", below=0.5, above=-1.0),
            viscosity=table.number("viscosity", 0.0, nonnegative=True),
            density=table.number("density", 1e-9, positive=True),
            orientation_deg=table.number("orientation_deg", 0.0),
            T_g=table.number("T_g", positive=True),
            transition_width=table.number("transition_width", positive=True),
            alpha_glassy=table.number("alpha_glassy", 0.0),
            alpha_rubbery=table.number("alpha_rubbery", 0.0),
        )
        if kw["E_rubbery"] > kw["E_glassy"]:
            raise table.error("E_rubbery", f"must not exceed E_glassy = {kw['E_glassy']:g} MPa "
                              f"(the glassy phase is the stiffer), got {kw['E_rubbery']:g}")
        pre = table.vector("pre_strain", [0.0], check=lambda v: v > -1.0, what="> -1")
        if len(pre) not in (1, 3):
            raise table.error("pre_strain", "must be one number (all axes) or three (x, y, z)")
        kw["pre_strain"] = pre * 3 if len(pre) == 1 else pre
        prog = Programme.from_table(table, instead="ramps")
        try:
            obj = cls(name, programme=prog, **kw)
        except UserError as exc:
            key = "T_g" if "T_g" in exc.message else None
            raise table.error(key, exc.message) from None
        table.finish()
        return obj

    def describe(self) -> dict:
        d = super().describe()
        d.update(E_glassy_MPa=self.E_glassy, E_rubbery_MPa=self.E_rubbery, T_g_K=self.T_g,
                 transition_width_K=self.width, alpha_glassy_per_K=self.alpha_glassy,
                 alpha_rubbery_per_K=self.alpha_rubbery, pre_strain=self.pre_strain.tolist(),
                 programme_points=len(self.programme.times))
        return d


@fourdp.hookimpl
def fourdp_register_materials():
    return [ShapeMemoryPolymer]
