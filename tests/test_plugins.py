"""The plugin manager: entry points, one-file plugins, registries and their errors.

Every test builds its own manager (``plugin_manager()`` is a function, never a global),
and ``FOURDP_PLUGINS`` is cleared so the caller's environment cannot leak in.
"""

from __future__ import annotations

import os
import textwrap

import pytest

import fourdp
from fourdp.errors import UserError
from fourdp.plugins import Registry, plugin_manager

FOAM = """
import fourdp

class Foam(fourdp.Material):
    kind = "{kind}"

@fourdp.hookimpl
def fourdp_register_materials():
    return [Foam]
"""


@pytest.fixture(autouse=True)
def no_env_plugins(monkeypatch):
    monkeypatch.delenv("FOURDP_PLUGINS", raising=False)


def write(directory, name, text):
    path = directory / name
    path.write_text(textwrap.dedent(text))
    return path


# --- built-ins ---------------------------------------------------------------------------

def test_builtins_come_from_entry_points():
    plugins = plugin_manager()
    assert {"hydrogel", "elastomer"} <= set(plugins.materials.names())
    assert {"chord_length", "bending_angle"} <= set(plugins.metrics.names())
    assert "entry point" in plugins.materials.sources["hydrogel"]
    assert "entry point" in plugins.metrics.sources["chord_length"]
    gel = plugins.materials.get("hydrogel")
    assert issubclass(gel, fourdp.Material) and gel.kind == "hydrogel"
    chord = plugins.metrics.get("chord_length")
    assert issubclass(chord, fourdp.Metric) and chord.name == "chord_length"


def test_without_entry_points_there_are_no_builtins():
    plugins = plugin_manager(entry_points=False)
    assert plugins.materials.names() == []
    assert plugins.metrics.names() == []


def test_every_call_builds_a_fresh_manager(tmp_path):
    write(tmp_path, "foam.py", FOAM.format(kind="foam"))
    with_dir = plugin_manager([tmp_path])
    without = plugin_manager()
    assert with_dir.pm is not without.pm
    assert "foam" in with_dir.materials and "foam" not in without.materials


# --- registry ----------------------------------------------------------------------------

def test_registry_rejects_a_duplicate_naming_both_sources():
    class A:
        kind = "gel"

    class B:
        kind = "gel"

    reg = Registry("material", "kind")
    reg.add(A, "first.py")
    with pytest.raises(UserError, match="material 'gel' is registered twice") as exc:
        reg.add(B, "second.py")
    assert "first.py" in str(exc.value) and "second.py" in str(exc.value)
    assert reg.get("gel") is A


def test_registry_unknown_name_lists_allowed():
    reg = Registry("metric", "name")
    for n in ("zeta", "alpha", "mid"):
        reg.add(type(n, (), {"name": n}), "here")
    with pytest.raises(UserError, match=r"unknown metric 'beta'; allowed: alpha, mid, zeta$"):
        reg.get("beta")
    assert "alpha" in reg and "beta" not in reg
    assert reg.names() == ["alpha", "mid", "zeta"]


def test_registry_class_without_name():
    reg = Registry("material", "kind")
    with pytest.raises(UserError, match="class Nameless from x.py has no 'kind' name"):
        reg.add(type("Nameless", (), {}), "x.py")


def test_builtin_unknown_material_lists_builtins():
    with pytest.raises(UserError) as exc:
        plugin_manager().materials.get("hydrojel")
    assert "allowed:" in str(exc.value)
    assert "elastomer" in str(exc.value) and "hydrogel" in str(exc.value)


# --- one-file plugins --------------------------------------------------------------------

def test_one_file_plugin_from_plugin_dirs(tmp_path):
    path = write(tmp_path, "foam.py", FOAM.format(kind="foam"))
    plugins = plugin_manager([tmp_path])
    cls = plugins.materials.get("foam")
    assert issubclass(cls, fourdp.Material) and cls.kind == "foam"
    assert str(path) in plugins.materials.sources["foam"]
    assert "hydrogel" in plugins.materials                  # built-ins still there


def test_one_file_plugin_from_environment(tmp_path, monkeypatch):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    write(a, "foam.py", FOAM.format(kind="foam"))
    write(b, "cork.py", FOAM.format(kind="cork"))
    monkeypatch.setenv("FOURDP_PLUGINS", f"{a}{os.pathsep}{b}")
    plugins = plugin_manager()
    assert "foam" in plugins.materials and "cork" in plugins.materials


def test_files_starting_with_underscore_are_not_plugins(tmp_path):
    write(tmp_path, "_helper.py", FOAM.format(kind="foam"))
    write(tmp_path, "notes.txt", "not python")
    assert "foam" not in plugin_manager([tmp_path]).materials


def test_plugin_registering_a_builtin_name_is_a_duplicate(tmp_path):
    path = write(tmp_path, "gel2.py", FOAM.format(kind="hydrogel"))
    with pytest.raises(UserError, match="material 'hydrogel' is registered twice") as exc:
        plugin_manager([tmp_path])
    msg = str(exc.value)
    assert "entry point" in msg and str(path) in msg


def test_two_plugin_files_with_the_same_name(tmp_path):
    write(tmp_path, "one.py", FOAM.format(kind="foam"))
    write(tmp_path, "two.py", FOAM.format(kind="foam"))
    with pytest.raises(UserError, match="registered twice") as exc:
        plugin_manager([tmp_path], entry_points=False)
    assert "one.py" in str(exc.value) and "two.py" in str(exc.value)


def test_misspelt_hook_is_a_user_error(tmp_path):
    write(tmp_path, "typo.py", """
        import fourdp

        class Foam(fourdp.Material):
            kind = "foam"

        @fourdp.hookimpl
        def fourdp_register_material():      # singular: no such hook
            return [Foam]
    """)
    with pytest.raises(UserError, match="unknown hook") as exc:
        plugin_manager([tmp_path])
    assert "fourdp_register_material" in str(exc.value)


def test_plugin_that_raises_on_import_names_the_file(tmp_path):
    path = write(tmp_path, "broken.py", """
        import fourdp
        raise RuntimeError("missing calibration data")
    """)
    with pytest.raises(UserError, match="plugin failed to load") as exc:
        plugin_manager([tmp_path])
    assert exc.value.file == str(path)
    assert str(path) in str(exc.value)
    assert "RuntimeError: missing calibration data" in str(exc.value)
    assert "\n" not in str(exc.value)


def test_plugin_with_a_syntax_error_names_the_file(tmp_path):
    path = write(tmp_path, "bad_syntax.py", "def f(:\n    pass\n")
    with pytest.raises(UserError, match="SyntaxError") as exc:
        plugin_manager([tmp_path])
    assert str(path) in str(exc.value)


def test_plugin_metric_is_found(tmp_path):
    write(tmp_path, "tip.py", """
        import fourdp

        class Tip(fourdp.Metric):
            name = "tip_height"

        @fourdp.hookimpl
        def fourdp_register_metrics():
            return [Tip]
    """)
    plugins = plugin_manager([tmp_path])
    assert plugins.metrics.get("tip_height").name == "tip_height"
    assert "tip_height" not in plugins.materials
