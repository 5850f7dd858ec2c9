"""Model fields named by path (``geometry.layers[1].thickness``): parse, get, with_values.

Reference: the model file's merged tables (a plain nested dict/list structure, or the
ModelData read from studies/fig2b_forward.toml).
"""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from fourdp.design import paths
from fourdp.errors import UserError
from fourdp.modelfile import ModelData, read_model_data

STUDIES = Path(__file__).resolve().parents[2] / "studies"


@pytest.fixture
def data():
    return {
        "geometry": {"length": 73.81,
                     "layers": [{"name": "tpu", "thickness": 1.0, "material": "tpu"},
                                {"name": "gel", "thickness": 3, "material": "gel"}]},
        "materials": {"gel": {"E": 0.3, "u_inf": 0.307, "swelling": "exponential"}},
        "mesh": {"nodes": [31, 9], "element": "quad9"},
        "solver": {"inertia": False},
        "grid": [[1.0, 2.0], [3.0, 4.0]],
    }


@pytest.mark.parametrize("path, keys", [
    ("geometry.length", ["geometry", "length"]),
    ("geometry.layers[1].thickness", ["geometry", "layers", 1, "thickness"]),
    ("mesh.nodes[0]", ["mesh", "nodes", 0]),
    ("grid[1][0]", ["grid", 1, 0]),
    ("materials.my-gel_2.E", ["materials", "my-gel_2", "E"]),
])
def test_parse(path, keys):
    assert paths.parse(path) == keys


@pytest.mark.parametrize("path", ["geometry..length", "geometry.layers[x]", "layers[-1]",
                                  "", ".length", "geometry.1length", "geometry.layers[1"])
def test_parse_rejects_malformed_paths(path):
    with pytest.raises(UserError, match="malformed path"):
        paths.parse(path)


def test_get_nested_keys_and_indices(data):
    assert paths.get(data, "geometry.length") == 73.81
    assert paths.get(data, "geometry.layers[1].thickness") == 3
    assert paths.get(data, "geometry.layers[0].name") == "tpu"
    assert paths.get(data, "mesh.nodes[1]") == 9
    assert paths.get(data, "grid[1][0]") == 3.0
    assert paths.get(data, "materials.gel") == data["materials"]["gel"]


def test_missing_key_is_named_with_what_exists(data):
    """The error names the first missing key, where it was looked for, and the
    keys that do exist there."""
    with pytest.raises(UserError) as exc:
        paths.get(data, "geometry.lenght")
    msg = str(exc.value)
    assert "'geometry.lenght'" in msg and "no 'lenght' in geometry" in msg
    assert "it has: layers, length" in msg
    with pytest.raises(UserError, match="no 'gemetry' in the model file"):
        paths.get(data, "gemetry.length")
    with pytest.raises(UserError, match=r"no 'E' in geometry\.layers\.0"):
        paths.get(data, "geometry.layers[0].E")


def test_missing_index_is_named(data):
    with pytest.raises(UserError, match=r"geometry\.layers has no entry \[2\]"):
        paths.get(data, "geometry.layers[2].thickness")
    with pytest.raises(UserError, match=r"geometry\.length has no entry \[0\]"):
        paths.get(data, "geometry.length[0]")        # a number is not a list
    with pytest.raises(UserError, match="no 'x' in geometry.length"):
        paths.get(data, "geometry.length.x")         # nor a table


@pytest.mark.parametrize("path, shown", [
    ("materials.gel.swelling", "'exponential'"),
    ("solver.inertia", "False"),                      # a bool is not a number
    ("mesh.nodes", "[31, 9]"),
    ("geometry", "{"),
])
def test_get_number_rejects_non_numbers(data, path, shown):
    with pytest.raises(UserError, match="not a number") as exc:
        paths.get_number(data, path)
    assert shown in str(exc.value) and repr(path) in str(exc.value)


def test_get_number_accepts_int_and_float(data):
    value = paths.get_number(data, "geometry.layers[1].thickness")
    assert value == 3.0 and isinstance(value, float)


def test_with_values_sets_and_leaves_the_original_alone(data):
    original = copy.deepcopy(data)
    new = paths.with_values(data, {"geometry.length": 50, "geometry.layers[1].thickness": 2.5,
                                   "mesh.nodes[0]": 11})
    assert new["geometry"]["length"] == 50.0 and isinstance(new["geometry"]["length"], float)
    assert new["geometry"]["layers"][1]["thickness"] == 2.5
    assert new["mesh"]["nodes"] == [11.0, 9]
    assert data == original                       # deep copy: nested lists/dicts untouched
    assert new["geometry"]["layers"] is not data["geometry"]["layers"]
    new["materials"]["gel"]["E"] = 99.0
    assert data["materials"]["gel"]["E"] == 0.3


def test_with_values_numbers_only(data):
    """Design variables must be numbers at numeric fields; [design.set] overrides
    (numbers_only=False) may set any TOML value at any existing path."""
    with pytest.raises(UserError, match="not a number"):
        paths.with_values(data, {"materials.gel.swelling": 1.0})
    new = paths.with_values(data, {"mesh.nodes": [11, 5], "materials.gel.swelling": "linear"},
                            numbers_only=False)
    assert new["mesh"]["nodes"] == [11, 5] and new["materials"]["gel"]["swelling"] == "linear"
    assert data["mesh"]["nodes"] == [31, 9]


def test_with_values_rejects_missing_paths(data):
    with pytest.raises(UserError, match="no 'width' in geometry"):
        paths.with_values(data, {"geometry.width": 3.0})
    with pytest.raises(UserError, match="no 'width' in geometry"):
        paths.with_values(data, {"geometry.width": 3.0}, numbers_only=False)
    assert "width" not in data["geometry"]


def test_with_values_keeps_model_data_origins():
    """The copy of a model file's ModelData is still ModelData with its origins (so a
    later error names the right file), and the read data is unchanged."""
    md = read_model_data(STUDIES / "fig2b_forward.toml")
    new = paths.with_values(md, {"geometry.length": 60.0, "materials.gel.u_inf": 0.2})
    assert isinstance(new, ModelData) and new.origins == md.origins
    assert new["geometry"]["length"] == 60.0 and md["geometry"]["length"] == 73.81
    assert new["materials"]["gel"]["u_inf"] == 0.2
    assert md["materials"]["gel"]["u_inf"] != 0.2
    assert paths.get(new, "geometry.layers[1].thickness") == 3.0
