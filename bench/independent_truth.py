"""Independent-truth recordings for the diagnosis benchmark (issue 13 item 1).

The same-code benchmark (``bench/diagnose.py``) makes its "true" recordings with the
diagnosis's own element and each effect exactly as its candidate parametrises it (the
inverse crime). Here every truth is made along another code path:

* **another element and mesh**: fourdp's 3D ``hex27`` brick as a plane-strain slab, 3×
  finer each way than the nominal quad9 model (``refine``), one element across the width
  with every node's z displacement held (exact plane strain; the gel's free strain has
  u_z = 0, as the 2D model's stimulus acts on xx and yy only);
* **each effect from its physics**, not through a candidate plugin:

  ``control``          nothing added;
  ``jaw``              a stiff block (E = 10⁴ × the gel's, 1 mm long) glued to the strip's
                       end face, mounted on a bed of x-springs at its outer face (rotational
                       stiffness ``rotational``, N·mm/rad) and y-springs at the clamp face
                       (``stiffness``, N/mm): it turns and shifts as one rigid body under the
                       load it carries. Its nominal model knows the part's weight
                       (``model_with_weight.toml``): a rigid jaw carrying no net force or
                       moment (no weight, no contact: the swelling is self-equilibrated) does
                       not move, so its compliance can only show under a load;
  ``diffusion``        swelling limited by the diffusion of water through the gel:
                       c_t = D c_yy across the gel (Crank–Nicolson, :func:`diffusion_profile`),
                       the exposed top at the nominal kinetics 1 − e^(−t/τ), no flux into the
                       elastomer; each element row of the gel gets the strain table u∞·c̄(t)
                       of its own row-mean c;
  ``two_mode``         two-mode kinetics, both time constants away from nominal, as a table;
  ``buoyant_gravity``  g = 9810 mm/s² along −y on the net density ρ_i − ρ_f of a part
                       immersed in a fluid of density ``fluid_density``;
  ``compliant_floor``  a floor ``offset`` mm below the bottom face with its own stiffness: a
                       Winkler foundation of modulus ``stiffness`` (N/mm³, pressure per mm of
                       penetration) under the part's lower boundary (bottom and end faces),
                       its energy ½ k_f ∫ δ(x)² dx over the floor integrated exactly on the
                       boundary's segments (:class:`WinklerFloor`): a curling strip meets the
                       floor with its tip corner, and a node-by-node penalty would make the
                       penetration of that corner depend on the nodes' spacing;
  ``jaw_gravity``      the jaw and buoyant gravity together (nominal without weight);

* parameters drawn at random within physical ranges from a seeded RNG (:func:`draw_case`),
  not tuned to the candidates; the Gaussian tracking noise σ drawn per case in
  [0.03, 0.05] mm.

Markers: 13 dots alternating top and bottom faces from 0.15 L to the tip, read at the
slab's mid-plane, in the nominal model's frame (the clamp face at x = 0). 51 frames over
the nominal's time span by default.

    from independent_truth import CASES, make_recording, nominal_for
    case = CASES[0]
    rec = make_recording(case)                    # cached in runs/independent/
    d = diagnose(nominal_for(case), rec)

Truths are cached (the clean marker tracks as JSON, the noisy recording as CSV) under
``runs/independent/`` keyed by the physics, the nominal model's content, the mesh and the
frames, so the benchmark does not recompute them.
"""

from __future__ import annotations

import hashlib
import json
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg as sla

import fourdp
from fourdp.diagnose.markers import map_markers
from fourdp.diagnose.recording import Recording, read_recording
from fourdp.fe.elements import element_family
from fourdp.fe.mesh import _add_standard_sets, layer_intervals, structured_grid
from fourdp.modelfile import read_model_data

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "diagnose_independent"
MODEL = STUDY / "model.toml"                       # 31 × 9 quad9
QUICK_MODEL = STUDY / "quick.toml"                 # 11 × 5, the tests' and --quick
CACHE = ROOT / "runs" / "independent"
VERSION = 1                                        # of the draws and of every cached truth
IMPLEMENTATION = {"compliant_floor": 2}            # per effect: bump to remake its truths

G = 9810.0                     # mm/s²
NOISE_RANGE = (0.03, 0.05)     # mm, σ of the tracker per coordinate, drawn per case
MARKERS = 13
MARKER_START = 0.15            # fraction of the length of the first dot
FRAMES = 51
JAW_LENGTH = 1.0               # mm
JAW_MODULUS = 1e4              # × the gel's E
TRUTH_RTOL = 5e-4              # the truth's step-error tolerance (nominal default 1e-3)
TABLE_SAMPLES = 1441           # samples of a strain table over the recording's span

EFFECTS = ("control", "jaw", "diffusion", "two_mode", "buoyant_gravity", "compliant_floor",
           "jaw_gravity")
#: what the diagnosis should name (set of candidates joined by " + "); None: no physics
EXPECTED = {"control": None, "jaw": "clamp_compliance",
            "diffusion": "diffusion_limited_swelling", "two_mode": "second_time_constant",
            "buoyant_gravity": "gravity", "compliant_floor": "rigid_plane",
            "jaw_gravity": "clamp_compliance + gravity"}
#: truth parameter → (candidate, that candidate's parameter) the diagnosis fits
PARAMETERS = {
    "control": {},
    "jaw": {"rotational": ("clamp_compliance", "rotational"),
            "stiffness": ("clamp_compliance", "stiffness")},
    "diffusion": {"diffusivity": ("diffusion_limited_swelling", "diffusivity")},
    "two_mode": {"tau1": ("second_time_constant", "tau1"),
                 "tau2": ("second_time_constant", "tau2"),
                 "weight2": ("second_time_constant", "weight2")},
    "buoyant_gravity": {"fluid_density": ("gravity", "fluid_density")},
    "compliant_floor": {"offset": ("rigid_plane", "offset"),
                        "stiffness": ("rigid_plane", "stiffness")},
    "jaw_gravity": {"rotational": ("clamp_compliance", "rotational"),
                    "stiffness": ("clamp_compliance", "stiffness"),
                    "fluid_density": ("gravity", "fluid_density")},
}
UNITS = {"rotational": "N·mm/rad", "stiffness": "N/mm", "diffusivity": "mm²/s", "tau1": "s",
         "tau2": "s", "weight2": "1", "fluid_density": "tonne/mm³", "offset": "mm"}


def unit(effect: str, name: str) -> str:
    """The unit of truth parameter ``name`` of ``effect`` (a floor's stiffness is a
    foundation modulus, N/mm³; a jaw's is N/mm)."""
    return "N/mm³" if (effect, name) == ("compliant_floor", "stiffness") else UNITS[name]
SEEDS = (1, 2)


def fitted_key(effect: str, name: str) -> str:
    """The key of truth parameter ``name`` of ``effect`` in the diagnosis's fitted values:
    the candidate's parameter, prefixed ``candidate.`` in a combination."""
    cand, par = PARAMETERS[effect][name]
    return f"{cand}.{par}" if " + " in (EXPECTED[effect] or "") else par


# --- cases -------------------------------------------------------------------------------

@dataclass(frozen=True)
class TruthCase:
    """One benchmark case: an effect, its drawn parameters and tracking noise.

    ``params`` (truth parameter → value, units: :func:`unit`); ``noise`` σ (mm);
    ``weight``: the nominal model includes the part's weight in air (the jaw case: see the
    module doc) — diagnose against :func:`nominal_for`."""

    effect: str
    seed: int
    params: dict = field(hash=False)
    noise: float
    weight: bool = False

    @property
    def name(self) -> str:
        return f"{self.effect}_{self.seed}"

    @property
    def expected(self) -> str | None:
        """The explanation the diagnosis should name, or None (the control)."""
        return EXPECTED[self.effect]

    @property
    def label(self) -> str:
        return self.expected or "none"

    @property
    def fitted(self) -> dict[str, float]:
        """The truth under the diagnosis's parameter names (``fitted_key``)."""
        return {fitted_key(self.effect, k): v for k, v in self.params.items()}


def _nominal_constants(nominal: Path) -> dict:
    data = read_model_data(nominal)
    layers = data["geometry"]["layers"]
    gel = next(layer for layer in layers
               if data["materials"][layer["material"]]["model"] == "hydrogel")
    mat = data["materials"][gel["material"]]
    return {"h_gel": float(gel["thickness"]), "tau": float(mat["tau"]),
            "rho_gel": float(mat.get("density", 1e-9))}


def _log_uniform(rng, lo, hi) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def draw_case(effect: str, seed: int, nominal: str | Path = MODEL) -> TruthCase:
    """The case of ``effect`` for ``seed``: σ and the parameters drawn from a seeded RNG
    within physical ranges (the gel's thickness, τ and density read from ``nominal``):

    * jaw: rotational stiffness log-uniform in [1.2, 3] N·mm/rad, translational in
      [0.02, 0.08] N/mm — a soft mount (a foam or silicone pad, a flexure) under a 0.35 g
      strip (weight 3.4 mN, moment 0.051 N·mm about the clamp in air): it turns by
      0.017–0.042 rad and shifts by 0.04–0.17 mm under its weight;
    * diffusion: D = h_gel² / (r τ), r log-uniform in [0.3, 1] (1 mm gel, τ = 900 s:
      1.1e-3 … 3.7e-3 mm²/s, i.e. 1.1–3.7e-9 m²/s, water in a loose gel);
    * two_mode: τ₁ = f τ, f log-uniform in [0.5, 0.8] or [1.25, 2] (either side with equal
      odds), τ₂ = τ₁ × log-uniform [3, 8], w = uniform [0.2, 0.5];
    * buoyant gravity: ρ_f uniform in [0, 0.6] ρ_gel (air to a light liquid; in water,
      ρ_f = 1.0e-9, this bilayer would all but float);
    * compliant floor: offset uniform [4, 8] mm (the strip's bottom sinks ~11 mm), a soft
      foundation log-uniform [0.003, 0.03] N/mm³ (a 10 mm foam pad of 30–300 kPa): the
      strip sinks 0.1–0.3 mm into it;
    * jaw + gravity: both draws.
    """
    if effect not in EFFECTS:
        raise ValueError(f"unknown effect {effect!r}; allowed: {', '.join(EFFECTS)}")
    c = _nominal_constants(Path(nominal))
    rng = np.random.default_rng([zlib.crc32(effect.encode()), int(seed), VERSION])
    noise = float(rng.uniform(*NOISE_RANGE))
    p: dict[str, float] = {}
    if effect in ("jaw", "jaw_gravity"):
        p["rotational"] = _log_uniform(rng, 1.2, 3.0)
        p["stiffness"] = _log_uniform(rng, 0.02, 0.08)
    if effect == "diffusion":
        p["diffusivity"] = c["h_gel"] ** 2 / (_log_uniform(rng, 0.3, 1.0) * c["tau"])
    if effect == "two_mode":
        f = _log_uniform(rng, 0.5, 0.8) if rng.uniform() < 0.5 else _log_uniform(rng, 1.25, 2.0)
        p["tau1"] = f * c["tau"]
        p["tau2"] = p["tau1"] * _log_uniform(rng, 3.0, 8.0)
        p["weight2"] = float(rng.uniform(0.2, 0.5))
    if effect in ("buoyant_gravity", "jaw_gravity"):
        p["fluid_density"] = float(rng.uniform(0.0, 0.6)) * c["rho_gel"]
    if effect == "compliant_floor":
        p["offset"] = float(rng.uniform(4.0, 8.0))
        p["stiffness"] = _log_uniform(rng, 0.003, 0.03)
    return TruthCase(effect, int(seed), p, noise, weight=(effect == "jaw"))


CASES: list[TruthCase] = [draw_case(e, s) for e in EFFECTS for s in SEEDS]


def nominal_for(case: TruthCase, nominal: str | Path = MODEL) -> Path:
    """The nominal model file to diagnose ``case`` against: ``nominal`` itself, or for a
    case whose nominal knows the part's weight its ``<stem>_with_weight.toml`` sibling."""
    nominal = Path(nominal)
    if not case.weight:
        return nominal
    other = nominal.with_name(f"{nominal.stem}_with_weight{nominal.suffix}")
    if not other.is_file():
        raise FileNotFoundError(f"{other}: the {case.effect} case needs the nominal model "
                                "with the part's weight beside the nominal")
    return other


# --- diffusion through the gel ------------------------------------------------------------

def diffusion_profile(D: float, h: float, surface, times, edges, *, cells: int = 360,
                      dt: float | None = None) -> np.ndarray:
    """Mean concentration (len(times), len(edges) − 1) over the bands ``edges`` (mm from
    the sealed face, 0 … h) of a layer of thickness ``h`` with c_t = D c_ss, c = 0 at
    t = 0, no flux at s = 0 and c(h, t) = ``surface(t)`` (a vectorised callable).

    Crank–Nicolson on ``cells`` equal cells (node-centred finite differences, a ghost node
    at the sealed face), two backward-Euler half steps first (Rannacher: no oscillation
    from a sudden surface value), steps of ``dt`` (default: 50 steps per diffusion time
    h²/D, or per span if that is shorter, and 400–4000 steps over the span).
    Band means are the trapezoid rule of the nodal profile (exact for the piecewise-linear
    profile; the band edges are snapped to the nearest node)."""
    times = np.asarray(times, float)
    edges = np.asarray(edges, float)
    if times[0] < 0 or np.any(np.diff(times) < 0):
        raise ValueError("times must be non-negative and increasing")
    ds = h / cells
    span = float(times[-1])
    if dt is None:
        n_steps = int(np.clip(50.0 * span / min(h * h / D, span), 400, 4000))
        dt = span / n_steps if span > 0 else 1.0
    n = cells                       # unknowns: nodes 0 … cells − 1 (node cells: the surface)
    r = D / ds ** 2
    # A c + b f: second difference, ghost c_{-1} = c_1 at the sealed face
    main = np.full(n, -2.0 * r)
    upper = np.full(n - 1, r)
    upper[0] = 2.0 * r
    lower = np.full(n - 1, r)

    def banded(theta, step):
        ab = np.zeros((3, n))
        ab[0, 1:] = -theta * step * upper
        ab[1] = 1.0 - theta * step * main
        ab[2, :-1] = -theta * step * lower
        return ab

    def apply_A(c):
        out = main * c
        out[:-1] += upper * c[1:]
        out[1:] += lower * c[:-1]
        return out

    def step_to(c, t0, step, theta):
        f0, f1 = float(surface(t0)), float(surface(t0 + step))
        rhs = c + (1.0 - theta) * step * apply_A(c)
        rhs[-1] += step * r * (theta * f1 + (1.0 - theta) * f0)
        return sla.solve_banded((1, 1), banded(theta, step), rhs)

    s = np.linspace(0.0, h, cells + 1)
    idx = np.clip(np.rint(edges / ds).astype(int), 0, cells)
    out = np.empty((times.size, edges.size - 1))

    def bands(c, t):
        full = np.append(c, float(surface(t)))
        for b in range(edges.size - 1):
            a, z = idx[b], idx[b + 1]
            yield np.trapezoid(full[a:z + 1], s[a:z + 1]) / (s[z] - s[a])

    c = np.zeros(n)
    t = 0.0
    k = 0
    first = 0
    while k < times.size and times[k] <= 0.0:
        out[k] = list(bands(c, 0.0))
        k += 1
    while k < times.size:
        target = times[k]
        while t < target - 1e-12 * max(1.0, target):
            step = min(dt, target - t)
            if first < 2:                        # Rannacher start: backward Euler halves
                half = min(0.5 * dt, target - t)
                c = step_to(c, t, half, 1.0)
                t += half
                first += 1
                continue
            c = step_to(c, t, step, 0.5)
            t += step
        out[k] = list(bands(c, target))
        k += 1
    return out


def uptake_series(D: float, h: float, t, terms: int = 200) -> np.ndarray:
    """Mean uptake of a layer sealed at one face with the other at c = 1 from t = 0
    (Crank, *The Mathematics of Diffusion*, eq. 4.18 for a sheet of half-thickness h):
    1 − Σ 8/((2n+1)²π²) exp(−(2n+1)² π² D t / (4h²))."""
    t = np.asarray(t, float)[..., None]
    m = 2 * np.arange(terms) + 1
    return 1.0 - np.sum(8.0 / (m * m * np.pi ** 2) * np.exp(-m * m * np.pi ** 2 * D * t
                                                            / (4.0 * h * h)), axis=-1)


def exponential_surface_series(D: float, h: float, tau: float, t, s, terms: int = 400):
    """Closed form of c(s, t) for the surface value 1 − e^(−t/τ) (sealed at s = 0,
    Duhamel on the eigenfunctions cos((2n+1)πs/2h)): c = f(t) − Σ 4(−1)ⁿ/((2n+1)π)
    cos(λₙ s) (e^(−t/τ) − e^(−Dλₙ²t)) / (Dλₙ²τ − 1). ``t`` (nt,), ``s`` (ns,) →
    (nt, ns)."""
    t = np.asarray(t, float)[:, None, None]
    s = np.asarray(s, float)[None, :, None]
    n = np.arange(terms)
    lam = (2 * n + 1) * np.pi / (2.0 * h)
    k = D * lam * lam
    coeff = 4.0 * (-1.0) ** n / ((2 * n + 1) * np.pi)
    with np.errstate(over="ignore", invalid="ignore"):
        g = np.where(np.isclose(k * tau, 1.0), t / tau * np.exp(-t / tau),
                     (np.exp(-t / tau) - np.exp(-k * t)) / (k * tau - 1.0))
    return (1.0 - np.exp(-t[..., 0] / tau)) - np.sum(coeff * np.cos(lam * s) * g, axis=-1)


# --- the truth slab ----------------------------------------------------------------------

def simpson_weights(axis: np.ndarray) -> np.ndarray:
    """∫ N_a over a 1D quadratic Lagrange grid (element = two intervals, the middle node at
    the midpoint): h/6, 4h/6, h/6 per element, summed at shared nodes."""
    w = np.zeros(axis.size)
    for a in range(0, axis.size - 2, 2):
        h = axis[a + 2] - axis[a]
        w[a] += h / 6.0
        w[a + 1] += 4.0 * h / 6.0
        w[a + 2] += h / 6.0
    return w


@dataclass
class Nominal:
    """What the truth takes from the nominal model file."""

    path: Path
    data: dict
    length: float
    layers: list            # (name, thickness, material table, nominal intervals)
    width: float
    nodes: tuple
    frames: np.ndarray
    digest: str

    @classmethod
    def read(cls, path: str | Path) -> "Nominal":
        path = Path(path)
        data = read_model_data(path)
        model = data.get("model", {})
        if model.get("plane", "strain") != "strain" or model.get("stimulus_zz", False):
            raise ValueError(f"{path}: the truth slab is for plane strain without zz swelling")
        mesh = data["mesh"]
        if mesh.get("element", "quad9") != "quad9" or len(mesh["nodes"]) != 2:
            raise ValueError(f"{path}: the truth slab refines a 2D quad9 model")
        cons = data.get("constraints", [])
        if not (len(cons) == 1 and cons[0].get("kind") == "fix" and cons[0].get("nodes") == "left"
                and sorted(cons[0].get("axes", [])) == ["x", "y"]):
            raise ValueError(f"{path}: the truth slab is clamped at its left end face: the "
                             "nominal must have one fix of node set 'left' in x and y")
        if data.get("terms") or data.get("subregions") or "base" in data["geometry"]:
            raise ValueError(f"{path}: terms, subregions and a base are not translated")
        loads = data.get("loads", [])
        if any(ld.get("kind") != "gravity" or list(ld["g"]) != [0.0, -G] for ld in loads):
            raise ValueError(f"{path}: only gravity g = [0, -{G:g}] is translated")
        nx, ny = mesh["nodes"]
        geo = data["geometry"]
        thick = [float(layer["thickness"]) for layer in geo["layers"]]
        counts = layer_intervals(thick, ny - 1, 2)
        layers = [(layer["name"], float(layer["thickness"]),
                   dict(data["materials"][layer["material"]]), n)
                  for layer, n in zip(geo["layers"], counts)]
        tt = data["time"]
        frames = np.asarray(tt["times"], float) if "times" in tt else \
            np.linspace(float(tt.get("start", 0.0)), float(tt["end"]), FRAMES)
        digest = hashlib.sha1(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()
        return cls(path, data, float(geo["length"]), layers, float(model.get("width", 1.0)),
                   (nx, ny), frames, digest)

    @property
    def thickness(self) -> float:
        return sum(t for _, t, _, _ in self.layers)

    @property
    def has_weight(self) -> bool:
        return bool(self.data.get("loads"))


def marker_places(length: float, thickness: float, n: int = MARKERS,
                  start: float = MARKER_START) -> np.ndarray:
    """``n`` tracked dots alternating top and bottom faces (the first on top) from
    ``start``·length to the tip, (n, 2) mm."""
    xs = np.linspace(start * length, length, n)
    ys = np.where(np.arange(n) % 2 == 0, thickness, 0.0)
    return np.column_stack([xs, ys])


def _material(plugins, name: str, table: dict, *, density: float | None = None,
              strain_table=None, E: float | None = None):
    """A fresh material from a nominal material table: elastomer or hydrogel (u∞ along
    x and y, u_z = 0), optionally with a strain table, another density or modulus."""
    kind = table["model"]
    extra = set(table) - {"model", "E", "nu", "viscosity", "density", "swelling", "u_inf", "tau"}
    if extra:
        raise ValueError(f"material {name!r}: field(s) {', '.join(sorted(extra))} are not "
                         "translated to the truth")
    common = dict(E=float(table["E"]) if E is None else E, nu=float(table["nu"]),
                  viscosity=float(table.get("viscosity", 0.0)),
                  density=float(table.get("density", 1e-9)) if density is None else density)
    if kind == "elastomer":
        return plugins.materials.get("elastomer")(name, **common)
    if kind != "hydrogel":
        raise ValueError(f"material {name!r}: kind {kind!r} is not translated to the truth")
    if table.get("swelling", "exponential") != "exponential" or table.get("weight2"):
        raise ValueError(f"material {name!r}: only single-mode exponential swelling is "
                         "translated to the truth")
    u = table.get("u_inf")
    u = [float(u)] * 3 if np.isscalar(u) else [float(v) for v in u]
    Hydrogel = plugins.materials.get("hydrogel")
    if strain_table is not None:
        return Hydrogel(name, table=strain_table, **common)
    return Hydrogel(name, u_inf=(u[0], u[1], 0.0), tau=float(table["tau"]), **common)


def _grouped_terms(nodes: np.ndarray, weights: np.ndarray, make) -> list:
    """One term per distinct node weight (``make(nodes, weight)``): the built-in terms take
    one stiffness for all their nodes."""
    out = []
    keys = np.round(weights / weights.max(), 12)
    for key in np.unique(keys):
        sel = keys == key
        out.append(make(nodes[sel], float(weights[sel][0])))
    return out


class WinklerFloor(fourdp.Term):
    """A frictionless elastic foundation: the floor y = −``offset`` pushes up on the part
    with pressure k_f·δ (δ the depth below it), over the floor area the part presses on.

    Energy ½ k_f Σ_k w_k ∫ δ_k(x)² dx: for each line of boundary nodes ``chains[k]``
    (the bottom face then the end face, at one z of the slab, tributary width ``w_k``) the
    boundary is the polyline through its nodes and the integral over the floor is exact on
    each segment (both ends below: ℓ (δ_a² + δ_a δ_b + δ_b²)/3; one end below: the part
    below, ℓ δ_a³ / (3 (δ_a − δ_b)); ℓ the segment's length along x). Its gradient is the
    nodal force (pressure normal to the boundary, so a wedge pressed in is pushed back and
    out); the tangent is a central difference of the gradient on each active segment.
    """

    kind = "winkler_floor"
    supports = False

    def __init__(self, offset: float, modulus: float, chains, widths):
        self.offset = float(offset)
        self.modulus = float(modulus)
        self.chains = [np.asarray(c, np.int64) for c in chains]
        self.widths = np.asarray(widths, float)

    def setup(self, model):
        super().setup(model)
        a = np.concatenate([c[:-1] for c in self.chains])
        b = np.concatenate([c[1:] for c in self.chains])
        w = np.concatenate([np.full(c.size - 1, wk) for c, wk in zip(self.chains, self.widths)])
        self.a, self.b, self.w = a, b, w

    def _grad(self, xa, ya, xb, yb, w):
        """Segment energies and their gradients wrt (xa, ya, xb, yb), vectorised."""
        da, db = -(ya + self.offset), -(yb + self.offset)
        dx = xb - xa
        ell = np.abs(dx)
        sgn = np.sign(dx)
        both = (da >= 0) & (db >= 0)
        only_a = (da > 0) & (db < 0)
        only_b = (db > 0) & (da < 0)
        I = np.zeros_like(da)
        Ia = np.zeros_like(da)
        Ib = np.zeros_like(da)
        I[both] = (da[both] ** 2 + da[both] * db[both] + db[both] ** 2) / 3.0
        Ia[both] = (2 * da[both] + db[both]) / 3.0
        Ib[both] = (da[both] + 2 * db[both]) / 3.0
        for m, p, q, Ip, Iq in ((only_a, da, db, Ia, Ib), (only_b, db, da, Ib, Ia)):
            pm, qm = p[m], q[m]
            den = pm - qm
            I[m] = pm ** 3 / (3.0 * den)
            Ip[m] = pm ** 2 * (2 * pm - 3 * qm) / (3.0 * den ** 2)
            Iq[m] = pm ** 3 / (3.0 * den ** 2)
        c = 0.5 * self.modulus * w
        E = c * ell * I
        g = np.stack([-c * sgn * I, -c * ell * Ia, c * sgn * I, -c * ell * Ib], axis=1)
        return E, g

    def _coords(self, u):
        P = self.X + u.reshape(-1, self.dim)
        return P[self.a, 0], P[self.a, 1], P[self.b, 0], P[self.b, 1]

    def energy(self, u, t):
        return float(self._grad(*self._coords(u), self.w)[0].sum())

    def evaluate(self, u, t):
        xa, ya, xb, yb = self._coords(u)
        R = np.zeros_like(u)
        active = np.flatnonzero(np.minimum(ya, yb) < -self.offset)     # a segment end below
        if active.size == 0:
            z = np.zeros(0, np.int64)
            return R, z, z, np.zeros(0)
        q = np.stack([xa[active], ya[active], xb[active], yb[active]], axis=1)
        w = self.w[active]
        _, g = self._grad(*q.T, w)
        dofs = np.stack([self.a[active] * self.dim, self.a[active] * self.dim + 1,
                         self.b[active] * self.dim, self.b[active] * self.dim + 1], axis=1)
        np.add.at(R, dofs.ravel(), g.ravel())
        h = 1e-7 * max(1.0, float(np.abs(q).max()))
        H = np.empty((active.size, 4, 4))
        for j in range(4):
            qp, qm = q.copy(), q.copy()
            qp[:, j] += h
            qm[:, j] -= h
            H[:, :, j] = (self._grad(*qp.T, w)[1] - self._grad(*qm.T, w)[1]) / (2 * h)
        H = 0.5 * (H + H.transpose(0, 2, 1))
        rows = np.repeat(dofs, 4, axis=1).ravel()
        cols = np.tile(dofs, (1, 4)).ravel()
        return R, rows, cols, H.reshape(active.size, 16).ravel()

    def force(self, u) -> np.ndarray:
        """The floor's total force on the part (N), (dim,)."""
        return -self.evaluate(u, 0.0)[0].reshape(-1, self.dim).sum(axis=0)


@dataclass
class TruthModel:
    """A built truth: the model, its marker places (3D), the run's times and what was
    added (for the checks)."""

    model: fourdp.Model
    markers3d: np.ndarray
    run_times: np.ndarray
    info: dict


def build_truth(case: TruthCase, nominal: Nominal, refine: int = 3, plugins=None,
                frames=None) -> TruthModel:
    """The hex27 plane-strain slab of ``case`` (see the module doc)."""
    plugins = plugins or fourdp.plugin_manager()
    frames = nominal.frames if frames is None else np.asarray(frames, float)
    p = case.params
    L, W, H = nominal.length, nominal.width, nominal.thickness
    nx = refine * (nominal.nodes[0] - 1) + 1
    x_axis = np.linspace(0.0, L, nx)
    jaw = case.effect in ("jaw", "jaw_gravity")
    if jaw:
        n_jaw = max(1, int(round(JAW_LENGTH / (2.0 * L / (nx - 1)))))
        x_axis = np.concatenate([np.linspace(-JAW_LENGTH, 0.0, 2 * n_jaw + 1)[:-1], x_axis])
    y_parts, y0, bands = [np.zeros(1)], 0.0, []
    for name, t, _, n in nominal.layers:
        y_parts.append(np.linspace(y0, y0 + t, refine * n + 1)[1:])
        bands.append((name, y0, y0 + t))
        y0 += t
    y_axis = np.concatenate(y_parts)
    z_axis = np.array([0.0, 0.5 * W, W])
    mesh = structured_grid([x_axis, y_axis, z_axis], element_family("hex27"))
    _add_standard_sets(mesh, W)
    model = fourdp.Model(mesh, plane="strain", width=W, name=f"truth {case.name}")
    X = mesh.X
    cen = mesh.centroids()
    tol = 1e-9 * L
    info: dict = {"nodes": [int(x_axis.size), int(y_axis.size), 3],
                  "unknowns": int(mesh.n_dofs)}

    fluid = p.get("fluid_density", 0.0)
    gravity = case.effect in ("buoyant_gravity", "jaw_gravity") or case.weight or \
        nominal.has_weight
    span = float(frames[-1] - min(frames[0], 0.0))
    t_table = np.linspace(0.0, max(float(frames[-1]), 1e-9), TABLE_SAMPLES)
    gel_table = None
    for name, y_lo, y_hi in bands:
        table = next(t for n, _, t, _ in nominal.layers if n == name)
        rows = np.flatnonzero((cen[:, 1] > y_lo) & (cen[:, 1] < y_hi) & (cen[:, 0] > 0.0))
        rho = float(table.get("density", 1e-9)) - fluid
        if rho < 0:
            raise ValueError(f"fluid density {fluid:g} floats layer {name!r}")
        if table["model"] == "hydrogel":
            gel_table = table
            u = table.get("u_inf")
            u = [float(u)] * 3 if np.isscalar(u) else [float(v) for v in u]
            if case.effect == "diffusion":
                h = y_hi - y_lo
                ys = np.unique(np.round(X[mesh.conn[rows]][:, :, 1], 12))
                edges = ys[::2] - y_lo                   # element rows: every other grid line
                tau = float(table["tau"])
                c = diffusion_profile(p["diffusivity"], h, lambda t: 1.0 - np.exp(-t / tau),
                                      t_table, edges)
                for r in range(edges.size - 1):
                    strains = np.column_stack([u[0] * c[:, r], u[1] * c[:, r],
                                               np.zeros(t_table.size)])
                    sel = rows[(cen[rows, 1] > y_lo + edges[r]) & (cen[rows, 1] < y_lo + edges[r + 1])]
                    model.set_subregion(sel, _material(plugins, f"{name}_row{r}", table,
                                                       density=rho,
                                                       strain_table=(t_table, strains)))
                info["gel_rows"] = int(edges.size - 1)
                continue
            if case.effect == "two_mode":
                w, t1, t2 = p["weight2"], p["tau1"], p["tau2"]
                k = (1 - w) * (1 - np.exp(-t_table / t1)) + w * (1 - np.exp(-t_table / t2))
                strains = np.column_stack([u[0] * k, u[1] * k, np.zeros(t_table.size)])
                model.set_subregion(rows, _material(plugins, name, table, density=rho,
                                                    strain_table=(t_table, strains)))
                continue
        model.set_subregion(rows, _material(plugins, name, table, density=rho))
    if gel_table is None:
        raise ValueError(f"{nominal.path}: no hydrogel layer")

    # held across the width: exact plane strain
    model.fix(np.arange(mesh.n_nodes), [2], "plane strain (z)")
    Springs = plugins.terms.get("springs")
    wz = simpson_weights(z_axis)
    if not jaw:
        model.fix(np.flatnonzero(np.abs(X[:, 0]) < tol), [0, 1], "clamp face")
    else:
        jaw_rows = np.flatnonzero(cen[:, 0] < 0.0)
        E_jaw = JAW_MODULUS * float(gel_table["E"])
        model.set_subregion(jaw_rows, _material(plugins, "jaw", {"model": "elastomer",
                                                                 "E": E_jaw, "nu": 0.3},
                                                density=1e-15))
        wy = simpson_weights(y_axis)
        yi = np.searchsorted(y_axis, X[:, 1] - tol)
        zi = np.searchsorted(z_axis, X[:, 2] - tol)
        area = wy[yi] * wz[zi]                   # tributary area on a y–z face
        outer = np.flatnonzero(np.abs(X[:, 0] + JAW_LENGTH) < tol)
        yc = float(np.sum(area[outer] * X[outer, 1]) / area[outer].sum())
        # a bed of x-springs k_i = c·A_i: moment of a rotation θ about yc = c Σ A_i (y_i − yc)² θ
        c_bed = p["rotational"] / float(np.sum(area[outer] * (X[outer, 1] - yc) ** 2))
        for term in _grouped_terms(outer, area[outer],
                                   lambda nodes, a: Springs(nodes, [c_bed * a, 0.0, 0.0])):
            model.add_term(term)
        face = np.flatnonzero(np.abs(X[:, 0]) < tol)
        ky = p["stiffness"] / area[face].sum()
        for term in _grouped_terms(face, area[face],
                                   lambda nodes, a: Springs(nodes, [0.0, ky * a, 0.0])):
            model.add_term(term)
        info["jaw"] = {"length_mm": JAW_LENGTH, "E_MPa": E_jaw, "rotation_centre_y": yc,
                       "bed_modulus_N_per_mm3": c_bed, "axial_N_per_mm": c_bed * float(
                           area[outer].sum())}
    if case.effect == "compliant_floor":
        # the lower boundary at each z: the bottom face from the clamp to the tip, then up
        # the end face; each z line stands for its tributary width of the slab
        chains = []
        for zk in z_axis:
            line = np.abs(X[:, 2] - zk) < tol
            bottom = np.flatnonzero(line & (np.abs(X[:, 1]) < tol))
            bottom = bottom[np.argsort(X[bottom, 0])]
            end = np.flatnonzero(line & (np.abs(X[:, 0] - L) < tol) & (X[:, 1] > tol))
            end = end[np.argsort(X[end, 1])]
            chains.append(np.concatenate([bottom, end]))
        floor = WinklerFloor(p["offset"], p["stiffness"], chains, wz)
        model.add_term(floor)
        info["floor_width_mm"] = float(wz.sum())
    if gravity:
        model.add_gravity([0.0, -G, 0.0])

    loaded = gravity
    t0 = min(float(frames[0]), 0.0)
    if loaded:           # the weight has crept to equilibrium before the first frame
        tau_v = max(m.viscosity / m.E for m in model.materials)
        t0 -= max(10.0 * tau_v, 0.02 * span)
    else:
        t0 -= 1e-3 * span
    run_times = np.concatenate([[t0], frames])
    markers = marker_places(L, H)
    markers3d = np.column_stack([markers, np.full(len(markers), 0.5 * W)])
    return TruthModel(model, markers3d, run_times, info)


def simulate_truth(case: TruthCase, nominal: Nominal, refine: int = 3, plugins=None,
                   frames=None) -> dict:
    """Run the truth of ``case``; the clean marker tracks (frames, markers, 2) in the
    nominal frame and what was checked (no inverted element, the floor touched)."""
    truth = build_truth(case, nominal, refine, plugins, frames)
    model = truth.model
    t_start = time.perf_counter()
    result = model.simulate(truth.run_times, fourdp.SolverOptions(rtol=TRUTH_RTOL))
    wall = time.perf_counter() - t_start
    mm = map_markers(model.mesh, truth.markers3d)
    pos = mm.positions(result.positions[1:])
    info = dict(truth.info)
    info.update(wall_s=wall, steps=int(result.stats["steps"]),
                newton=int(result.stats["newton_iterations"]),
                z_drift_mm=float(np.abs(pos[..., 2] - truth.markers3d[None, :, 2]).max()))
    U = result.positions[-1] - model.mesh.X
    F, _ = model.kinematics(U)
    info["min_detF"] = float(np.linalg.det(F).min())
    if info["min_detF"] <= 0.2:
        raise RuntimeError(f"truth {case.name}: an element inverts (det F = "
                           f"{info['min_detF']:.3g}): refine less or soften the effect")
    if case.effect == "compliant_floor":
        floor = next(t for t in model.terms if isinstance(t, WinklerFloor))
        depth = -(result.positions[1:, :, 1] + floor.offset)          # > 0: below the floor
        touched = (depth > 0).any(axis=1)
        if not touched.any():
            raise RuntimeError(f"truth {case.name}: the floor {floor.offset:.3g} mm below is "
                               "never touched")
        boundary = np.zeros(model.mesh.n_nodes, bool)
        for c in floor.chains:
            boundary[c] = True
        if np.any(depth[:, ~boundary] > 0):
            raise RuntimeError(f"truth {case.name}: nodes off the bottom and end faces pass "
                               "the floor")
        first = int(np.argmax(touched))
        U_end = (result.positions[-1] - model.mesh.X).ravel()
        info.update(first_contact_s=float(truth.run_times[1:][first]),
                    max_penetration_mm=float(depth.max()),
                    contact_nodes_final=int((depth[-1] > 0).sum()),
                    floor_force_final_N=floor.force(U_end).tolist())
    return {"positions": pos[..., :2], "info": info}


# --- recordings and the cache -------------------------------------------------------------

def _physics_key(case: TruthCase, nominal: Nominal, refine: int, frames: np.ndarray) -> str:
    payload = {"effect": case.effect, "params": case.params, "weight": case.weight,
               "nominal": nominal.digest, "refine": refine, "frames": frames.tolist(),
               "version": VERSION, "rtol": TRUTH_RTOL, "markers": [MARKERS, MARKER_START],
               "jaw": [JAW_LENGTH, JAW_MODULUS], "table": TABLE_SAMPLES}
    if case.effect in IMPLEMENTATION:
        payload["implementation"] = IMPLEMENTATION[case.effect]
    return hashlib.sha1(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:12]


def clean_truth(case: TruthCase, nominal: str | Path = MODEL, *, refine: int = 3,
                frames=None, cache_dir: str | Path | None = CACHE, plugins=None) -> dict:
    """The clean truth of ``case`` (``positions`` (frames, markers, 2) mm, ``times``,
    ``reference``, ``info``), from ``cache_dir`` when made before (None: no cache)."""
    nom = Nominal.read(nominal)
    frames = nom.frames if frames is None else np.asarray(frames, float)
    key = _physics_key(case, nom, refine, frames)
    path = None
    if cache_dir is not None:
        path = Path(cache_dir) / f"truth-{case.effect}-{key}.json"
        if path.is_file():
            d = json.loads(path.read_text(encoding="utf-8"))
            d["positions"] = np.asarray(d["positions"], float)
            d["times"] = np.asarray(d["times"], float)
            d["reference"] = np.asarray(d["reference"], float)
            return d
    run = simulate_truth(case, nom, refine, plugins, frames)
    d = {"effect": case.effect, "params": case.params, "weight": case.weight,
         "nominal": str(nom.path), "refine": refine, "key": key,
         "times": frames, "reference": marker_places(nom.length, nom.thickness),
         "positions": run["positions"], "info": run["info"]}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(d, indent=1, default=lambda v: np.asarray(v).tolist()),
                       encoding="utf-8")
        tmp.replace(path)
    return d


def make_recording(case: TruthCase, nominal: str | Path = MODEL, *, refine: int = 3,
                   frames=None, cache_dir: str | Path | None = CACHE, plugins=None) -> Recording:
    """The recording of ``case``: its truth's marker tracks plus Gaussian noise of σ =
    ``case.noise`` (seeded by the case), X, Y in the nominal model's frame. ``nominal``
    is the benchmark's nominal model (for the jaw case the truth adds the part's weight
    itself; diagnose it against :func:`nominal_for`). Cached in ``cache_dir`` as the
    clean truth (JSON) and the recording (CSV, read back)."""
    truth = clean_truth(case, nominal, refine=refine, frames=frames, cache_dir=cache_dir,
                        plugins=plugins)
    rng = np.random.default_rng([zlib.crc32(case.effect.encode()), case.seed, 7919])
    clean = truth["positions"]
    noisy = clean + case.noise * rng.standard_normal(clean.shape)
    params = ", ".join(f"{k} = {v:.6g} {unit(case.effect, k)}"
                       for k, v in case.params.items()) or "none"
    meta = {"source": f"independent truth (bench/independent_truth.py): hex27 slab "
                      f"{'×'.join(map(str, truth['info']['nodes']))} nodes",
            "effect": case.effect, "truth": params,
            "noise": f"{case.noise:.6g} mm, seed {case.seed}",
            "expected": case.label}
    rec = Recording(truth["times"], [f"m{i + 1}" for i in range(len(truth["reference"]))],
                    truth["reference"], noisy, ["1"], meta)
    if cache_dir is None:
        return rec
    tag = hashlib.sha1(f"{truth['key']} {case.seed} {case.noise!r}".encode()).hexdigest()[:8]
    path = Path(cache_dir) / f"{case.name}-{tag}.csv"
    if not path.is_file():
        rec.write_csv(path)
    return read_recording(path)


def baseline_case(case: TruthCase) -> TruthCase:
    """The case without its effect (what the nominal model knows): the control, or for a
    case whose nominal knows the part's weight, the weight alone."""
    return TruthCase("control", 0, {}, case.noise, weight=case.weight)


def effect_size(case: TruthCase, nominal: str | Path = MODEL, **kw) -> dict:
    """How big the effect is: the largest marker displacement (mm) of the truth from its
    baseline (:func:`baseline_case`, same mesh and frames), when, and in σ of the case."""
    truth = clean_truth(case, nominal, **kw)
    b = clean_truth(baseline_case(case), nominal, **kw)["positions"]
    d = np.linalg.norm(truth["positions"] - b, axis=-1)
    k, m = np.unravel_index(int(d.argmax()), d.shape)
    return {"peak_mm": float(d.max()), "peak_sigma": float(d.max() / case.noise),
            "rms_mm": float(np.sqrt(np.mean(d ** 2))), "frame": int(k), "marker": int(m),
            "time": float(truth["times"][k])}
