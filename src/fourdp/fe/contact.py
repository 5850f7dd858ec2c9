"""Contact: the geometry of gaps, their penalty forces and tangents, and Coulomb friction.

Two kinds of gap, each with a penalty energy ½ k ⟨−g⟩² (k in N/mm per node, ⟨·⟩ the
positive part), so the force on a node is k·(penetration) along the contact normal and
the tangent k (∇g ∇gᵀ + g ∇²g) is the exact second derivative (Newton converges
quadratically once the set of nodes in contact settles):

``node_obstacle``
    a node against a rigid obstacle whose signed distance is known in closed form — a
    plane (g = (x − p)·n) or a circle / cylinder (g = |P(x − c)| − r with P the projector
    normal to the axis). Vectorised NumPy: one gap per node, no search.
``node_segment`` (numba)
    self-contact in 2D: each boundary node against the part's own boundary polyline
    (segments between consecutive boundary nodes, oriented with the body on their left),
    g = ((x_p − x_a) × (x_b − x_a)) / |x_b − x_a|, negative inside. A node is paired with
    the segment it penetrates least among those that (i) it projects onto, (ii) it lies
    less than ``depth`` behind, (iii) faces it (the outward normal of one of the node's
    two segments more than 120° from its own) and (iv) were at least ``exclude`` mm away
    in the as-printed shape if on the same body — which drops a node's own and neighbouring segments and the opposite face of a
    thin strip; two bodies of one mesh (two fingers) are never excluded. Candidates come
    from a uniform grid of segment midpoints (cell ≥ half the longest segment + depth, so
    a node's segments lie in its own or the 8 neighbouring cells).

Forces obey action–reaction: g is invariant to translating all three nodes, so the force
on the node is minus the sum on the segment's two nodes.

``node_friction`` / ``friction_return``
    Coulomb friction at a node against a rigid obstacle, regularised by a tangential
    penalty (Wriggers, *Computational Contact Mechanics*, §5.2): the node is tied to its
    stick point ξ by a tangential spring k_t, f_t = −k_t e_t with e_t the tangential part
    of x − ξ, as long as |f_t| ≤ μ p (p = k·penetration, the normal force); beyond, it
    slips, f_t = −μ p e_t/|e_t|. The stick point is the history: it moves only when a
    step is accepted (``friction_return``, the return map: ξ follows the node so that the
    elastic stretch is μp/k_t), and each slip dissipates μ p × its length. The tangent is
    the exact derivative of the force at fixed ξ — unsymmetric in slip (the friction
    force follows the normal force: −μ k ŝ nᵀ).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..errors import UserError


# --- rigid obstacles ------------------------------------------------------------------

def plane_gap(x: np.ndarray, point: np.ndarray, normal: np.ndarray):
    """Signed distances (m,), unit normals (m, d) and gap Hessians (zero) of points x
    (m, d) from the plane through ``point`` with unit ``normal`` (into the free side)."""
    g = (x - point) @ normal
    n = np.broadcast_to(normal, x.shape)
    return g, n, np.zeros((x.shape[0], x.shape[1], x.shape[1]))


def cylinder_gap(x: np.ndarray, center: np.ndarray, radius: float, axis=None):
    """Signed distances, outward normals and gap Hessians of points x (m, d) from a circle
    (2D) or a cylinder of unit ``axis`` through ``center`` (3D): g = ρ − r with ρ the
    distance from the axis; ∇²g = (P − n nᵀ)/ρ."""
    d = x - center
    dim = x.shape[1]
    P = np.eye(dim) if axis is None else np.eye(dim) - np.outer(axis, axis)
    dp = d @ P
    rho = np.linalg.norm(dp, axis=1)
    rho_safe = np.where(rho > 0, rho, 1.0)
    n = dp / rho_safe[:, None]
    H = (P[None] - n[:, :, None] * n[:, None, :]) / rho_safe[:, None, None]
    return rho - radius, n, H


def node_obstacle(nodes: np.ndarray, g: np.ndarray, n: np.ndarray, H: np.ndarray,
                  stiffness: float, ndof: int):
    """Penalty residual (ndof,) and tangent triplets of nodes with gaps ``g``.

    Nodes with g ≤ 0 are in contact (touching counts, so a part resting on the obstacle
    alone keeps a regular tangent): R = k g n, K = k (n nᵀ + g ∇²g).
    """
    dim = n.shape[1]
    R = np.zeros(ndof)
    active = g <= 0
    m = int(active.sum())
    if m == 0:
        return R, np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    ga, na, Ha, nodes = g[active], n[active], H[active], nodes[active]
    R.reshape(-1, dim)[nodes] += stiffness * ga[:, None] * na
    dofs = nodes[:, None] * dim + np.arange(dim)[None]
    rows = np.repeat(dofs, dim, axis=1).ravel()
    cols = np.tile(dofs, (1, dim)).ravel()
    block = stiffness * (na[:, :, None] * na[:, None, :] + ga[:, None, None] * Ha)
    return R, rows, cols, block.ravel()


# --- Coulomb friction against a rigid obstacle -----------------------------------------

def _tangential(g, n, H, e):
    """e_t = (I − n nᵀ) e and ∂e_t/∂x (m, d, d) for nodes with gaps g, unit normals n =
    ∇g and gap Hessians H = ∇²g, at e = x − ξ (the stick point ξ held fixed)."""
    en = np.einsum("md,md->m", n, e)
    e_t = e - en[:, None] * n
    He = np.einsum("mij,mj->mi", H, e)
    P = np.eye(n.shape[1])[None] - n[:, :, None] * n[:, None, :]
    return e_t, P - n[:, :, None] * He[:, None, :] - en[:, None, None] * H


def node_friction(g, n, H, e, k: float, k_t: float, mu: float):
    """Friction at nodes in contact (g ≤ 0): the tangential force on the part f_t (m, d),
    the tangent ∂(−f_t)/∂x (m, d, d) and which nodes slip (m,), at e = x − ξ.

    A node only touching (g = 0: no normal force, so no friction force) keeps the stick
    tangent: from the as-printed state, where resting nodes touch, the slip tangent
    would couple the tangential force to the penetration alone and let the first Newton
    update drag the part to the far end of its slip."""
    p = k * np.maximum(-g, 0.0)
    e_t, De = _tangential(g, n, H, e)
    stretch = np.linalg.norm(e_t, axis=1)
    slip = k_t * stretch > mu * p
    f_t = -k_t * e_t
    K = k_t * De
    if slip.any():
        s = e_t[slip] / stretch[slip, None]
        f_t[slip] = -(mu * p[slip])[:, None] * s
        across = np.eye(n.shape[1])[None] - s[:, :, None] * s[:, None, :]
        pressed = (p[slip] > 0)[:, None, None]
        K[slip] = np.where(pressed, -mu * k * s[:, :, None] * n[slip][:, None, :]
                           + (mu * p[slip] / stretch[slip])[:, None, None]
                           * (across @ De[slip]), K[slip])
    return f_t, K, slip


def friction_return(g, n, H, x, xi, k: float, k_t: float, mu: float):
    """The stick points after an accepted step, and the slip length of each node (mm):
    a sticking node keeps ξ, a slipping one drags it to e_t = μp/k_t behind, a node out
    of contact (g > 0) takes its stick point where it is (it lands without stretch)."""
    p = k * np.maximum(-g, 0.0)
    e_t = _tangential(g, n, H, x - xi)[0]
    stretch = np.linalg.norm(e_t, axis=1)
    elastic = mu * p / k_t
    slip = (stretch > elastic) & (g <= 0)
    new = np.where((g > 0)[:, None], x, xi)
    if slip.any():
        keep = (elastic[slip] / stretch[slip])[:, None]
        new[slip] = x[slip] - keep * e_t[slip]
    return new, np.where(slip, stretch - elastic, 0.0)


# --- the part's boundary ------------------------------------------------------------

def boundary_segments(mesh) -> np.ndarray:
    """Boundary segments (ns, 2) of a 2D mesh, each oriented with the body on its left.

    Each element's perimeter nodes are taken counter-clockwise (the reference nodes by
    angle about the reference centroid; an interior node such as quad9's centre is left
    out) and joined by straight segments; a segment that belongs to one element only is
    on the boundary. Quadratic edges become two straight segments through the mid-node.
    """
    if mesh.dim != 2:
        raise UserError("self-contact is implemented in 2D only")
    perim = perimeter(mesh.family)
    a = mesh.conn[:, perim]
    b = np.roll(a, -1, axis=1)
    seg = np.column_stack([a.ravel(), b.ravel()])
    key = np.sort(seg, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    seg = seg[counts[inverse.ravel()] == 1]
    # orientation: the element maps the reference counter-clockwise only if det J > 0
    X = mesh.X
    e = np.repeat(np.arange(mesh.n_elements), perim.size)[counts[inverse.ravel()] == 1]
    centre = X[mesh.conn].mean(axis=1)[e]
    ta = X[seg[:, 1]] - X[seg[:, 0]]
    wa = centre - X[seg[:, 0]]
    flip = ta[:, 0] * wa[:, 1] - ta[:, 1] * wa[:, 0] < 0      # centroid on the right
    seg[flip] = seg[flip][:, ::-1]
    return np.ascontiguousarray(seg, dtype=np.int64)


def boundary_edges(mesh) -> np.ndarray:
    """A 2D mesh's boundary edges (ne, order + 1), each an element edge's nodes in order
    along it (vertex, mid-node(s), vertex), oriented with the body on the left
    (counter-clockwise round the part): a face's outward normal is its tangent turned
    clockwise. :func:`boundary_segments` are their straight pieces."""
    if mesh.dim != 2:
        raise UserError("boundary edges are implemented in 2D only")
    fam = mesh.family
    ref = fam.ref_nodes
    perim = perimeter(fam)
    lo, hi = ref.min(axis=0), ref.max(axis=0)
    # a vertex of the reference cell: no coordinate strictly inside (quads) / a corner
    # of the triangle (simplex: every perimeter node of a linear triangle)
    vertex = np.array([fam.simplex or bool(np.all((np.abs(ref[i] - lo) < 1e-9) |
                                                   (np.abs(ref[i] - hi) < 1e-9)))
                       for i in perim])
    perim = np.roll(perim, -int(np.flatnonzero(vertex)[0]))
    order = fam.order
    n_edges = perim.size // order
    local = np.array([[perim[(k * order + j) % perim.size] for j in range(order + 1)]
                      for k in range(n_edges)])                       # (edges, order + 1)
    edges = mesh.conn[:, local].reshape(-1, order + 1)                # every element's
    owner = np.repeat(np.arange(mesh.n_elements), n_edges)
    key = np.sort(edges[:, [0, -1]], axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    outer = counts[inverse.ravel()] == 1
    edges, owner = edges[outer], owner[outer]
    # counter-clockwise in the reference is so in the part only where det J > 0
    X = mesh.X
    t = X[edges[:, -1]] - X[edges[:, 0]]
    w = X[mesh.conn].mean(axis=1)[owner] - X[edges[:, 0]]
    flip = t[:, 0] * w[:, 1] - t[:, 1] * w[:, 0] < 0
    edges[flip] = edges[flip][:, ::-1]
    return np.ascontiguousarray(edges, dtype=np.int64)


def bodies(mesh) -> np.ndarray:
    """The body (connected component of the elements) of every node (nn,), numbered
    from 0 in node order."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    conn = mesh.conn
    rows = np.repeat(conn[:, 0], conn.shape[1])
    graph = coo_matrix((np.ones(rows.size), (rows, conn.ravel())),
                       shape=(mesh.n_nodes, mesh.n_nodes))
    return connected_components(graph, directed=False)[1].astype(np.int64)


def facet_normals(F: np.ndarray) -> np.ndarray:
    """Outward unit normals (..., d) of facets with corner positions F (..., m, d): a
    segment's (2D, the body on its left) or a triangle's (3D, corners counter-clockwise
    seen from outside)."""
    if F.shape[-1] == 2:
        t = F[..., 1, :] - F[..., 0, :]
        n = np.stack([t[..., 1], -t[..., 0]], axis=-1)
    else:
        n = np.cross(F[..., 1, :] - F[..., 0, :], F[..., 2, :] - F[..., 0, :])
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def wall_thickness(X: np.ndarray, facets: np.ndarray, body: np.ndarray) -> float | None:
    """The thinnest wall of a part as printed, across its layers (mm): the least distance
    between the centres of two boundary facets (segments, triangles; oriented, normal
    out) of one body (``body``: each node's) whose normals are more than 120° apart and
    within 30° of ±y — a strip's top facet and the bottom one below it; two bodies facing
    each other are no wall, nor a 3D strip's width. None when no facet has an opposed one
    among its 128 nearest (a thick block). A body's extent would not do: a strip printed
    onto a fixed block is as tall as the block."""
    from scipy.spatial import cKDTree      # here: loading the plugins must stay cheap
    corners = X[facets]
    centre = corners.mean(axis=1)
    normal = facet_normals(corners)
    dist, near = cKDTree(centre).query(centre, k=min(129, len(centre)))
    owner = body[facets[:, 0]]
    across = np.abs(normal[:, 1]) > np.cos(np.radians(30.0))
    opposed = (np.einsum("fd,fkd->fk", normal, normal[near]) < -FACING) & \
        (owner[near] == owner[:, None]) & across[:, None] & across[near]
    return float(dist[opposed].min()) if opposed.any() else None


def boundary_node_segments(seg: np.ndarray, n_nodes: int):
    """Boundary nodes (nb,) and, for each, its two adjacent segments (nb, 2): the one
    that ends at it and the one that starts at it (a closed boundary has both)."""
    nodes = np.unique(seg)
    incoming = np.full(n_nodes, -1, np.int64)
    outgoing = np.full(n_nodes, -1, np.int64)
    incoming[seg[:, 1]] = np.arange(seg.shape[0])
    outgoing[seg[:, 0]] = np.arange(seg.shape[0])
    return nodes, np.column_stack([incoming[nodes], outgoing[nodes]])


# --- node-to-segment self-contact (numba) ---------------------------------------------

#: a node faces a segment (triangle) when the angle between the outward normal of one of
#: its own segments (triangles) and the segment's is more than 120° (cos < −0.5): a tip's
#: end face meeting a face it slides along passes, the face seen through the strip's
#: thickness at right angles does not; a corner node faces what either of its faces does
#: (a mean normal flickers about the threshold as a corner rolls over a face)
FACING = 0.5


@njit(cache=True)
def _segment_grid(x, seg, cell):
    """Counting sort of segments by the grid cell of their midpoint: (origin, shape,
    start (ncell + 1,), order (ns,), cell size). The cell grows (doubles) until there are
    at most a few cells per segment, so a long thin part cannot ask for a huge grid."""
    ns = seg.shape[0]
    lo0, lo1 = np.inf, np.inf
    hi0, hi1 = -np.inf, -np.inf
    mid = np.empty((ns, 2))
    for s in range(ns):
        for i in range(2):
            mid[s, i] = 0.5 * (x[seg[s, 0], i] + x[seg[s, 1], i])
        lo0, lo1 = min(lo0, mid[s, 0]), min(lo1, mid[s, 1])
        hi0, hi1 = max(hi0, mid[s, 0]), max(hi1, mid[s, 1])
    n0 = int((hi0 - lo0) / cell) + 1
    n1 = int((hi1 - lo1) / cell) + 1
    while n0 * n1 > 4 * ns + 64:
        cell *= 2.0
        n0 = int((hi0 - lo0) / cell) + 1
        n1 = int((hi1 - lo1) / cell) + 1
    cell_of = np.empty(ns, np.int64)
    start = np.zeros(n0 * n1 + 1, np.int64)
    for s in range(ns):
        c = int((mid[s, 0] - lo0) / cell) + n0 * int((mid[s, 1] - lo1) / cell)
        cell_of[s] = c
        start[c + 1] += 1
    for c in range(n0 * n1):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(ns, np.int64)
    for s in range(ns):
        order[fill[cell_of[s]]] = s
        fill[cell_of[s]] += 1
    return lo0, lo1, n0, n1, start, order, cell


@njit(cache=True)
def _point_segment_distance(p0, p1, a0, a1, b0, b1):
    t0, t1 = b0 - a0, b1 - a1
    s = ((p0 - a0) * t0 + (p1 - a1) * t1) / (t0 * t0 + t1 * t1)
    s = min(max(s, 0.0), 1.0)
    d0, d1 = p0 - a0 - s * t0, p1 - a1 - s * t1
    return np.sqrt(d0 * d0 + d1 * d1)


@njit(cache=True)
def _outward(x, seg, s):
    """Outward unit normal of segment s (the right-hand normal of a → b)."""
    t0 = x[seg[s, 1], 0] - x[seg[s, 0], 0]
    t1 = x[seg[s, 1], 1] - x[seg[s, 0], 1]
    L = np.sqrt(t0 * t0 + t1 * t1)
    return t1 / L, -t0 / L


@njit(cache=True)
def node_segment_pairs(x, X, body, seg, nodes, adjacent, depth, exclude, pair, gap):
    """For each boundary node, the segment it penetrates least (``pair``, −1 for none)
    and the gap (``gap``); the selection rules are in the module docstring."""
    ns = seg.shape[0]
    longest = 0.0
    for s in range(ns):
        d0 = x[seg[s, 1], 0] - x[seg[s, 0], 0]
        d1 = x[seg[s, 1], 1] - x[seg[s, 0], 1]
        longest = max(longest, np.sqrt(d0 * d0 + d1 * d1))
    cell = 0.5 * longest + depth
    lo0, lo1, n0, n1, start, order, cell = _segment_grid(x, seg, cell)
    for k in range(nodes.shape[0]):
        p = nodes[k]
        pair[k] = -1
        gap[k] = 0.0
        # the node's outward normals: its adjacent segments' (none: zero)
        m00 = m01 = m10 = m11 = 0.0
        if adjacent[k, 0] >= 0:
            m00, m01 = _outward(x, seg, adjacent[k, 0])
        if adjacent[k, 1] >= 0:
            m10, m11 = _outward(x, seg, adjacent[k, 1])
        c0 = int(np.floor((x[p, 0] - lo0) / cell))
        c1 = int(np.floor((x[p, 1] - lo1) / cell))
        best = -np.inf
        for i1 in range(max(c1 - 1, 0), min(c1 + 2, n1)):
            for i0 in range(max(c0 - 1, 0), min(c0 + 2, n0)):
                c = i0 + n0 * i1
                for q in range(start[c], start[c + 1]):
                    s = order[q]
                    a, b = seg[s, 0], seg[s, 1]
                    if a == p or b == p:
                        continue
                    t0, t1 = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1]
                    w0, w1 = x[p, 0] - x[a, 0], x[p, 1] - x[a, 1]
                    L2 = t0 * t0 + t1 * t1
                    sp = (w0 * t0 + w1 * t1) / L2
                    if sp < 0.0 or sp > 1.0:
                        continue
                    g = (w0 * t1 - w1 * t0) / np.sqrt(L2)
                    if g >= 0.0 or g <= -depth or g <= best:
                        continue
                    L = np.sqrt(L2)        # facing: one of the node's segments opposed
                    if min(m00 * t1 - m01 * t0, m10 * t1 - m11 * t0) >= -FACING * L:
                        continue
                    if body[p] == body[a] and _point_segment_distance(
                            X[p, 0], X[p, 1], X[a, 0], X[a, 1], X[b, 0], X[b, 1]) < exclude:
                        continue
                    best = g
                    pair[k] = s
        if pair[k] >= 0:
            gap[k] = best


@njit(cache=True)
def node_segment_penalty(x, seg, nodes, pair, gap, stiffness, R, rows, cols, vals):
    """Penalty residual (added into R, (ndof,)) and tangent triplets (36 per pair, filled
    from the start of rows/cols/vals) of the pairs found by :func:`node_segment_pairs`.
    Returns the number of triplets written."""
    grad4 = np.empty(4)
    H4 = np.empty((4, 4))
    grad6 = np.empty(6)
    H6 = np.empty((6, 6))
    # (w, t) = (p − a, b − a): ∂(w, t)/∂(p, a, b) per node
    C = np.array([[1.0, 0.0], [-1.0, -1.0], [0.0, 1.0]])
    dofs = np.empty(6, np.int64)
    n = 0
    for k in range(nodes.shape[0]):
        s = pair[k]
        if s < 0:
            continue
        p, a, b = nodes[k], seg[s, 0], seg[s, 1]
        w0, w1 = x[p, 0] - x[a, 0], x[p, 1] - x[a, 1]
        t0, t1 = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1]
        L = np.sqrt(t0 * t0 + t1 * t1)
        c = w0 * t1 - w1 * t0
        g = c / L
        # ∇g and ∇²g in (w, t): g = c/L, c = w × t, L = |t|
        gc = (t1, -t0, -w1, w0)
        gL = (0.0, 0.0, t0 / L, t1 / L)
        for i in range(4):
            grad4[i] = gc[i] / L - c * gL[i] / (L * L)
        for i in range(4):
            for j in range(4):
                H4[i, j] = -(gc[i] * gL[j] + gL[i] * gc[j]) / (L * L) \
                    + 2.0 * c * gL[i] * gL[j] / (L * L * L)
        H4[0, 3] += 1.0 / L
        H4[3, 0] += 1.0 / L
        H4[1, 2] -= 1.0 / L
        H4[2, 1] -= 1.0 / L
        for i in range(2):
            for j in range(2):
                H4[2 + i, 2 + j] -= c * ((1.0 if i == j else 0.0) - gL[2 + i] * gL[2 + j]) \
                    / (L * L * L)
        for I in range(3):
            for i in range(2):
                grad6[2 * I + i] = C[I, 0] * grad4[i] + C[I, 1] * grad4[2 + i]
                for J in range(3):
                    for j in range(2):
                        h = 0.0
                        for u in range(2):
                            for v in range(2):
                                h += C[I, u] * C[J, v] * H4[2 * u + i, 2 * v + j]
                        H6[2 * I + i, 2 * J + j] = h
        for i in range(2):
            dofs[i], dofs[2 + i], dofs[4 + i] = 2 * p + i, 2 * a + i, 2 * b + i
        for i in range(6):
            R[dofs[i]] += stiffness * g * grad6[i]
            for j in range(6):
                rows[n] = dofs[i]
                cols[n] = dofs[j]
                vals[n] = stiffness * (grad6[i] * grad6[j] + g * H6[i, j])
                n += 1
    return n


# --- checking a result ------------------------------------------------------------

def perimeter(family) -> np.ndarray:
    """Local indices of an element's perimeter nodes, counter-clockwise."""
    ref = family.ref_nodes
    c = ref.mean(axis=0)
    r = np.linalg.norm(ref - c, axis=1)
    perim = np.flatnonzero(r > 1e-9 * r.max())
    return perim[np.argsort(np.arctan2(ref[perim, 1] - c[1], ref[perim, 0] - c[0]))]


def interpenetration(mesh, x: np.ndarray, exclude: float) -> float:
    """The deepest interpenetration (mm) of a deformed 2D part with positions x (nn, 2).

    Independent of the contact search: a boundary node inside a deformed element it does
    not belong to (crossing-number test on the element's perimeter polygon) is as deep as
    its distance to the nearest boundary segment of another body or more than
    ``exclude`` mm from it as printed (its own face does not count). 0 when nothing
    overlaps.
    """
    seg = boundary_segments(mesh)
    nodes = np.unique(seg)
    poly = x[mesh.conn[:, perimeter(mesh.family)]]              # (ne, m, 2)
    a, b = poly, np.roll(poly, -1, axis=1)
    p = x[nodes][:, None, None, :]                               # (nb, 1, 1, 2)
    straddle = (a[None, ..., 1] > p[..., 1]) != (b[None, ..., 1] > p[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        cross_x = a[None, ..., 0] + (p[..., 1] - a[None, ..., 1]) * \
            (b[None, ..., 0] - a[None, ..., 0]) / (b[None, ..., 1] - a[None, ..., 1])
    inside = np.count_nonzero(straddle & (p[..., 0] < cross_x), axis=2) % 2 == 1
    own = (mesh.conn[None, :, :] == nodes[:, None, None]).any(axis=2)
    k_in = np.flatnonzero((inside & ~own).any(axis=1))
    if k_in.size == 0:
        return 0.0
    X = mesh.X
    xa, xb, Xa, Xb = x[seg[:, 0]], x[seg[:, 1]], X[seg[:, 0]], X[seg[:, 1]]

    def dist(q, s0, s1):
        t = s1 - s0
        s = np.clip(np.sum((q - s0) * t, axis=-1) / np.sum(t * t, axis=-1), 0.0, 1.0)
        return np.linalg.norm(q - s0 - s[..., None] * t, axis=-1)

    body = bodies(mesh)
    worst = 0.0
    for k in k_in:
        far = (dist(X[nodes[k]], Xa, Xb) > exclude) | (body[seg[:, 0]] != body[nodes[k]])
        if far.any():
            worst = max(worst, float(dist(x[nodes[k]], xa[far], xb[far]).min()))
    return worst


# --- friction on self-contact (2D segments, 3D triangles) -----------------------------

def _in_plane(F, d):
    """d (..., d) without its component along the facets' normals (F: their corners)."""
    n = facet_normals(F)
    return d - np.sum(d * n, axis=-1, keepdims=True) * n


@njit(cache=True)
def _facet_normal(F):
    """Outward unit normal of one facet (F: its m corners, (m, d)), as facet_normals."""
    dim = F.shape[1]
    n = np.empty(dim)
    if dim == 2:
        n[0], n[1] = F[1, 1] - F[0, 1], F[0, 0] - F[1, 0]
    else:
        ab, ac = F[1] - F[0], F[2] - F[0]
        n[0] = ab[1] * ac[2] - ab[2] * ac[1]
        n[1] = ab[2] * ac[0] - ab[0] * ac[2]
        n[2] = ab[0] * ac[1] - ab[1] * ac[0]
    return n / np.sqrt(np.sum(n * n))


@njit(cache=True)
def facet_coordinates(F, q):
    """The facet's affine coordinates λ (m,) of the foot of q on the facet's line/plane
    (F: its m corners (m, d); λ may leave [0, 1]: the point lies beyond the facet)."""
    m = F.shape[0]
    lam = np.empty(m)
    e1, w = F[1] - F[0], q - F[0]
    if m == 2:
        s = np.sum(w * e1) / np.sum(e1 * e1)
        lam[0], lam[1] = 1.0 - s, s
    else:                                   # the normal equations of the 3 × 2 system
        e2 = F[2] - F[0]
        a11, a12, a22 = np.sum(e1 * e1), np.sum(e1 * e2), np.sum(e2 * e2)
        b1, b2 = np.sum(e1 * w), np.sum(e2 * w)
        det = a11 * a22 - a12 * a12
        s, r = (a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det
        lam[0], lam[1], lam[2] = 1.0 - s - r, s, r
    return lam


@njit(cache=True)
def _pair_friction(y, dim, m, lam0, k, k_t, mu, slip, out):
    """Forces (out, ((1 + 2m)·dim,)) on (p, the facet's m nodes, the stick facet's m
    nodes) of node p against a facet, stuck at the point λ0 of the stick facet: the
    spring k_t from that point to p within the facet's plane, capped at μ k|g| (``slip``:
    the capped branch; g p's signed distance from the facet), applied at p and, opposite,
    at p's foot on the facet. y: the nodes' positions, flat."""
    pts = y.reshape(-1, dim)
    xp, F, S = pts[0], pts[1:1 + m], pts[1 + m:]
    n = _facet_normal(F)
    g = np.sum((xp - F[0]) * n)
    d = xp.copy()
    for v in range(m):
        d -= lam0[v] * S[v]
    d -= np.sum(d * n) * n
    if slip:
        f = -mu * k * max(-g, 0.0) * d / np.sqrt(np.sum(d * d))
    else:
        f = -k_t * d
    lam = facet_coordinates(F, xp)
    out[:] = 0.0
    out[:dim] = f
    for v in range(m):
        out[dim * (1 + v):dim * (2 + v)] = -lam[v] * f


@njit(cache=True)
def _pairs_friction(Y, dim, m, LAM0, k, k_t, mu, SLIP, step, R, K):
    """Each pair's friction forces R (n, s) and their tangent −∂R/∂y K (n, s, s): central
    differences, the stick/slip branch held."""
    size = Y.shape[1]
    plus, minus = np.empty(size), np.empty(size)
    for q in range(Y.shape[0]):
        _pair_friction(Y[q], dim, m, LAM0[q], k, k_t, mu, SLIP[q], R[q])
        z = Y[q].copy()
        for j in range(size):
            z[j] = Y[q, j] + step
            _pair_friction(z, dim, m, LAM0[q], k, k_t, mu, SLIP[q], plus)
            z[j] = Y[q, j] - step
            _pair_friction(z, dim, m, LAM0[q], k, k_t, mu, SLIP[q], minus)
            z[j] = Y[q, j]
            K[q, :, j] = -(plus - minus) / (2.0 * step)


def facet_friction(x, facets, nodes, pair, gap, stick_facet, stick_lam, k, k_t, mu, ndof,
                   step):
    """Coulomb friction of self-contact: (R (ndof,), rows, cols, vals, slipping (nb,),
    tangential force (nb,)). A node in contact that stuck at a point of the boundary at
    the last accepted step (``stick_facet`` −1: none; ``stick_lam``: the point's affine
    coordinates on it) is held to it within its facet's plane by k_t, up to μ × its
    normal force; its reaction acts at the node's foot. The tangent: central
    differences of each pair's forces (numba), the stick/slip branch held."""
    dim, m = x.shape[1], facets.shape[1]
    R = np.zeros(ndof)
    slipping = np.zeros(nodes.size, bool)
    force = np.zeros(nodes.size)
    q = np.flatnonzero((pair >= 0) & (stick_facet >= 0))
    if q.size == 0:
        z = np.zeros(0, np.int64)
        return R, z, z, np.zeros(0), slipping, force
    who = np.column_stack([nodes[q], facets[pair[q]], facets[stick_facet[q]]])
    lam0 = np.ascontiguousarray(stick_lam[q])
    stuck_at = np.einsum("qv,qvd->qd", lam0, x[facets[stick_facet[q]]])
    d = _in_plane(x[facets[pair[q]]], x[nodes[q]] - stuck_at)
    slip = k_t * np.linalg.norm(d, axis=1) > mu * k * np.abs(gap[q])
    Y = np.ascontiguousarray(x[who].reshape(q.size, -1))
    F, K = np.empty_like(Y), np.empty((q.size, Y.shape[1], Y.shape[1]))
    _pairs_friction(Y, dim, m, lam0, float(k), float(k_t), float(mu), slip, float(step), F, K)
    slipping[q] = slip
    force[q] = np.linalg.norm(F[:, :dim], axis=1)
    dofs = (who[:, :, None] * dim + np.arange(dim)).reshape(q.size, -1)
    np.add.at(R, dofs.ravel(), -F.ravel())
    size = dofs.shape[1]
    return (R, np.repeat(dofs, size, axis=1).ravel(), np.tile(dofs, (1, size)).ravel(),
            K.ravel(), slipping, force)


def facet_stick_return(x, facets, nodes, pair, gap, stick_facet, stick_lam, k, k_t, mu):
    """The stick points after an accepted step (facet, affine coordinates (nb, m)) and
    each node's slip (mm): a node that slipped is put back μ k|g|/k_t behind itself
    within its facet's plane, a stuck one keeps its point (re-expressed on its current
    facet), a new contact sticks where it touched, a node out of contact forgets it."""
    m = facets.shape[1]
    new_facet = np.full(nodes.size, -1, np.int64)
    new_lam = np.zeros((nodes.size, m))
    slid = np.zeros(nodes.size)
    for q in np.flatnonzero(pair >= 0):
        F = x[facets[pair[q]]]
        xp = x[nodes[q]]
        new_facet[q] = pair[q]
        if stick_facet[q] < 0:
            new_lam[q] = facet_coordinates(F, xp)
            continue
        xs = stick_lam[q] @ x[facets[stick_facet[q]]]
        d = _in_plane(F, xp - xs)
        limit = mu * k * abs(gap[q]) / k_t
        if np.linalg.norm(d) > limit:
            slid[q] = np.linalg.norm(d) - limit
            xs = xp - limit * d / np.linalg.norm(d)
        new_lam[q] = facet_coordinates(F, xs)
    return new_facet, new_lam, slid
