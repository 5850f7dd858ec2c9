"""Draw a field of a `studyctl export` file with matplotlib — no ParaView needed.

    studyctl export runs/fig2b_forward.h5                     # → runs/fig2b_forward_fields.xdmf
    python docs/examples/render_export.py runs/fig2b_forward_fields.xdmf von_mises out.png

Reads the XDMF time series with meshio and colours the deformed 2D elements (quad9 or
quad4, in VTK's node order) of the last frame by a cell field.
"""

from __future__ import annotations

import sys

import matplotlib
import meshio
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

#: VTK's quad9 / quad: the outline through corners and mid-edge nodes
OUTLINE = {"quad9": [0, 4, 1, 5, 2, 6, 3, 7], "quad": [0, 1, 2, 3]}


def render(xdmf: str, field: str, png: str, frame: int = -1) -> np.ndarray:
    """Write the PNG; the per-element values drawn."""
    with meshio.xdmf.TimeSeriesReader(xdmf) as reader:
        points, cells = reader.read_points_cells()
        t, point, cell = reader.read_data(range(reader.num_steps)[frame])
    block = cells[0]
    x = points + point["displacement"]
    values = cell[field][0]
    values = values if values.ndim == 1 else values[:, 0]     # a tensor: its xx component
    fig, ax = plt.subplots(figsize=(6, 4.5))
    art = PolyCollection(x[block.data[:, OUTLINE[block.type]], :2], array=values,
                         cmap="magma", edgecolor="0.4", linewidth=0.3)
    ax.add_collection(art)
    ax.set_aspect("equal")
    ax.autoscale()
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(f"{field} at t = {t:g} s (from the XDMF export)")
    fig.colorbar(art, ax=ax, label=f"{field} (MPa)" if "stress" in field or field == "von_mises"
                 else field)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return values


if __name__ == "__main__":
    render(sys.argv[1], sys.argv[2], sys.argv[3])
