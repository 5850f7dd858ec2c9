"""Synthetic recordings: a model's markers at given frames plus seeded tracking noise.

The proofs of the diagnosis (tests/diagnose), its benchmark (bench/diagnose.py) and the
demo study make recordings from a "true" model that contains an effect the nominal model
lacks, exactly as a tracker would report them: reference coordinates X, tracked positions
x = x_sim + noise. :class:`ConcealedCase` is the one definition of such a case that the
tests and the benchmark share.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..modelfile import build_model
from .candidates import candidate_apply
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


# --- concealed-effect cases: one definition for the tests and the benchmark -------------

@dataclass(frozen=True)
class ConcealedCase:
    """A recording made from the nominal model with effects switched on.

    ``effects`` are (candidate name, true values) applied through the candidate plugins
    themselves, in order; ``nodes`` simulates the "true" sample on another mesh (the
    recording then also carries the nominal mesh's own discretisation error); ``length``
    changes the strip's length; ``frames`` (s), ``markers`` / ``start`` / ``faces``
    place the tracked dots (:func:`strip_markers`)."""

    name: str
    effects: tuple = ()
    nodes: tuple | None = None
    length: float | None = None
    frames: tuple | None = None
    markers: int = 12
    start: float = 0.2
    faces: str = "top,bottom"

    @property
    def truth(self) -> dict[str, float]:
        """The concealed parameters, ``candidate.parameter`` → value."""
        return {f"{c}.{k}": v for c, vals in self.effects for k, v in vals.items()}

    @property
    def label(self) -> str:
        """The true explanation as the diagnosis names it (``none`` for the control)."""
        return " + ".join(c for c, _ in self.effects) or "none"


def concealed_recording(case: ConcealedCase, source: str | Path, plugins, *,
                        noise: float, seed: int, frames=None) -> Recording:
    """The recording of ``case`` made from the nominal model file ``source``."""
    from .candidates import ModelContext
    from .diagnosis import active_materials
    from ..modelfile import read_model_data

    data = read_model_data(source)
    if case.nodes is not None:
        # the effects are built on the true sample's mesh (a clamp's springs shared by
        # its nodes there), so their parameters mean the same physics on every mesh
        data["mesh"]["nodes"] = list(case.nodes)
    spec = build_model(data, Path(source), plugins)
    frames = np.asarray(case.frames if case.frames is not None else frames, float)
    ctx = ModelContext(data, source, spec, plugins, active_materials(spec, frames[-1]),
                       float(frames[0]), float(frames[-1]))
    true = copy.deepcopy(data)
    for cand, values in case.effects:
        true = candidate_apply(plugins.candidates.get(cand)(), true, dict(values), ctx)
    length = data["geometry"]["length"]
    thickness = sum(layer["thickness"] for layer in data["geometry"]["layers"])
    markers = strip_markers(length, thickness, case.markers, start=case.start,
                            faces=case.faces)
    effect_text = " + ".join(f"{c} {dict(v)}" for c, v in case.effects) or "none"
    return synthesize(true, source, plugins, markers, frames, noise=noise, seed=seed,
                      metadata={"concealed": effect_text})
