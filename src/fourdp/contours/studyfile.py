"""The calibration study file: which model, which states train and which test, and the
values to calibrate (``[study]`` and its ``[[study.parameters]]``), read and checked.

A parameter is a model path with bounds and a start (optionally on a log scale), or
``@passive_thickness`` — the passive layer's thickness, which the study sets on every
state's model itself (see :mod:`fourdp.contours.simulator`). A study file may ``extends``
another: the base's tables with this file's fields on top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from ..config import Table, load_toml
from ..design import paths
from ..errors import UserError
from ..modelfile import read_model_data
from .simulated import LINES

PASSIVE_THICKNESS = "@passive_thickness"


@dataclass
class Parameter:
    """A calibrated value: a model path (or ``@passive_thickness``), bounds, start."""

    name: str
    path: str
    lower: float
    upper: float
    initial: float
    log: bool = False
    role: str | None = None              # "strain" | "modulus" | "passive_thickness"
    temperature_K: float | None = None   # for a strain: the temperature it belongs to

    def internal(self, value: float) -> float:
        return math.log10(value) if self.log else float(value)

    def external(self, z: float) -> float:
        return 10.0 ** z if self.log else float(z)

    @property
    def bounds(self) -> tuple[float, float]:
        return self.internal(self.lower), self.internal(self.upper)


@dataclass
class StudySpec:
    name: str
    source: Path
    model_source: Path
    model_data: dict
    train: list[Path]
    test: list[Path]
    parameters: list[Parameter]
    scale: float = 1.0
    line: str = "convex"            # the traced line of the strip (sets the length)
    theta_line: str = "mid"         # the line whose turning angle is θ (continuous in T)
    reflection: bool = True
    passive_thickness: float = 0.5
    thickness_mode: str = "same_passive"   # or "same_total"
    passive_path: str = "geometry.layers[0].thickness"
    active_path: str = "geometry.layers[1].thickness"
    length_path: str = "geometry.length"
    temperature_path: str = "materials.pnipam.T_end"
    active_E_path: str = "materials.pnipam.E"
    passive_material: str = "pdms"
    active_material: str = "pnipam"
    nodes: list[int] | None = None
    max_nfev: int = 30
    length_passes: int = 2
    warm_start: bool = True
    reference: dict = field(default_factory=dict)
    output: Path | None = None
    output_json: Path | None = None
    figure: Path | None = None
    notes: list[str] = field(default_factory=list)


def load_study(path: str | Path) -> StudySpec:
    """Read and check a study file (``[study]`` and ``[[study.parameters]]``)."""
    path = Path(path)
    top = load_toml(path)
    base = top.data.get("study", {}).get("extends") if isinstance(top.data.get("study"),
                                                                    dict) else None
    if base is not None:
        # a variant: the base study's tables, this file's fields on top (paths in both
        # are relative to this file; parameters are replaced as a whole if given)
        if not isinstance(base, str):
            raise top.table("study").error("extends", "must be a study file name")
        base_path = path.parent / base
        if not base_path.is_file():
            raise top.table("study").error("extends", f"study file {base_path} not found")
        merged = _merged(load_toml(base_path).data, top.data)
        merged["study"].pop("extends", None)
        top = Table(merged, file=str(path), text=top.text)
    st = top.table("study")
    here = path.parent
    model_file = here / st.string("model")
    if not model_file.is_file():
        raise st.error("model", f"model file {model_file} not found")
    data = read_model_data(model_file)

    def folders(key):
        names = st.raw(key)
        if isinstance(names, str):
            names = [names]
        if not isinstance(names, list) or not names or not all(isinstance(n, str)
                                                               for n in names):
            raise st.error(key, "must be a list of folder names (relative to this file)")
        out = []
        for n in names:
            p = (here / n).resolve()
            if not p.is_dir():
                raise st.error(key, f"folder {p} not found")
            out.append(p)
        return out

    spec = StudySpec(name=st.string("name", path.stem), source=path, model_source=model_file,
                     model_data=data, train=folders("train"), test=folders("test"),
                     parameters=[])
    spec.scale = st.number("scale", 1.0, positive=True)
    for key in ("line", "theta_line"):
        value = st.raw(key, getattr(spec, key))
        if not (value in LINES or (isinstance(value, (int, float)) and
                                   not isinstance(value, bool) and 0 <= value <= 1)):
            raise st.error(key, f"must be one of {', '.join(LINES)} or a fraction of the "
                           f"thickness in [0, 1], got {value!r}")
        setattr(spec, key, value)
    spec.reflection = st.boolean("reflection", True)
    spec.max_nfev = st.integer("max_nfev", 30, minimum=1)
    spec.length_passes = st.integer("length_passes", 2, minimum=1)
    spec.warm_start = st.boolean("warm_start", True)
    nodes = st.raw("nodes", None)
    if nodes is not None:
        if not (isinstance(nodes, list) and len(nodes) == 2 and
                all(isinstance(n, int) and n >= 3 for n in nodes)):
            raise st.error("nodes", f"must be [nx, ny], got {nodes!r}")
        spec.nodes = nodes
    gt = st.table("thickness", {})
    spec.passive_thickness = gt.number("passive", 0.5, positive=True)
    spec.thickness_mode = gt.string("mode", "same_passive",
                                    choices=("same_passive", "same_total"))
    for key, attr in (("passive_path", "passive_path"), ("active_path", "active_path")):
        setattr(spec, attr, gt.string(key, getattr(spec, attr)))
    gt.finish()
    pt = st.table("paths", {})
    for key in ("length_path", "temperature_path", "active_E_path"):
        setattr(spec, key, pt.string(key.replace("_path", ""), getattr(spec, key)))
    spec.passive_material = pt.string("passive_material", spec.passive_material)
    spec.active_material = pt.string("active_material", spec.active_material)
    pt.finish()
    for p in (spec.passive_path, spec.active_path, spec.length_path, spec.temperature_path):
        try:
            paths.get_number(data, p)
        except UserError as exc:
            raise st.error("paths", exc.message) from None
    for vt in st.tables("parameters"):
        spec.parameters.append(_parameter(vt, data))
    if not spec.parameters:
        raise st.error("parameters", "needs at least one [[study.parameters]]")
    names = [p.name for p in spec.parameters]
    if len(set(names)) != len(names):
        raise st.error("parameters", "parameter names must be unique")
    ref = st.table("reference", {})
    spec.reference = {"label": ref.string("label", "data-driven reference"),
                      "theta_mae_deg": ref.number("theta_mae_deg", None),
                      "source": ref.string("source", ""),
                      "reproduce": ref.boolean("reproduce", True)}
    ref.finish()
    for key, attr in (("output", "output"), ("output_json", "output_json"),
                      ("figure", "figure")):
        value = st.string(key, None)
        setattr(spec, attr, (here / value).resolve() if value else None)
    spec.notes = [str(n) for n in st.raw("notes", [])]
    st.finish()
    top.finish()
    return spec


def _merged(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) \
            else v
    return out


def _parameter(vt: Table, data: dict) -> Parameter:
    path = vt.string("path")
    if path != PASSIVE_THICKNESS:
        try:
            paths.get_number(data, path)
        except UserError as exc:
            raise vt.error("path", exc.message) from None
    bounds = vt.vector("bounds", length=2)
    if not bounds[0] < bounds[1]:
        raise vt.error("bounds", f"lower bound must be below the upper one, got {bounds}")
    log = vt.boolean("log", False)
    if log and bounds[0] <= 0:
        raise vt.error("bounds", "a log parameter needs positive bounds")
    initial = vt.number("initial", None)
    if initial is None:
        initial = math.sqrt(bounds[0] * bounds[1]) if log else 0.5 * (bounds[0] + bounds[1])
    if not bounds[0] <= initial <= bounds[1]:
        raise vt.error("initial", f"{initial:g} lies outside the bounds {bounds}")
    role = vt.string("role", None, choices=("strain", "modulus", "passive_thickness"))
    T = vt.number("temperature", None, positive=True)
    if role == "strain" and T is None:
        raise vt.error("temperature", "a strain parameter needs the temperature (K) it "
                       "belongs to")
    if path == PASSIVE_THICKNESS:
        role = "passive_thickness"
    p = Parameter(vt.string("name", path), path, bounds[0], bounds[1], initial, log, role, T)
    vt.finish()
    return p

