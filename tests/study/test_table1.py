"""studies/table1.toml, the paper's Table 1 (SPEC §4), run in local processes.

Reference: the target is met within the design's tolerance (0.01 mm) wherever the
length bounds bracket it; for h = 2 mm the widest chord on [40, 70] mm is ≈ 17.9 mm at
l = 40 mm (measured on this model, 31 × 9 nodes: the chord falls monotonically there as
the strip curls), so l_c = 20 mm is out of reach and must be reported with the closest
design l = 40 mm. Reduced: the hopeless case's fallback search is capped at 14
evaluations (the closest design is the bound, evaluated first either way).
"""

from __future__ import annotations

import shutil

import pytest

from fourdp.study import load_study, open_study, run_study
from fourdp.study.tables import case_table

from .conftest import STUDIES

FILES = ("table1.toml", "table1_design.toml", "table1_model.toml", "materials.toml",
         "calibrated.toml")


@pytest.fixture(scope="module")
def table1(tmp_path_factory, plugins):
    d = tmp_path_factory.mktemp("table1")
    for name in FILES:
        shutil.copy(STUDIES / name, d / name)
    study = d / "table1.toml"
    study.write_text(study.read_text() + '\n[study.set]\n"design.optimizer" = '
                     '{ name = "bracket_root", max_evaluations = 14 }\n')
    result = run_study(load_study(study, plugins), output=d / "table1.h5",
                       executor="processes", workers=2)
    return result, open_study(d / "table1.h5")


def test_h2_target20_is_out_of_reach_and_the_rest_reach_their_targets(table1):
    result, ds = table1
    assert result.exit_code == 4 and result.executor == "processes (2 workers)"
    assert dict(ds.sizes)["h"] == 3 and dict(ds.sizes)["target"] == 2
    for h in (1.0, 2.0, 3.0):
        for target in (10.0, 20.0):
            case = ds.sel(h=h, target=target)
            if (h, target) == (2.0, 20.0):
                assert str(case.status.values) == "failed"
                assert str(case.failure.values) == "out_of_reach"
                assert float(case.optimum.sel(variable="length")) == 40.0
                assert float(case.optimum_metric) == pytest.approx(17.88, abs=0.05)
            else:
                assert str(case.status.values) == "done", (h, target)
                assert abs(float(case.error)) <= 0.01
                lo, hi = {1.0: (40, 90), 2.0: (40, 70), 3.0: (50, 80)}[h]
                assert lo < float(case.optimum.sel(variable="length")) < hi


def test_table1_marks_the_out_of_reach_case(table1):
    _, ds = table1
    table = case_table(ds)
    assert table.headers[:6] == ["hydrogel h (mm)", "target l_c (mm)", "optimal l (mm)",
                                 "simulated l_c (mm)", "error (mm)", "simulations"]
    notes = dict(zip([(r[0], r[1]) for r in table.rows], table.notes))
    assert notes[2.0, 20.0].startswith("out of reach: closest l = 40 mm gives l_c = 17.8")
    assert sum(bool(n) for n in notes.values()) == 1
