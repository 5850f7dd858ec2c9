"""The contour workflows on the one command line: ``studyctl contours study|diagnose`` print
what their results hold, fail with one line and exit 2 on a user's mistake, and ``python
-m fourdp`` (the same command line without the console script) prints the same, byte for
byte."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

STUDYCTL = Path(sys.executable).with_name("studyctl")


def _both(command: str, args: list[str], cwd: Path):
    new = subprocess.run([str(STUDYCTL), "contours", command, *args], cwd=cwd,
                         capture_output=True, text=True)
    old = subprocess.run([sys.executable, "-m", "fourdp", "contours", command, *args], cwd=cwd,
                         capture_output=True, text=True)
    return new, old


def _result(path: Path, study: str, value: float) -> Path:
    """A contour study's JSON result with the fields the summary and the calibration read."""
    path.write_text(json.dumps({
        "study": study,
        "assumed": {"thickness_mode": "same_passive", "passive_thickness": 0.5},
        "parameters": {"u_40C": {"value": value, "path": "materials.pnipam.u_inf"}},
        "calibration": {"cost": 1234.4},
        "theta_mae_deg": {"train": 21.04, "test": 57.61, "test_without_test_lengths": None,
                          "reference_reimplemented": 45.2}}), encoding="utf-8")
    return path


def test_summary_rows_come_from_the_results_and_the_alias_prints_the_same(tmp_path):
    a, b = _result(tmp_path / "a.json", "pnipam_pdms", 0.0123), \
        _result(tmp_path / "b.json", "pnipam_pdms_h10", -0.0456)
    new, old = _both("study", ["--summary", str(a), str(b)], tmp_path)
    assert new.returncode == old.returncode == 0, new.stderr + old.stderr
    assert new.stdout == old.stdout
    rows = new.stdout.splitlines()
    assert len(rows) == 4                                  # header, rule, one row per file
    assert rows[2].startswith("| pnipam_pdms | same PDMS 0.5 | u_40C = 0.0123 | 1234 |")
    assert "| 21.0° | 57.6° | —° | 45.2° |" in rows[2]
    assert rows[3].startswith("| pnipam_pdms_h10 |") and "u_40C = -0.0456" in rows[3]


def test_write_calibration_writes_the_values_table_by_either_name(tmp_path):
    src = _result(tmp_path / "fit.json", "pnipam_pdms", 0.0123)
    new, old = _both("diagnose", ["--write-calibration", str(src), "new.toml"], tmp_path)
    assert new.returncode == old.returncode == 0, new.stderr + old.stderr
    assert new.stdout == old.stdout == "new.toml\n"
    text = (tmp_path / "new.toml").read_text(encoding="utf-8")
    assert '[values]\n"materials.pnipam.u_inf" = 0.0123    # u_40C\n' in text


@pytest.mark.parametrize("command, args, words", [
    ("study", ["missing.toml"], ("missing.toml", "file not found")),
    ("study", [], ("STUDY.toml", "give one study file")),
    ("study", ["a.toml", "b.toml"], ("got 2",)),
    ("study", ["--summary"], ("--summary", "JSON files")),
    ("diagnose", [], ("DIAGNOSE.toml", "give a [diagnose] file")),
    ("diagnose", ["missing.toml"], ("missing.toml", "file not found")),
])
def test_a_mistake_is_one_line_and_exit_2_by_either_name(tmp_path, command, args, words):
    new, old = _both(command, args, tmp_path)
    for run in (new, old):
        assert run.returncode == 2
        lines = run.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), run.stderr
        assert all(w in lines[0] for w in words), lines[0]
        assert "Traceback" not in run.stderr
    assert new.stderr == old.stderr


def test_studyctl_help_lists_every_workflow_the_readme_names():
    out = subprocess.run([str(STUDYCTL), "--help"], capture_output=True, text=True).stdout
    for command in ("simulate", "design", "plot", "run", "status", "table", "plugins",
                    "diagnose", "uncertainty", "fit-strain", "contours", "export", "serve"):
        assert f"\n  {command} " in out, command
    sub = subprocess.run([str(STUDYCTL), "contours", "--help"], capture_output=True,
                         text=True).stdout
    assert "\n  study " in sub and "\n  diagnose " in sub
