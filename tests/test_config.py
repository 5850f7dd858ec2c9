"""Checked TOML reading: every error names the file, the line and the field.

Line numbers are counted by hand from the literal files written in each test.
"""

from __future__ import annotations

import textwrap

import pytest

from fourdp.config import Table, load_toml
from fourdp.errors import UserError
from fourdp.stimuli.materials import Material


def write(tmp_path, text, name="model.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text).lstrip("\n"))
    return path


MATERIALS = """
title = "strip"

[materials.tpu]
E = 12.0
nu = 0.3

[materials.gel]
model = "hydrogel"
E = 0.3
nu = 0.5
density = 1.1e-9
"""


def test_out_of_range_value_names_file_line_and_field(tmp_path):
    path = write(tmp_path, MATERIALS)
    root = load_toml(path)
    gel = root.table("materials").table("gel")
    with pytest.raises(UserError) as exc:
        Material.common_fields(gel)
    err = exc.value
    assert err.file == str(path)
    assert err.line == 10                                 # `nu = 0.5` under [materials.gel]
    assert err.field == "materials.gel.nu"
    msg = str(err)
    assert msg.startswith(f"{path}:10: ")
    assert "field 'materials.gel.nu'" in msg and "must be < 0.5, got 0.5" in msg
    # the same key in an earlier table is not the one reported
    tpu = root.table("materials").table("tpu")
    assert tpu.line_of("nu") == 5


@pytest.mark.parametrize("value,getter,kwargs,message", [
    ('"soft"', "number", {}, "must be a number, got 'soft'"),
    ("true", "number", {}, "must be a number, got True"),
    ("nan", "number", {}, "must be finite"),
    ("-1.0", "number", {"positive": True}, "must be > 0, got -1"),
    ("-1.0", "number", {"nonnegative": True}, "must be >= 0, got -1"),
    ("1.0", "number", {"above": 1.0}, "must be > 1, got 1"),
    ("2.5", "integer", {}, "must be an integer, got 2.5"),
    ("1", "integer", {"minimum": 2}, "must be >= 2, got 1"),
    ("3", "string", {}, "must be a string, got 3"),
    ('"cubic"', "string", {"choices": ["linear", "quadratic"]},
     "unknown value 'cubic'; allowed: linear, quadratic"),
    ("1", "boolean", {}, "must be true or false, got 1"),
    ('[1, "a"]', "vector", {}, "must be a list of numbers"),
    ("[1, 2]", "vector", {"length": 3}, "must have 3 entries, got 2"),
    ("[1, -2]", "vector", {"check": lambda v: v > 0, "what": "> 0"}, "every entry must be > 0"),
    ("4", "table", {}, "must be a table, got 4"),
    ("4", "tables", {}, "must be an array of tables"),
])
def test_typed_getters_report_where(tmp_path, value, getter, kwargs, message):
    path = write(tmp_path, f"""
        # a comment
        [solver]
        rtol = 1e-3
        key = {value}
    """)
    solver = load_toml(path).table("solver")
    with pytest.raises(UserError) as exc:
        getattr(solver, getter)("key", **kwargs)
    assert exc.value.line == 4
    assert exc.value.field == "solver.key"
    assert str(exc.value).startswith(f"{path}:4: field 'solver.key': {message}")


def test_getters_return_typed_values_and_defaults():
    t = Table({"a": 2, "b": 1.5, "c": "x", "d": True, "e": [1, 2], "f": 3, "g": {"h": 1},
               "k": [{"n": 1}, {"n": 2}]})
    assert t.number("a") == 2.0 and isinstance(t.number("a"), float)
    assert t.number("b", positive=True, below=2.0) == 1.5
    assert t.number("missing", 4.0) == 4.0
    assert t.number("missing2", None) is None
    assert t.string("c", choices=["x", "y"]) == "x"
    assert t.boolean("d") is True
    assert t.vector("e", length=2) == [1.0, 2.0]
    assert t.vector("f") == [3.0]                                # a scalar is a 1-vector
    assert t.integer("a", minimum=2) == 2
    sub = t.table("g")
    assert sub.prefix == "g" and sub.integer("h") == 1
    ks = t.tables("k")
    assert [k.prefix for k in ks] == ["k[0]", "k[1]"]
    assert [k.integer("n") for k in ks] == [1, 2]


def test_missing_required_key(tmp_path):
    path = write(tmp_path, """
        [geometry]
        length = 20.0
    """)
    geo = load_toml(path).table("geometry")
    with pytest.raises(UserError, match="field 'geometry.nodes': is required but missing") as exc:
        geo.vector("nodes")
    assert exc.value.file == str(path)
    assert exc.value.line is None


def test_finish_rejects_unknown_keys_listing_the_allowed(tmp_path):
    path = write(tmp_path, """
        [materials.tpu]
        E = 12.0
        nuu = 0.3
    """)
    tpu = load_toml(path).table("materials").table("tpu")
    tpu.number("E")
    tpu.number("nu", 0.3)
    with pytest.raises(UserError) as exc:
        tpu.finish(allowed_extra=("model",))
    err = exc.value
    assert err.field == "materials.tpu.nuu" and err.line == 3
    assert "unknown field; allowed here: E, model, nu" in str(err)
    assert str(err).startswith(f"{path}:3: ")


def test_finish_passes_when_everything_was_read():
    t = Table({"a": 1, "b": 2, "c": 3})
    t.integer("a")
    t.raw("b")
    t.finish(allowed_extra=("c",))
    with pytest.raises(UserError, match="field 'c': unknown field; allowed here: a, b$"):
        t.finish()


def test_finish_reports_the_first_unknown_key_alphabetically():
    t = Table({"zeta": 1, "alpha": 2, "ok": 3})
    t.raw("ok")
    with pytest.raises(UserError, match="field 'alpha'"):
        t.finish()


def test_invalid_toml_is_a_one_line_error(tmp_path):
    path = write(tmp_path, """
        [geometry]
        length = 20.0
        nodes = [31, 9
    """)
    with pytest.raises(UserError, match="not valid TOML") as exc:
        load_toml(path)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(str(path))
    assert exc.value.file == str(path)


def test_duplicate_key_is_invalid_toml(tmp_path):
    path = write(tmp_path, "a = 1\na = 2\n")
    with pytest.raises(UserError, match="not valid TOML"):
        load_toml(path)


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(UserError, match="file not found") as exc:
        load_toml(path)
    assert exc.value.file == str(path)
    assert str(exc.value) == f"{path}: file not found"


def test_directory_is_not_readable(tmp_path):
    with pytest.raises(UserError, match="cannot read file"):
        load_toml(tmp_path)


def test_error_without_a_file_names_the_field_only():
    t = Table({"E": -1.0}, prefix="materials.x")
    with pytest.raises(UserError) as exc:
        t.number("E", positive=True)
    assert str(exc.value) == "field 'materials.x.E': must be > 0, got -1"


def test_line_of_a_key_in_the_second_table_of_an_array(tmp_path):
    path = write(tmp_path, """
        [[layers]]
        name = "a"
        thickness = 1.0

        [[layers]]
        name = "b"
        thickness = -1.0
    """)
    layers = load_toml(path).tables("layers")
    with pytest.raises(UserError) as exc:
        layers[1].number("thickness", positive=True)
    assert exc.value.field == "layers[1].thickness"
    assert exc.value.line == 7


def test_line_of_a_missing_key_is_not_borrowed_from_a_later_table(tmp_path):
    path = write(tmp_path, """
        [materials.a]
        E = 1.0

        [materials.b]
        E = 2.0
        nu = 0.3
    """)
    a = load_toml(path).table("materials").table("a")
    with pytest.raises(UserError) as exc:
        a.number("nu")
    assert exc.value.line in (None, 1)          # not line 6, which is materials.b's nu
