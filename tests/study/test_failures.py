"""Failed cases are results: a target out of reach and a solver failure are recorded with
their reasons, the other cases go on, the exit code says so, and the table marks them.

Reference: on the 11 × 5 grid l_c(l) rises monotonically to ≈ 53 mm at l = 70 mm for
h = 2 mm (conftest), so 60 mm is out of reach and the closest design is the upper bound;
``max_steps = 4`` cannot cover the 20 s swelling history (the integrator needs ~50
steps), a SolverError by construction.
"""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from fourdp.cli import studyctl
from fourdp.study import open_study

from .conftest import make_dir

FAILING = """
[study]
name = "small"
design = "small_design.toml"
executor = "serial"

[study.set]
"design.optimizer" = { name = "bracket_root", max_evaluations = 12 }

[[sweep.axes]]
name = "target"
path = "design.target"
values = [15.0, 60.0]

[[sweep.axes]]
name = "solver"
values = ["default", "starved"]
zip = { "model.solver.max_steps" = [100000, 4] }
"""


@pytest.fixture(scope="module")
def failing(tmp_path_factory):
    d = tmp_path_factory.mktemp("failing")
    study = make_dir(d, FAILING)
    result = CliRunner().invoke(studyctl, ["run", str(study), "-o", str(d / "f.h5"), "--json"])
    return d, result


def test_failures_are_recorded_and_the_rest_goes_on(failing):
    d, result = failing
    assert result.exit_code == 5                  # a solver failure: not only out of reach
    summary = json.loads(result.stdout)
    assert summary["counts"] == {"pending": 0, "running": 0, "done": 1, "failed": 3}
    assert summary["failures"] == {"out_of_reach": 1, "solver": 2}
    ds = open_study(d / "f.h5")
    ok = ds.sel(target=15, solver="default")
    assert str(ok.status.values) == "done" and abs(float(ok.error)) <= 0.01
    far = ds.sel(target=60, solver="default")
    assert str(far.status.values) == "failed" and str(far.failure.values) == "out_of_reach"
    assert "out of reach" in str(far.reason.values)
    assert float(far.optimum.sel(variable="length")) == pytest.approx(70.0, abs=0.01)
    assert float(far.optimum_metric) < 60
    for target in (15, 60):
        bad = ds.sel(target=target, solver="starved")
        assert str(bad.failure.values) == "solver"
        reason = str(bad.reason.values)
        assert "more than 4 steps" in reason and "length = " in reason   # where it stopped
        assert int(bad.iterations) == 0


def test_table_marks_failed_cases(failing, tmp_path):
    d, _ = failing
    md = tmp_path / "t.md"
    out = CliRunner().invoke(studyctl, ["table", str(d / "f.h5"), "--markdown", str(md)])
    assert out.exit_code == 0, out.output
    text = md.read_text()
    far = next(line for line in text.splitlines() if "| 60 | default |" in line)
    assert "out of reach: closest length = 70 mm gives chord_fixed =" in far
    starved = [line for line in text.splitlines() if "| starved |" in line]
    assert len(starved) == 2 and all("solver failed: at length = " in s for s in starved)


def test_exit_4_when_only_out_of_reach(tmp_path):
    only = FAILING.split("[[sweep.axes]]")[0].replace("max_evaluations = 12",
                                                      "max_evaluations = 3")
    only += '[[sweep.axes]]\nname = "target"\npath = "design.target"\nvalues = [60.0]\n'
    study = make_dir(tmp_path, only)
    result = CliRunner().invoke(studyctl, ["run", str(study), "-o", str(tmp_path / "o.h5")])
    assert result.exit_code == 4
    assert "1 of 1 cases failed (1 out of reach)" in result.stderr
