"""Design files (SPEC §3): a valid one loads into a checked DesignSpec; each mistake is a
one-line UserError naming the file and the field (the config module's contract).

The files are variants of studies/fig2_free.toml written into tmp_path, pointing at the
studies' model file by absolute path.
"""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path

import pytest

import fourdp
from fourdp.design.designfile import load_design
from fourdp.errors import UserError

STUDIES = Path(__file__).resolve().parents[2] / "studies"
MODEL = STUDIES / "fig2b_forward.toml"

BASE = f"""
[design]
name = "fig2_free"
model = '{MODEL}'
metric = "chord_length"
target = 0.0
tolerance = 0.01
optimizer = "bounded_scalar"

[[design.variables]]
path = "geometry.length"
bounds = [50.0, 100.0]
"""


def write(tmp_path, text, name="design.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text).lstrip("\n"))
    return path


def variant(tmp_path, old, new, base=BASE):
    assert old in base, old
    return write(tmp_path, base.replace(old, new, 1))


def error_of(path) -> UserError:
    with pytest.raises(UserError) as exc:
        load_design(path)
    err = exc.value
    assert "\n" not in str(err)                     # one line for the command line
    assert err.file == str(path) and str(path) in str(err)
    return err


# --- valid files ------------------------------------------------------------------------

def test_the_study_file_loads():
    """studies/fig2_free.toml as shipped: chord_length → 0 by newton_scalar over the length."""
    spec = load_design(STUDIES / "fig2_free.toml")
    assert spec.name == "fig2_free" and spec.metric_name == "chord_length"
    assert type(spec.metric).name == "chord_length" and type(spec.metric).unit == "mm"
    assert spec.optimizer_name == "newton_scalar"
    assert type(spec.optimizer).name == "newton_scalar" and spec.optimizer.xtol == 1e-4
    assert spec.target == 0.0 and spec.tolerance > 0
    (v,) = spec.variables
    assert (v.path, v.lower, v.upper, v.initial, v.unit, v.name) == \
        ("geometry.length", 50.0, 100.0, None, "mm", "length")
    assert spec.model_source == STUDIES / "fig2b_forward.toml"
    assert spec.model_data["geometry"]["length"] == 73.81
    assert spec.model_data["materials"]["gel"]["model"] == "hydrogel"   # include merged
    assert "[design]" in spec.text


def test_a_copied_study_loads_from_tmp_path(tmp_path):
    """A design file finds its model relative to itself (copied studies files)."""
    for name in ("fig2_free.toml", "fig2b_forward.toml", "materials.toml", "calibrated.toml"):
        if (STUDIES / name).exists():
            shutil.copy(STUDIES / name, tmp_path / name)
    spec = load_design(tmp_path / "fig2_free.toml")
    assert spec.model_source == tmp_path / "fig2b_forward.toml"
    assert spec.source == tmp_path / "fig2_free.toml"


def test_options_tables_overrides_and_several_variables(tmp_path):
    """Metric and optimiser as tables with options; [design.set] overrides the model (a
    copy: the model file's data is unchanged); `initial` and several variables for
    nelder_mead; units from the path's last key."""
    path = write(tmp_path, f"""
        [design]
        model = '{MODEL}'
        target = 10.0
        [design.metric]
        name = "displacement"
        point = "right_top"
        component = "y"
        [design.optimizer]
        name = "nelder_mead"
        xtol = 1e-3
        [design.set]
        "mesh.nodes" = [11, 5]
        "time.frames" = 3
        [[design.variables]]
        path = "geometry.layers[1].thickness"
        bounds = [1.0, 4.0]
        initial = 2.0
        [[design.variables]]
        path = "materials.gel.E"
        bounds = [0.1, 1.0]
        """)
    spec = load_design(path)
    assert spec.name == "design"                            # default: the file's stem
    assert spec.tolerance == 1e-3                           # default tolerance
    assert (spec.metric.point, spec.metric.component) == ("right_top", "y")
    assert spec.optimizer_name == "nelder_mead" and spec.optimizer.xtol == 1e-3
    assert spec.overrides == {"mesh.nodes": [11, 5], "time.frames": 3}
    assert spec.model_data["mesh"]["nodes"] == [11, 5]
    assert fourdp.read_model_data(MODEL)["mesh"]["nodes"] == [31, 9]
    assert [(v.path, v.unit, v.initial) for v in spec.variables] == \
        [("geometry.layers[1].thickness", "mm", 2.0), ("materials.gel.E", "MPa", None)]


def test_bracket_root_options(tmp_path):
    path = variant(tmp_path, 'optimizer = "bounded_scalar"',
                   'optimizer = { name = "bracket_root", signed = true, xtol = 1e-6 }')
    spec = load_design(path)
    assert spec.optimizer.signed is True and spec.optimizer.xtol == 1e-6


# --- one-line errors naming file and field ----------------------------------------------

def test_unknown_metric(tmp_path):
    err = error_of(variant(tmp_path, 'metric = "chord_length"', 'metric = "chord_lenght"'))
    assert err.field == "design.metric"
    assert "unknown metric 'chord_lenght'" in err.message and "chord_length" in err.message


def test_unknown_metric_in_a_table(tmp_path):
    err = error_of(variant(tmp_path, 'metric = "chord_length"',
                           'metric = { name = "bendng_angle" }'))
    assert err.field == "design.metric.name" and "'bendng_angle'" in err.message
    assert "bending_angle" in err.message


def test_unknown_metric_option(tmp_path):
    err = error_of(variant(tmp_path, 'metric = "chord_length"',
                           'metric = { name = "chord_fixed", tipp = "right_top" }'))
    assert err.field == "design.metric.tipp" and "unknown field" in err.message


def test_bad_metric_option_value(tmp_path):
    err = error_of(variant(tmp_path, 'metric = "chord_length"',
                           'metric = { name = "displacement", component = "w" }'))
    assert err.field == "design.metric" and "unknown component 'w'" in err.message


def test_unknown_optimizer(tmp_path):
    err = error_of(variant(tmp_path, 'optimizer = "bounded_scalar"', 'optimizer = "fminbnd"'))
    assert err.field == "design.optimizer"
    assert "unknown optimizer 'fminbnd'" in err.message and "bounded_scalar" in err.message


def test_bad_optimizer_option(tmp_path):
    err = error_of(variant(tmp_path, 'optimizer = "bounded_scalar"',
                           'optimizer = { name = "bounded_scalar", xtol = -1.0 }'))
    assert err.field == "design.optimizer.xtol" and "must be > 0" in err.message


def test_reversed_bounds(tmp_path):
    err = error_of(variant(tmp_path, "bounds = [50.0, 100.0]", "bounds = [100.0, 50.0]"))
    assert err.field == "design.variables[0].bounds" and "lower bound" in err.message
    assert err.line == 11                                  # the bounds line of BASE


def test_equal_bounds(tmp_path):
    err = error_of(variant(tmp_path, "bounds = [50.0, 100.0]", "bounds = [70.0, 70.0]"))
    assert err.field == "design.variables[0].bounds"


def test_bounds_need_two_numbers(tmp_path):
    err = error_of(variant(tmp_path, "bounds = [50.0, 100.0]", "bounds = [50.0]"))
    assert err.field == "design.variables[0].bounds" and "2 entries" in err.message


def test_initial_outside_bounds(tmp_path):
    err = error_of(variant(tmp_path, "bounds = [50.0, 100.0]",
                           "bounds = [50.0, 100.0]\ninitial = 120.0"))
    assert err.field == "design.variables[0].initial"
    assert "120" in err.message and "outside the bounds" in err.message


def test_variable_path_that_does_not_exist(tmp_path):
    err = error_of(variant(tmp_path, 'path = "geometry.length"', 'path = "geometry.lenght"'))
    assert err.field == "design.variables[0].path"
    assert "'lenght'" in err.message and "length" in err.message


def test_variable_path_index_that_does_not_exist(tmp_path):
    err = error_of(variant(tmp_path, 'path = "geometry.length"',
                           'path = "geometry.layers[2].thickness"'))
    assert err.field == "design.variables[0].path" and "no entry [2]" in err.message


def test_variable_path_that_is_not_a_number(tmp_path):
    err = error_of(variant(tmp_path, 'path = "geometry.length"',
                           'path = "materials.gel.swelling"'))
    assert err.field == "design.variables[0].path" and "not a number" in err.message


def test_multi_variable_design_with_a_scalar_optimizer(tmp_path):
    text = BASE + '\n[[design.variables]]\npath = "materials.gel.E"\nbounds = [0.1, 1.0]\n'
    err = error_of(write(tmp_path, text))
    assert err.field == "design.optimizer"
    assert "'bounded_scalar' handles 1 variable(s)" in err.message
    assert "nelder_mead" in err.message


def test_missing_target(tmp_path):
    err = error_of(variant(tmp_path, "target = 0.0\n", ""))
    assert err.field == "design.target" and "required" in err.message


def test_non_numeric_target(tmp_path):
    err = error_of(variant(tmp_path, "target = 0.0", 'target = "zero"'))
    assert err.field == "design.target" and "must be a number" in err.message


def test_missing_variables(tmp_path):
    base = BASE[:BASE.index("[[design.variables]]")]
    err = error_of(write(tmp_path, base))
    assert err.field == "design.variables"


def test_missing_model_file(tmp_path):
    err = error_of(variant(tmp_path, f"model = '{MODEL}'", 'model = "nowhere.toml"'))
    assert err.field == "design.model" and "not found" in err.message


def test_unknown_field(tmp_path):
    err = error_of(variant(tmp_path, "tolerance = 0.01", "tolerance = 0.01\ntolerence = 0.1"))
    assert err.field == "design.tolerence" and "unknown field" in err.message


def test_override_of_a_missing_field(tmp_path):
    err = error_of(write(tmp_path, BASE + '\n[design.set]\n"mesh.nodez" = [11, 5]\n'))
    assert err.field == "design.set.mesh.nodez" and "'nodez'" in err.message


# --- regressions of bugs found while writing these tests ------------------------------

def test_unquoted_dotted_override_keeps_sibling_fields(tmp_path):
    spec = load_design(write(tmp_path, BASE + "\n[design.set]\nmesh.nodes = [11, 5]\n"))
    assert spec.model_data["mesh"]["nodes"] == [11, 5]
    assert spec.model_data["mesh"]["element"] == "quad9"


def test_shape_distance_points_must_be_pairs(tmp_path):
    err = error_of(variant(tmp_path, 'metric = "chord_length"',
                           'metric = { name = "shape_distance", points = [10.0, 0.5] }'))
    assert err.field.startswith("design.metric")
