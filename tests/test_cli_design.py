"""``studyctl design`` and ``studyctl plot``: the JSON summary, the record, the figures,
and the exit codes of an unreachable target (4) and a bad design file (2)."""

import json
from pathlib import Path

import h5py
from click.testing import CliRunner

from fourdp.cli import studyctl

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "tests" / "data" / "small.toml"


def run(*args):
    return CliRunner().invoke(studyctl, [str(a) for a in args])


def design_file(tmp_path, target, bounds, metric='"chord_length"', extra=""):
    path = tmp_path / "d.toml"
    path.write_text(f"""
[design]
name = "d"
model = "{SMALL}"
metric = {metric}
target = {target}
tolerance = 0.01
optimizer = "bracket_root"
{extra}
[[design.variables]]
path = "geometry.length"
bounds = {bounds}
""", encoding="utf-8")
    return path


def test_design_json_summary_record_and_plots(tmp_path):
    """A reachable chord target: the JSON keys the issue names, the optimum meets the
    target within the tolerance, every simulation is a row of the record, and the plot
    command writes the convergence and shape figures."""
    rec = tmp_path / "rec.h5"
    result = run("design", design_file(tmp_path, 19.0, "[15.0, 25.0]"), "--json", "-o", rec)
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    for key in ("optimum", "metric", "target", "simulations", "converged", "wall_time_s"):
        assert key in out
    assert out["converged"] and abs(out["metric"] - 19.0) <= 0.01
    with h5py.File(rec) as f:
        assert f["design/metric"].shape == (out["simulations"],)
    result = run("plot", rec, "--outdir", tmp_path)
    assert result.exit_code == 0, result.output
    for name in ("rec_convergence.png", "rec_shapes.png"):
        png = tmp_path / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_out_of_reach_target_names_the_closest_design_and_exits_4(tmp_path):
    """Chord 0 with length bounds [10, 20] mm cannot be reached (issue 3 acceptance)."""
    result = run("design", design_file(tmp_path, 0.0, "[10.0, 20.0]"), "--json",
                 "-o", tmp_path / "r.h5")
    assert result.exit_code == 4
    assert "out of reach" in result.stderr and "closest design is length = " in result.stderr
    assert json.loads(result.stdout)["reached"] is False


def test_bad_design_files_are_one_line_exit_2(tmp_path):
    cases = {
        "unknown metric": dict(metric='"wiggle"'),
        "reversed bounds": dict(bounds="[20.0, 10.0]"),
        "unknown optimizer": dict(extra='optimizer_ = 1'),
    }
    for what, kw in cases.items():
        args = dict(target=1.0, bounds="[10.0, 20.0]") | kw
        result = run("design", design_file(tmp_path, **args))
        assert result.exit_code == 2, what
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and "d.toml" in lines[0], what
        assert "Traceback" not in result.output
