"""Calibrate a bilayer model on traced contours of some states, predict the others.

The study of issue 9 (studies/pnipam_pdms.toml): free PNIPAM/PDMS strips photographed at
20–60 °C, thickness ratios 1:1 and 3:1 for calibration (train), 5:1 for prediction (test).

    studyctl contours study studies/pnipam_pdms.toml

What happens:

1. the **train** folders are read (and only they): each state's contour, its thickness
   ratio and temperature (from the folder names), its traced length and descriptors;
2. a **warm start** from the thick-bilayer closed form (Timoshenko, plane strain: E/(1−ν²)),
   when the parameters are per-temperature strains plus one modulus: the strains follow
   in closed form for each modulus ratio, the ratio by a 1-D search;
3. **least squares with the FE model in the loop** (scipy ``least_squares``, trust region,
   finite differences with the sparsity pattern: a strain at temperature T moves only the
   states at T, so one Jacobian costs two sets of simulations whatever the number of
   temperatures) on the residuals θ_pred − θ_meas (degrees) of the train states;
4. **prediction** of the test states with the fitted values (their contours are opened
   only now: the traced length is a model input — the sample's size — and the shape is
   what is compared);
5. a table per state — measured vs predicted θ_tip, mean curvature and its spread, chord,
   and the registered contour distance — beside the dataset's own data-driven model
   (second-order polynomial regression on ratio and temperature, re-implemented here: it
   reproduces the published test MAE of 45.2°), as Markdown and JSON.

Each state's model is the model file with, set by path: the length (so that the traced
line of the deformed strip is as long as the contour — see ``line``), the active layer's
thickness (ratio × the passive one), the final temperature of the programme, and the
parameter values. The traced line's stretch is not known before a simulation: each state
is run once at the current values to measure it (a "length pass"), held fixed during a
least-squares run, and θ is rescaled by L_traced/L_simulated, exact for a uniform curl.

Signs: θ is compared signed, in the data's own convention (Kappa's ``Point Curvature
Sign``; the reader returns y-up curves whose counter-clockwise turn equals it), with the
active layer on top of the model (y up) and the strip traversed along +x. One global sign
convention, no per-photo flip: a swelling active layer then curls the strip clockwise
(θ < 0), as the data's cold states do. The contour *distance* may allow a mirror image
(``reflection``), since which face is PNIPAM in a photo is unknown; it then measures
shape only and θ carries the sign.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import Table, load_toml
from ..design import paths
from ..errors import SolverError, UserError
from ..modelfile import build_model, read_model_data
from ..plugins import plugin_manager
from ..viz.figures import pyplot, save_figure
from . import geometry
from .io import State, find_states, load_state
from .simulated import LINES, strip_line

PASSIVE_THICKNESS = "@passive_thickness"


# --- the study file ---------------------------------------------------------------------

@dataclass
class Parameter:
    """A calibrated value: a model path (or ``@passive_thickness``), bounds, start."""

    name: str
    path: str
    lower: float
    upper: float
    initial: float
    log: bool = False
    role: str | None = None              # "strain" | "modulus" | "passive_thickness"
    temperature_K: float | None = None   # for a strain: the temperature it belongs to

    def internal(self, value: float) -> float:
        return math.log10(value) if self.log else float(value)

    def external(self, z: float) -> float:
        return 10.0 ** z if self.log else float(z)

    @property
    def bounds(self) -> tuple[float, float]:
        return self.internal(self.lower), self.internal(self.upper)


@dataclass
class StudySpec:
    name: str
    source: Path
    model_source: Path
    model_data: dict
    train: list[Path]
    test: list[Path]
    parameters: list[Parameter]
    scale: float = 1.0
    line: str = "convex"            # the traced line of the strip (sets the length)
    theta_line: str = "mid"         # the line whose turning angle is θ (continuous in T)
    reflection: bool = True
    passive_thickness: float = 0.5
    thickness_mode: str = "same_passive"   # or "same_total"
    passive_path: str = "geometry.layers[0].thickness"
    active_path: str = "geometry.layers[1].thickness"
    length_path: str = "geometry.length"
    temperature_path: str = "materials.pnipam.T_end"
    active_E_path: str = "materials.pnipam.E"
    passive_material: str = "pdms"
    active_material: str = "pnipam"
    nodes: list[int] | None = None
    max_nfev: int = 30
    length_passes: int = 2
    warm_start: bool = True
    reference: dict = field(default_factory=dict)
    output: Path | None = None
    output_json: Path | None = None
    figure: Path | None = None
    notes: list[str] = field(default_factory=list)


def load_study(path: str | Path) -> StudySpec:
    """Read and check a study file (``[study]`` and ``[[study.parameters]]``)."""
    path = Path(path)
    top = load_toml(path)
    base = top.data.get("study", {}).get("extends") if isinstance(top.data.get("study"),
                                                                    dict) else None
    if base is not None:
        # a variant: the base study's tables, this file's fields on top (paths in both
        # are relative to this file; parameters are replaced as a whole if given)
        if not isinstance(base, str):
            raise top.table("study").error("extends", "must be a study file name")
        base_path = path.parent / base
        if not base_path.is_file():
            raise top.table("study").error("extends", f"study file {base_path} not found")
        merged = _merged(load_toml(base_path).data, top.data)
        merged["study"].pop("extends", None)
        top = Table(merged, file=str(path), text=top.text)
    st = top.table("study")
    here = path.parent
    model_file = here / st.string("model")
    if not model_file.is_file():
        raise st.error("model", f"model file {model_file} not found")
    data = read_model_data(model_file)

    def folders(key):
        names = st.raw(key)
        if isinstance(names, str):
            names = [names]
        if not isinstance(names, list) or not names or not all(isinstance(n, str)
                                                               for n in names):
            raise st.error(key, "must be a list of folder names (relative to this file)")
        out = []
        for n in names:
            p = (here / n).resolve()
            if not p.is_dir():
                raise st.error(key, f"folder {p} not found")
            out.append(p)
        return out

    spec = StudySpec(name=st.string("name", path.stem), source=path, model_source=model_file,
                     model_data=data, train=folders("train"), test=folders("test"),
                     parameters=[])
    spec.scale = st.number("scale", 1.0, positive=True)
    for key in ("line", "theta_line"):
        value = st.raw(key, getattr(spec, key))
        if not (value in LINES or (isinstance(value, (int, float)) and
                                   not isinstance(value, bool) and 0 <= value <= 1)):
            raise st.error(key, f"must be one of {', '.join(LINES)} or a fraction of the "
                           f"thickness in [0, 1], got {value!r}")
        setattr(spec, key, value)
    spec.reflection = st.boolean("reflection", True)
    spec.max_nfev = st.integer("max_nfev", 30, minimum=1)
    spec.length_passes = st.integer("length_passes", 2, minimum=1)
    spec.warm_start = st.boolean("warm_start", True)
    nodes = st.raw("nodes", None)
    if nodes is not None:
        if not (isinstance(nodes, list) and len(nodes) == 2 and
                all(isinstance(n, int) and n >= 3 for n in nodes)):
            raise st.error("nodes", f"must be [nx, ny], got {nodes!r}")
        spec.nodes = nodes
    gt = st.table("thickness", {})
    spec.passive_thickness = gt.number("passive", 0.5, positive=True)
    spec.thickness_mode = gt.string("mode", "same_passive",
                                    choices=("same_passive", "same_total"))
    for key, attr in (("passive_path", "passive_path"), ("active_path", "active_path")):
        setattr(spec, attr, gt.string(key, getattr(spec, attr)))
    gt.finish()
    pt = st.table("paths", {})
    for key in ("length_path", "temperature_path", "active_E_path"):
        setattr(spec, key, pt.string(key.replace("_path", ""), getattr(spec, key)))
    spec.passive_material = pt.string("passive_material", spec.passive_material)
    spec.active_material = pt.string("active_material", spec.active_material)
    pt.finish()
    for p in (spec.passive_path, spec.active_path, spec.length_path, spec.temperature_path):
        try:
            paths.get_number(data, p)
        except UserError as exc:
            raise st.error("paths", exc.message) from None
    for vt in st.tables("parameters"):
        spec.parameters.append(_parameter(vt, data))
    if not spec.parameters:
        raise st.error("parameters", "needs at least one [[study.parameters]]")
    names = [p.name for p in spec.parameters]
    if len(set(names)) != len(names):
        raise st.error("parameters", "parameter names must be unique")
    ref = st.table("reference", {})
    spec.reference = {"label": ref.string("label", "data-driven reference"),
                      "theta_mae_deg": ref.number("theta_mae_deg", None),
                      "source": ref.string("source", ""),
                      "reproduce": ref.boolean("reproduce", True)}
    ref.finish()
    for key, attr in (("output", "output"), ("output_json", "output_json"),
                      ("figure", "figure")):
        value = st.string(key, None)
        setattr(spec, attr, (here / value).resolve() if value else None)
    spec.notes = [str(n) for n in st.raw("notes", [])]
    st.finish()
    top.finish()
    return spec


def _merged(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) \
            else v
    return out


def _parameter(vt: Table, data: dict) -> Parameter:
    path = vt.string("path")
    if path != PASSIVE_THICKNESS:
        try:
            paths.get_number(data, path)
        except UserError as exc:
            raise vt.error("path", exc.message) from None
    bounds = vt.vector("bounds", length=2)
    if not bounds[0] < bounds[1]:
        raise vt.error("bounds", f"lower bound must be below the upper one, got {bounds}")
    log = vt.boolean("log", False)
    if log and bounds[0] <= 0:
        raise vt.error("bounds", "a log parameter needs positive bounds")
    initial = vt.number("initial", None)
    if initial is None:
        initial = math.sqrt(bounds[0] * bounds[1]) if log else 0.5 * (bounds[0] + bounds[1])
    if not bounds[0] <= initial <= bounds[1]:
        raise vt.error("initial", f"{initial:g} lies outside the bounds {bounds}")
    role = vt.string("role", None, choices=("strain", "modulus", "passive_thickness"))
    T = vt.number("temperature", None, positive=True)
    if role == "strain" and T is None:
        raise vt.error("temperature", "a strain parameter needs the temperature (K) it "
                       "belongs to")
    if path == PASSIVE_THICKNESS:
        role = "passive_thickness"
    p = Parameter(vt.string("name", path), path, bounds[0], bounds[1], initial, log, role, T)
    vt.finish()
    return p


# --- states and simulations -------------------------------------------------------------

@dataclass
class StateData:
    """A state as the study sees it: where it came from and what its contour measures."""

    state: State
    points: np.ndarray
    measured: dict

    @property
    def key(self) -> str:
        return f"{self.state.series}/{self.state.name}"

    @property
    def length(self) -> float:
        return self.measured["length"]


def read_states(folders, scale: float) -> list[StateData]:
    """Every state under the folders, contours read (the only place a contour is opened)."""
    out = []
    for folder in folders:
        for state in find_states(folder):
            contour = load_state(state, scale)
            measured = geometry.descriptors(contour.points)
            # the file's own ∫κ ds (Kappa's signed point curvature), as the dataset's
            # data-driven model defines θ_tip; within 0.05° of the geometric one here
            measured["theta_file_deg"] = contour.file_turning_angle()
            out.append(StateData(state, contour.points, measured))
    return out


@dataclass
class Simulated:
    theta: float                 # θ_tip of the theta line, rescaled to the traced length
    theta_raw: float
    traced_length: float         # length of the traced line as simulated
    reference_length: float      # L0 used
    line: np.ndarray             # the traced line (n, 2)
    theta_line: np.ndarray
    positions: np.ndarray
    model: object
    stats: dict


class Simulator:
    """Builds and runs one state's model at given parameter values; counts runs."""

    def __init__(self, spec: StudySpec, plugins=None):
        self.spec = spec
        self.plugins = plugins or plugin_manager()
        self.runs = 0
        self.wall = 0.0

    def thicknesses(self, ratio: float, values: dict) -> tuple[float, float]:
        h = values.get(PASSIVE_THICKNESS, self.spec.passive_thickness)
        if self.spec.thickness_mode == "same_passive":
            return h, ratio * h
        total = 2.0 * h                  # "same_total": 2 h shared as 1 : ratio
        return total / (1.0 + ratio), total * ratio / (1.0 + ratio)

    def model_data(self, sd: StateData, values: dict, L0: float) -> dict:
        spec = self.spec
        hp, ha = self.thicknesses(sd.state.ratio, values)
        setting = {p: v for p, v in values.items() if p != PASSIVE_THICKNESS}
        setting.update({spec.length_path: L0, spec.passive_path: hp, spec.active_path: ha,
                        spec.temperature_path: sd.state.temperature_K})
        data = paths.with_values(spec.model_data, setting)
        if spec.nodes is not None:
            data = paths.with_values(data, {"mesh.nodes": list(spec.nodes)},
                                     numbers_only=False)
        return data

    def run(self, sd: StateData, values: dict, stretch: float) -> Simulated:
        L0 = sd.length / stretch
        ms = build_model(self.model_data(sd, values, L0), self.spec.model_source,
                         self.plugins)
        t0 = time.perf_counter()
        try:
            result = ms.model.simulate(ms.times, ms.options)
        finally:
            self.runs += 1
            self.wall += time.perf_counter() - t0
        P = result.final
        line = strip_line(P, ms.model, self.spec.line)
        tline = strip_line(P, ms.model, self.spec.theta_line)
        raw = geometry.turning_angle(tline)
        Lt = geometry.length(line)
        return Simulated(raw * sd.length / Lt, raw, Lt, L0, line, tline, P, ms.model,
                         result.stats)


def values_of(params: list[Parameter], z) -> dict:
    return {p.path: p.external(zi) for p, zi in zip(params, z)}


# --- warm start: the thick-bilayer closed form ------------------------------------------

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


# --- calibration ------------------------------------------------------------------------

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


# --- prediction and comparison ----------------------------------------------------------

@dataclass
class StateResult:
    split: str
    sd: StateData
    simulated: dict               # descriptors of the simulated traced line (θ rescaled)
    theta_pred: float
    distance_rms: float
    distance_max: float
    reflected: bool
    ends_meet_measured: bool
    ends_meet_simulated: bool
    comparison: geometry.ContourComparison
    line: np.ndarray
    reference_theta: float | None = None


def _ends_meet(P: np.ndarray, thickness: float) -> bool:
    """Does an end come within two thicknesses of another part of the strip (the traced
    line runs along one face, so touching faces are a thickness apart, plus tracing
    error)? Contact is not modelled: this flags where it would act."""
    s = geometry.arclength(P)
    L = s[-1]
    for end, sd in ((P[0], s), (P[-1], L - s)):
        far = sd > max(3 * thickness, 0.1 * L)
        if np.any(far) and np.min(np.linalg.norm(P[far] - end, axis=1)) < 2.0 * thickness:
            return True
    return False


def evaluate_states(spec: StudySpec, values: dict, states: list[StateData], split: str,
                    plugins=None, sim: Simulator | None = None) -> list[StateResult]:
    """Simulate each state at the values (a length pass, then the run reported) and
    compare it with its contour."""
    sim = sim or Simulator(spec, plugins)
    out = []
    for sd in states:
        try:
            first = sim.run(sd, values, 1.0)
            run = sim.run(sd, values, first.traced_length / first.reference_length)
        except SolverError as exc:
            raise SolverError(f"state {sd.key}: {exc}", time=exc.time) from None
        cmp = geometry.contour_residuals(run.line, sd.points, reflection=spec.reflection)
        hp, ha = sim.thicknesses(sd.state.ratio, values)
        desc = geometry.descriptors(run.line)
        desc["theta_deg"] = run.theta
        desc["mean_curvature"] = math.radians(run.theta) / sd.length
        out.append(StateResult(split, sd, desc, run.theta, cmp.rms, cmp.max,
                               cmp.registration.reflected,
                               _ends_meet(sd.points, hp + ha),
                               _ends_meet(run.theta_line, hp + ha), cmp, run.line))
    return out


def polynomial_reference(train: list[StateData], test: list[StateData]) -> np.ndarray:
    """The dataset's PolyLinear model, re-implemented: features (r, r/(1+r), T in °C),
    all monomials of degree ≤ 2 without the constant, standardised, ordinary least
    squares with an intercept (minimum-norm where the 10 train states leave it
    rank-deficient). Trained on the train θ_tip; returns its θ_tip for ``test``."""
    def features(rows):
        r = np.array([sd.state.ratio for sd in rows])
        T = np.array([sd.state.temperature_C for sd in rows])
        b = [r, r / (1 + r), T]
        cols = b + [b[i] * b[j] for i in range(3) for j in range(i, 3)]
        return np.column_stack(cols)
    X, Xt = features(train), features(test)

    def theta(sd):
        v = sd.measured.get("theta_file_deg")
        return sd.measured["theta_deg"] if v is None else v
    y = np.array([theta(sd) for sd in train])
    mu, sd_ = X.mean(axis=0), X.std(axis=0)
    sd_[sd_ == 0] = 1.0
    Z, Zt = (X - mu) / sd_, (Xt - mu) / sd_
    zm, ym = Z.mean(axis=0), y.mean()
    coef, *_ = np.linalg.lstsq(Z - zm, y - ym, rcond=None)
    return Zt @ coef + (ym - zm @ coef)


# --- the whole study --------------------------------------------------------------------

@dataclass
class StudyOutcome:
    spec: StudySpec
    calibration: Calibration
    results: list[StateResult]
    train_mae: float
    test_mae: float
    reference_mae: float | None
    reference_mae_published: float | None
    wall_time_s: float
    test_mae_without_lengths: float | None = None
    length_free: list[tuple[str, float]] = field(default_factory=list)


def run_study(spec: StudySpec, *, plugins=None, max_nfev: int | None = None,
              progress=None, length_free: bool = True) -> StudyOutcome:
    t0 = time.perf_counter()
    plugins = plugins or plugin_manager()
    cal = calibrate(spec, spec.train, plugins=plugins, max_nfev=max_nfev, progress=progress)
    # the test contours are opened only now, after the calibration has ended
    test = read_states(spec.test, spec.scale)
    sim = Simulator(spec, plugins)
    results = evaluate_states(spec, cal.values, cal.states, "train", sim=sim) + \
        evaluate_states(spec, cal.values, test, "test", sim=sim)
    ref_mae = None
    if spec.reference.get("reproduce", True):
        ref = polynomial_reference(cal.states, test)
        for r, v in zip([r for r in results if r.split == "test"], ref):
            r.reference_theta = float(v)
        def file_theta(m):
            return m["theta_deg"] if m.get("theta_file_deg") is None else m["theta_file_deg"]
        ref_mae = float(np.mean([abs(r.reference_theta - file_theta(r.sd.measured))
                                 for r in results if r.split == "test"]))

    def mae(split):
        e = [abs(r.theta_pred - r.sd.measured["theta_deg"]) for r in results
             if r.split == split]
        return float(np.mean(e)) if e else float("nan")

    outcome = StudyOutcome(spec, cal, results, mae("train"), mae("test"), ref_mae,
                           spec.reference.get("theta_mae_deg"), 0.0)
    if length_free:
        # the same prediction without the test strips' traced lengths: each test state
        # gets the mean traced length of the train states at its temperature
        errs = []
        for r in [r for r in results if r.split == "test"]:
            same_T = [s.length for s in cal.states
                      if abs(s.state.temperature_C - r.sd.state.temperature_C) < 1e-6]
            if not same_T:
                continue
            L = float(np.mean(same_T))
            proxy = StateData(r.sd.state, r.sd.points, dict(r.sd.measured, length=L))
            first = sim.run(proxy, cal.values, 1.0)
            run = sim.run(proxy, cal.values, first.traced_length / first.reference_length)
            outcome.length_free.append((r.sd.key, run.theta))
            errs.append(abs(run.theta - r.sd.measured["theta_deg"]))
        outcome.test_mae_without_lengths = float(np.mean(errs)) if errs else None
    outcome.wall_time_s = time.perf_counter() - t0
    return outcome


# --- reporting --------------------------------------------------------------------------

def _f(v, fmt):
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else \
        format(v, fmt)


def table_markdown(outcome: StudyOutcome) -> str:
    spec, cal = outcome.spec, outcome.calibration
    lines = [f"# {spec.name}: calibrated on train (1:1, 3:1), predicted test (5:1)", ""]
    lines += [f"Study file `{_rel(spec.source)}`, model `{_rel(spec.model_source)}`. "
              f"Lengths in image units (scale {spec.scale:g} mm per unit). θ_tip = ∫κ ds "
              "(degrees, signed as the data's Point Curvature Sign), κ̄ = θ/L and its "
              "spread s_κ along the strip (1/unit), chord end to end, d = RMS distance "
              "between the registered contour and the simulated traced line "
              f"({'mirror image allowed' if spec.reflection else 'rotation + translation'}"
              "). ‖ = the ends meet (contact, not modelled).", ""]
    head = ("| split | state | r | T (°C) | L | θ meas | θ pred | Δθ | κ̄ meas | κ̄ pred | "
            "s_κ meas | s_κ pred | chord meas | chord pred | d | data-driven θ | Δθ dd |")
    lines += [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for r in outcome.results:
        m, s = r.sd.measured, r.simulated
        flag = (" ‖" if r.ends_meet_measured else "") + (" (sim ‖)" if r.ends_meet_simulated
                                                        and not r.ends_meet_measured else "")
        ref = r.reference_theta
        lines.append(
            f"| {r.split} | {r.sd.state.name}{flag} | {r.sd.state.ratio:g} | "
            f"{r.sd.state.temperature_C:g} | {m['length']:.2f} | {m['theta_deg']:.1f} | "
            f"{r.theta_pred:.1f} | {r.theta_pred - m['theta_deg']:+.1f} | "
            f"{m['mean_curvature']:.4f} | {s['mean_curvature']:.4f} | "
            f"{m['curvature_std']:.4f} | {s['curvature_std']:.4f} | {m['chord']:.2f} | "
            f"{s['chord']:.2f} | {r.distance_rms:.3f} | {_f(ref, '.1f')} | "
            f"{_f(None if ref is None else ref - m['theta_deg'], '+.1f')} |")
    lines.append("")
    pub = outcome.reference_mae_published
    lines.append(f"**θ_tip mean absolute error** — train (fitted, {len(cal.states)} states): "
                 f"{outcome.train_mae:.1f}°; **test (predicted, 5:1): "
                 f"{outcome.test_mae:.1f}°**; data-driven model on the same test states: "
                 f"{_f(outcome.reference_mae, '.1f')}° (re-implemented)"
                 + (f", {pub:.1f}° published ({spec.reference.get('source', '')})"
                    if pub is not None else "") + ".")
    if outcome.test_mae_without_lengths is not None:
        lines.append("")
        lines.append(f"Without the test strips' traced lengths (each test state given the "
                     f"mean train length at its temperature, as the data-driven model knows "
                     f"only ratio and temperature): test MAE "
                     f"{outcome.test_mae_without_lengths:.1f}°.")
    if pub is not None:
        verdict = ("beats" if outcome.test_mae < pub else "does not beat")
        lines += ["", f"Verdict: the physics model {verdict} the data-driven model on the "
                  f"test states ({outcome.test_mae:.1f}° vs {pub:.1f}°)."]
    lines += ["", "## Fitted parameters (train states only)", "",
              "| parameter | path | start (warm) | fitted | bounds |", "|---|---|---|---|---|"]
    for p, z0, z in zip(spec.parameters, cal.start, cal.z):
        lines.append(f"| {p.name} | `{p.path}` | {p.external(z0):.5g} | "
                     f"{p.external(z):.5g} | [{p.lower:g}, {p.upper:g}] |")
    lines += ["", f"Warm start: {'thick-bilayer closed form' if cal.warm_started else 'none'};"
              f" FE least squares: ½Σr² {cal.cost_start:.4g} → {cal.cost:.4g} deg² in "
              f"{cal.evaluations} evaluations, {cal.simulations} simulations, "
              f"{cal.wall_time_s:.0f} s ({cal.message}). Whole study "
              f"{outcome.wall_time_s:.0f} s.", ""]
    hp = spec.passive_thickness
    lines += ["## Assumed, not fitted", "",
              f"- passive (PDMS) thickness {hp:g} image units in every sample "
              f"({'the ratio sets the PNIPAM thickness' if spec.thickness_mode == 'same_passive' else 'total thickness shared as 1 : r'});",
              f"- traced line: `{spec.line}` face sets the length; θ from the `{spec.theta_line}` line;"]
    lines += [f"- {n}" for n in spec.notes]
    return "\n".join(lines) + "\n"


def _rel(p: Path) -> str:
    try:
        return str(Path(p).resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(p)


def outcome_json(outcome: StudyOutcome) -> dict:
    spec, cal = outcome.spec, outcome.calibration
    return {
        "study": spec.name, "model": str(spec.model_source),
        "units": {"length": f"image unit x {spec.scale:g} mm", "angle": "deg",
                  "curvature": "1/length", "temperature": "K (states also in C)"},
        "parameters": {p.name: {"path": p.path, "value": p.external(z),
                                "start": p.external(z0), "bounds": [p.lower, p.upper]}
                       for p, z, z0 in zip(spec.parameters, cal.z, cal.start)},
        "assumed": {"passive_thickness": spec.passive_thickness,
                    "thickness_mode": spec.thickness_mode, "line": spec.line,
                    "theta_line": spec.theta_line, "reflection": spec.reflection},
        "calibration": {"cost_start": cal.cost_start, "cost": cal.cost,
                        "evaluations": cal.evaluations, "simulations": cal.simulations,
                        "wall_time_s": cal.wall_time_s, "warm_started": cal.warm_started,
                        "history": cal.history, "stretch": cal.stretch,
                        "message": cal.message},
        "states": [{"split": r.split, "state": r.sd.key, "ratio": r.sd.state.ratio,
                    "temperature_C": r.sd.state.temperature_C,
                    "measured": r.sd.measured, "simulated": r.simulated,
                    "distance_rms": r.distance_rms, "distance_max": r.distance_max,
                    "reflected": r.reflected, "ends_meet_measured": r.ends_meet_measured,
                    "ends_meet_simulated": r.ends_meet_simulated,
                    "reference_theta_deg": r.reference_theta} for r in outcome.results],
        "theta_mae_deg": {"train": outcome.train_mae, "test": outcome.test_mae,
                          "reference_reimplemented": outcome.reference_mae,
                          "reference_published": outcome.reference_mae_published,
                          "test_without_test_lengths": outcome.test_mae_without_lengths},
        "length_free_predictions": dict(outcome.length_free),
        "wall_time_s": outcome.wall_time_s,
    }


def shapes_figure(outcome: StudyOutcome, path: Path) -> None:
    """Every state: the registered contour over the simulated traced line."""
    plt = pyplot()
    res = outcome.results
    series = list(dict.fromkeys(r.sd.state.series for r in res))
    temps = sorted({r.sd.state.temperature_C for r in res})
    fig, axes = plt.subplots(len(series), len(temps), figsize=(2.6 * len(temps),
                                                                2.6 * len(series)))
    axes = np.atleast_2d(axes)
    for r in res:
        ax = axes[series.index(r.sd.state.series), temps.index(r.sd.state.temperature_C)]
        ax.plot(r.line[:, 0], r.line[:, 1], "-", color="tab:blue", lw=2, label="simulated")
        X = r.comparison.registered
        ax.plot(X[:, 0], X[:, 1], "--", color="tab:red", lw=1.2, label="photo contour")
        ax.set_aspect("equal")
        ax.set_title(f"{r.sd.state.name} ({r.split})\nθ {r.sd.measured['theta_deg']:.0f}° "
                     f"vs {r.theta_pred:.0f}°, d {r.distance_rms:.2f}", fontsize=8)
        ax.tick_params(labelsize=6)
    axes[0, 0].legend(fontsize=6)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, dpi=110)


def live_line(params: list[Parameter]):
    """A progress printer: one line per FE evaluation of all train states."""
    def show(ev):
        vals = " ".join(f"{k}={v:.4g}" for k, v in ev["values"].items())
        print(f"  eval {ev['evaluation']:3d}  sims {ev['simulations']:4d}  "
              f"½Σr² {ev['cost']:10.2f}  MAE {ev['theta_mae_deg']:6.2f}°  "
              f"{ev['wall_time_s']:6.1f}s  {vals}", flush=True)
    return show


def summary_markdown(json_paths) -> str:
    """One row per study run (its JSON): what was assumed, the train cost and the θ_tip
    errors, for comparing a headline study with its sensitivity variants."""
    rows = ["| study | thickness assumption | fitted | ½Σr² train (deg²) | MAE train | "
            "MAE test | MAE test, train lengths | data-driven |",
            "|---|---|---|---|---|---|---|---|"]
    for p in json_paths:
        d = json.loads(Path(p).read_text(encoding="utf-8"))
        a = d["assumed"]
        fitted = ", ".join(f"{k} = {v['value']:.3g}" for k, v in d["parameters"].items())
        h = d["parameters"].get("h_PDMS", {}).get("value", a["passive_thickness"])
        geo = (f"same PDMS {h:.3g}" if a["thickness_mode"] == "same_passive"
               else f"same total {2 * a['passive_thickness']:.3g}")
        m = d["theta_mae_deg"]
        rows.append(f"| {d['study']} | {geo} | {fitted} | {d['calibration']['cost']:.0f} | "
                    f"{m['train']:.1f}° | {m['test']:.1f}° | "
                    f"{_f(m.get('test_without_test_lengths'), '.1f')}° | "
                    f"{_f(m.get('reference_reimplemented'), '.1f')}° |")
    return "\n".join(rows) + "\n"


def to_json(obj, indent: int | None = None) -> str:
    """JSON text of an outcome (:func:`outcome_json`): arrays as lists, paths as text."""
    return json.dumps(obj, indent=indent, default=_json_default)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))
