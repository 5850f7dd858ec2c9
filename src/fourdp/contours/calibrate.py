"""Calibrating a study's parameters on its train states, with the FE model in the loop.

1. a **warm start** from the thick-bilayer closed form (Timoshenko, plane strain:
   E/(1−ν²)), when the parameters are per-temperature strains plus one modulus: the
   strains follow in closed form for each modulus ratio, the ratio by a 1-D search;
2. **least squares** (scipy ``least_squares``, trust region, finite differences with the
   sparsity pattern: a strain at temperature T moves only the states at T, so one
   Jacobian costs two sets of simulations whatever the number of temperatures) on the
   residuals θ_pred − θ_meas (degrees) of the train states. Each state's traced-line
   stretch is measured by a length pass and held fixed during a least-squares run.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import SolverError
from .measured import StateData, read_states
from .simulator import Simulator, values_of
from .studyfile import StudySpec


def bilayer_curvature(u, h_passive, h_active, E_passive, E_active, nu_passive, nu_active,
                      green: bool = False):
    """Curvature (1/mm, counter-clockwise +) of a free bilayer, active layer on top, with
    free strain u in the active layer: Timoshenko (1925) with plane-strain moduli
    E/(1 − ν²) and the Green strain u + u²/2 as the mismatch (``green=True``: u is that
    Green strain already). A swelling top layer (u > 0) curls the strip clockwise: κ < 0."""
    Ep = E_passive / (1 - nu_passive ** 2)
    Ea = E_active / (1 - nu_active ** 2)
    m, n = h_active / h_passive, Ea / Ep
    h = h_active + h_passive
    u = np.asarray(u, float)
    eps = u if green else u + 0.5 * u ** 2
    return -6.0 * eps * (1 + m) ** 2 / (h * (3 * (1 + m) ** 2 + (1 + m * n)
                                              * (m ** 2 + 1.0 / (m * n))))


def warm_start(spec: StudySpec, states: list[StateData], sim: Simulator) -> np.ndarray | None:
    """Starting values from :func:`bilayer_curvature` fitted to the states' θ: strains per
    temperature in closed form (θ is linear in the Green strain) for each modulus ratio,
    the ratio by a scan and a bounded 1-D search. None if the parameters are not
    per-temperature strains plus one modulus."""
    from scipy import optimize
    params = spec.parameters
    strains = [p for p in params if p.role == "strain"]
    moduli = [p for p in params if p.role == "modulus"]
    if len(moduli) != 1 or moduli[0].path != spec.active_E_path or \
            len(strains) + 1 + sum(p.role == "passive_thickness" for p in params) \
            != len(params):
        return None
    data = spec.model_data
    mats = data["materials"]
    Ep = float(mats[spec.passive_material]["E"])
    nup = float(mats[spec.passive_material]["nu"])
    nua = float(mats[spec.active_material]["nu"])
    start = {p.path: p.initial for p in params}
    by_T = {}
    for p in strains:
        by_T.setdefault(round(p.temperature_K, 6), p)
    rows = [(sd, by_T.get(round(sd.state.temperature_K, 6))) for sd in states]
    if any(p is None for _, p in rows):
        return None
    mod = moduli[0]

    def fit(logE):
        Ea = 10.0 ** logE
        eps = {}
        sse = 0.0
        for T, p in by_T.items():
            a, y = [], []
            for sd, q in rows:
                if q is p:
                    hp, ha = sim.thicknesses(sd.state.ratio, start)
                    a.append(np.degrees(sd.length * bilayer_curvature(
                        1.0, hp, ha, Ep, Ea, nup, nua, green=True)))  # θ per Green strain
                    y.append(sd.measured["theta_deg"])
            a, y = np.array(a), np.array(y)
            e = float(a @ y / (a @ a))
            lo, hi = p.lower + 0.5 * p.lower ** 2, p.upper + 0.5 * p.upper ** 2
            e = min(max(e, lo), hi)
            eps[p.path] = e
            sse += float(np.sum((a * e - y) ** 2))
        return sse, eps

    lo, hi = math.log10(mod.lower), math.log10(mod.upper)
    grid = np.linspace(lo, hi, 61)
    k = int(np.argmin([fit(g)[0] for g in grid]))
    res = optimize.minimize_scalar(lambda g: fit(g)[0], bounds=(grid[max(k - 1, 0)],
                                   grid[min(k + 1, 60)]), method="bounded")
    _, eps = fit(res.x)
    z = []
    for p in params:
        if p is mod:
            v = 10.0 ** res.x
        elif p.role == "strain":
            v = math.sqrt(1.0 + 2.0 * eps[p.path]) - 1.0     # u from the Green strain
        else:
            v = p.initial
        v = min(max(v, p.lower), p.upper)
        z.append(p.internal(v))
    return np.array(z)


@dataclass
class Calibration:
    values: dict                 # path → fitted value
    z: np.ndarray
    start: np.ndarray            # internal start (after the warm start)
    warm_started: bool
    cost_start: float            # ½ Σ r² at the start (FE)
    cost: float
    residuals: np.ndarray
    states: list[StateData]
    stretch: dict                # state key → traced-line stretch used
    evaluations: int
    simulations: int
    wall_time_s: float
    history: list[dict]
    message: str


def calibrate(spec: StudySpec, train_folders, *, plugins=None, max_nfev: int | None = None,
              progress=None, start: np.ndarray | None = None) -> Calibration:
    """Fit the parameters on the states under ``train_folders`` — the only contours read.

    ``progress(dict)`` sees every evaluation (a live table)."""
    from scipy import optimize
    t0 = time.perf_counter()
    sim = Simulator(spec, plugins)
    states = read_states(train_folders, spec.scale)
    params = spec.parameters
    z = np.array([p.internal(p.initial) for p in params]) if start is None else \
        np.asarray(start, float)
    warm = False
    if start is None and spec.warm_start:
        zw = warm_start(spec, states, sim)
        if zw is not None:
            z, warm = zw, True
    lo = np.array([p.bounds[0] for p in params])
    hi = np.array([p.bounds[1] for p in params])
    z = np.clip(z, lo, hi)
    z_start = z.copy()
    history: list[dict] = []
    stretch = {sd.key: 1.0 for sd in states}
    cache: dict = {}

    def residuals(zv, record=True):
        key = tuple(np.round(zv, 12)) + tuple(round(stretch[s.key], 12) for s in states)
        if key in cache:
            return cache[key]
        values = values_of(params, zv)
        r = np.empty(len(states))
        for i, sd in enumerate(states):
            try:
                out = sim.run(sd, values, stretch[sd.key])
                r[i] = out.theta - sd.measured["theta_deg"]
            except SolverError:
                r[i] = 1e3        # a failed state: far off, so the step is rejected
        cache[key] = r
        if record:
            ev = {"evaluation": len(history) + 1, "simulations": sim.runs,
                  "cost": 0.5 * float(r @ r), "theta_mae_deg": float(np.mean(np.abs(r))),
                  "values": {p.name: p.external(v) for p, v in zip(params, zv)},
                  "wall_time_s": time.perf_counter() - t0}
            history.append(ev)
            if progress is not None:
                progress(ev)
        return r

    def length_pass(zv):
        values = values_of(params, zv)
        for sd in states:
            try:
                out = sim.run(sd, values, stretch[sd.key])
            except SolverError:
                continue          # keep the stretch it had; the residual will say
            stretch[sd.key] = out.traced_length / out.reference_length

    # sparsity: a parameter tied to one temperature moves only that temperature's states
    sparsity = np.ones((len(states), len(params)), int)
    for j, p in enumerate(params):
        if p.role == "strain" and p.temperature_K is not None:
            sparsity[:, j] = [abs(sd.state.temperature_K - p.temperature_K) < 1e-6
                              for sd in states]
    budget = max_nfev or spec.max_nfev
    cost_start = None
    res = None
    for k in range(spec.length_passes):
        length_pass(z)
        r0 = residuals(z)
        if cost_start is None:
            cost_start = 0.5 * float(r0 @ r0)
        res = optimize.least_squares(residuals, z, jac="2-point", bounds=(lo, hi),
                                     jac_sparsity=sparsity, diff_step=1e-3,
                                     x_scale="jac", max_nfev=budget if k == 0 else
                                     max(3, budget // 3), xtol=1e-4, ftol=1e-4)
        z = res.x
    r = residuals(z)
    return Calibration(values_of(params, z), z, z_start, warm, cost_start,
                       0.5 * float(r @ r), r, states, dict(stretch), len(history), sim.runs,
                       time.perf_counter() - t0, history, res.message if res else "")
