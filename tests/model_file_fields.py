"""Which fields the model-file checker accepts, found by watching it read (issue 17 item 8).

:func:`accepted` builds a corpus of model files — every shipped one in ``studies/`` and
variants of them that take each branch of the checker (every constraint, load, term and
material kind, the optional tables, both ways of giving times, node selections by name,
box and fraction, included files and top-level plugins) — with :class:`fourdp.config.Table`
recording every field it is asked for. Every ``raw`` read (all typed reads go through it)
ticks a field off for :meth:`Table.finish`, so the recorded fields are exactly the ones a
model file may hold: anything else is refused as "unknown field". They are grouped by
section, as ``docs/model-file.md`` documents them: ``[materials.NAME] model = "hydrogel"``,
``[[constraints]] kind = "fix"``, ``{ node selection }``, ``top level`` …

Used by ``tests/test_model_file_doc.py``; ``python tests/model_file_fields.py`` prints
the sections and fields.
"""

from __future__ import annotations

import copy
import re
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path

from fourdp.config import Table
from fourdp.modelfile import build_model, read_model_data

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"

#: sections whose tables are chosen by a field (``kind`` or, for materials, ``model``)
BY_FIELD = {"constraints": "kind", "loads": "kind", "terms": "kind"}
SELECTIONS = ("nodes", "with", "elements")


def section_of(prefix: str, data: dict) -> str | None:
    """The documentation section of a table read with ``prefix`` (None: not a section
    of its own, e.g. ``[materials]`` whose keys are material names)."""
    parts = [re.sub(r"\[\d+\]$", "", p) for p in prefix.split(".")] if prefix else []
    if not parts:
        return "top level"
    if parts[-1] in SELECTIONS and len(parts) == 2 and isinstance(data, dict) and (
            "box" in data or "fraction" in data):
        return "{ node selection }"
    if parts == ["materials"]:
        return None
    if parts[0] == "materials" and len(parts) == 2:
        return f'[materials.NAME] model = "{data.get("model")}"'
    if parts[0] in BY_FIELD and len(parts) == 1:
        return f'[[{parts[0]}]] {BY_FIELD[parts[0]]} = "{data.get(BY_FIELD[parts[0]])}"'
    if parts[0] in ("subregions",) and len(parts) == 1:
        return "[[subregions]]"
    if parts == ["geometry", "layers"]:
        return "[[geometry.layers]]"
    return f"[{'.'.join(parts)}]"


@contextmanager
def recording():
    """Record (section, field) for every field the checker reads or allows."""
    seen: dict[str, set[str]] = defaultdict(set)
    raw, finish = Table.raw, Table.finish

    def raw_(self, key, *default):
        section = section_of(self.prefix, self.data)
        if section is not None:
            seen[section].add(key)
        return raw(self, key, *default)

    def finish_(self, allowed_extra=()):
        section = section_of(self.prefix, self.data)
        if section is not None:
            seen[section].update(allowed_extra)
        return finish(self, allowed_extra)

    Table.raw, Table.finish = raw_, finish_
    try:
        yield seen
    finally:
        Table.raw, Table.finish = raw, finish


# -- the corpus --------------------------------------------------------------------------

def shipped_models() -> list[Path]:
    """Every model file in studies/ (a file with a [geometry] table)."""
    return sorted(p for p in STUDIES.rglob("*.toml")
                  if re.search(r"^\[geometry\]", p.read_text(encoding="utf-8"), re.M))


PLUGIN = '''
import fourdp

class Cork(fourdp.Material):
    kind = "cork"

@fourdp.hookimpl
def fourdp_register_materials():
    return [Cork]
'''

GEL = {"model": "hydrogel", "E": 0.3, "nu": 0.45, "viscosity": 0.03, "density": 1.1e-9}
THERMO = {"model": "thermo_hydrogel", "E": 0.1, "nu": 0.45}


def _variants(tmp: Path) -> list[tuple[str, callable]]:
    """(name, change) pairs: each changes a copy of fig2c_forward's merged tables."""
    csv = tmp / "strain.csv"
    csv.write_text("time,u_x,u_y,u_z\n0,0,0,0\n10,0.1,0.05,0.05\n", encoding="utf-8")
    (tmp / "cork.py").write_text(PLUGIN, encoding="utf-8")

    def material(table):
        def change(d):
            d["materials"]["gel"] = dict(table)
        return change

    def add(key, table):
        def change(d):
            d.setdefault(key, []).append(table)
        return change

    def term(table):
        return add("terms", table)

    return [
        ("model head", lambda d: d["model"].update(width=2.0, stimulus_zz=True)),
        ("plugins", lambda d: d.update(plugins=["cork.py"])),
        ("times", lambda d: d.update(time={"times": [0.0, 1.0, 2.0]})),
        ("start/end/frames", lambda d: d.update(time={"start": 0.0, "end": 2.0, "frames": 3})),
        ("solver", lambda d: d.update(solver={
            "integrator": "paper", "inertia": False, "rtol": 1e-3, "atol": 1e-6,
            "dt_initial": 0.01, "dt_max": 1.0, "max_newton": 20, "baumgarte_alpha": 2000.0,
            "max_steps": 1000, "linear_solver": "auto"})),
        ("base", lambda d: d["geometry"].update(base={
            "name": "block", "length": 5.0, "thickness": 2.0, "material": "tpu",
            "intervals": 2, "intervals_x": 4})),
        ("mirror", lambda d: d["geometry"].update(mirror_y=-2.0)),
        ("subregion by box", add("subregions", {"material": "tpu", "elements": {
            "box": [[0.0, 0.0], [5.0, 4.0]]}})),
        ("subregion by name", add("subregions", {"material": "tpu", "elements": "gel"})),
        ("prescribe value", add("constraints", {"kind": "prescribe", "nodes": "right",
                                                "axis": "x", "value": 0.1, "ramp": 1.0})),
        ("prescribe table", add("constraints", {"kind": "prescribe", "nodes": "right_top",
                                                "axis": "y", "table": [[0, 0], [1, 0.1]]})),
        ("tie", add("constraints", {"kind": "tie", "nodes": "right_bottom",
                                    "with": {"box": [[0.0, 4.0], [0.0, 4.0]]},
                                    "axes": ["y"]})),
        ("gravity", add("loads", {"kind": "gravity", "g": [0.0, -9810.0]})),
        ("force", add("loads", {"kind": "force", "nodes": "right_top", "force": [0.0, 0.01]})),
        ("springs", term({"kind": "springs", "nodes": "right", "stiffness": [1.0, 1.0]})),
        ("rigid_jaw penalty", term({"kind": "rigid_jaw", "nodes": "left", "stiffness": 1.0,
                                    "rotational": 1.0, "penalty": 10.0, "weights": "equal"})),
        ("rigid_jaw grip", term({"kind": "rigid_jaw", "nodes": "left", "stiffness": 1.0,
                                 "rotational": 1.0, "grip": 10.0, "weights": "tributary"})),
        ("buoyancy", term({"kind": "buoyancy", "fluid_density": 1e-9, "g": [0.0, -9810.0]})),
        ("rigid_plane", term({"kind": "rigid_plane", "point": [0.0, -1.0],
                              "normal": [0.0, 1.0], "stiffness": 1.0, "nodes": "bottom"})),
        ("rigid_plane friction", term({"kind": "rigid_plane", "point": [0.0, -1.0],
                                       "normal": [0.0, 1.0], "stiffness": 1.0,
                                       "friction": 0.3, "tangential_stiffness": 1.0,
                                       "motion": [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]]})),
        ("rigid_plane free", term({"kind": "rigid_plane", "point": [0.0, -1.0],
                                   "normal": [0.0, 1.0], "stiffness": 1.0,
                                   "load": [[0.5, 0.0, 0.0], [1.0, 0.0, -1.0]]})),
        ("rigid_plane foundation", term({"kind": "rigid_plane", "point": [0.0, -1.0],
                                         "normal": [0.0, 1.0], "foundation": 1.0})),
        ("rigid_circle", term({"kind": "rigid_circle", "center": [10.0, -8.0],
                               "radius": 2.0, "stiffness": 1.0, "nodes": "bottom"})),
        ("rigid_circle moving", term({"kind": "rigid_circle", "center": [10.0, -8.0],
                                      "radius": 2.0, "stiffness": 1.0, "friction": 0.5,
                                      "motion": [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]]})),
        ("rigid_circle free", term({"kind": "rigid_circle", "center": [10.0, -8.0],
                                    "radius": 2.0, "stiffness": 1.0,
                                    "load": [[0.5, 0.0, 0.0], [1.0, 0.0, -1.0]]})),
        ("self_contact", term({"kind": "self_contact", "stiffness": 1.0, "exclude": 2.0,
                               "depth": 1.0, "nodes": "all"})),
        ("self_contact friction", term({"kind": "self_contact", "stiffness": 1.0,
                                        "friction": 0.3, "tangential_stiffness": 2.0})),
        ("hydrogel two modes", material(GEL | {"swelling": "exponential", "u_inf": [0.1],
                                               "tau": 2.0, "tau2": 10.0, "weight2": 0.3,
                                               "orientation_deg": 10.0, "delay": 1.0})),
        ("hydrogel csv", material(GEL | {"swelling": "table", "file": str(csv)})),
        ("hydrogel inline", material(GEL | {"swelling": "table",
                                            "table": [[0.0, 0.0], [1.0, 0.1]]})),
        ("elastomer", material({"model": "elastomer", "E": 1.0, "nu": 0.3, "viscosity": 0.0,
                                "density": 1e-9, "orientation_deg": 0.0, "delay": 0.0})),
        ("eap", material({"model": "eap_hydrogel", "E": 0.07, "nu": 0.45, "c_g": 0.07,
                          "layer": 2, "layers": 5, "duration": 90.0, "voltage": 20.0,
                          "temperature": 298.0})),
        ("thermo logistic ramp", material(THERMO | {
            "law": "logistic", "T_c": 305.0, "width": 2.0, "E_high": 0.3, "u_low": 0.0,
            "u_high": -0.3, "T_start": 293.0, "T_end": 313.0, "ramp": 10.0})),
        ("thermo table programme", material(THERMO | {
            "law": "table", "table": [[293.0, 0.0], [313.0, -0.3]],
            "programme": [[0.0, 293.0], [10.0, 313.0]]})),
        ("smp ramps", material({"model": "smp", "E_glassy": 1000.0, "E_rubbery": 5.0,
                                "nu": 0.4, "viscosity": 0.5, "density": 1.15e-9,
                                "orientation_deg": 0.0, "T_g": 333.0,
                                "transition_width": 6.0, "alpha_glassy": 1e-4,
                                "alpha_rubbery": 2e-4, "pre_strain": [0.2],
                                "T_start": 298.0, "ramps": [{"to": 358.0, "rate": 1.0}]})),
        ("smp programme", material({"model": "smp", "E_glassy": 1000.0, "E_rubbery": 5.0,
                                    "nu": 0.4, "T_g": 333.0, "transition_width": 6.0,
                                    "programme": [[0.0, 298.0], [60.0, 358.0]]})),
    ]


def _3d_variants() -> list[tuple[str, callable]]:
    """Fields only a 3D model reads (a cylinder's axis)."""
    def change(d):
        d["mesh"]["nodes"] = [5, 11, 3]
        d["terms"] = [{"kind": "rigid_circle", "center": [10.0, -8.0, 0.5], "radius": 2.0,
                       "axis": [0.0, 0.0, 1.0], "stiffness": 1.0}]
    return [("rigid_circle 3D", change)]


def accepted(tmp: Path) -> dict[str, set[str]]:
    """Section → fields the checker read or allowed over the whole corpus (``tmp``: a
    directory for the corpus's own files)."""
    base_file = tmp / "fig2c_forward.toml"
    for name in ("fig2c_forward.toml", "materials.toml", "calibrated.toml",
                 "gripper3d_model.toml", "gripper3d_materials.toml"):
        base_file.parent.joinpath(name).write_bytes((STUDIES / name).read_bytes())
    for k in range(5):
        (tmp / f"gripper3d_strain_{k}.csv").write_bytes(
            (STUDIES / f"gripper3d_strain_{k}.csv").read_bytes())
    with recording() as seen:
        for path in shipped_models():
            data = read_model_data(path)
            if len(data["mesh"]["nodes"]) == 3:      # keep the corpus quick: a small mesh
                data["mesh"]["nodes"] = [5, 11, 3]
            build_model(data, path)
        base = read_model_data(base_file)
        for name, change in _variants(tmp):
            data = copy.deepcopy(base)
            data["mesh"]["nodes"] = [11, 5]
            change(data)
            data.origins = base.origins
            build_model(data, base_file)
        base3 = read_model_data(tmp / "gripper3d_model.toml")
        for name, change in _3d_variants():
            data = copy.deepcopy(base3)
            change(data)
            data.origins = base3.origins
            build_model(data, tmp / "gripper3d_model.toml")
    return dict(seen)


if __name__ == "__main__":
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        for section, fields in sorted(accepted(Path(d)).items()):
            print(f"{section}: {', '.join(sorted(fields))}")
