"""Several bodies in one mesh: a part and its mirror image (two gripper fingers).

The bodies share nothing but the mesh arrays, so they interact only through terms
(contact) and constraints. Node and element sets keep their names and hold the nodes of
both bodies (``left`` clamps both fingers); ``body_0`` and ``body_1`` tell them apart.
"""

from __future__ import annotations

import numpy as np

from ..errors import UserError
from .mesh import Mesh


def _mirror_permutation(ref: np.ndarray, axis: int) -> np.ndarray | None:
    """Local node order of an element mirrored across ``axis``: node a of the mirrored
    element is node perm[a] of the original (None when the reference element is not
    symmetric across that axis)."""
    c = 0.5 * (ref.min(axis=0) + ref.max(axis=0))
    target = ref.copy()
    target[:, axis] = 2 * c[axis] - target[:, axis]
    d = np.linalg.norm(ref[None, :, :] - target[:, None, :], axis=2)
    perm = d.argmin(axis=1)
    if np.any(d[np.arange(len(ref)), perm] > 1e-12) or len(set(perm)) != len(ref):
        return None
    return perm


def mirrored_pair(mesh: Mesh, y: float) -> Mesh:
    """The mesh and its mirror image across the plane (line in 2D) y = ``y``.

    The image's elements are renumbered so that they keep a positive Jacobian (tensor
    elements: the reference nodes mirrored; simplices: two vertices swapped). Its nodes
    follow the original's (node i of the image is n_nodes + i).
    """
    X = mesh.X
    if not (y < X[:, 1].min() or y > X[:, 1].max()):
        raise UserError(f"the mirror plane y = {y:g} mm must not cut the part "
                        f"(its y range is {X[:, 1].min():g} to {X[:, 1].max():g} mm)")
    fam = mesh.family
    Xm = X.copy()
    Xm[:, 1] = 2.0 * y - X[:, 1]
    perm = _mirror_permutation(fam.ref_nodes, 1)
    conn_m = mesh.conn.copy()
    if perm is not None:
        conn_m = conn_m[:, perm]
    elif fam.simplex:
        conn_m[:, [1, 2]] = conn_m[:, [2, 1]]
    else:
        raise UserError(f"cannot mirror element {fam.name!r}")
    n, ne = mesh.n_nodes, mesh.n_elements
    out = Mesh(np.vstack([X, Xm]), np.vstack([mesh.conn, conn_m + n]), fam, mesh.grid_shape)
    for name, nodes in mesh.node_sets.items():
        out.node_sets[name] = np.concatenate([nodes, nodes + n])
    for name, els in mesh.element_sets.items():
        out.element_sets[name] = np.concatenate([els, els + ne])
    out.node_sets["body_0"], out.node_sets["body_1"] = np.arange(n), np.arange(n, 2 * n)
    out.element_sets["body_0"] = np.arange(ne)
    out.element_sets["body_1"] = np.arange(ne, 2 * ne)
    return out
