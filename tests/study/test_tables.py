"""``studyctl table``: the paper-style comparison, as terminal table, CSV and Markdown.

Reference: the numbers must be the record's (open_study) for every case — the CSV at full
precision, the Markdown as formatted by the study's [table] — and measured values the
mean ± sample standard deviation of the CSV rows given for each case.
"""

from __future__ import annotations

import csv
import io
import statistics

import pytest
from click.testing import CliRunner

from fourdp.cli import studyctl
from fourdp.errors import UserError
from fourdp.study import open_study
from fourdp.study.tables import case_table, read_measured, to_markdown


def test_csv_and_markdown_hold_the_case_results(small_reference, tmp_path):
    measured = tmp_path / "measured.csv"
    measured.write_text("# units: mm\nh,target,measured\n1,15,14.2\n1,15,14.6\n1,15,15.0\n"
                        "3,30.0,29.1\n")
    csv_out, md_out = tmp_path / "t.csv", tmp_path / "t.md"
    result = CliRunner().invoke(studyctl, ["table", str(small_reference), "--measured",
                                           str(measured), "--csv", str(csv_out),
                                           "--markdown", str(md_out)])
    assert result.exit_code == 0, result.output
    ds = open_study(small_reference)
    rows = list(csv.DictReader(io.StringIO(csv_out.read_text())))
    assert len(rows) == 4
    for row in rows:
        case = ds.sel(h=float(row["h (mm)"]), target=float(row["target (mm)"]))
        assert float(row["optimal l (mm)"]) == float(case.optimum.sel(variable="length"))
        assert float(row["simulated l_c (mm)"]) == float(case.optimum_metric)
        assert float(row["error (mm)"]) == float(case.error)
        assert int(row["simulations"]) == int(case.simulations)
        assert row["status"] == "done" and row["note"] == ""
    m = {(r["h (mm)"], r["target (mm)"]): r for r in rows}
    assert float(m["1.0", "15.0"]["measured l_c (mm)"]) == pytest.approx(14.6)
    assert float(m["1.0", "15.0"]["measured sd"]) == pytest.approx(statistics.stdev([14.2, 14.6, 15.0]))
    assert m["1.0", "15.0"]["measured n"] == "3"
    assert m["1.0", "30.0"]["measured l_c (mm)"] == ""          # not measured
    md = md_out.read_text()
    case = ds.sel(h=3, target=30)
    line = next(x for x in md.splitlines() if x.startswith("| 3 | 30 |"))
    assert f"| {float(case.optimum.sel(variable='length')):.3f} |" in line
    assert f"| {float(case.optimum_metric):.4f} |" in line and "| 29.10 |" in line
    assert "14.60 ± 0.40 (n=3)" in md
    assert md.splitlines()[0] == "**Small table**"
    assert md.splitlines()[2].startswith("| h (mm) | target (mm) | optimal l (mm) |")


def test_the_study_files_table_spec_is_used(small_reference):
    ds = open_study(small_reference)
    table = case_table(ds)
    assert table.title == "Small table"
    assert table.headers == ["h (mm)", "target (mm)", "optimal l (mm)", "simulated l_c (mm)",
                             "error (mm)", "simulations"]          # no measurements given
    assert table.cells[0][2] == f"{float(ds.optimum[0, 0, 0]):.3f}"
    assert table.cells[0][4] == f"{float(ds.error[0, 0]):+.1e}"
    assert "| optimal l (mm) |" in to_markdown(table)


def test_measured_csv_errors_name_file_and_line(small_reference, tmp_path):
    ds = open_study(small_reference)
    bad = tmp_path / "m.csv"
    bad.write_text("h,measured\n1,2\n")
    with pytest.raises(UserError, match="missing: target"):
        read_measured(bad, ds)
    bad.write_text("h,target,measured\n1,15,14\n2,15,3\n")
    with pytest.raises(UserError) as exc:
        read_measured(bad, ds)
    assert str(exc.value).startswith(f"{bad}:3: field 'h': h = '2' is not a value of the sweep")


def test_table_and_status_json_for_scripts(small_reference):
    import json
    ds = open_study(small_reference)
    out = CliRunner().invoke(studyctl, ["table", str(small_reference), "--json"])
    assert out.exit_code == 0
    rows = json.loads(out.stdout)["rows"]
    assert [r["optimal l (mm)"] for r in rows] == [float(v) for v in ds.optimum.values.ravel()]
    st = CliRunner().invoke(studyctl, ["status", str(small_reference), "--json"])
    status = json.loads(st.stdout)
    assert status["counts"]["done"] == 4 and status["complete"] is True
    assert [c["iterations"] for c in status["cases"]] == [int(v) for v in ds.iterations.values.ravel()]
    text = CliRunner().invoke(studyctl, ["status", str(small_reference)])
    assert "small: 4 done, 0 failed, 0 running, 0 pending" in text.stdout and "complete" in text.stdout
