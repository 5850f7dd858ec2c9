"""The paper's Fig. 2 panels for any design record: convergence (d, e) and shapes (f–i)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.collections import PolyCollection

from .figures import pyplot, save_figure

plt = pyplot()

# corner nodes of each family's element, in drawing order (tensor-product node numbering)
_OUTLINE = {4: [0, 1, 3, 2], 9: [0, 1, 2, 5, 8, 7, 6, 3], 3: [0, 1, 2]}


def plot_convergence(ds, path: Path) -> Path:
    """Design variable(s) and J against iteration (Fig. 2 d, e)."""
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    units = json.loads(ds["variable"].attrs.get("units", "[]"))
    for k, name in enumerate(ds["variable"].values):
        unit = units[k] if k < len(units) else ""
        ax1.plot(ds["iteration"], ds["design_value"][:, k], "o-", label=f"{name} ({unit})")
    ax1.set_ylabel("design variable")
    ax1.legend()
    J = np.asarray(ds["objective"])
    ax2.semilogy(ds["iteration"], np.maximum(J, 1e-30), "s-", color="C3")
    unit = ds.attrs.get("metric_unit", "")
    ax2.set_ylabel(f"J = ({ds.attrs.get('metric_name', 'D')} − target)²  [{unit}²]")
    ax2.set_xlabel("iteration (forward simulation)")
    fig.suptitle(f"{ds.attrs.get('name', '')}: target {ds.attrs.get('metric_name', '')} = "
                 f"{ds.attrs.get('target', 0):g} {unit}")
    return save_figure(fig, path)


def _polys(X: np.ndarray, conn: np.ndarray) -> np.ndarray:
    order = _OUTLINE.get(conn.shape[1])
    if order is None:
        raise ValueError(f"cannot draw elements with {conn.shape[1]} nodes")
    return X[conn[:, order], :2]


def plot_shapes(ds, path: Path, iteration: int | None = None) -> Path:
    """As-printed and final shape of one iteration (default: the best), Fig. 2 f–i."""
    it = int(np.argmin(ds["objective"].values)) if iteration is None else iteration
    conn = ds["connectivity"].values.astype(int) if "connectivity" in ds else None
    X0 = ds["as_printed_position"].values[it]
    X1 = ds["final_position"].values[it]
    fig, ax = plt.subplots(figsize=(7, 4))
    if conn is not None:
        ax.add_collection(PolyCollection(_polys(X0, conn), facecolor="none", edgecolor="0.6",
                                         linewidth=0.5, label="as printed"))
        ax.add_collection(PolyCollection(_polys(X1, conn), facecolor="C0", alpha=0.35,
                                         edgecolor="C0", linewidth=0.5, label="final"))
    else:
        ax.plot(X0[:, 0], X0[:, 1], ",", color="0.6", label="as printed")
        ax.plot(X1[:, 0], X1[:, 1], ".", ms=1.5, color="C0", label="final")
    ax.set_aspect("equal")
    ax.autoscale()
    values = ", ".join(f"{n} = {v:.4g}" for n, v in zip(ds["variable"].values,
                                                        ds["design_value"].values[it]))
    ax.set_title(f"iteration {it}: {values}; {ds.attrs.get('metric_name', '')} = "
                 f"{float(ds['metric'][it]):.4g} {ds.attrs.get('metric_unit', '')}")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.legend(loc="best")
    return save_figure(fig, path)
