"""Pictures of a forward run (a result file of ``studyctl simulate``): the deformed part at
chosen frames coloured by a field, the trajectories of its named tips, and an animation of
the part moving. A 3D result is drawn as its nodes seen along z.

Fields are per element (what a researcher compares between layers): ``displacement``, the
element's mean nodal |u| (mm), and ``material``, its material's index in the model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.collections import PolyCollection

from ..errors import UserError
from .design_plots import _polys
from .figures import pyplot, save_figure

plt = pyplot()

FIELDS = {"displacement": "mean |u| of the element (mm)", "material": "material index"}


def frames_at(ds, times: list[float] | None, count: int = 4) -> list[int]:
    """The output frames nearest to ``times`` (s); by default ``count`` frames evenly spread
    from the first output time to the last."""
    t = np.asarray(ds["time"].values, float)
    if not times:
        return sorted(set(np.linspace(0, t.size - 1, min(count, t.size)).round().astype(int)))
    out = []
    for s in times:
        if not t[0] - 1e-9 <= s <= t[-1] + 1e-9:
            raise UserError(f"{s:g} s is outside the result's times {t[0]:g}–{t[-1]:g} s",
                            field="--times")
        out.append(int(np.argmin(np.abs(t - s))))
    return out


def element_field(ds, field: str, frame: int) -> np.ndarray:
    """Per-element values of ``field`` at ``frame`` (see :data:`FIELDS`)."""
    if field == "material":
        return np.asarray(ds["element_material"].values, float)
    if field == "displacement":
        u = np.linalg.norm(ds["displacement"].values[frame], axis=-1)
        return u[ds["connectivity"].values.astype(int)].mean(axis=1)
    raise UserError(f"unknown field {field!r}; allowed: {', '.join(FIELDS)}", field="--field")


def tip_names(ds) -> list[str]:
    """The node sets of a single node (the named tips and corners of a strip)."""
    sets = ds["node_sets"].values
    return [str(n) for n, row in zip(ds["node_set"].values, sets) if row.sum() == 1]


def _draw(ax, ds, frame: int, values: np.ndarray, norm, cmap: str = "viridis"):
    X = ds["position"].values[frame]
    conn = ds["connectivity"].values.astype(int)
    if X.shape[1] == 2:
        art = PolyCollection(_polys(X, conn), array=values, cmap=cmap, norm=norm,
                             edgecolor="0.3", linewidth=0.3)
        ax.add_collection(art)
    else:                                   # 3D: the nodes seen along z
        per_node = np.zeros(X.shape[0])
        count = np.zeros(X.shape[0])
        np.add.at(per_node, conn, values[:, None])
        np.add.at(count, conn, 1.0)
        art = ax.scatter(X[:, 0], X[:, 1], c=per_node / np.maximum(count, 1), s=2,
                         cmap=cmap, norm=norm)
    return art


def _limits(ds, frames) -> tuple[tuple[float, float], tuple[float, float]]:
    P = ds["position"].values[list(frames)][..., :2].reshape(-1, 2)
    pad = 0.03 * float(np.ptp(P, axis=0).max())
    return ((P[:, 0].min() - pad, P[:, 0].max() + pad),
            (P[:, 1].min() - pad, P[:, 1].max() + pad))


def _norm(ds, field: str, frames):
    from matplotlib.colors import Normalize
    v = np.concatenate([element_field(ds, field, k) for k in frames])
    return Normalize(float(v.min()), float(v.max()) if v.max() > v.min() else float(v.min()) + 1)


def plot_frames(ds, path: Path, frames: list[int], field: str = "displacement") -> Path:
    """The deformed part at each of ``frames``, one panel each, one colour scale."""
    norm = _norm(ds, field, frames)
    fig, axes = plt.subplots(1, len(frames), figsize=(3.2 * len(frames) + 1.0, 3.4),
                             squeeze=False)
    xlim, ylim = _limits(ds, frames)
    t = ds["time"].values
    for ax, k in zip(axes[0], frames):
        art = _draw(ax, ds, k, element_field(ds, field, k), norm)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal")
        ax.set_title(f"t = {t[k]:g} s")
        ax.set_xlabel("x (mm)")
    axes[0][0].set_ylabel("y (mm)")
    fig.colorbar(art, ax=axes[0].tolist(), label=FIELDS[field], shrink=0.8)
    fig.suptitle(f"{ds.attrs.get('model', '')}: deformed shape")
    fig.set_layout_engine("constrained")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_trajectories(ds, path: Path) -> Path:
    """The named tips' paths in the plane, over the as-printed and final outlines."""
    names = tip_names(ds)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    X0, X1 = ds["reference_position"].values, ds["position"].values[-1]
    if X0.shape[1] == 2:
        conn = ds["connectivity"].values.astype(int)
        ax.add_collection(PolyCollection(_polys(X0, conn), facecolor="none", edgecolor="0.75",
                                         linewidth=0.4))
        ax.add_collection(PolyCollection(_polys(X1, conn), facecolor="C0", alpha=0.2,
                                         edgecolor="C0", linewidth=0.3))
    sets = {str(n): row for n, row in zip(ds["node_set"].values, ds["node_sets"].values)}
    for k, name in enumerate(names):
        node = int(np.flatnonzero(sets[name])[0])
        P = ds["position"].values[:, node, :2]
        ax.plot(P[:, 0], P[:, 1], ".-", color=f"C{k + 1}", ms=3, label=name)
    ax.set_aspect("equal")
    ax.autoscale()
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(f"{ds.attrs.get('model', '')}: tip trajectories, "
                 f"{ds['time'].values[0]:g}–{ds['time'].values[-1]:g} s")
    if names:
        ax.legend(loc="best", fontsize=8)
    return save_figure(fig, path)


def animate(ds, path: Path, field: str = "displacement", fps: int = 8) -> tuple[Path, int]:
    """Every output frame of the part moving, as a GIF (Pillow) or MP4 (ffmpeg); the path
    and the number of frames written."""
    from matplotlib import animation
    path = Path(path)
    if path.suffix.lower() == ".gif":
        writer = animation.PillowWriter(fps=fps)
    elif path.suffix.lower() == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise UserError("an .mp4 needs ffmpeg on the PATH; write a .gif instead",
                            field="--animate")
        writer = animation.FFMpegWriter(fps=fps)
    else:
        raise UserError(f"must end in .gif or .mp4, got {path.name!r}", field="--animate")
    frames = list(range(ds["time"].size))
    norm = _norm(ds, field, frames)
    xlim, ylim = _limits(ds, frames)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap="viridis"), ax=ax, label=FIELDS[field])
    t = ds["time"].values
    path.parent.mkdir(parents=True, exist_ok=True)
    with writer.saving(fig, str(path), dpi=90):
        for k in frames:
            ax.clear()
            _draw(ax, ds, k, element_field(ds, field, k), norm)
            ax.set_xlim(*xlim)
            ax.set_ylim(*ylim)
            ax.set_aspect("equal")
            ax.set_xlabel("x (mm)")
            ax.set_ylabel("y (mm)")
            ax.set_title(f"{ds.attrs.get('model', '')}: t = {t[k]:g} s")
            writer.grab_frame()
    plt.close(fig)
    return path, len(frames)
