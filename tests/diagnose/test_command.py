"""``diagnose`` on the command line (the click command, invoked directly): the summary,
``--json`` as one JSON object, the report files, and user errors."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from fourdp.cli.diagnose import diagnose_command
from fourdp.errors import UserError

from .cases import MODEL, RECORDINGS

RECORDING = RECORDINGS / "compliance.csv"       # written by tests/diagnose/cases.py
FAST = ["--candidates", "clamp_compliance,gravity,onset_delay", "--no-refine"]


@pytest.fixture(scope="module")
def json_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    result = CliRunner().invoke(diagnose_command, [str(MODEL), str(RECORDING), "--out", str(out),
                                                   "--json"] + FAST)
    return result, out


def test_json_is_one_object_with_the_verdict_and_numbers(json_run):
    """--json prints exactly one JSON object with the fields the issue names; on the
    committed compliance recording it names the clamp and recovers K = 1 N/mm."""
    result, out = json_run
    assert result.exit_code == 0, result.output
    payload = json.loads(result.stdout)
    for key in ("verdict", "parameters", "rms_before", "rms_after", "noise", "ranking",
                "distinguishable"):
        assert key in payload
    assert payload["verdict"] == "physics" and payload["explanation"] == "clamp_compliance"
    assert abs(payload["parameters"]["grip"]["value"] - 1.0) < 0.05   # the old spring bed of K
    assert payload["rms_after"] < 1.5 * payload["noise"] < payload["rms_before"]
    assert [r["candidate"] for r in payload["ranking"]][:2] == ["nominal", "clamp_compliance"]


def test_report_has_tables_verdict_and_figures(json_run):
    _, out = json_run
    md = (out / "report.md").read_text()
    assert "## Verdict" in md and "compliance of the clamp" in md
    assert "| region |" in md and "| time window |" in md and "ΔBIC vs nominal" in md
    for png in ("residual_map.png", "residual_time.png", "residual_markers.png", "overlay.png"):
        assert (out / png).stat().st_size > 10_000
        assert f"]({png})" in md
    assert json.loads((out / "diagnosis.json").read_text())["verdict"] == "physics"


def test_summary_names_the_physics(tmp_path):
    result = CliRunner().invoke(diagnose_command, [str(MODEL), str(RECORDING), "--out",
                                                   str(tmp_path), "--no-figures"] + FAST)
    assert result.exit_code == 0, result.output
    assert "compliance of the clamp" in result.stdout and "RMS" in result.stdout
    assert "fitting clamp_compliance" in result.stderr          # progress on stderr


@pytest.mark.parametrize("args, message", [
    (["--candidates", "magnetism"], "unknown candidate 'magnetism'"),
    (["--noise", "-1"], "must be > 0"),
])
def test_user_errors_are_user_errors(tmp_path, args, message):
    """Mistakes raise UserError (the studyctl group turns it into one line and exit 2)."""
    result = CliRunner().invoke(diagnose_command, [str(MODEL), str(RECORDING), "--out",
                                                   str(tmp_path)] + args)
    assert isinstance(result.exception, UserError) and message in str(result.exception)


def test_a_bad_recording_names_the_file(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,marker,X,x,y\n0,a,1,1,0\n")
    result = CliRunner().invoke(diagnose_command, [str(MODEL), str(bad)])
    assert isinstance(result.exception, UserError)
    assert str(bad) in str(result.exception) and "missing column 'Y'" in str(result.exception)
