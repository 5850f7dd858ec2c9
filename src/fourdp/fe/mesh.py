"""Structured meshes of layered strips and boxes, named node sets and subregions.

The counterpart of the paper's ``meshObject`` and ``setSubregion``. A strip is a grid of
``nx × ny`` nodes (``nx × ny × nz`` for a box); layers are stacked along y from the bottom
face, and the grid lines always fall on layer interfaces, so an element never straddles
two materials. Quadratic families span two grid intervals per element, so each layer gets
an even number of intervals.

Frame (SPEC §6): x along the length from the left end, y through the thickness from the
bottom face, z across the width, origin at the left-bottom corner.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from .elements import ElementFamily, element_family

_TOL = 1e-9


@dataclass
class Mesh:
    """Nodes, connectivity and named sets. Nothing here depends on the physics."""

    X: np.ndarray                     # (nn, dim) reference coordinates, mm
    conn: np.ndarray                  # (nel, nen) node indices
    family: ElementFamily
    grid_shape: tuple[int, ...]       # nodes per axis of the structured grid
    node_sets: dict[str, np.ndarray] = field(default_factory=dict)
    element_sets: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def dim(self) -> int:
        return self.X.shape[1]

    @property
    def n_nodes(self) -> int:
        return self.X.shape[0]

    @property
    def n_elements(self) -> int:
        return self.conn.shape[0]

    @property
    def n_dofs(self) -> int:
        return self.X.size

    def centroids(self) -> np.ndarray:
        return self.X[self.conn].mean(axis=1)

    def nodes_in_box(self, lower, upper) -> np.ndarray:
        """Indices of nodes inside the closed box [lower, upper] (with a small tolerance)."""
        lower = np.asarray(lower, float)
        upper = np.asarray(upper, float)
        scale = _TOL * max(1.0, float(np.ptp(self.X, axis=0).max()))
        inside = np.all((self.X >= lower - scale) & (self.X <= upper + scale), axis=1)
        return np.flatnonzero(inside)

    def elements_in_box(self, lower, upper) -> np.ndarray:
        """Indices of elements whose centroid lies inside the box."""
        c = self.centroids()
        inside = np.all((c >= np.asarray(lower) - _TOL) & (c <= np.asarray(upper) + _TOL),
                        axis=1)
        return np.flatnonzero(inside)

    def node_set(self, name: str) -> np.ndarray:
        try:
            return self.node_sets[name]
        except KeyError:
            raise UserError(f"unknown node set {name!r}; allowed: "
                            + ", ".join(sorted(self.node_sets))) from None

    def element_set(self, name: str) -> np.ndarray:
        try:
            return self.element_sets[name]
        except KeyError:
            raise UserError(f"unknown subregion {name!r}; allowed: "
                            + ", ".join(sorted(self.element_sets))) from None

    def with_coordinates(self, X: np.ndarray) -> "Mesh":
        """Same topology and sets on moved nodes (used to stretch a design's length)."""
        return Mesh(np.asarray(X, float), self.conn, self.family, self.grid_shape,
                    dict(self.node_sets), dict(self.element_sets))


def layer_intervals(thicknesses: list[float], intervals: int, multiple: int) -> list[int]:
    """Share ``intervals`` grid intervals among layers in proportion to their thickness.

    Each layer gets a positive multiple of ``multiple`` (2 for quadratic elements), by the
    largest-remainder rule, so that layer interfaces are element boundaries.
    """
    if intervals % multiple:
        raise UserError(f"{intervals + 1} nodes through the thickness do not fit "
                        f"{'quadratic' if multiple == 2 else 'these'} elements: the node "
                        f"count must be {multiple}·k + 1")
    units = intervals // multiple
    if units < len(thicknesses):
        raise UserError(f"{intervals + 1} nodes through the thickness are too few for "
                        f"{len(thicknesses)} layers (each needs at least one element)")
    total = float(sum(thicknesses))
    share = np.array(thicknesses) / total * units
    counts = np.maximum(np.floor(share).astype(int), 1)
    while counts.sum() < units:
        counts[np.argmax(share - counts)] += 1
    while counts.sum() > units:
        j = np.argmax(np.where(counts > 1, counts - share, -np.inf))
        counts[j] -= 1
    return [int(c) * multiple for c in counts]


def _axis_coordinates(thicknesses: list[float], counts: list[int]) -> np.ndarray:
    pieces = [np.zeros(1)]
    y0 = 0.0
    for t, n in zip(thicknesses, counts):
        pieces.append(np.linspace(y0, y0 + t, n + 1)[1:])
        y0 += t
    return np.concatenate(pieces)


def structured_grid(axes: list[np.ndarray], family: ElementFamily) -> Mesh:
    """A tensor grid of nodes on the given axis coordinates, meshed with ``family``."""
    dim = len(axes)
    if family.dim != dim:
        raise UserError(f"element {family.name!r} is {family.dim}D but the mesh is {dim}D")
    shape = tuple(len(a) for a in axes)
    p = family.order
    for k, n in enumerate(shape):
        if (n - 1) % p or n < 2:
            raise UserError(f"{n} nodes along axis {'xyz'[k]} do not fit element "
                            f"{family.name!r}: the count must be {p}·k + 1")
    grids = np.meshgrid(*axes, indexing="ij")
    # node index = i + nx*j + nx*ny*k  (x fastest)
    X = np.column_stack([g.transpose(tuple(reversed(range(dim)))).ravel() for g in grids])
    strides = np.cumprod((1,) + shape[:-1])
    cells = [range(0, n - 1, p) for n in shape]
    local = [tuple(reversed(t)) for t in itertools.product(range(p + 1), repeat=dim)]
    conn = []
    for cell in itertools.product(*reversed(cells)):
        cell = tuple(reversed(cell))
        nodes = [int(np.dot(np.add(cell, off), strides)) for off in local]
        if family.simplex:
            conn.extend(_split_cell(nodes, dim))
        else:
            conn.append(nodes)
    conn = np.array(conn, dtype=np.int64)
    if family.simplex:
        conn = _fix_orientation(X, conn)
    return Mesh(X, conn, family, shape)


def _split_cell(nodes: list[int], dim: int) -> list[list[int]]:
    """Split a grid cell into simplices along one diagonal (the paper's triangles)."""
    if dim == 2:
        a, b, c, d = nodes  # (0,0) (1,0) (0,1) (1,1)
        return [[a, b, d], [a, d, c]]
    # 3D: six tetrahedra around the main diagonal 0-7 (Kuhn triangulation)
    n = nodes
    paths = [(1, 3), (1, 5), (2, 3), (2, 6), (4, 5), (4, 6)]
    return [[n[0], n[i], n[j], n[7]] for i, j in paths]


def _fix_orientation(X: np.ndarray, conn: np.ndarray) -> np.ndarray:
    Xe = X[conn]
    J = Xe[:, 1:, :] - Xe[:, :1, :]
    neg = np.linalg.det(J) < 0
    conn = conn.copy()
    conn[neg, 1], conn[neg, 2] = conn[neg, 2].copy(), conn[neg, 1].copy()
    return conn


@dataclass(frozen=True)
class Base:
    """A block under the left end of the strip: the fixed part of the paper's Fig. 3(d).

    The strip's layers run over the whole length; the block fills [0, length] × [0,
    thickness] below them, and the region beside it under the free strip stays empty.
    Its x-grid is its own, so stretching the strip in a design leaves the block alone.
    """

    name: str
    length: float
    thickness: float
    intervals: int = 4          # grid intervals through the block's thickness
    intervals_x: int = 4        # grid intervals along it (of the strip's nx − 1), fixed so
    #                             that a design changing the length keeps the node count


def strip_mesh(length: float, layers: list[tuple[str, float]], nodes: tuple[int, ...],
               element: str = "quad9", width: float | None = None,
               base: Base | None = None) -> Mesh:
    """The layered strip of the paper (2D) or a layered box (3D, when ``width`` and a
    third node count are given), optionally on a ``base`` block.

    ``layers`` are (name, thickness) from the bottom face up; ``nodes`` count the strip's
    grid (the base adds ``base.intervals`` rows). Node sets: the edges (``left``,
    ``right``, ``bottom``, ``top``: the extreme coordinates), the corners (``left_bottom``:
    the lowest node of the left edge, …); with a base also ``<base>`` (its nodes),
    ``<base>_bottom`` and ``<base>_top_right`` (where the free strip leaves the block).
    Element sets: one per layer and the base, by name, and ``all``.
    """
    family = element_family(element)
    if length <= 0:
        raise UserError(f"length must be > 0, got {length:g}")
    thick = [t for _, t in layers]
    if any(t <= 0 for t in thick):
        raise UserError("every layer thickness must be > 0")
    nx, ny = nodes[0], nodes[1]
    counts = layer_intervals(thick, ny - 1, family.order)
    if base is None:
        x_axis, y0 = np.linspace(0.0, length, nx), 0.0
        y_axis = _axis_coordinates(thick, counts)
    else:
        if not 0 < base.length < length:
            raise UserError(f"the base ({base.length:g} mm) must be shorter than the strip "
                            f"({length:g} mm)")
        p = family.order
        if base.thickness <= 0 or min(base.intervals, base.intervals_x) < 1 or \
                base.intervals % p or base.intervals_x % p:
            raise UserError(f"the base needs a thickness > 0 and positive multiples of {p} "
                            "grid intervals through and along it")
        if base.intervals_x > nx - 1 - p:
            raise UserError(f"the base takes {base.intervals_x} of the strip's {nx - 1} "
                            "intervals along x: leave some for the free part")
        x_axis = _axis_coordinates([base.length, length - base.length],
                                   [base.intervals_x, nx - 1 - base.intervals_x])
        y0 = base.thickness
        y_axis = _axis_coordinates([base.thickness] + thick, [base.intervals] + counts)
    axes = [x_axis, y_axis]
    if family.dim == 3:
        if len(nodes) != 3 or width is None:
            raise UserError("a 3D mesh needs three node counts and a width")
        axes.append(np.linspace(0.0, width, nodes[2]))
    mesh = structured_grid(axes, family)
    if base is not None:
        c = mesh.centroids()
        mesh = _keep_elements(mesh, ~((c[:, 0] > base.length) & (c[:, 1] < base.thickness)))
    _add_standard_sets(mesh, width if family.dim == 3 else None)
    lo = [-np.inf] * mesh.dim
    hi = [np.inf] * mesh.dim
    if base is not None:
        lo[0], hi[0], lo[1], hi[1] = 0.0, base.length, 0.0, base.thickness
        mesh.element_sets[base.name] = mesh.elements_in_box(lo, hi)
        block = mesh.nodes_in_box(lo, hi)
        X = mesh.X
        mesh.node_sets[base.name] = block
        mesh.node_sets[f"{base.name}_bottom"] = block[np.abs(X[block, 1]) < _TOL * length]
        corner = (np.abs(X[block, 0] - base.length) < _TOL * length) & \
            (np.abs(X[block, 1] - base.thickness) < _TOL * length)
        mesh.node_sets[f"{base.name}_top_right"] = block[corner]
        lo[0], hi[0] = -np.inf, np.inf
    for name, t in layers:
        lo[1], hi[1] = y0, y0 + t
        mesh.element_sets[name] = mesh.elements_in_box(lo, hi)
        y0 += t
    mesh.element_sets["all"] = np.arange(mesh.n_elements)
    return mesh


def _keep_elements(mesh: Mesh, keep: np.ndarray) -> Mesh:
    """The mesh without the dropped elements and the nodes only they used."""
    conn = mesh.conn[keep]
    used = np.unique(conn)
    new = np.full(mesh.n_nodes, -1, dtype=np.int64)
    new[used] = np.arange(used.size)
    return Mesh(mesh.X[used], new[conn], mesh.family, mesh.grid_shape)


def _add_standard_sets(mesh: Mesh, W: float | None) -> None:
    X = mesh.X
    lo, hi = X.min(axis=0), X.max(axis=0)
    tol = _TOL * float(np.max(hi - lo))
    left, right = np.abs(X[:, 0] - lo[0]) < tol, np.abs(X[:, 0] - hi[0]) < tol
    bottom, top = np.abs(X[:, 1] - lo[1]) < tol, np.abs(X[:, 1] - hi[1]) < tol
    sets = {"left": left, "right": right, "bottom": bottom, "top": top, "all": np.ones(len(X), bool)}
    if W is not None:
        sets["back"], sets["front"] = np.abs(X[:, 2]) < tol, np.abs(X[:, 2] - W) < tol
    for side, edge in (("left", left), ("right", right)):
        y = X[:, 1]
        lowest = np.abs(y - y[edge].min()) < tol
        highest = np.abs(y - y[edge].max()) < tol
        sets[f"{side}_bottom"] = edge & lowest
        sets[f"{side}_top"] = edge & highest
    mesh.node_sets.update({k: np.flatnonzero(v) for k, v in sets.items()})
