"""Fields of a forward run for ParaView (``studyctl export``), written with meshio.

From a result file (``studyctl simulate``) and the model it ran, per output time:

* point data: ``displacement`` (mm; 3 components, z = 0 in 2D, as ParaView's vectors);
* cell data, each the quadrature-weighted mean over the element: ``green_lagrange_strain``
  E, ``free_strain`` ε⁴ᴰ (the stimulus strain of the material at that time),
  ``pk2_stress`` S and ``cauchy_stress`` σ = F S Fᵀ / det F (MPa), ``von_mises`` of σ
  (MPa; in 2D of the in-plane components), ``material`` (its index in the model);
  tensors as 3 × 3 (zero-padded in 2D);
* point data ``gap_<term>`` for each contact term (a rigid plane or circle): the signed gap
  (mm, < 0 in contact) of the nodes it watches, NaN at the others.

The Kelvin–Voigt stress needs the strain rate: Ė is the backward difference of the output
frames (exact at rest, where the viscous part vanishes; 0 at the first frame), the free
strain's rate the material's own. A time series opens in ParaView as one animated
dataset: XDMF with its HDF5 heavy data (``xdmf``, the default) or a ``.pvd`` beside one
``.vtu`` per time (``vtu``). Elements are written as their VTK cell types, the nodes in
VTK's order (:data:`VTK_ORDER`).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from ..errors import UserError

#: fourdp element → (meshio cell type, the element's local nodes in VTK's order). fourdp
#: numbers an element's nodes as a tensor product (ξ fastest, then η, then ζ); VTK lists
#: the corners counter-clockwise (bottom face, then top), then the mid-edges (edges (0,1),
#: (1,2), (2,3), (3,0), then the top's, then the vertical ones), the face centres (x−, x+,
#: y−, y+, z−, z+) and the centre (vtkBiQuadraticQuad, vtkTriQuadraticHexahedron)
VTK_ORDER: dict[str, tuple[str, list[int]]] = {
    "tri3": ("triangle", [0, 1, 2]),
    "quad4": ("quad", [0, 1, 3, 2]),
    "quad9": ("quad9", [0, 2, 8, 6, 1, 5, 7, 3, 4]),
    "hex8": ("hexahedron", [0, 1, 3, 2, 4, 5, 7, 6]),
    "hex27": ("hexahedron27", [0, 2, 8, 6, 18, 20, 26, 24,          # corners
                               1, 5, 7, 3, 19, 23, 25, 21,          # bottom, top edges
                               9, 11, 17, 15,                       # vertical edges
                               12, 14, 10, 16, 4, 22,               # faces x−, x+, y−, y+, z−, z+
                               13]),                                # centre
}

FORMATS = ("xdmf", "vtu")


def model_of(ds, plugins, result_file: str | Path, model_file: str | Path | None = None):
    """The model a result (read from ``result_file``) was run with: ``model_file``, or the
    one the result names."""
    from ..modelfile import load_model
    named = model_file or ds.attrs.get("model_file", "")
    # as given, else where it was given from: the result's folder or the one above it
    # (runs/ beside studies/)
    here = Path(result_file).resolve()
    tries = [Path(named)] + [base / named for base in (here.parent, here.parent.parent)]
    path = next((p for p in tries if named and p.is_file()), None)
    if path is None:
        raise UserError(f"needs the model file it was run with ({named or 'not recorded'} "
                        "is not there); give it with --model", field="--model")
    spec = load_model(path, plugins)
    if spec.model.mesh.X.shape != ds["reference_position"].shape or \
            not np.array_equal(spec.model.mesh.conn, ds["connectivity"].values):
        raise UserError("its mesh is not the result's (another model, or the file has "
                        "changed since the run)", file=str(path))
    return spec.model


def _pad(T: np.ndarray) -> np.ndarray:
    """(…, d, d) → (…, 3, 3), zero-padded."""
    out = np.zeros(T.shape[:-2] + (3, 3))
    d = T.shape[-1]
    out[..., :d, :d] = T
    return out


def _cell_mean(q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Quadrature-weighted mean over each element's points: q (nel, nq, …), w (nel, nq)."""
    return np.einsum("eq...,eq->e...", q, w) / w.sum(axis=1).reshape(
        (-1,) + (1,) * (q.ndim - 2))


def von_mises(sigma: np.ndarray) -> np.ndarray:
    """√(3/2 s:s), s the deviator of σ (…, 3, 3)."""
    s = sigma - np.trace(sigma, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) / 3.0
    return np.sqrt(1.5 * np.einsum("...ij,...ij->...", s, s))


def contact_gaps(model, U: np.ndarray, t: float) -> dict[str, np.ndarray]:
    """``gap_<term>`` per contact term (:meth:`fourdp.fe.terms.Term.node_gaps`): the signed
    gap (mm, < 0 in contact) at the nodes it watches, NaN elsewhere."""
    out = {}
    for k, term in enumerate(model.terms):
        found = term.node_gaps(U.ravel(), t)
        if found is None:
            continue
        nodes, gaps = found
        values = np.full(U.shape[0], np.nan)
        values[np.asarray(nodes, int)] = gaps
        name = f"gap_{term.kind or type(term).__name__}"
        out[name if name not in out else f"{name}_{k}"] = values
    return out


def frame_fields(ds, model) -> list[tuple[float, dict, dict]]:
    """Per output time: (t, point data, cell data) — see the module's list."""
    X = ds["reference_position"].values
    times = ds["time"].values
    w = model.geometry.wdet
    out, E_prev, t_prev = [], None, None
    for k, t in enumerate(times):
        U = ds["position"].values[k] - X
        F, E = model.kinematics(U)
        st = model.material_state(float(t))
        E_dot = np.zeros_like(E) if E_prev is None else (E - E_prev) / (t - t_prev)
        S = model.stress(st, E, E_dot - st.e4_rate[:, None], st.zz_rate)
        J = np.linalg.det(F)
        sigma = np.einsum("eqik,eqkl,eqjl->eqij", F, S, F) / J[..., None, None]
        sigma3 = _pad(_cell_mean(sigma, w))
        point = {"displacement": _xyz(U)} | contact_gaps(model, U, float(t))
        cell = {"material": np.asarray(ds["element_material"].values, np.int64),
                "green_lagrange_strain": _pad(_cell_mean(E, w)),
                "free_strain": _pad(st.e4),
                "pk2_stress": _pad(_cell_mean(S, w)),
                "cauchy_stress": sigma3, "von_mises": von_mises(sigma3)}
        out.append((float(t), point, cell))
        E_prev, t_prev = E, t
    return out


@contextlib.contextmanager
def _working_directory(path: Path):
    old = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


def _xyz(X: np.ndarray) -> np.ndarray:
    """(n, d) → (n, 3), z = 0 in 2D: the points and vectors VTK wants."""
    return np.pad(X, ((0, 0), (0, 3 - X.shape[1])))


#: an element family from (dimension, nodes per element): records keep the connectivity
_FAMILY = {(2, 3): "tri3", (2, 4): "quad4", (2, 9): "quad9", (3, 8): "hex8", (3, 27): "hex27"}


def _cells(conn: np.ndarray, dim: int) -> list:
    """The elements as one meshio block of their VTK cell type, nodes in VTK's order."""
    import meshio
    family = _FAMILY.get((dim, conn.shape[1]))
    if family is None:
        raise UserError(f"cannot export {conn.shape[1]}-node elements in {dim}D; allowed: "
                        + ", ".join(VTK_ORDER))
    kind, order = VTK_ORDER[family]
    return [meshio.CellBlock(kind, np.asarray(conn, np.int64)[:, order])]


def _pvd(path: Path, rows: list[tuple[float, str]]) -> Path:
    """A ParaView collection: one dataset per (time, file)."""
    lines = [f'    <DataSet timestep="{t:.17g}" part="0" file="{name}"/>' for t, name in rows]
    path.write_text('<?xml version="1.0"?>\n<!-- fourdp: mm, s, MPa -->\n'
                    '<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
                    + "\n".join(lines) + "\n  </Collection>\n</VTKFile>\n", encoding="utf-8")
    return path


def export_design(ds, out_dir: str | Path, stem: str) -> list[Path]:
    """A design record (``studyctl design``): one ``.vtu`` per evaluation — the as-printed
    part, ``displacement`` to its final shape (ParaView: Warp By Vector), the design values,
    metric and objective as constant cell data (meshio's VTU writer drops field data) — in a
    ``.pvd`` whose time is the iteration."""
    return _evaluations(ds, Path(out_dir), f"{stem}_fields")


def export_study(ds, out_dir: str | Path, stem: str) -> list[Path]:
    """A study record (``studyctl run``): :func:`export_design` for every case that has
    evaluations, ``<stem>_<case>_fields.pvd`` (the case's sweep values as cell data too);
    the files written, the cases' collections first."""
    dims = [d for d in ds["case"].dims]
    pvds, files = [], []
    for index in np.ndindex(*ds["case"].shape):
        case = ds.isel(dict(zip(dims, index)))
        done = ~np.isnan(case["design_value"].values).any(axis=1)
        if not done.any():
            continue                        # failed before its first evaluation
        sweep = {d: float(case[d]) for d in dims}
        out = _evaluations(case.isel(iteration=np.flatnonzero(done)), Path(out_dir),
                           f"{stem}_{case['case'].item()}_fields", sweep)
        pvds.append(out[0])
        files += out[1:]
    if not pvds:
        raise UserError("no case of the study has an evaluation yet")
    return pvds + files


def _evaluations(ds, out_dir: Path, stem: str, constants: dict | None = None) -> list[Path]:
    import meshio
    out_dir.mkdir(parents=True, exist_ok=True)
    conn = ds["connectivity"].values.astype(np.int64)
    conn = conn[(conn >= 0).all(axis=1)]          # a study pads smaller meshes with −1
    used = np.unique(conn)
    cells = _cells(conn, ds["as_printed_position"].shape[-1])
    nodes = used.max() + 1                        # (and its unused, padded nodes)
    names = [str(v) for v in ds["variable"].values]
    rows, files = [], []
    for k, it in enumerate(ds["iteration"].values):
        X0 = ds["as_printed_position"].values[k][:nodes]
        X1 = ds["final_position"].values[k][:nodes]
        values = (constants or {}) | dict(zip(names, ds["design_value"].values[k])) | {
            "metric": float(ds["metric"][k]), "objective": float(ds["objective"][k])}
        vtu = out_dir / f"{stem}_{int(it):04d}.vtu"
        meshio.write(str(vtu), meshio.Mesh(
            _xyz(X0), cells, point_data={"displacement": _xyz(X1 - X0)},
            cell_data={n: [np.full(len(conn), v)] for n, v in values.items()}))
        files.append(vtu)
        rows.append((float(it), vtu.name))
    return [_pvd(out_dir / f"{stem}.pvd", rows)] + files


def _flat(cell: dict) -> dict:
    """Cell data as meshio wants it: one array per block, tensors as 9 components."""
    return {k: [v.reshape(v.shape[0], -1) if v.ndim == 3 else v] for k, v in cell.items()}


def export(ds, model, out_dir: str | Path, stem: str, fmt: str = "xdmf") -> list[Path]:
    """Write the time series of :func:`frame_fields`; the files written (the one to open
    in ParaView first)."""
    import meshio
    if fmt not in FORMATS:
        raise UserError(f"unknown format {fmt!r}; allowed: {', '.join(FORMATS)}",
                        field="--format")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    X = ds["reference_position"].values
    points, cells = _xyz(X), _cells(ds["connectivity"].values, X.shape[1])
    fields = frame_fields(ds, model)
    stem = f"{stem}_fields"          # never the result's own name (a .h5 beside it)
    if fmt == "xdmf":
        path = out_dir / f"{stem}.xdmf"
        # meshio writes the heavy data into the working directory: write from out_dir
        with _working_directory(out_dir), meshio.xdmf.TimeSeriesWriter(path.name) as writer:
            writer.write_points_cells(points, cells)
            for t, point, cell in fields:
                writer.write_data(t, point_data=point, cell_data=_flat(cell))
        return [path, path.with_suffix(".h5")]
    files, rows = [], []
    for k, (t, point, cell) in enumerate(fields):
        vtu = out_dir / f"{stem}_{k:04d}.vtu"
        meshio.write(str(vtu), meshio.Mesh(points, cells, point_data=point,
                                           cell_data=_flat(cell)))
        files.append(vtu)
        rows.append((t, vtu.name))
    return [_pvd(out_dir / f"{stem}.pvd", rows)] + files
