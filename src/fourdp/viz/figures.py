"""Off-screen matplotlib for every PNG the tool writes: one backend choice, one save.

pyplot is imported on first use, so commands that draw nothing never pay for it.
"""

from __future__ import annotations

from pathlib import Path


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed: CI, clusters, ssh)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save_figure(fig, path: Path, dpi: int = 120) -> Path:
    """Lay out, write and close ``fig`` (closing frees it: studies draw hundreds)."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path
