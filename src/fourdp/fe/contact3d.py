"""3D self-contact: the part's boundary nodes against its own boundary triangles.

The boundary of a hex mesh (faces that belong to one element) is cut along each face's
node grid into triangles (hex8: 2 a face, hex27: 8), each oriented with its normal out
of the part. A probing boundary node x_p is paired with the triangle it penetrates
least among those that (i) it projects onto (barycentric λ ≥ −10⁻³), (ii) it lies less than
``depth`` behind, (iii) face it (the node's outward normal, area-weighted over its own
triangles, more than 120° from the triangle's) and (iv) were at least ``exclude`` mm
away in the as-printed shape if on the same body. Its gap is the signed distance from
the triangle's plane, g = n̂·(x_p − x_a) < 0 inside, with the penalty ½ k g².

Because the projection q = Σ λ_i x_i is the closest point of the plane, δg = n̂·(δx_p −
Σ λ_i δx_i) exactly (the normal's variation is orthogonal to x_p − q, and Σ δλ_i = 0 moves
q within the plane): the residual k g ∇g is exact and its forces obey action–reaction.
The tangent is the central difference of that exact residual, pair by pair (12 × 12
blocks; step 1e-7 of the part's size), so Newton converges as with an exact Hessian to
about 1e-8 of its entries.
"""

from __future__ import annotations

import numpy as np

from ..errors import UserError

#: how far outside a triangle (in barycentric coordinates) a node's projection still
#: pairs with it: a node on the edge of a face (a strip's side) projects onto that edge
#: exactly, and must not gain or lose its partner by round-off
EDGE = 1e-3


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
    n = np.cross(X[tri[:, 1]] - X[tri[:, 0]], X[tri[:, 2]] - X[tri[:, 0]])
    inward = X[mesh.conn].mean(axis=1)[owner] - X[tri].mean(axis=1)
    flip = np.einsum("td,td->t", n, inward) > 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return np.ascontiguousarray(tri, dtype=np.int64)


def node_normals(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Outward unit normals at the nodes (nn, 3): the area-weighted mean of their
    triangles' (zero for a node on no triangle)."""
    n = np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]])
    out = np.zeros_like(x)
    for k in range(3):
        np.add.at(out, tri[:, k], n)
    norm = np.linalg.norm(out, axis=1)
    return np.divide(out, norm[:, None], out=np.zeros_like(out), where=norm[:, None] > 0)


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


def node_triangle_pairs(x, X, body, tri, nodes, depth: float, exclude: float):
    """(triangle (nb,), gap (nb,)) of each probing node; triangle −1: none."""
    from scipy.spatial import cKDTree      # here: loading the plugins must stay cheap
    normals = node_normals(x, tri)
    centroid = x[tri].mean(axis=1)
    reach = float(np.linalg.norm(x[tri] - centroid[:, None], axis=2).max()) + depth
    found = cKDTree(centroid).query_ball_point(x[nodes], reach)
    p = np.repeat(np.arange(nodes.size), [len(f) for f in found])
    t = np.fromiter((j for f in found for j in f), np.int64, count=p.size)
    pair, gap = np.full(nodes.size, -1, np.int64), np.zeros(nodes.size)
    if p.size == 0:
        return pair, gap
    node = nodes[p]
    g, nh, lam = _gap(x[node], x[tri[t, 0]], x[tri[t, 1]], x[tri[t, 2]])
    own = np.any(tri[t] == node[:, None], axis=1)
    far = np.min(np.linalg.norm(X[tri[t]] - X[node][:, None], axis=2), axis=1) >= exclude
    ok = (~own & (g <= 0) & (g > -depth) & np.all(lam >= -EDGE, axis=1)
          & (np.einsum("md,md->m", normals[node], nh) < -0.5)
          & ((body[node] != body[tri[t, 0]]) | far))
    p, t, g = p[ok], t[ok], g[ok]
    if p.size == 0:
        return pair, gap
    order = np.lexsort((-g, p))                 # per node: the least penetration first
    p, t, g = p[order], t[order], g[order]
    first = np.r_[True, p[1:] != p[:-1]]
    pair[p[first]], gap[p[first]] = t[first], g[first]
    return pair, gap


def _local_residual(y: np.ndarray, k: float) -> np.ndarray:
    """k g ∇g of pairs whose node and triangle coordinates are y (m, 12): (m, 12)."""
    g, nh, lam = _gap(y[:, 0:3], y[:, 3:6], y[:, 6:9], y[:, 9:12])
    grad = np.concatenate([nh, -lam[:, :1] * nh, -lam[:, 1:2] * nh, -lam[:, 2:3] * nh],
                          axis=1)
    return k * g[:, None] * grad


def node_triangle_penalty(x, tri, nodes, pair, stiffness: float, ndof: int, step: float):
    """Penalty residual (ndof,) and tangent triplets of the paired nodes."""
    on = pair >= 0
    R = np.zeros(ndof)
    if not on.any():
        z = np.zeros(0, np.int64)
        return R, z, z, np.zeros(0)
    who = np.column_stack([nodes[on], tri[pair[on]]])                  # (m, 4)
    dofs = (who[:, :, None] * 3 + np.arange(3)).reshape(-1, 12)
    y = x[who].reshape(-1, 12)
    np.add.at(R, dofs.ravel(), _local_residual(y, stiffness).ravel())
    K = np.empty((y.shape[0], 12, 12))
    for j in range(12):
        e = np.zeros(12)
        e[j] = step
        K[:, :, j] = (_local_residual(y + e, stiffness)
                      - _local_residual(y - e, stiffness)) / (2 * step)
    K = 0.5 * (K + K.transpose(0, 2, 1))        # the Hessian of ½ k g²: symmetric
    rows = np.repeat(dofs, 12, axis=1).ravel()
    cols = np.tile(dofs, (1, 12)).ravel()
    return R, rows, cols, K.ravel()
