"""3D self-contact: the part's boundary nodes against its own boundary triangles.

The boundary of a hex mesh (faces that belong to one element) is cut along each face's
node grid into triangles (hex8: 2 a face, hex27: 8), each oriented with its normal out
of the part. A probing boundary node x_p is compared with the triangles near it that
(i) face it (one of the node's own triangles more than 120° from it — an end face's
edge node faces the end face it closes onto, however much larger its top-face triangles
are, whose area-weighted mean normal would not) and (ii) were at least ``exclude`` mm
away in the as-printed shape if on the same body; the nearest one's closest point c — on its face, an edge or
a vertex — gives the gap g = ±|x_p − c|, negative behind the surface by that feature's
pseudo-normal (the face's normal, the mean of an edge's two faces', a vertex's
angle-weighted one: Bærentzen & Aanæs), so g stays continuous as a node slides over an
edge — except at a convex edge or vertex, where the node must be behind every plane
there: the pseudo-normal's verdict holds where c is the nearest point of the whole
surface, and a node past a face's edge is nearer the end face beside it, which does not
face it. A node with −depth < g < 0 is in contact, with the penalty ½ k g².

Since c is the closest point of its feature, δg = e·(δx_p − Σ μ_i δx_i) exactly (e the
unit direction of x_p − c with g's sign, μ the barycentric coordinates of c): the
residual k g ∇g is exact and its forces obey action–reaction. The tangent is the central
difference of that residual pair by pair, measured to the pair's feature held fixed
(its plane, its edge's line, its vertex: smooth where the clamped closest point is not;
12 × 12 blocks, step 1e-7 of the part's size), exact to ~1e-8 of its entries.

A node in contact keeps its triangle (``held``) while it stays near it and the two
planes are parallel, so that Newton does not cycle between the facets at a vertex.

Verified term by term and on a whole run against 2D plane strain
(tests/test_self_contact_3d.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from numba import njit

from ..errors import UserError
from .contact import FACING

#: a projection this little outside a triangle (barycentric) still counts as on its face:
#: a node level with a face's edge (a strip's side) must not switch between the plane's
#: distance and the edge's by round-off, whose Hessians differ
ON_EDGE = 1e-4
#: a node in contact keeps its triangle while its projection is this little outside it
#: (barycentric) and the two are within ~8° of parallel (a faceted face, not an edge)
HOLD, HOLD_COS = 0.1, 0.99
#: a node this close to a face's plane (× the part's size) is in it: round-off must not
#: decide whether the flush end of one body lets the other's corner node in
ON_PLANE = 1e-9


def boundary_triangles(mesh) -> np.ndarray:
    """The boundary of a 3D hex mesh as triangles (nt, 3) of node indices, each with its
    normal (x_b − x_a) × (x_c − x_a) pointing out of the part."""
    fam = mesh.family
    if mesh.dim != 3 or fam.simplex:
        raise UserError("3D self-contact needs a hex mesh (hex8 or hex27)")
    ref = fam.ref_nodes
    local, corners = [], []                        # per reference face
    for axis in range(3):
        for side in (-1.0, 1.0):
            on = np.flatnonzero(np.abs(ref[:, axis] - side) < 1e-9)
            s, t = (ref[on][:, a] for a in range(3) if a != axis)
            grid = {(round(a, 9), round(b, 9)): n for a, b, n in zip(s, t, on)}
            ls, lt = np.unique(np.round(s, 9)), np.unique(np.round(t, 9))
            tris = []
            for i in range(ls.size - 1):
                for j in range(lt.size - 1):
                    a, b = grid[ls[i], lt[j]], grid[ls[i + 1], lt[j]]
                    c, d = grid[ls[i + 1], lt[j + 1]], grid[ls[i], lt[j + 1]]
                    tris += [(a, b, c), (a, c, d)]
            local.append(np.array(tris))
            corners.append([grid[ls[0], lt[0]], grid[ls[-1], lt[0]], grid[ls[-1], lt[-1]],
                            grid[ls[0], lt[-1]]])
    corners = np.array(corners)                                       # (6, 4)
    keys = np.sort(mesh.conn[:, corners], axis=2).reshape(-1, 4)      # (ne · 6, 4)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    outer = np.flatnonzero(counts[inverse.ravel()] == 1)
    element, face = np.divmod(outer, 6)
    tri = np.concatenate([mesh.conn[e][local[f]] for e, f in zip(element, face)])
    owner = np.repeat(element, [len(local[f]) for f in face])
    X = mesh.X
    n = _area_vectors(X, tri)
    inward = X[mesh.conn].mean(axis=1)[owner] - X[tri].mean(axis=1)
    flip = np.einsum("td,td->t", n, inward) > 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return np.ascontiguousarray(tri, dtype=np.int64)


def _area_vectors(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(x_b − x_a) × (x_c − x_a) of every triangle: outward, twice its area long."""
    return np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]])


@dataclass(frozen=True)
class BoundarySurface:
    """A hex mesh's boundary for the contact search, with what never changes in a run:
    its triangles (:func:`boundary_triangles`), the triangle across each of their edges,
    the triangles of every node, and the triangles' centres and largest radius as
    printed (for the exclusion bound)."""

    tri: np.ndarray
    neighbours: np.ndarray
    corner_of: np.ndarray
    printed_centre: np.ndarray
    printed_radius: float


def boundary_surface(mesh) -> BoundarySurface:
    tri = boundary_triangles(mesh)
    centre = mesh.X[tri].mean(axis=1)
    radius = float(np.linalg.norm(mesh.X[tri] - centre[:, None], axis=2).max())
    return BoundarySurface(tri, triangle_neighbours(tri), node_triangles(tri, mesh.n_nodes),
                           centre, radius)


def node_triangles(tri: np.ndarray, n_nodes: int) -> np.ndarray:
    """The triangles each node is a corner of (nn, most), padded with −1."""
    node = tri.ravel()
    order = np.argsort(node, kind="stable")
    count = np.bincount(node, minlength=n_nodes)
    slot = np.arange(node.size) - np.repeat(np.cumsum(count) - count, count)
    out = np.full((n_nodes, max(int(count.max()), 1)), -1, np.int64)
    out[node[order], slot] = order // 3
    return out


def _gap(xp, xa, xb, xc):
    """Signed distance of points from triangles' planes, unit normals, barycentric λ."""
    n = np.cross(xb - xa, xc - xa)
    area2 = np.linalg.norm(n, axis=-1)
    nh = n / area2[..., None]
    g = np.einsum("...d,...d->...", xp - xa, nh)
    q = xp - g[..., None] * nh
    lam_b = np.einsum("...d,...d->...", np.cross(xc - q, xa - q), nh) / area2   # (q, c, a)
    lam_c = np.einsum("...d,...d->...", np.cross(xa - q, xb - q), nh) / area2   # (q, a, b)
    return g, nh, np.stack([1.0 - lam_b - lam_c, lam_b, lam_c], axis=-1)


def triangle_neighbours(tri: np.ndarray) -> np.ndarray:
    """For each triangle's edges (ab, bc, ca) the triangle across it (nt, 3); −1 on an open
    edge (a closed boundary has none)."""
    edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    owner = np.tile(np.arange(tri.shape[0]), 3)
    key = np.sort(edges, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    out = np.full(edges.shape[0], -1, np.int64)
    same = np.all(key[order][1:] == key[order][:-1], axis=1)
    a, b = order[:-1][same], order[1:][same]
    out[a], out[b] = owner[b], owner[a]
    return out.reshape(3, -1).T


def _unit(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def _closest(xp, xa, xb, xc, lam):
    """The closest points of triangles to points: x_p − c (m, 3), the barycentric
    coordinates of c (m, 3) and its feature (m,): 0 the face, 1–3 the edges ab, bc, ca,
    4–6 the vertices a, b, c (``lam``: the projections' barycentric coordinates)."""
    mu = lam.copy()
    feature = np.zeros(xp.shape[0], np.int64)
    outside = ~np.all(lam >= -ON_EDGE, axis=1)
    best = np.full(xp.shape[0], np.inf)
    corners = (xa, xb, xc)
    for k, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        a, ab = corners[i], corners[j] - corners[i]
        s = np.clip(np.einsum("md,md->m", xp - a, ab) / np.einsum("md,md->m", ab, ab),
                    0.0, 1.0)
        d2 = np.sum((xp - a - s[:, None] * ab) ** 2, axis=1)
        take = outside & (d2 < best)
        best[take] = d2[take]
        mu[take] = 0.0
        mu[take, i], mu[take, j] = 1.0 - s[take], s[take]
        feature[take] = np.where(s[take] <= 0.0, 4 + i, np.where(s[take] >= 1.0, 4 + j, 1 + k))
    c = mu[:, :1] * xa + mu[:, 1:2] * xb + mu[:, 2:] * xc
    return xp - c, mu, feature


def vertex_normals(x: np.ndarray, tri: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Angle-weighted outward normals at the nodes (nn, 3) from the triangles' unit
    normals n: with them the sign of the distance to the closest vertex is the side of
    the surface (Bærentzen & Aanæs)."""
    out = np.zeros_like(x)
    for k in range(3):
        u = _unit(x[tri[:, (k + 1) % 3]] - x[tri[:, k]])
        v = _unit(x[tri[:, (k + 2) % 3]] - x[tri[:, k]])
        angle = np.arccos(np.clip(np.einsum("td,td->t", u, v), -1.0, 1.0))
        np.add.at(out, tri[:, k], angle[:, None] * n)
    return _unit(out)


def _convex_side(x, tri, tn, xp, owners, tol: float):
    """For points xp (m, 3) nearest to an edge or vertex whose triangles are ``owners``
    (m, k; −1 padding): whether the feature is convex (every corner of its triangles
    behind, within ``tol`` mm, all their planes) and whether the point is behind (within
    ``tol``: a node in a flush end's plane is in) every one of the planes."""
    valid = owners >= 0
    o = np.where(valid, owners, owners[:, :1])          # pad with a real owner: harmless
    n = tn[o]                                            # (m, k, 3)
    level = np.einsum("mkd,mkd->mk", x[tri[o, 0]], n)
    side = np.einsum("md,mkd->mk", xp, n) - level
    corners = x[tri[o]]                                  # (m, j, 3 corners, 3)
    height = np.einsum("mjcd,mkd->mkjc", corners, n) - level[:, :, None, None]
    return np.all(height <= tol, axis=(1, 2, 3)), np.all(side <= tol, axis=1)


def node_triangle_pairs(x, X, body, surface: BoundarySurface, nodes, depth: float,
                        exclude: float, held=None):
    """(triangle, gap, feature) (nb,) of each probing node (triangle −1: none; feature as
    :func:`_closest`'s). The gap is
    the signed distance to the nearest candidate triangle's closest point (face, edge or
    vertex), negative behind the surface by that feature's pseudo-normal, so it is
    continuous as a node slides over an edge.

    ``held`` (nb,): each node's triangle of the last search (−1: none). A node in contact
    keeps it, measured to its plane, while its projection is within ``HOLD`` of it and
    it is as good as parallel to the nearest (``HOLD_COS``): where a node presses onto a
    vertex of a faceted face the nearest triangle flips with every Newton iterate
    between planes a hair apart, and Newton cycles without end."""
    from scipy.spatial import cKDTree      # here: loading the plugins must stay cheap
    tri, neighbours = surface.tri, surface.neighbours
    tn = _unit(_area_vectors(x, tri))
    centroid = x[tri].mean(axis=1)
    reach = float(np.linalg.norm(x[tri] - centroid[:, None], axis=2).max()) + depth
    near = cKDTree(x[nodes]).sparse_distance_matrix(cKDTree(centroid), reach,
                                                     output_type="ndarray")
    p, t = near["i"].astype(np.int64), near["j"].astype(np.int64)
    pair, gap = np.full(nodes.size, -1, np.int64), np.zeros(nodes.size)
    kind = np.zeros(nodes.size, np.int64)
    node = nodes[p]
    # as printed, a body's own neighbourhood (its triangles and the opposite face of a
    # thin part) is no partner: most candidates go here, before the costlier tests
    other = body[node] != body[tri[t, 0]]
    maybe = other | (np.linalg.norm(surface.printed_centre[t] - X[node], axis=1)
                     >= exclude - surface.printed_radius)                   # cheap bound
    p, t, node, other = p[maybe], t[maybe], node[maybe], other[maybe]
    far = np.min(np.linalg.norm(X[tri[t]] - X[node][:, None], axis=2), axis=1) >= exclude
    ok = other | far
    p, t, node = p[ok], t[ok], node[ok]
    mine = surface.corner_of[node]                                   # (m, most)
    facing = np.where(mine >= 0, np.einsum("mkd,md->mk", tn[mine], tn[t]), 1.0).min(axis=1)
    ok = ~np.any(tri[t] == node[:, None], axis=1) & (facing < -FACING)
    p, t, node = p[ok], t[ok], node[ok]
    if p.size == 0:
        return pair, gap, kind
    corners = (x[tri[t, 0]], x[tri[t, 1]], x[tri[t, 2]])
    plane, _, lam = _gap(x[node], *corners)
    d, _, feature = _closest(x[node], *corners, lam)
    pseudo = tn[t].copy()
    edge = (feature >= 1) & (feature <= 3)
    across = neighbours[t[edge], feature[edge] - 1]
    pseudo[edge] = _unit(tn[t[edge]] + np.where((across >= 0)[:, None], tn[across], 0.0))
    vertex = feature >= 4
    pseudo[vertex] = vertex_normals(x, tri, tn)[tri[t[vertex], feature[vertex] - 4]]
    dist = np.linalg.norm(d, axis=1)
    behind = np.einsum("md,md->m", d, pseudo) < 0
    # at a convex edge or vertex the point is inside only if behind every plane there
    # (module docstring): by the pseudo-normal a node past a face's edge would be in
    # as it sinks below the face's plane and out as it rises, and Newton would cycle
    off = np.flatnonzero(feature > 0)
    if off.size:
        owners = np.full((off.size, surface.corner_of.shape[1]), -1, np.int64)
        on_edge = feature[off] <= 3
        owners[on_edge, 0] = t[off[on_edge]]
        owners[on_edge, 1] = neighbours[t[off[on_edge]], feature[off[on_edge]] - 1]
        owners[~on_edge] = surface.corner_of[tri[t[off[~on_edge]], feature[off[~on_edge]] - 4]]
        convex, behind_all = _convex_side(x, tri, tn, x[node[off]], owners,
                                          ON_PLANE * float(np.ptp(X, axis=0).max()))
        behind[off[convex]] = behind_all[convex]
    g = np.where(behind, -dist, dist)
    order = np.lexsort((feature, dist, p))      # per node: the nearest, a face first
    p, t, g, feature, plane, lam = (a[order] for a in (p, t, g, feature, plane, lam))
    first = np.flatnonzero(np.r_[True, p[1:] != p[:-1]])
    if held is not None:
        count = np.diff(np.r_[first, p.size])
        nearest, in_contact = np.repeat(t[first], count), np.repeat(g[first] < 0, count)
        keep = np.flatnonzero((t == held[p]) & in_contact & (lam.min(axis=1) >= -HOLD)
                              & (plane < 0) & (plane > -depth)
                              & (np.einsum("md,md->m", tn[t], tn[nearest]) > HOLD_COS))
        slot = np.searchsorted(first, keep, side="right") - 1
        first[slot] = keep
        g[keep], feature[keep] = plane[keep], 0
    p, t, g, feature = p[first], t[first], g[first], feature[first]
    inside = (g < 0) & (g > -depth)
    pair[p[inside]], gap[p[inside]], kind[p[inside]] = t[inside], g[inside], feature[inside]
    return pair, gap, kind


@njit(cache=True)
def _pair_residual(y, k, sign, feature, out):
    """k g ∇g (12,) of one pair whose node and triangle coordinates are y (12,), measured
    to its closest feature held fixed — the triangle's plane, the line of an edge, a
    vertex — whose distances are smooth where the clamped closest point is not."""
    mu = np.zeros(3)
    d = np.empty(3)
    if feature == 0:                                # the plane, barycentric μ of the foot
        ab, ac = y[6:9] - y[3:6], y[9:12] - y[3:6]
        n = np.array([ab[1] * ac[2] - ab[2] * ac[1], ab[2] * ac[0] - ab[0] * ac[2],
                      ab[0] * ac[1] - ab[1] * ac[0]])
        area2 = np.sqrt(np.sum(n * n))
        n /= area2
        g = np.sum((y[0:3] - y[3:6]) * n)
        q = y[0:3] - g * n
        for v in range(3):                          # μ_v: the sub-triangle opposite v
            p1, p2 = y[3 + 3 * ((v + 1) % 3):6 + 3 * ((v + 1) % 3)] - q, \
                y[3 + 3 * ((v + 2) % 3):6 + 3 * ((v + 2) % 3)] - q
            mu[v] = ((p1[1] * p2[2] - p1[2] * p2[1]) * n[0] + (p1[2] * p2[0] - p1[0] * p2[2])
                     * n[1] + (p1[0] * p2[1] - p1[1] * p2[0]) * n[2]) / area2
        e = n
    else:
        if feature <= 3:                            # the line through edge (i, j)
            i = feature - 1
            j = (i + 1) % 3
            a, ab = y[3 + 3 * i:6 + 3 * i], y[3 + 3 * j:6 + 3 * j] - y[3 + 3 * i:6 + 3 * i]
            t = np.sum((y[0:3] - a) * ab) / np.sum(ab * ab)
            mu[i], mu[j] = 1.0 - t, t
            d[:] = y[0:3] - a - t * ab
        else:                                       # a vertex
            v = feature - 4
            mu[v] = 1.0
            d[:] = y[0:3] - y[3 + 3 * v:6 + 3 * v]
        dist = np.sqrt(np.sum(d * d))
        g = sign * dist
        e = sign * d / dist if dist > 0.0 else np.zeros(3)
    for c in range(3):
        out[c] = k * g * e[c]
        for v in range(3):
            out[3 + 3 * v + c] = -k * g * mu[v] * e[c]


@njit(cache=True)
def _pairs_penalty(y, k, sign, feature, step, R, K):
    """Each pair's residual R (m, 12) and its tangent K (m, 12, 12): central differences
    of the residual, symmetrised (the Hessian of ½ k g²)."""
    plus, minus = np.empty(12), np.empty(12)
    for m in range(y.shape[0]):
        _pair_residual(y[m], k, sign[m], feature[m], R[m])
        z = y[m].copy()
        for j in range(12):
            z[j] = y[m, j] + step
            _pair_residual(z, k, sign[m], feature[m], plus)
            z[j] = y[m, j] - step
            _pair_residual(z, k, sign[m], feature[m], minus)
            z[j] = y[m, j]
            K[m, :, j] = (plus - minus) / (2.0 * step)
        for i in range(12):
            for j in range(i):
                K[m, i, j] = K[m, j, i] = 0.5 * (K[m, i, j] + K[m, j, i])


def node_triangle_penalty(x, tri, nodes, pair, gap, feature, stiffness: float, ndof: int,
                          step: float):
    """Penalty residual (ndof,) and tangent triplets of the paired nodes."""
    on = pair >= 0
    R = np.zeros(ndof)
    if not on.any():
        z = np.zeros(0, np.int64)
        return R, z, z, np.zeros(0)
    who = np.column_stack([nodes[on], tri[pair[on]]])                  # (m, 4)
    dofs = (who[:, :, None] * 3 + np.arange(3)).reshape(-1, 12)
    y = x[who].reshape(-1, 12)
    R_pair, K = np.empty((y.shape[0], 12)), np.empty((y.shape[0], 12, 12))
    _pairs_penalty(y, float(stiffness), np.sign(gap[on]), feature[on], float(step), R_pair, K)
    np.add.at(R, dofs.ravel(), R_pair.ravel())
    rows = np.repeat(dofs, 12, axis=1).ravel()
    cols = np.tile(dofs, (1, 12)).ravel()
    return R, rows, cols, K.ravel()
