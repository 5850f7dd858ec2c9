"""Shared builders and measuring tools of the verification suite.

Nothing here asserts anything: the tests do. The tools are deliberately independent of
the code under test (no metric plugins, no solver internals): curvature by a geometric
circle fit, rigid motions by a Kabsch/Procrustes fit, the Timoshenko bilayer formula and
an independent composite-beam solution.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

import fourdp

# The paper's bilayer (SPEC §4): hydrogel 3 mm on TPU 1 mm, plane strain.
LENGTH = 73.81
LAYERS = (("tpu", 1.0), ("gel", 3.0))
E_TPU, NU_TPU = 12.0, 0.3
E_GEL, NU_GEL = 0.3, 0.45


# --- materials with exactly known stimulus histories ----------------------------------------

class StepStrain(fourdp.Material):
    """Free strain ``strain`` switched on at t = 0⁺ (zero at t = 0, rate 0 elsewhere)."""

    def __init__(self, name, strain, **common):
        super().__init__(name, **common)
        self.strain = np.asarray(strain, float)

    def stimulus_strain(self, t):
        return self.strain.copy() if t > 0.0 else np.zeros(3)

    def stimulus_strain_rate(self, t):
        return np.zeros(3)


class RampStrain(fourdp.Material):
    """Free strain ramped linearly from 0 at t = 0 to ``strain`` at ``ramp_time``, then held."""

    def __init__(self, name, strain, ramp_time=1.0, **common):
        super().__init__(name, **common)
        self.strain = np.asarray(strain, float)
        self.ramp_time = float(ramp_time)

    def stimulus_strain(self, t):
        return self.strain * min(max(t, 0.0) / self.ramp_time, 1.0)

    def stimulus_strain_rate(self, t):
        return self.strain / self.ramp_time if 0.0 <= t < self.ramp_time else np.zeros(3)


# --- the standard bilayer ----------------------------------------------------------------------

def bilayer_model(u, *, length=LENGTH, nodes=(31, 9), element="quad9", plane="strain",
                  ramp_time=1.0, gel_viscosity=0.0, tpu_viscosity=0.0):
    """The paper's gel-on-TPU strip; the gel's free strain ramps to ``u`` in x and y.

    ``u`` is a number (the same in x, y and z; z acts only with ``stimulus_zz``) or a
    3-vector. Elastic by default, so the state at ``ramp_time`` is the static solution.
    """
    mesh = fourdp.strip_mesh(length, list(LAYERS), nodes=nodes, element=element)
    model = fourdp.Model(mesh, plane=plane)
    strain = np.broadcast_to(np.asarray(u, float), (3,))
    model.set_subregion("tpu", fourdp.Material("tpu", E=E_TPU, nu=NU_TPU,
                                               viscosity=tpu_viscosity))
    model.set_subregion("gel", RampStrain("gel", strain, ramp_time, E=E_GEL, nu=NU_GEL,
                                          viscosity=gel_viscosity))
    return model


def static_final(model, t_end=1.0, **options):
    """Quasi-static implicit run from 0 to ``t_end``; returns the Result."""
    opts = dict(integrator="implicit", inertia=False, rtol=1e-3, atol=1e-8)
    opts.update(options)
    return model.simulate(np.linspace(0.0, t_end, 3), fourdp.SolverOptions(**opts))


def sorted_set(mesh, name, axis=0):
    """Node indices of a set ordered by their reference coordinate along ``axis``."""
    nodes = mesh.node_set(name)
    return nodes[np.argsort(mesh.X[nodes, axis])]


def line_nodes(mesh, y, x_range=None):
    """Nodes on the reference line Y = y (optionally x_lo ≤ X ≤ x_hi), ordered by X."""
    lo = [-np.inf if x_range is None else x_range[0], y]
    hi = [np.inf if x_range is None else x_range[1], y]
    nodes = mesh.nodes_in_box(lo, hi)
    return nodes[np.argsort(mesh.X[nodes, 0])]


# --- closed forms --------------------------------------------------------------------------

def plane_strain_modulus(E, nu):
    return E / (1.0 - nu * nu)


def timoshenko_curvature(d_eps, h1, h2, E1, E2):
    """Timoshenko (1925) bimetal curvature κ = 6Δε(1+m)² / (h[3(1+m)² + (1+mn)(m² + 1/(mn))])
    with m = h1/h2, n = E1/E2, h = h1 + h2 (E are the beam moduli, E/(1−ν²) in plane strain)."""
    m, n, h = h1 / h2, E1 / E2, h1 + h2
    return 6.0 * d_eps * (1 + m) ** 2 / (h * (3 * (1 + m) ** 2 + (1 + m * n) * (m * m + 1 / (m * n))))


def composite_beam_curvature(d_eps, h1, h2, E1, E2):
    """Independent route: Euler–Bernoulli strain ε(y) = ε₀ + κ y across two bonded layers
    (layer 1 on 0 < y < h1, layer 2 with free strain Δε on h1 < y < h1 + h2); zero axial force
    and zero moment give a 2 × 2 linear system in (ε₀, κ). Returns (κ, ε₀)."""
    layers = [(0.0, h1, E1, 0.0), (h1, h1 + h2, E2, d_eps)]
    A = np.zeros((2, 2))
    b = np.zeros(2)
    for y0, y1, E, e in layers:
        m0, m1, m2 = y1 - y0, (y1**2 - y0**2) / 2, (y1**3 - y0**3) / 3
        # ∫ E (ε₀ + κ y − e) [1, y] dy = 0
        A[0] += E * np.array([m0, m1])
        A[1] += E * np.array([m1, m2])
        b += E * e * np.array([m0, m1])
    eps0, kappa = np.linalg.solve(A, b)
    return kappa, eps0


# --- measuring -----------------------------------------------------------------------------

def rigid_fit(A, B):
    """Kabsch: rotation R and translation t minimising Σ|R a + t − b|². Returns (R, t, max
    residual)."""
    a0, b0 = A.mean(axis=0), B.mean(axis=0)
    H = (A - a0).T @ (B - b0)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    D = np.diag([1.0] * (A.shape[1] - 1) + [d])
    R = Vt.T @ D @ U.T
    t = b0 - R @ a0
    res = np.linalg.norm(A @ R.T + t - B, axis=1).max()
    return R, t, res


def shape_difference(x1, x2):
    """Largest nodal distance between two deformed shapes after the best rigid fit."""
    return rigid_fit(x1, x2)[2]


def fit_curvature(points):
    """Curvature (magnitude, 1/mm) of the circle best fitting ``points`` (n, 2) in the
    geometric (orthogonal-distance) sense.

    The points are centred and turned to their principal axes; the circle is parameterised
    by its point (x0, y0) of horizontal tangent and its signed curvature k, with the
    orthogonal distance written in a form that stays regular as k → 0, so that nearly flat
    arcs (k L ~ 1e-3) fit as well as strongly curved ones (up to a half circle).
    """
    p = np.asarray(points, float)
    p = p - p.mean(axis=0)
    _, _, Vt = np.linalg.svd(p, full_matrices=False)
    q = p @ Vt.T
    x, y = q[:, 0], q[:, 1]
    c2, c1, c0 = np.polyfit(x, y, 2)
    x0 = -c1 / (2 * c2) if abs(c1) < abs(2 * c2) * np.ptp(x) else 0.0

    def residual(par):
        xa, ya, k = par
        dx, dy = x - xa, y - ya
        return (k * (dx * dx + dy * dy) - 2 * dy) / (1 + np.sqrt((k * dx) ** 2 + (1 - k * dy) ** 2))

    y0 = np.polyval([c2, c1, c0], x0)
    sol = least_squares(residual, [x0, y0, 2 * c2], xtol=1e-15, ftol=1e-15, gtol=1e-15,
                        x_scale=[np.ptp(x), np.ptp(x), 1.0 / np.ptp(x)])
    return abs(sol.x[2]), np.abs(sol.fun).max()


def turning_angle(points):
    """Total turning (rad) of the polyline through ``points``: the sum of the angle changes
    between successive segments."""
    seg = np.diff(points, axis=0)
    ang = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
    return ang[-1] - ang[0]


def polyline_length(points):
    return np.linalg.norm(np.diff(points, axis=0), axis=1).sum()


def rotation(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def stored_energy(model, E, state):
    """∫ ½ ε^VE : D : ε^VE dV, with ε^VE = E − ε⁴ᴰ and the plane-strain zz part, computed
    here from the Lamé constants (independent of the stress routine)."""
    eve = E - state.e4[:, None]
    tr = np.trace(eve, axis1=2, axis2=3) + state.zz[:, None]
    ee = np.einsum("eqij,eqij->eq", eve, eve) + state.zz[:, None] ** 2
    w = 0.5 * state.lam[:, None] * tr**2 + state.mu[:, None] * ee
    return float((w * model.geometry.wdet).sum())
