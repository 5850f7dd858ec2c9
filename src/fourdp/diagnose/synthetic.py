"""Synthetic recordings: a model's markers at given frames plus seeded tracking noise.

The proofs of the diagnosis (tests/diagnose) and the demo study make recordings from a
"true" model that contains an effect the nominal model lacks, exactly as a tracker would
report them: reference coordinates X, tracked positions x = x_sim + noise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..modelfile import build_model
from .markers import map_markers
from .recording import Recording
from .residuals import simulation_times


def synthesize(data: dict, source: str | Path, plugins, markers: np.ndarray,
               times: np.ndarray, *, noise: float = 0.0, seed: int = 0, trials: int = 1,
               names: list[str] | None = None, preroll: float | None = None,
               metadata: dict | None = None) -> Recording:
    """Simulate the model of ``data`` and sample ``markers`` (reference coordinates,
    (nm, dim) mm) at ``times`` (s), adding Gaussian noise of σ = ``noise`` mm per
    coordinate (independent per trial, seeded). The run starts as the diagnosis runs it
    (:func:`fourdp.diagnose.residuals.simulation_times`: dead loads settle before the
    first frame) or ``preroll`` s before the first frame and t = 0."""
    spec = build_model(data, Path(source), plugins)
    model = spec.model
    times = np.asarray(times, float)
    run_times = simulation_times(model, times)
    if preroll is not None:
        run_times[0] = min(float(times[0]), 0.0) - preroll
    result = model.simulate(run_times, spec.options)
    mmap = map_markers(model.mesh, markers)
    clean = mmap.positions(result.positions[1:])
    rng = np.random.default_rng(seed)
    positions = clean[None] + noise * rng.standard_normal((trials,) + clean.shape)
    names = names or [f"m{i + 1}" for i in range(len(markers))]
    meta = {"source": f"synthetic: {spec.name}, noise {noise:g} mm, seed {seed}"}
    meta.update(metadata or {})
    return Recording(times, names, np.asarray(markers, float), positions,
                     [str(i + 1) for i in range(trials)], meta)


def strip_markers(length: float, thickness: float, n: int = 12, start: float = 0.1,
                  faces: str = "top,bottom") -> np.ndarray:
    """``n`` marker places along a strip's faces (alternating top and bottom), from
    ``start``·length to the tip — a typical tracked-dot layout."""
    sides = faces.split(",")
    xs = np.linspace(start * length, length, n)
    ys = [thickness if sides[i % len(sides)] == "top" else 0.0 for i in range(n)]
    return np.column_stack([xs, ys])
