"""Markers as material points: the inverse isoparametric map is exact where the element
is (patch-test logic: an affine field for every family, a biquadratic one for quad9)."""

from __future__ import annotations

import numpy as np
import pytest

from fourdp.diagnose import map_markers
from fourdp.fe.mesh import strip_mesh


def _distorted(element: str):
    """A two-layer strip with interior nodes moved (elements no longer rectangles)."""
    mesh = strip_mesh(10.0, [("a", 1.0), ("b", 2.0)], nodes=(9, 9) if element != "quad4" else (9, 7),
                      element=element)
    X = mesh.X.copy()
    rng = np.random.default_rng(1)
    inner = (X[:, 0] > 0) & (X[:, 0] < 10) & (X[:, 1] > 0) & (X[:, 1] < 3)
    if element == "quad9":    # move whole element corners only, keeping edges straight
        inner &= (np.round(X[:, 0] / 1.25) % 2 == 0) & (np.round(X[:, 1] / 0.5) % 2 == 0)
    X[inner] += rng.uniform(-0.12, 0.12, size=(inner.sum(), 2))
    if element == "quad9":    # mid-side and centre nodes back on the straight edges
        for e in mesh.conn:
            c = X[e[[0, 2, 8, 6]]]
            X[e[1]], X[e[3]] = (c[0] + c[1]) / 2, (c[0] + c[3]) / 2
            X[e[5]], X[e[7]] = (c[1] + c[2]) / 2, (c[3] + c[2]) / 2
            X[e[4]] = c.mean(axis=0)
    return mesh.with_coordinates(X)


@pytest.mark.parametrize("element", ["quad9", "quad4", "tri3"])
def test_affine_field_is_interpolated_exactly_at_any_reference_point(element):
    """x = A X + b on the nodes ⇒ x = A X + b at every marker (to round-off), on a
    distorted mesh, including markers on the faces and at corners."""
    mesh = _distorted(element)
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(0, 10, 40), rng.uniform(0, 3, 40)])
    pts = np.vstack([pts, [[0, 0], [10, 3], [5, 3], [0, 1.7], [10, 0.3]]])
    A = np.array([[1.1, 0.3], [-0.2, 0.9]])
    b = np.array([0.5, -1.0])
    nodal = mesh.X @ A.T + b
    m = map_markers(mesh, pts)
    assert np.allclose(m.positions(nodal), pts @ A.T + b, atol=1e-11)
    # and the same through a history axis: (nt, nn, dim) → (nt, nm, dim)
    assert m.positions(np.stack([mesh.X, nodal])).shape == (2, len(pts), 2)


def test_quad9_reproduces_a_biquadratic_field():
    """The 9-node element interpolates any field in span{1, X, Y, X², XY, Y², X²Y, XY²,
    X²Y²} exactly on a rectangular grid."""
    mesh = strip_mesh(6.0, [("a", 2.0)], nodes=(7, 5))
    f = lambda P: np.column_stack([P[:, 0] ** 2 * P[:, 1] ** 2 - P[:, 0] * P[:, 1],
                                   P[:, 1] ** 2 + 3 * P[:, 0] ** 2 * P[:, 1]])
    pts = np.random.default_rng(3).uniform([0, 0], [6, 2], size=(30, 2))
    assert np.allclose(map_markers(mesh, pts).positions(f(mesh.X)), f(pts), atol=1e-10)


def test_strip_direction_follows_a_rigid_rotation():
    """Rotating the whole part by θ turns the strip direction F e_x into (cos θ, sin θ)."""
    mesh = strip_mesh(10.0, [("a", 1.0)], nodes=(11, 5))
    th = np.radians(35.0)
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    m = map_markers(mesh, np.array([[2.0, 0.5], [7.3, 1.0]]))
    t = m.tangents(mesh.X @ R.T, mesh.X)
    assert np.allclose(t, [[np.cos(th), np.sin(th)]] * 2, atol=1e-12)


def test_a_marker_drawn_just_outside_a_face_is_taken_onto_it():
    """Within the surface tolerance (1% of the element) a marker sits on the face."""
    mesh = strip_mesh(10.0, [("a", 1.0)], nodes=(11, 5))
    m = map_markers(mesh, np.array([[4.0, 1.004]]))
    assert np.allclose(m.positions(mesh.X), [[4.0, 1.0]])
