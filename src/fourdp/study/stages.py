"""Chained studies: stages run in order, each stage's optimum feeding the next's model.

A calibration followed by a design (the paper's gripper, Steps 2 and 3) is one study:
the calibration's result is a model field of the design, so it cannot be a sweep. In a
study file, ``[[stages]]`` replaces ``[[sweep.axes]]``::

    [[stages]]
    name = "calibrate"                          # the coordinate value (dim "stage")
    design = "gripper_calibrate.toml"           # a design file, relative to this one
    outputs = { c_g = "materials.eap_1.c_g" }   # a named result: this design's variable
                                                # (by its path or short name)
    [[stages]]
    name = "design"
    design = "gripper_design.toml"
    inputs = { c_g = ["materials.eap_1.c_g", "materials.eap_2.c_g"] }
                                                # an earlier stage's result, written into
                                                # these model paths of this stage
    outputs = { l_star = "geometry.length" }

    [results.c_g]                               # optional: how the result is reported
    symbol = "c_g"
    paper = 0.0484                              # the published value beside ours
    note = "u_k = (k - 1) c_g t/T"              # e.g. the definition that gives it

Each stage is one case of the record (``cases/0000``, … in stage order, coordinate
``stage``), run only when every earlier stage is done; the values it was given are
journaled first (a ``{"t": "inputs"}`` frame) and stored as the case's ``inputs``
attribute. Resuming skips finished stages and replays the unfinished one, so a stage is
never recomputed and the chain's values are bit-identical to an uninterrupted run's. A
stage that fails ends the chain: the later stages are recorded as failed with failure
``"upstream"``, naming the stage that stopped them.
"""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..config import Table, load_toml
from ..design import paths
from ..design.designfile import design_from_table, field_unit
from ..errors import UserError
from ..modelfile import ModelData

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: keys of the ``studyctl run --json`` summary a result name must not shadow
SUMMARY_KEYS = frozenset({"study", "study_file", "record_file", "executor", "nothing_to_do",
                          "interrupted", "worker_lost", "simulations_run", "cases_resumed",
                          "wall_time_s", "counts", "failures", "exit_code", "cases",
                          "results", "stage"})


@dataclass
class Stage:
    """One stage of a chained study: a design, what it takes and what it gives."""

    name: str
    design: dict                      # its [design] table without [design.set]
    design_source: Path
    design_text: str
    model_data: ModelData             # its model with its [design.set] applied
    inputs: dict[str, tuple[str, ...]] = field(default_factory=dict)   # result → paths
    outputs: dict[str, int] = field(default_factory=dict)   # result → variable index

    def to_json(self, study_dir: Path) -> dict:
        return {"name": self.name, "design_file": _rel(self.design_source, study_dir),
                "inputs": {k: list(v) for k, v in self.inputs.items()},
                "outputs": self.outputs}


def _rel(path: Path, base: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(base.resolve()))
    except ValueError:
        return str(path)


def parse_stages(top: Table, study_path: Path, plugins) -> tuple[list[Stage], dict]:
    """The ``[[stages]]`` and ``[results]`` of a study file, checked."""
    stages: list[Stage] = []
    produced: dict[str, tuple[str, str]] = {}        # result → (stage, variable path)
    for stt in top.tables("stages"):
        name = stt.string("name")
        if not _NAME.match(name):
            raise stt.error("name", f"must be an identifier (letters, digits, _), got {name!r}")
        if name in [s.name for s in stages]:
            raise stt.error("name", f"stage {name!r} is named twice")
        source = study_path.parent / stt.string("design")
        if not source.is_file():
            raise stt.error("design", f"design file {source} not found")
        dtop = load_toml(source)
        dt = dtop.table("design")
        base = design_from_table(dt, source, plugins, dtop)
        design = {k: v for k, v in dt.data.items() if k != "set"}
        inputs = {}
        it = stt.table("inputs", {})
        for result in list(it.keys()):
            targets = it.raw(result)
            targets = [targets] if isinstance(targets, str) else targets
            if result not in produced:
                raise it.error(result, "is not a result of an earlier stage; results so far: "
                               + (", ".join(produced) or "none"))
            if not (isinstance(targets, list) and targets
                    and all(isinstance(p, str) for p in targets)):
                raise it.error(result, f"must be a model path or a list of them, got "
                               f"{targets!r}")
            for p in targets:
                try:
                    paths.get_number(base.model_data, p)
                except UserError as exc:
                    raise it.error(result, exc.message) from None
            inputs[result] = tuple(targets)
        it.finish()
        outputs = {}
        ot = stt.table("outputs", {})
        for result in list(ot.keys()):
            if not _NAME.match(result) or result in SUMMARY_KEYS:
                raise ot.error(result, "a result name must be an identifier and not one of "
                               + ", ".join(sorted(SUMMARY_KEYS)))
            if result in produced:
                raise ot.error(result, f"result {result!r} is already given by stage "
                               f"{produced[result][0]!r}")
            ref = ot.string(result)
            index = next((i for i, v in enumerate(base.variables)
                          if ref in (v.path, v.name) or ref in v.paths), None)
            if index is None:
                raise ot.error(result, f"{ref!r} is not a variable of {source.name}; its "
                               "variables: " + ", ".join(v.path for v in base.variables))
            outputs[result] = index
            produced[result] = (name, base.variables[index].path)
        ot.finish()
        stt.finish()
        stages.append(Stage(name, design, source, dt.text or "", base.model_data, inputs,
                            outputs))
    if not stages:
        raise top.error("stages", "needs at least one [[stages]] table")
    results = {}
    rt = top.table("results", {})
    for result in list(rt.keys()):
        if result not in produced:
            raise rt.error(result, "is not an output of any stage; outputs: "
                           + ", ".join(produced))
    for result, (stage, var_path) in produced.items():
        entry = rt.table(result, {})
        results[result] = {
            "stage": stage, "variable": var_path,
            "symbol": entry.string("symbol", result),
            "units": entry.string("units", field_unit(var_path)),
            "paper": entry.number("paper", None),
            "note": entry.string("note", ""),
        }
        entry.finish()
    rt.finish()
    return stages, results


# -- running them in order ---------------------------------------------------------------

def inputs_for(manifest: dict, record, index: int) -> dict[str, float]:
    """The values stage ``index`` takes from the optima of earlier, finished stages."""
    stage = manifest["stages"][index]
    values = {}
    for result, targets in stage["inputs"].items():
        value = result_value(manifest, record, result)
        for p in targets:
            values[p] = value
    return values


def result_value(manifest: dict, record, result: str) -> float:
    """A named result: the optimum of its stage's variable (NaN until that stage is done)."""
    names = [s["name"] for s in manifest["stages"]]
    k = names.index(manifest["results"][result]["stage"])
    case = record.cases[k]
    outcome = (case.final or {}).get("outcome") if case.status == "done" else None
    if not outcome:
        return math.nan
    return float(json.loads(outcome["optimum"])[manifest["stages"][k]["outputs"][result]])


def run_stages(spec, record, execute, handle, plugin_dirs: tuple = ()) -> None:
    """Run the unfinished stages in order through ``execute([task], handle)``."""
    manifest = record.manifest
    for k, case in enumerate(record.cases):
        if case.status == "done":
            continue
        if case.status == "failed":
            _stop_after(record, k, handle)
            return
        values = inputs_for(manifest, record, k)
        if values != case.inputs:
            handle({"t": "inputs", "case": case.key, "values": values, "time": time.time()})
        fed = {f"model.{p}": v for p, v in values.items()}
        execute([spec.task(spec.cases[k], replay=case.rows, plugin_dirs=plugin_dirs,
                           extra=fed)], handle)
        if case.status != "done":
            _stop_after(record, k, handle)
            return


def _stop_after(record, k: int, handle) -> None:
    """Stage ``k`` did not finish: the later stages cannot run."""
    stopped = record.cases[k]
    if stopped.status != "failed":
        return                          # interrupted, not failed: resumable as it is
    why = stopped.final.get("reason", "") if stopped.final else ""
    for case in record.cases[k + 1:]:
        if case.status == "pending":
            handle({"t": "failed", "case": case.key, "failure": "upstream",
                    "reason": f"not run: stage {stopped.info['coords']['stage']!r} failed "
                              f"({why})", "time": time.time()})


# -- reporting -----------------------------------------------------------------------------

def chain_results(record) -> dict:
    """``{name: {value, symbol, units, paper, difference, relative_difference, note,
    stage}}`` of a chained study's record; ``{}`` for a sweep."""
    manifest = record.manifest
    out = {}
    for name, r in manifest.get("results", {}).items():
        value = result_value(manifest, record, name)
        paper = r.get("paper")
        diff = None if paper is None or math.isnan(value) else value - paper
        out[name] = {"value": None if math.isnan(value) else value, "symbol": r["symbol"],
                     "units": r["units"], "paper": paper, "difference": diff,
                     "relative_difference": None if diff is None or paper == 0 else
                     diff / paper, "note": r["note"], "stage": r["stage"],
                     "variable": r["variable"]}
    return out


def results_table(record):
    """The results beside the paper's values, as a :class:`~.tables.CaseTable`."""
    from .tables import CaseTable
    results = chain_results(record)
    table = CaseTable(f"{record.manifest['name']}: results beside the paper",
                      ["quantity", "stage", "fourdp", "paper", "difference"],
                      ["quantity", "stage", "value", "paper", "difference"])
    for name, r in results.items():
        u = f" {r['units']}" if r["units"] else ""
        value = "—" if r["value"] is None else f"{r['value']:.5g}{u}"
        paper = "—" if r["paper"] is None else f"{r['paper']:.5g}{u}"
        diff = "—" if r["difference"] is None else (
            f"{r['difference']:+.4g}{u} ({r['relative_difference']:+.1%})"
            if r["relative_difference"] is not None else f"{r['difference']:+.4g}{u}")
        table.rows.append([r["symbol"], r["stage"], r["value"], r["paper"], r["difference"]])
        table.cells.append([r["symbol"], r["stage"], value, paper, diff])
        table.status.append("done" if r["value"] is not None else "pending")
        table.notes.append(r["note"])
        table.measured_spread.append((math.nan, 0))
    return table
