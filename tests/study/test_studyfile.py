"""Study files: the format, its sweep, and one-line errors for every mistake.

Each bad file must fail before anything runs, with exit code 2 and one line naming the
file, the line (where the field is on one), the field and what is allowed.
"""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from fourdp.cli import studyctl
from fourdp.study import load_study

from .conftest import SMALL, make_dir

BAD = [
    # (replace this, with this) in the small study → (field, part of the message)
    (('executor = "serial"', 'exector = "serial"'), ("study.exector", "unknown field")),
    (('executor = "serial"', 'executor = "threads"'),
     ("study.executor", "allowed: serial, processes, dask")),
    (('executor = "serial"', 'executor = "serial"\nscheduler = "tcp://127.0.0.1:8786"'),
     ("study.scheduler", 'is for executor = "dask"')),
    (('design = "small_design.toml"', 'design = "nope.toml"'),
     ("study.design", "design file")),
    (("values = [1.0, 3.0]", "values = []"), ("sweep.axes[0].values", "non-empty list")),
    (("values = [1.0, 3.0]", "values = [1.0, 1.0]"), ("sweep.axes[0].values", "distinct")),
    (('path = "model.geometry.layers[1].thickness"', 'path = "geometry.layers[1].thickness"'),
     ("sweep.axes[0].path", "must start with 'model.'")),
    (('path = "model.geometry.layers[1].thickness"', 'path = "design.model"'),
     ("sweep.axes[0].path", "cannot be swept")),
    (('[[20.0, 60.0], [20.0, 70.0]]', '[[20.0, 60.0]]'),
     ("sweep.axes[0].zip.design.variables[0].bounds", "one entry per value of axis 'h' (2)")),
    (('name = "target"', 'name = "h"'), ("sweep.axes", "axis name 'h' is used twice")),
    (('name = "target"', 'name = "metric"'), ("sweep.axes[1].name", "reserved")),
    (('path = "model.geometry.layers[1].thickness"', 'path = "model.geometry.layers[7].thickness"'),
     ("sweep.axes", "case h=1, target=15 is not a valid design")),
    (("values = [1.0, 3.0]", "values = [1.0, -3.0]"),
     ("sweep.axes", "case h=-3, target=15 is not a valid design")),
    (('{ value = "optimum", format = ".3f" }', '{ value = "optimal", format = ".3f" }'),
     ("table.columns[2].value", "unknown column 'optimal'")),
    (('{ value = "optimum", format = ".3f" }', '{ value = "optimum", format = "x" }'),
     ("table.columns[2].format", "not a Python format spec")),
]


@pytest.mark.parametrize("change, expected", BAD, ids=[e[0] for _, e in BAD])
def test_bad_study_files_fail_in_one_line(tmp_path, change, expected):
    old, new = change
    assert old in SMALL
    study = make_dir(tmp_path, SMALL.replace(old, new, 1))
    result = CliRunner().invoke(studyctl, ["run", str(study), "-o", str(tmp_path / "x.h5")])
    assert result.exit_code == 2, result.output
    line = result.output.strip()
    assert "\n" not in line and "Traceback" not in line
    field, message = expected
    assert f"field '{field}'" in line and message in line, line
    assert line.startswith(f"error: {study}")
    assert not (tmp_path / "x.h5").exists()             # nothing ran


def test_errors_carry_the_line_of_the_field(tmp_path):
    study = make_dir(tmp_path, SMALL.replace('executor = "serial"', 'executor = "threads"'))
    line_no = next(i for i, line in enumerate(study.read_text().splitlines(), 1)
                   if line.startswith("executor"))
    result = CliRunner().invoke(studyctl, ["run", str(study)])
    assert result.output.startswith(f"error: {study}:{line_no}: field 'study.executor'")


def test_cases_are_the_product_with_zipped_fields(tmp_path, plugins):
    spec = load_study(make_dir(tmp_path), plugins)
    assert [c.coords for c in spec.cases] == [
        {"h": 1.0, "target": 15.0}, {"h": 1.0, "target": 30.0},
        {"h": 3.0, "target": 15.0}, {"h": 3.0, "target": 30.0}]
    task = spec.task(spec.cases[3])
    assert task.model_data["geometry"]["layers"][1]["thickness"] == 3.0
    assert task.design["variables"][0]["bounds"] == [20.0, 70.0]
    assert task.design["target"] == 30.0
    assert task.model_data["mesh"]["nodes"] == [11, 5]         # the design's [design.set]
    assert spec.task(spec.cases[0]).design["variables"][0]["bounds"] == [20.0, 60.0]
    # the base design is not changed by the cases
    assert spec.design["variables"][0]["bounds"] == [20.0, 70.0]
    assert spec.case_info["0000"]["n_nodes"] > 0


def test_inline_design_and_study_set(tmp_path, plugins):
    inline = SMALL.replace('design = "small_design.toml"\n', "") + """
[study.set]
"model.time.end" = 10.0
model.mesh.nodes = [7, 5]

[design]
model = "table1_model.toml"
metric = "chord_fixed"
target = 15.0
[[design.variables]]
path = "geometry.length"
bounds = [20.0, 70.0]
"""
    spec = load_study(make_dir(tmp_path, inline), plugins)
    task = spec.task(spec.cases[0])
    assert task.model_data["time"]["end"] == 10.0 and task.model_data["mesh"]["nodes"] == [7, 5]
    assert task.design_source == str(tmp_path / "small.toml")


def test_hash_ignores_comments_and_how_to_run(tmp_path, plugins):
    study = make_dir(tmp_path)
    a = load_study(study, plugins).hash
    study.write_text("# a comment\n" + study.read_text().replace('"serial"', '"dask"\nworkers = 3'))
    assert load_study(study, plugins).hash == a
    study.write_text(study.read_text().replace("values = [15.0, 30.0]", "values = [15.0, 31.0]"))
    assert load_study(study, plugins).hash != a


def test_the_table1_study_file_is_valid(plugins):
    from .conftest import STUDIES
    spec = load_study(STUDIES / "table1.toml", plugins)
    assert [c.label for c in spec.cases] == [
        "h=1, target=10", "h=1, target=20", "h=2, target=10", "h=2, target=20",
        "h=3, target=10", "h=3, target=20"]
    bounds = [spec.task(c).design["variables"][0]["bounds"] for c in spec.cases[::2]]
    assert bounds == [[40.0, 90.0], [40.0, 70.0], [50.0, 80.0]]
    assert spec.case_info["0000"]["header"]["metric_name"] == "chord_fixed"
    assert spec.executor == "processes"
