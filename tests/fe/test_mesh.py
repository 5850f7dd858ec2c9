"""Structured layered meshes: counts, layer interfaces on grid lines, sets, areas.

Areas are checked by the shoelace formula on element corners (independent of the
element machinery) and volumes of 3D boxes by the quadrature weights.
"""

from __future__ import annotations

import numpy as np
import pytest

from fourdp.errors import UserError
from fourdp.fe.elements import reference_geometry
from fourdp.fe.mesh import layer_intervals, strip_mesh

FAMILIES_2D = ["quad4", "quad9", "tri3"]
LAYERS = [("tpu", 1.0), ("gel", 3.0)]
# corner positions (local node numbers) in counter-clockwise order
CORNERS = {"quad4": [0, 1, 3, 2], "quad9": [0, 2, 8, 6], "tri3": [0, 1, 2]}


def shoelace(P):
    x, y = P[..., 0], P[..., 1]
    return 0.5 * (np.sum(x * np.roll(y, -1, axis=-1), axis=-1)
                  - np.sum(y * np.roll(x, -1, axis=-1), axis=-1))


def element_areas(mesh):
    return shoelace(mesh.X[mesh.conn[:, CORNERS[mesh.family.name]]])


# --- layer_intervals ---------------------------------------------------------------------

def test_layer_intervals_proportional():
    assert layer_intervals([1.0, 3.0], 8, 2) == [2, 6]
    assert layer_intervals([1.0, 1.0], 8, 1) == [4, 4]
    assert layer_intervals([1.0, 3.0], 8, 1) == [2, 6]
    assert layer_intervals([2.0, 1.0, 1.0], 8, 1) == [4, 2, 2]


def test_layer_intervals_rounding_keeps_multiples_and_total():
    counts = layer_intervals([1.0, 2.0], 8, 2)
    assert sum(counts) == 8
    assert all(c % 2 == 0 and c > 0 for c in counts)
    assert counts[1] >= counts[0]                       # the thicker layer gets more
    for thick in ([1.0, 2.0, 0.3], [5.0, 0.1], [0.7, 0.7, 0.7, 0.7]):
        for multiple in (1, 2):
            counts = layer_intervals(thick, 16, multiple)
            assert sum(counts) == 16
            assert all(c >= multiple and c % multiple == 0 for c in counts)


def test_layer_intervals_thin_layer_still_gets_one_element():
    assert layer_intervals([100.0, 1.0], 8, 2) == [6, 2]


def test_layer_intervals_errors():
    with pytest.raises(UserError, match="8 nodes through the thickness"):
        layer_intervals([1.0], 7, 2)                         # 8 nodes: not 2k + 1
    with pytest.raises(UserError, match="too few for 3 layers"):
        layer_intervals([1.0, 1.0, 1.0], 4, 2)


# --- 2D strips ---------------------------------------------------------------------------

@pytest.mark.parametrize("element,n_el", [("quad4", 8 * 8), ("quad9", 4 * 4), ("tri3", 2 * 8 * 8)])
def test_node_and_element_counts(element, n_el):
    mesh = strip_mesh(20.0, LAYERS, nodes=(9, 9), element=element)
    assert mesh.n_nodes == 81
    assert mesh.X.shape == (81, 2)
    assert mesh.n_dofs == 162
    assert mesh.n_elements == n_el
    assert mesh.conn.shape[1] == mesh.family.nodes_per_element
    assert mesh.grid_shape == (9, 9)
    # every node is used, and x runs fastest
    assert set(np.unique(mesh.conn)) == set(range(81))
    assert mesh.X[1, 0] > mesh.X[0, 0] and mesh.X[1, 1] == mesh.X[0, 1]


@pytest.mark.parametrize("element", FAMILIES_2D)
def test_layers_do_not_straddle_interfaces(element):
    mesh = strip_mesh(10.0, LAYERS, nodes=(5, 9), element=element)
    ys = np.unique(mesh.X[:, 1])
    assert np.any(np.isclose(ys, 1.0)), "layer interface y = 1 must be a grid line"
    bounds = {"tpu": (0.0, 1.0), "gel": (1.0, 4.0)}
    c = mesh.centroids()[:, 1]
    tol = 1e-12
    seen = np.zeros(mesh.n_elements, int)
    for name, (y0, y1) in bounds.items():
        els = mesh.element_set(name)
        assert els.size > 0
        seen[els] += 1
        assert np.all((c[els] > y0) & (c[els] < y1))
        y_nodes = mesh.X[mesh.conn[els], 1]
        assert np.all((y_nodes >= y0 - tol) & (y_nodes <= y1 + tol))
    np.testing.assert_array_equal(seen, 1)                   # each element in exactly one
    # and an independent check: centroid in exactly one layer range
    inside = [(c > y0) & (c < y1) for y0, y1 in bounds.values()]
    np.testing.assert_array_equal(np.sum(inside, axis=0), 1)
    np.testing.assert_array_equal(mesh.element_set("all"), np.arange(mesh.n_elements))


def test_layer_grid_spacing_follows_layer_intervals():
    mesh = strip_mesh(10.0, LAYERS, nodes=(3, 9), element="quad9")
    ys = np.unique(mesh.X[:, 1])
    np.testing.assert_allclose(ys, [0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0])
    mesh = strip_mesh(10.0, [("a", 1.0), ("b", 2.0)], nodes=(3, 9), element="quad4")
    ys = np.unique(mesh.X[:, 1])
    # 8 intervals for thicknesses 1 : 2 → 3 + 5 (largest remainder) → grid line at 1
    assert np.any(np.isclose(ys, 1.0)) and len(ys) == 9
    assert np.isclose(ys[-1], 3.0)


@pytest.mark.parametrize("element", FAMILIES_2D)
def test_corner_and_edge_sets(element):
    L, H = 12.0, 4.0
    mesh = strip_mesh(L, LAYERS, nodes=(5, 9), element=element)
    corners = {"left_bottom": (0, 0), "left_top": (0, H),
               "right_bottom": (L, 0), "right_top": (L, H)}
    for name, pos in corners.items():
        nodes = mesh.node_set(name)
        assert nodes.size == 1, name
        np.testing.assert_allclose(mesh.X[nodes[0]], pos)
    for name, axis, value, count in [("left", 0, 0, 9), ("right", 0, L, 9),
                                     ("bottom", 1, 0, 5), ("top", 1, H, 5)]:
        nodes = mesh.node_set(name)
        assert nodes.size == count, name
        np.testing.assert_allclose(mesh.X[nodes, axis], value)
    assert mesh.node_set("all").size == mesh.n_nodes
    with pytest.raises(UserError, match="unknown node set 'middle'.*left_bottom"):
        mesh.node_set("middle")
    with pytest.raises(UserError, match="unknown subregion 'glue'.*gel"):
        mesh.element_set("glue")


def test_tri3_two_positive_triangles_per_cell():
    mesh = strip_mesh(6.0, LAYERS, nodes=(4, 5), element="tri3")
    cells = 3 * 4
    assert mesh.n_elements == 2 * cells
    areas = element_areas(mesh)
    assert np.all(areas > 0)
    # the two triangles of a cell together cover it: pair them by their bounding box
    X = mesh.X[mesh.conn]
    boxes = np.round(np.hstack([X.min(axis=1), X.max(axis=1)]), 9)
    uniq, counts = np.unique(boxes, axis=0, return_counts=True)
    assert len(uniq) == cells and np.all(counts == 2)
    for box in uniq:
        same = np.all(boxes == box, axis=1)
        cell_area = (box[2] - box[0]) * (box[3] - box[1])
        assert areas[same].sum() == pytest.approx(cell_area, rel=1e-12)
        assert np.allclose(areas[same], cell_area / 2)


@pytest.mark.parametrize("element", FAMILIES_2D)
def test_total_area_equals_length_times_height(element):
    L, layers = 17.0, [("a", 0.8), ("b", 1.3), ("c", 0.4)]
    mesh = strip_mesh(L, layers, nodes=(9, 13), element=element)
    areas = element_areas(mesh)
    assert np.all(areas > 0)
    assert areas.sum() == pytest.approx(L * 2.5, rel=1e-12)
    g = reference_geometry(mesh.family, mesh.X, mesh.conn, width=3.0)
    assert g.wdet.sum() == pytest.approx(L * 2.5 * 3.0, rel=1e-12)
    for name, t in layers:
        els = mesh.element_set(name)
        assert areas[els].sum() == pytest.approx(L * t, rel=1e-12), name


def test_quad9_needs_odd_node_counts():
    with pytest.raises(UserError, match="10 nodes along axis x"):
        strip_mesh(10.0, LAYERS, nodes=(10, 9), element="quad9")
    with pytest.raises(UserError, match="8 nodes through the thickness"):
        strip_mesh(10.0, LAYERS, nodes=(9, 8), element="quad9")
    # linear elements take any count ≥ 2 (with enough layers' intervals)
    assert strip_mesh(10.0, LAYERS, nodes=(10, 8), element="quad4").n_nodes == 80


def test_invalid_strip_arguments():
    with pytest.raises(UserError, match="length must be > 0"):
        strip_mesh(0.0, LAYERS, nodes=(5, 5))
    with pytest.raises(UserError, match="thickness must be > 0"):
        strip_mesh(10.0, [("a", 1.0), ("b", 0.0)], nodes=(5, 5))
    with pytest.raises(UserError, match="unknown element"):
        strip_mesh(10.0, LAYERS, nodes=(5, 5), element="quad8")
    with pytest.raises(UserError, match="three node counts and a width"):
        strip_mesh(10.0, LAYERS, nodes=(3, 5), element="hex8", width=2.0)


def test_with_coordinates_keeps_topology_and_sets():
    mesh = strip_mesh(10.0, LAYERS, nodes=(5, 5), element="quad4")
    moved = mesh.with_coordinates(mesh.X * [2.0, 1.0])
    assert moved.conn is mesh.conn
    np.testing.assert_array_equal(moved.node_set("right"), mesh.node_set("right"))
    assert np.isclose(moved.X[:, 0].max(), 20.0)
    assert mesh.X[:, 0].max() == 10.0                        # original untouched


def test_nodes_and_elements_in_box():
    mesh = strip_mesh(4.0, [("a", 2.0)], nodes=(5, 3), element="quad4")
    inside = mesh.nodes_in_box([1.0, 0.0], [2.0, 1.0])
    expected = np.flatnonzero((mesh.X[:, 0] >= 1) & (mesh.X[:, 0] <= 2)
                              & (mesh.X[:, 1] <= 1))
    np.testing.assert_array_equal(inside, expected)
    els = mesh.elements_in_box([0.0, 0.0], [2.0, 1.0])
    c = mesh.centroids()
    np.testing.assert_array_equal(els, np.flatnonzero((c[:, 0] < 2) & (c[:, 1] < 1)))


# --- 3D boxes ----------------------------------------------------------------------------

@pytest.mark.parametrize("element,n_el", [("hex8", 4 * 4 * 2), ("hex27", 2 * 2 * 1)])
def test_box_counts_and_volume(element, n_el):
    L, W = 8.0, 3.0
    mesh = strip_mesh(L, LAYERS, nodes=(5, 5, 3), element=element, width=W)
    assert mesh.dim == 3
    assert mesh.n_nodes == 5 * 5 * 3
    assert mesh.n_elements == n_el
    g = reference_geometry(mesh.family, mesh.X, mesh.conn, width=123.0)   # ignored in 3D
    assert g.wdet.sum() == pytest.approx(L * 4.0 * W, rel=1e-12)
    wdet_el = g.wdet.sum(axis=1)
    for name, t in LAYERS:
        assert wdet_el[mesh.element_set(name)].sum() == pytest.approx(L * t * W, rel=1e-12)
    assert mesh.node_set("back").size == 25 and mesh.node_set("front").size == 25
    np.testing.assert_allclose(mesh.X[mesh.node_set("front"), 2], W)
    # a 3D "corner" set is an edge along z
    lb = mesh.node_set("left_bottom")
    assert lb.size == 3
    np.testing.assert_allclose(mesh.X[lb, :2], 0.0)


def test_hex27_needs_odd_node_counts_in_all_three_axes():
    with pytest.raises(UserError, match="4 nodes along axis z"):
        strip_mesh(8.0, LAYERS, nodes=(5, 5, 4), element="hex27", width=3.0)
