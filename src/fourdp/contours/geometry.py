"""Shape descriptors of a planar curve, point-to-curve distances and rigid registration.

Everything here works on an ordered polyline ``P`` (n, 2) in a y-up frame (mm) and does
not care whether it came from a photo (a traced contour) or from a simulation (a node row
of the deformed mesh).

Descriptors (:func:`descriptors`):

* θ_tip — total turning angle ∫κ ds (degrees, signed, counter-clockwise positive along
  the point order): the unwrapped change of the tangent direction from the first to the
  last point. End tangents come from the quadratic through the first (last) three points,
  so a coarse polyline through an arc — a simulated node row with 31 nodes — gives the
  arc's angle, not the chords' (which fall short by θ/N on N chords);
* mean curvature θ/L (1/mm, signed) and the spread (standard deviation) of the signed
  curvature along the curve, both on ``samples`` equally spaced stations (the same
  resolution for a dense trace and a coarse node row);
* end-to-end chord |P_end − P_start| (mm) and its ratio to the length.

Distance (:func:`register`, :func:`compare`): the measured curve is moved by the rigid
motion (rotation + translation; a mirror image as an option) that minimises the
symmetric mean-square point-to-curve distance (iterative closest points, from both
curves' points to the other polyline, started from arc-length correspondences in both
traversal directions). The result does not depend on where, or which way round, the strip
lies in the photo. :func:`compare` returns the per-point residuals along the measured
curve — the signed distance to the simulated curve at each contour point, with its arc
length — for locating where a shape differs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UserError


# --- basic polyline operations ----------------------------------------------------------

def _clean(P) -> np.ndarray:
    P = np.asarray(P, float)
    if P.ndim != 2 or P.shape[1] != 2:
        raise UserError(f"a curve must be an (n, 2) array of points, got shape {P.shape}")
    keep = np.concatenate([[True], np.linalg.norm(np.diff(P, axis=0), axis=1) > 0.0])
    P = P[keep]
    if len(P) < 2:
        raise UserError("a curve needs at least two distinct points")
    return P


def arclength(P) -> np.ndarray:
    P = np.asarray(P, float)
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])


def length(P) -> float:
    return float(arclength(P)[-1])


def resample(P, n: int) -> np.ndarray:
    """n points equally spaced in arc length along the polyline (linear interpolation)."""
    P = _clean(P)
    s = arclength(P)
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, P[:, 0]), np.interp(t, s, P[:, 1])])


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def _end_tangent(P: np.ndarray, at_start: bool) -> float:
    """Direction angle of the tangent at an end: derivative of the quadratic (Lagrange,
    chord-length parameter) through the three end points; the chord if only two."""
    Q = P[:3] if at_start else P[::-1][:3]
    if len(Q) < 3:
        d = Q[1] - Q[0]
    else:
        s1 = np.linalg.norm(Q[1] - Q[0])
        s2 = s1 + np.linalg.norm(Q[2] - Q[1])
        # d/ds of the Lagrange interpolant at s = 0
        d = Q[0] * (-(s1 + s2) / (s1 * s2)) + Q[1] * (s2 / (s1 * (s2 - s1))) \
            + Q[2] * (-s1 / (s2 * (s2 - s1)))
    a = float(np.arctan2(d[1], d[0]))
    return a if at_start else float(_wrap(a + np.pi))


def tangent_angles(P) -> tuple[np.ndarray, np.ndarray]:
    """Unwrapped direction of each chord and the arc length of its midpoint."""
    P = _clean(P)
    d = np.diff(P, axis=0)
    phi = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    s = arclength(P)
    return phi, 0.5 * (s[1:] + s[:-1])


def turning_angle(P, end_tangents: str = "quadratic") -> float:
    """θ_tip = ∫κ ds in degrees: signed total turn of the tangent (counter-clockwise +).

    ``end_tangents = "quadratic"`` adds the turn between each end tangent and the end
    chord (exact on a polyline through an arc); ``"chord"`` is the polyline's own turn."""
    P = _clean(P)
    phi, _ = tangent_angles(P)
    total = phi[-1] - phi[0]
    if end_tangents == "quadratic" and len(P) >= 3:
        total += _wrap(phi[0] - _end_tangent(P, True))
        total += _wrap(_end_tangent(P, False) - phi[-1])
    elif end_tangents not in ("quadratic", "chord"):
        raise UserError(f"unknown end_tangents {end_tangents!r}; allowed: quadratic, chord")
    return float(np.degrees(total))


def curvature_profile(P, samples: int = 31) -> tuple[np.ndarray, np.ndarray]:
    """Signed curvature κ (1/mm) at ``samples`` stations equally spaced in arc length,
    and their arc lengths: the derivative of the unwrapped tangent angle, which is
    interpolated from the chords' midpoints (where a chord of an arc is exactly tangent)."""
    P = _clean(P)
    phi, sm = tangent_angles(P)
    L = length(P)
    s = np.linspace(0.0, L, samples)
    if len(P) >= 3:     # the end tangents anchor the angle at s = 0 and s = L
        sm = np.concatenate([[0.0], sm, [L]])
        phi = np.concatenate([[phi[0] - _wrap(phi[0] - _end_tangent(P, True))], phi,
                              [phi[-1] + _wrap(_end_tangent(P, False) - phi[-1])]])
    return np.gradient(np.interp(s, sm, phi), s), s


def descriptors(P, samples: int = 31) -> dict:
    """θ_tip (deg), length, mean curvature θ/L and its spread (1/mm), chord (mm)."""
    P = _clean(P)
    L = length(P)
    theta = turning_angle(P)
    kappa, _ = curvature_profile(P, samples)
    chord = float(np.linalg.norm(P[-1] - P[0]))
    return {"theta_deg": theta, "length": L, "mean_curvature": np.radians(theta) / L,
            "curvature_std": float(np.std(kappa)), "chord": chord, "chord_ratio": chord / L}


# --- point-to-curve distance ------------------------------------------------------------

@dataclass
class Projection:
    """The closest points on a polyline for each of a set of points."""

    distance: np.ndarray     # (m,) ≥ 0
    signed: np.ndarray       # (m,) + when the point lies left of the curve's direction
    closest: np.ndarray      # (m, 2)
    segment: np.ndarray      # (m,) index of the closest segment
    parameter: np.ndarray    # (m,) arc length of the closest point along the curve


def point_to_curve(points, curve, chunk: int = 512) -> Projection:
    """Distance from each point to the polyline ``curve`` (its segments, ends included)."""
    p = np.atleast_2d(np.asarray(points, float))
    C = _clean(curve)
    ax, ay = C[:-1, 0], C[:-1, 1]
    bx, by = np.diff(C[:, 0]), np.diff(C[:, 1])
    L2 = bx * bx + by * by
    s_nodes = arclength(C)
    m = len(p)
    dist, signed = np.empty(m), np.empty(m)
    closest, seg, par = np.empty((m, 2)), np.empty(m, np.int64), np.empty(m)
    for i in range(0, m, chunk):
        qx, qy = p[i:i + chunk, 0:1], p[i:i + chunk, 1:2]
        wx, wy = qx - ax, qy - ay
        t = np.clip((wx * bx + wy * by) / L2, 0.0, 1.0)
        dx, dy = wx - t * bx, wy - t * by
        d2 = dx * dx + dy * dy
        k = np.argmin(d2, axis=1)
        r = np.arange(len(k))
        tk = t[r, k]
        cc = np.column_stack([ax[k] + tk * bx[k], ay[k] + tk * by[k]])
        dk = np.sqrt(d2[r, k])
        cross = bx[k] * dy[r, k] - by[k] * dx[r, k]
        sl = slice(i, i + len(k))
        dist[sl] = dk
        signed[sl] = np.where(cross >= 0.0, 1.0, -1.0) * dk
        closest[sl] = cc
        seg[sl] = k
        par[sl] = s_nodes[k] + tk * np.sqrt(L2[k])
    return Projection(dist, signed, closest, seg, par)


# --- rigid registration -----------------------------------------------------------------

def kabsch(A, B, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """Proper rotation R and translation t minimising Σ w |R a + t − b|² (2D)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    w = np.ones(len(A)) if weights is None else np.asarray(weights, float)
    w = w / w.sum()
    ca, cb = w @ A, w @ B
    H = (A - ca).T @ ((B - cb) * w[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, d]) @ U.T
    return R, cb - R @ ca


_MIRROR = np.diag([1.0, -1.0])


@dataclass
class Registration:
    """x ↦ R (M x) + t, with M the mirror y → −y if ``reflected`` (else the identity)."""

    rotation: np.ndarray
    translation: np.ndarray
    reflected: bool
    rms: float               # symmetric RMS point-to-curve distance after registration
    iterations: int
    reversed_start: bool     # the best start paired the curves in opposite directions

    @property
    def angle_deg(self) -> float:
        return float(np.degrees(np.arctan2(self.rotation[1, 0], self.rotation[0, 0])))

    def apply(self, P) -> np.ndarray:
        Q = np.asarray(P, float)
        if self.reflected:
            Q = Q @ _MIRROR
        return Q @ self.rotation.T + self.translation

    def inverse(self, P) -> np.ndarray:
        Q = (np.asarray(P, float) - self.translation) @ self.rotation
        return Q @ _MIRROR if self.reflected else Q


def _symmetric_rms(S, T) -> float:
    d1 = point_to_curve(S, T).distance
    d2 = point_to_curve(T, S).distance
    return float(np.sqrt(0.5 * (np.mean(d1 ** 2) + np.mean(d2 ** 2))))


def _icp(S, T, R, t, max_iter, tol):
    """Symmetric ICP from (R, t): pairs each source point with its closest point on the
    target polyline and each target point with its closest point on the moved source.
    Stops when an iteration gains less than ``tol`` (absolute) or a 1e-9 fraction."""
    prev = np.inf
    it = 0
    rms = np.inf
    for it in range(1, max_iter + 1):
        X = S @ R.T + t
        fwd = point_to_curve(X, T)
        bwd = point_to_curve(T, X)
        rms = float(np.sqrt(0.5 * (np.mean(fwd.distance ** 2) + np.mean(bwd.distance ** 2))))
        if prev - rms <= max(tol, 1e-9 * rms):
            break
        prev = rms
        # the source point (in source coordinates) closest to each target point
        src_b = S[bwd.segment] + (S[bwd.segment + 1] - S[bwd.segment]) * \
            _fraction(X, bwd)[:, None]
        R, t = kabsch(np.vstack([S, src_b]), np.vstack([fwd.closest, T]))
    return R, t, it, rms


def _fraction(X, proj: Projection) -> np.ndarray:
    """Position of each closest point within its segment of X, as a fraction 0…1."""
    a = X[proj.segment]
    b = X[proj.segment + 1]
    L = np.linalg.norm(b - a, axis=1)
    return np.clip(np.linalg.norm(proj.closest - a, axis=1) / np.where(L > 0, L, 1.0), 0, 1)


def register(source, target, reflection: bool = False, samples: int = 200,
             max_iter: int = 200, tol: float = 1e-12) -> Registration:
    """The rigid motion (and, with ``reflection``, mirror image) of ``source`` that best
    matches the polyline ``target`` (symmetric point-to-curve least squares).

    Both curves are resampled to ``samples`` points equally spaced in arc length; ICP is
    started from the arc-length correspondence in both traversal directions (and for the
    mirrored source), and the best result is kept."""
    S0 = resample(source, samples)
    T = resample(target, samples)
    scale = max(length(S0), length(T))
    starts = []
    for mirrored in ((False, True) if reflection else (False,)):
        S = S0 @ _MIRROR if mirrored else S0
        for rev in (False, True):
            R, t = kabsch(S, T[::-1] if rev else T)
            # a few iterations from every start, then the best one to convergence
            R, t, it, rms = _icp(S, T, R, t, min(15, max_iter), tol * scale)
            starts.append((rms, mirrored, rev, S, R, t, it))
    rms, mirrored, rev, S, R, t, it = min(starts, key=lambda c: c[0])
    R, t, it2, _ = _icp(S, T, R, t, max_iter, tol * scale)
    return Registration(R, t, mirrored, _symmetric_rms(S @ R.T + t, T), it + it2, rev)


# --- comparing a simulated curve with a measured one -----------------------------------

@dataclass
class ContourComparison:
    """A measured contour registered onto a simulated curve, with per-point residuals.

    ``residual[i]`` is the signed distance (mm) from the i-th measured point (moved into
    the simulation's frame) to the simulated curve; ``s[i]`` its arc length along the
    measured contour (``s_norm`` = s/L)."""

    registration: Registration
    s: np.ndarray
    s_norm: np.ndarray
    residual: np.ndarray
    measured: dict
    simulated: dict
    rms: float               # symmetric RMS distance (the registration's objective), mm
    max: float               # largest distance from a measured point to the curve, mm
    registered: np.ndarray   # the measured points in the simulation's frame

    def summary(self) -> dict:
        return {"distance_rms": self.rms, "distance_max": self.max,
                "reflected": self.registration.reflected,
                "rotation_deg": self.registration.angle_deg,
                "theta_measured_deg": self.measured["theta_deg"],
                "theta_simulated_deg": self.simulated["theta_deg"]}


def contour_residuals(simulated, measured, reflection: bool = False, samples: int = 200
                      ) -> ContourComparison:
    """Register ``measured`` (n, 2) onto ``simulated`` (m, 2) and return the per-point
    residuals along the measured curve (the entry point for diagnosis on contours)."""
    M = _clean(measured)
    Sim = _clean(simulated)
    reg = register(M, Sim, reflection=reflection, samples=samples)
    X = reg.apply(M)
    proj = point_to_curve(X, Sim)
    s = arclength(M)
    return ContourComparison(reg, s, s / s[-1], proj.signed, descriptors(M),
                             descriptors(Sim), reg.rms, float(proj.distance.max()), X)


compare = contour_residuals
