"""``studyctl``: exit codes, one-line errors, the simulate summary and the plugin list."""

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

import fourdp
from fourdp.cli import studyctl

ROOT = Path(__file__).resolve().parents[1]
SMALL = (ROOT / "tests" / "data" / "small.toml").read_text(encoding="utf-8")


def run(*args):
    return CliRunner().invoke(studyctl, [str(a) for a in args])


def variant(tmp_path, old, new, name="m.toml"):
    assert old in SMALL, old
    path = tmp_path / name
    path.write_text(SMALL.replace(old, new, 1), encoding="utf-8")
    return path


def one_error_line(result) -> str:
    assert "Traceback" not in result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ")
    assert result.stdout == ""
    return lines[0]


BAD_INPUTS = {
    "missing field": ("length = 20.0\n", "", "geometry.length"),
    "misspelt field": ("length = 20.0", "lenght = 20.0", "geometry.lenght"),
    "nu = 0.5": ("nu = 0.45", "nu = 0.5", "materials.gel.nu"),
    "E = 0": ("E = 0.3", "E = 0", "materials.gel.E"),
    "E < 0": ("E = 12.0", "E = -12.0", "materials.tpu.E"),
    "thickness 0": ("thickness = 1.0, material = \"gel\"", "thickness = 0.0, material = \"gel\"",
                    "geometry.layers[1].thickness"),
    "unknown kind": ('model = "hydrogel"', 'model = "hydrogle"', "materials.gel.model"),
    "undefined material": ('material = "gel"', 'material = "gell"',
                           "geometry.layers[1].material"),
    "ny = 8": ("nodes = [11, 5]", "nodes = [11, 8]", "mesh.nodes"),
    "unknown element": ('element = "quad9"', 'element = "quad8"', "mesh.element"),
    "unknown node set": ('nodes = "left"', 'nodes = "lefft"', "constraints[0].nodes"),
    "bad axis": ('nodes = "left"', 'nodes = "left"\naxes = ["x", "z"]', "constraints[0].axes"),
    "unknown table": ("[time]", "[solvr]\n[time]", "solvr"),
}


@pytest.mark.parametrize("old, new, field", BAD_INPUTS.values(), ids=BAD_INPUTS.keys())
def test_bad_input_is_one_line_naming_file_and_field(tmp_path, old, new, field):
    path = variant(tmp_path, old, new)
    result = run("simulate", path)
    assert result.exit_code == 2
    line = one_error_line(result)
    assert str(path) in line
    assert f"field '{field}'" in line


def test_swelling_table_with_decreasing_time_names_the_csv(tmp_path):
    (tmp_path / "x.csv").write_text("time,u\n0,0\n2,0.1\n1,0.2\n", encoding="utf-8")
    path = variant(tmp_path, "u_inf = 0.1\ntau = 2.0", 'swelling = "table"\nfile = "x.csv"')
    result = run("simulate", path)
    assert result.exit_code == 2
    line = one_error_line(result)
    assert str(tmp_path / "x.csv") in line and "field 'time'" in line
    assert "strictly increasing" in line


def test_missing_file_and_plugin_directory_are_user_errors(tmp_path):
    result = run("simulate", tmp_path / "none.toml")
    assert result.exit_code == 2 and "file not found" in one_error_line(result)
    result = run("--plugins", tmp_path / "nowhere", "plugins")
    assert result.exit_code == 2 and "--plugins" in one_error_line(result)


def test_debug_shows_the_traceback(tmp_path):
    result = run("--debug", "simulate", variant(tmp_path, "nu = 0.45", "nu = 0.5"))
    assert result.exit_code == 2
    assert "Traceback" in result.stderr
    assert result.stderr.strip().splitlines()[-1].startswith("error: ")


def test_newton_failure_is_one_line_exit_3(tmp_path):
    """A 5 mm jump of the right end at t = 0 cannot be reached in one Newton iteration
    however small the step, so the run must stop."""
    path = variant(tmp_path, "[time]", '[[constraints]]\nkind = "prescribe"\nnodes = "right"\n'
                   'axis = "y"\nvalue = 5.0\n[solver]\nmax_newton = 1\n[time]')
    result = run("simulate", path, "--output", tmp_path / "r.h5")
    assert result.exit_code == 3
    line = one_error_line(result)
    assert str(path) in line and "Newton did not converge" in line
    assert not (tmp_path / "r.h5").exists()


@pytest.fixture(scope="module")
def fig2b(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig2b") / "fig2b.h5"
    result = run("simulate", ROOT / "studies" / "fig2b_forward.toml", "--json", "--output", out)
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout), out


def test_simulate_json_fig2b_closes_into_a_ring(fig2b):
    summary, out = fig2b
    assert {"tip", "chord_length", "bending_angle_deg", "steps", "newton_iterations",
            "wall_time_s", "integrator", "result_file"} <= set(summary)
    assert summary["integrator"] == "implicit"
    assert summary["chord_length"] < 1.0          # SPEC §4: u∞ = 0.307 closes the ring
    assert len(summary["tip"]) == 2
    assert summary["steps"] > 0 and summary["newton_iterations"] >= summary["steps"]
    assert summary["result_file"] == str(out)


def test_simulate_result_file_reads_back(fig2b):
    summary, out = fig2b
    ds = fourdp.open_result(out)
    assert ds["position"].dims == ("time", "node", "axis")
    assert ds["position"].attrs["units"] == "mm"
    assert ds.sizes["time"] == 11 and ds.sizes["node"] == 31 * 9
    assert ds["position"].values[-1, -1].tolist() == pytest.approx(summary["tip"])


def test_simulate_table_and_default_output(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = run("simulate", ROOT / "tests" / "data" / "small.toml", "--integrator", "implicit")
    assert result.exit_code == 0, result.output
    for label in ("tip position", "chord length", "bending angle", "steps",
                  "Newton iterations", "wall time", "integrator"):
        assert label in result.stdout
    assert (tmp_path / "runs" / "small.h5").is_file()
    assert str(Path("runs") / "small.h5") in result.stdout


def test_plugins_json_lists_builtins():
    result = run("plugins", "--json")
    assert result.exit_code == 0
    listing = json.loads(result.stdout)
    assert {m["name"] for m in listing["materials"]} >= {"hydrogel", "elastomer"}
    assert {m["name"] for m in listing["metrics"]} >= {"chord_length", "bending_angle"}
    assert all("entry point" in m["source"] for m in listing["materials"] + listing["metrics"])


def test_plugin_directory_adds_a_material(tmp_path):
    (tmp_path / "stiff.py").write_text(
        "import fourdp\n\n"
        "class Stiff(fourdp.Material):\n    kind = 'stiff'\n\n"
        "@fourdp.hookimpl\ndef fourdp_register_materials():\n    return [Stiff]\n",
        encoding="utf-8")
    result = run("--plugins", tmp_path, "plugins", "--json")
    assert result.exit_code == 0, result.output
    sources = {m["name"]: m["source"] for m in json.loads(result.stdout)["materials"]}
    assert str(tmp_path / "stiff.py") in sources["stiff"]


def test_trace_hooks_logs_hook_calls():
    result = run("--trace-hooks", "plugins", "--json")
    assert result.exit_code == 0
    assert "fourdp_register_materials" in result.stderr
    json.loads(result.stdout)
