"""Contact kernels (fourdp.fe.contact) against closed forms, a brute-force NumPy search,
central differences and action–reaction."""

from __future__ import annotations

import numpy as np
import pytest

import fourdp
from fourdp.fe import contact
from fourdp.fe.bodies import mirrored_pair
from fourdp.fe.contact3d import boundary_triangles
from fourdp.fe.mesh import Base


def _strip(length=40.0, nodes=(21, 5), element="quad9", base=None):
    return fourdp.strip_mesh(length, [("a", 1.0), ("b", 1.0)], nodes=nodes,
                             element=element, base=base)


@pytest.mark.parametrize("base", [None, Base("block", 10.0, 7.0, 4, 4)])
def test_the_thinnest_wall_is_the_strips_thickness_even_on_a_block(base):
    """A 2 mm strip is 2 mm thick whether or not it is printed onto a 9 mm tall block
    (2D segments); a 3D box 4 × 2 × 1 mm is 2 mm thick across its layers (its
    triangles), not its 1 mm width."""
    mesh = _strip(base=base)
    assert contact.wall_thickness(mesh.X, contact.boundary_segments(mesh),
                                  contact.bodies(mesh)) == \
        pytest.approx(2.0, rel=1e-12)
    box = fourdp.strip_mesh(4.0, [("a", 2.0)], nodes=(5, 3, 4), element="hex8", width=1.0)
    assert contact.wall_thickness(box.X, boundary_triangles(box), contact.bodies(box)) == \
        pytest.approx(2.0)


@pytest.mark.parametrize("element,base", [("quad9", None), ("quad4", None), ("tri3", None),
                                          ("quad9", Base("block", 10.0, 3.0, 2, 4))])
def test_boundary_is_the_closed_outline_counter_clockwise(element, base):
    """The boundary segments of a strip (and a strip on a block) form closed loops, their
    total length is the outline's perimeter and their shoelace sum is +area (closed form:
    a rectangle, or the L-shape of strip plus block), so the body is on their left."""
    mesh = _strip(element=element, nodes=(21, 5), base=base)
    seg = contact.boundary_segments(mesh)
    X = mesh.X
    a, b = X[seg[:, 0]], X[seg[:, 1]]
    L, h = 40.0, 2.0
    area = L * h + (10.0 * 3.0 if base else 0.0)
    perimeter = 2 * (L + h) + (2 * 3.0 if base else 0.0)
    assert np.sum(np.linalg.norm(b - a, axis=1)) == pytest.approx(perimeter, rel=1e-12)
    assert 0.5 * np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]) == pytest.approx(area,
                                                                              rel=1e-12)
    nodes, adjacent = contact.boundary_node_segments(seg, mesh.n_nodes)
    assert np.all(adjacent >= 0)                          # every node: one in, one out


def _curled(mesh, turns=1.1, sink=1.8):
    """An analytic curl of a strip past a full ring that sinks the far end inward by
    ``sink`` mm, so its top face penetrates the start's bottom face by 0.2–0.36 mm."""
    X = mesh.X
    L = X[:, 0].max()
    R = L / (2 * np.pi * turns)
    theta = X[:, 0] / R
    r = R + X[:, 1] - sink * X[:, 0] / L
    x = np.column_stack([-r * np.sin(theta), -r * np.cos(theta)])   # orientation kept
    return x


def _reference_pairs(x, X, body, seg, nodes, adjacent, depth, exclude):
    """Brute force over every segment with the rules of the module docstring."""
    def outward(s):
        t = x[seg[s, 1]] - x[seg[s, 0]]
        return np.array([t[1], -t[0]]) / np.linalg.norm(t)
    pair = np.full(nodes.size, -1)
    gap = np.zeros(nodes.size)
    for k, p in enumerate(nodes):
        m = sum(outward(s) for s in adjacent[k])
        best = -np.inf
        for s, (a, b) in enumerate(seg):
            if p in (a, b):
                continue
            t, w = x[b] - x[a], x[p] - x[a]
            sp = w @ t / (t @ t)
            g = (w[0] * t[1] - w[1] * t[0]) / np.linalg.norm(t)
            tr = X[b] - X[a]
            sr = np.clip((X[p] - X[a]) @ tr / (tr @ tr), 0, 1)
            dref = np.linalg.norm(X[p] - X[a] - sr * tr)
            if 0 <= sp <= 1 and -depth < g < 0 and g > best and \
                    m @ outward(s) < -contact.FACING * np.linalg.norm(m) and \
                    not (body[p] == body[a] and dref < exclude):
                best, pair[k] = g, s
        gap[k] = best if pair[k] >= 0 else 0.0
    return pair, gap


def _self_contact_setup(sink=1.8):
    mesh = _strip(length=60.0, nodes=(61, 5))
    seg = contact.boundary_segments(mesh)
    nodes, adjacent = contact.boundary_node_segments(seg, mesh.n_nodes)
    x = _curled(mesh, sink=sink)
    return mesh, seg, nodes, adjacent, x, contact.bodies(mesh)


@pytest.mark.parametrize("far_copy", [False, True])
def test_grid_search_finds_the_pairs_of_a_brute_force_search(far_copy):
    """The grid search returns exactly the pairs and gaps of an all-segments loop — also
    with a mirror-image second body 1 m away (a sparse grid: the cell size grows)."""
    mesh, seg, nodes, adjacent, x, body = _self_contact_setup()
    if far_copy:
        mesh = mirrored_pair(mesh, -500.0)
        x = np.vstack([x, x * [1.0, -1.0] + [0.0, -1000.0]])
        seg = contact.boundary_segments(mesh)
        nodes, adjacent = contact.boundary_node_segments(seg, mesh.n_nodes)
        body = contact.bodies(mesh)
    pair = np.empty(nodes.size, np.int64)
    gap = np.empty(nodes.size)
    contact.node_segment_pairs(x, mesh.X, body, seg, nodes, adjacent, 1.0, 3.0, pair, gap)
    ref_pair, ref_gap = _reference_pairs(x, mesh.X, body, seg, nodes, adjacent, 1.0, 3.0)
    assert (pair >= 0).sum() >= 5                   # the curl really penetrates
    assert np.array_equal(pair, ref_pair)
    assert np.allclose(gap, ref_gap, atol=1e-13)


def _penalty(x, seg, nodes, pair, gap, k):
    m = int((pair >= 0).sum())
    R = np.zeros(x.size)
    rows, cols = np.empty(36 * m, np.int64), np.empty(36 * m, np.int64)
    vals = np.empty(36 * m)
    n = contact.node_segment_penalty(x, seg, nodes, pair, gap, k, R, rows, cols, vals)
    assert n == 36 * m
    K = np.zeros((x.size, x.size))
    np.add.at(K, (rows, cols), vals)
    return R, K


def test_node_segment_penalty_is_the_gradient_and_hessian_of_the_energy():
    """With the pairs held, R = ∂/∂x ½kΣg² and K = ∂R/∂x by central differences (the
    gap recomputed in NumPy); the forces sum to zero and carry no torque (action–reaction
    between a node and its segment)."""
    mesh, seg, nodes, adjacent, x, body = _self_contact_setup()
    pair = np.empty(nodes.size, np.int64)
    gap = np.empty(nodes.size)
    contact.node_segment_pairs(x, mesh.X, body, seg, nodes, adjacent, 1.0, 3.0, pair, gap)
    k = 7.0
    on = pair >= 0

    def energy(xx):
        p, a, b = xx[nodes[on]], xx[seg[pair[on], 0]], xx[seg[pair[on], 1]]
        t, w = b - a, p - a
        g = (w[:, 0] * t[:, 1] - w[:, 1] * t[:, 0]) / np.linalg.norm(t, axis=1)
        return 0.5 * k * np.sum(g * g)

    R, K = _penalty(x, seg, nodes, pair, gap, k)
    rng = np.random.default_rng(5)
    d = rng.normal(size=x.shape)
    h = 1e-6
    dE = (energy(x + h * d) - energy(x - h * d)) / (2 * h)
    assert R @ d.ravel() == pytest.approx(dE, rel=1e-7)
    Rp = _penalty(x + h * d, seg, nodes, pair, gap, k)[0]
    Rm = _penalty(x - h * d, seg, nodes, pair, gap, k)[0]
    assert np.allclose(K @ d.ravel(), (Rp - Rm) / (2 * h), rtol=1e-6, atol=1e-8 * abs(K).max())
    f = R.reshape(-1, 2)
    assert np.abs(f.sum(axis=0)).max() < 1e-12 * np.abs(f).max()
    torque = np.sum(x[:, 0] * f[:, 1] - x[:, 1] * f[:, 0])
    assert abs(torque) < 1e-12 * np.abs(f).max() * np.abs(x).max()


def test_cylinder_gap_closed_form():
    """Distance from a circle and from a cylinder of oblique axis: g = ρ − r, with ρ from
    the cross product; the normal is the unit radial vector."""
    rng = np.random.default_rng(2)
    x = rng.normal(size=(20, 2)) * 5
    g, n, _ = contact.cylinder_gap(x, np.array([1.0, -2.0]), 3.0)
    assert np.allclose(g, np.linalg.norm(x - [1.0, -2.0], axis=1) - 3.0)
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    x3 = rng.normal(size=(20, 3)) * 5
    g3, n3, _ = contact.cylinder_gap(x3, np.zeros(3), 2.0, axis)
    assert np.allclose(g3, np.linalg.norm(np.cross(x3, axis), axis=1) - 2.0)
    assert np.allclose(n3 @ axis, 0.0) and np.allclose(np.linalg.norm(n3, axis=1), 1.0)


def test_mirrored_pair_keeps_positive_jacobians_and_sets():
    """The mirror image of a quad9/tri3 strip: coordinates reflected, every element's
    area positive (shoelace over its perimeter), sets doubled, two bodies."""
    for element in ("quad9", "tri3"):
        mesh = _strip(element=element)
        pair = mirrored_pair(mesh, -3.0)
        X = pair.X
        assert np.allclose(X[mesh.n_nodes:, 1], -6.0 - mesh.X[:, 1])
        seg = contact.boundary_segments(pair)
        a, b = X[seg[:, 0]], X[seg[:, 1]]
        assert 0.5 * np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]) == pytest.approx(160.0)
        geo = fourdp.fe.elements.reference_geometry(pair.family, X, pair.conn)
        assert np.all(geo.wdet > 0)
        assert np.array_equal(np.bincount(contact.bodies(pair)), [mesh.n_nodes] * 2)
        assert pair.node_sets["left"].size == 2 * mesh.node_sets["left"].size
    with pytest.raises(fourdp.UserError, match="must not cut the part"):
        mirrored_pair(mesh, 1.0)


def _reference_interpenetration(mesh, x, exclude):
    """Point-in-polygon by matplotlib, distances by a plain loop over segments (one
    body: every segment's as-printed distance counts)."""
    from matplotlib.path import Path as Polygon
    ref = mesh.family.ref_nodes
    c = ref.mean(axis=0)
    r = np.linalg.norm(ref - c, axis=1)
    perim = np.flatnonzero(r > 1e-9)
    perim = perim[np.argsort(np.arctan2(*(ref[perim] - c).T[::-1]))]
    seg = contact.boundary_segments(mesh)
    nodes = np.unique(seg)
    X = mesh.X

    def dist(q, a, b):
        t = b - a
        s = min(max((q - a) @ t / (t @ t), 0.0), 1.0)
        return np.linalg.norm(q - a - s * t)

    worst = 0.0
    for e in range(mesh.n_elements):
        inside = Polygon(x[mesh.conn[e, perim]]).contains_points(x[nodes])
        for p in nodes[inside]:
            if p in mesh.conn[e]:
                continue
            d = [dist(x[p], x[a], x[b]) for a, b in seg if dist(X[p], X[a], X[b]) > exclude]
            worst = max(worst, min(d))
    return worst


def test_interpenetration_of_two_overlapping_strips_closed_form():
    """A strip and its mirror image pushed δ = 0.3 mm into each other: the deepest
    boundary node is δ inside the other body (closed form); apart, nothing overlaps."""
    mesh = mirrored_pair(_strip(nodes=(11, 5)), -0.5)          # 1 mm apart
    x = mesh.X.copy()
    n = mesh.n_nodes // 2
    x[n:, 1] += 1.3                                              # overlap 0.3 mm
    assert contact.interpenetration(mesh, x, 1.0) == pytest.approx(0.3, rel=1e-12)
    assert contact.interpenetration(mesh, mesh.X, 1.0) == 0.0


def test_interpenetration_matches_a_point_in_polygon_reference():
    """On the analytic self-penetrating curl (and the quad4 and tri3 meshes of it) the
    vectorised measure equals a matplotlib point-in-polygon loop."""
    for element, nodes in (("quad9", (61, 5)), ("quad4", (61, 5)), ("tri3", (41, 3))):
        mesh = _strip(length=60.0, nodes=nodes, element=element)
        x = _curled(mesh)
        depth = contact.interpenetration(mesh, x, 3.0)
        assert depth > 0.1
        assert depth == pytest.approx(_reference_interpenetration(mesh, x, 3.0), rel=1e-12)
