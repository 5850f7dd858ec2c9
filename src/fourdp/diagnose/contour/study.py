"""The PNIPAM/PDMS states diagnosed from a ``[diagnose]`` file: a study-like command.

The file names a calibration study and its calibrated values (the model of each state),
the states to diagnose and the assumed tracing accuracy; each state gets its own report
(``studyctl contours diagnose studies/diagnose_pnipam/diagnose.toml``), and a summary
table compares them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ...contours.io import Contour
from ...errors import UserError
from ...plugins import plugin_manager
from .diagnosis import ContourDiagnosis, diagnose_contour
from .report import write_contour_report


@dataclass
class ContourStudy:
    source: Path
    study: object                  # fourdp.contours.studyfile.StudySpec
    values: dict                   # calibrated model path → value
    states: list[str]
    sigma: float                   # image units, assumed
    sigma_fraction: float | None   # or a fraction of each strip's thickness
    candidates: list[str] | None
    exclude: dict[str, str]
    budget: int
    out: Path


def load_contour_study(path: str | Path) -> ContourStudy:
    """Read a ``[diagnose]`` file: the calibration study, its calibrated values, the
    states to diagnose, the assumed tracing accuracy and the candidates."""
    from ...config import load_toml
    from ...contours.studyfile import load_study
    path = Path(path)
    top = load_toml(path)
    t = top.table("diagnose")
    here = path.parent
    study_file = here / t.string("study")
    if not study_file.is_file():
        raise t.error("study", f"study file {study_file} not found")
    cal_file = here / t.string("calibration")
    if not cal_file.is_file():
        raise t.error("calibration", f"calibration file {cal_file} not found (write it with "
                      "--write-calibration from the study's JSON result)")
    values = {str(k): float(v) for k, v in load_toml(cal_file).table("values").data.items()}
    states = t.raw("states")
    if not isinstance(states, list) or not states or not all(isinstance(s, str) for s in states):
        raise t.error("states", "must be a list of state names, e.g. [\"c_20C\", \"e_60C\"]")
    sigma = t.number("trace_sigma", None, positive=True)
    frac = t.number("trace_sigma_fraction", None, positive=True)
    if (sigma is None) == (frac is None):
        raise t.error("trace_sigma", "give exactly one of trace_sigma (image units) and "
                      "trace_sigma_fraction (of the strip's thickness)")
    cands = t.raw("candidates", None)
    exclude = {str(k): str(v) for k, v in t.raw("exclude", {}).items()}
    spec = ContourStudy(path, load_study(study_file), values, states, sigma or 0.0, frac,
                        cands, exclude, t.integer("budget", 16, minimum=4),
                        (here / t.string("out", "../../runs/diagnose_pnipam")).resolve())
    t.finish()
    top.finish()
    return spec


def study_states(cs: ContourStudy):
    """(StateData, model tables) of every named state, from the study's data folders."""
    from ...contours.measured import read_states
    from ...contours.simulator import Simulator
    spec = cs.study
    found = {sd.state.name: sd for sd in read_states(spec.train + spec.test, spec.scale)}
    missing = [n for n in cs.states if n not in found]
    if missing:
        raise UserError(f"no state {', '.join(missing)} in the study's folders; allowed: "
                        + ", ".join(sorted(found)), file=str(cs.source), field="states")
    sim = Simulator(spec, plugin_manager())
    return [(found[n], sim.model_data(found[n], cs.values, found[n].length)) for n in cs.states]


def run_contour_study(cs: ContourStudy, plugins=None, progress=None) -> list[ContourDiagnosis]:
    plugins = plugins or plugin_manager()
    out = []
    for sd, data in study_states(cs):
        if progress:
            progress(f"{sd.key}")
        contour = Contour(sd.points, str(sd.state.path), sd.state.name,
                          meta={"ratio": sd.state.ratio, "temperature_C": sd.state.temperature_C})
        thickness = sum(layer["thickness"] for layer in data["geometry"]["layers"])
        sigma = cs.sigma or cs.sigma_fraction * thickness
        d = diagnose_contour(data, cs.study.model_source, contour, plugins, sigma=sigma,
                             line=cs.study.line, candidates=cs.candidates, exclude=cs.exclude,
                             budget=cs.budget, length_path=cs.study.length_path,
                             name=f"{sd.state.name} (ratio {sd.state.ratio:g}:1, "
                                  f"{sd.state.temperature_C:g} °C)")
        write_contour_report(d, cs.out / sd.state.name)
        out.append(d)
    return out


def summary_markdown(results: list[ContourDiagnosis]) -> str:
    rows = ["| state | RMS distance nominal → best | best explanation | contact left out | "
            "curvature uniform | top signature along the strip |",
            "|---|---|---|---|---|---|"]
    for d in results:
        sg = d.curvature.signatures[0]
        rows.append(f"| {d.name} | {d.rms_before:.3g} → {d.rms_after:.3g} | "
                    f"{d.best.name if d.best else '—'} | "
                    f"{'**yes**' if d.contact.missing else 'no'} | "
                    f"{'yes' if d.curvature.uniform else 'no'} | {sg.name} "
                    f"({100 * sg.explained:.0f}%) |")
    return "\n".join(rows) + "\n"


def write_calibration(json_path: str | Path, toml_path: str | Path) -> Path:
    """Write a calibration study's fitted values (its JSON result) as a ``[values]`` table
    of model paths, the form ``[diagnose] calibration`` reads."""
    d = json.loads(Path(json_path).read_text(encoding="utf-8"))
    lines = [f"# Calibrated values of study {d['study']!r}, written by `studyctl contours "
             f"diagnose --write-calibration` from its JSON result.",
             "# Fitted on the train states only; see studies/pnipam_pdms_results.md.", "",
             "[values]"]
    for name, p in d["parameters"].items():
        lines.append(f'"{p["path"]}" = {p["value"]!r}    # {name}')
    path = Path(toml_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
