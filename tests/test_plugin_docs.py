"""The plugin author's guide (docs/plugins.md) and its example, and how plugins load.

References: the example material's closed form — a free strip stretches uniformly by
1 + u(t) with u(t) = u_eq(1 − e^(−t/τ)) while lit and u(t_off) e^(−(t − t_off)/τ_back)
after, u_eq = u_sat I/(I + I_half) — through the FE (a stress-free free contraction is
exact), and the same closed form inverted for the intensity that gives a target chord;
docs that cannot drift (the page shows the tested file verbatim and names every hook).
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from fourdp.plugins import hookspecs
from fourdp.cli import studyctl
from fourdp.errors import UserError
from fourdp.modelfile import load_model
from fourdp.plugins import plugin_manager

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
EXAMPLES = DOCS / "examples"
STUDYCTL = Path(sys.executable).with_name("studyctl")

MODEL = """
[materials.lce]
model = "light_contraction"
E = 1.5
nu = 0.45
u_sat = -0.2
intensity = {intensity}
I_half = 50.0
tau = 5.0
{extra}

[geometry]
length = 20.0
layers = [ {{ name = "lce", thickness = 1.0, material = "lce" }} ]

[mesh]
nodes = [9, 3]

[[constraints]]
kind = "fix"
nodes = "left"
axes = ["x"]

[[constraints]]
kind = "fix"
nodes = "left_bottom"
axes = ["y"]

[time]
end = 40.0
frames = 4
"""


@pytest.fixture(autouse=True)
def no_env_plugins(monkeypatch):
    monkeypatch.delenv("FOURDP_PLUGINS", raising=False)


def u_closed(t, intensity=100.0, t_off=math.inf, tau_back=20.0):
    u_eq = -0.2 * intensity / (intensity + 50.0)
    if t <= t_off:
        return u_eq * (1 - math.exp(-t / 5.0))
    return u_eq * (1 - math.exp(-t_off / 5.0)) * math.exp(-(t - t_off) / tau_back)


def test_the_page_shows_the_tested_example_and_every_hook():
    """docs/plugins.md holds docs/examples/light_contraction.py verbatim, and documents
    every hook of hookspecs.py."""
    page = (DOCS / "plugins.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", page, re.S)
    assert (EXAMPLES / "light_contraction.py").read_text() in blocks
    hooks = [n for n in dir(hookspecs) if n.startswith("fourdp_")]
    assert hooks and all(f"`{h}`" in page for h in hooks)


def test_example_material_contracts_by_its_closed_form(tmp_path):
    """Loaded with --plugins DIR: the free strip's length after 30 s of light and 10 s of
    dark is 20 (1 + u(40 s)) mm, its thickness unchanged (strain along the director only)."""
    model = tmp_path / "lce.toml"
    model.write_text(MODEL.format(intensity=100.0, extra="t_off = 30.0\ntau_back = 20.0"))
    res = CliRunner().invoke(studyctl, ["--plugins", str(EXAMPLES), "simulate", str(model),
                                        "--json", "-o", str(tmp_path / "r.h5")])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["chord_length"] == pytest.approx(
        20.0 * (1 + u_closed(40.0, t_off=30.0)), rel=1e-7)
    ms = load_model(model, plugin_manager([EXAMPLES]))
    r = ms.model.simulate(ms.times, ms.options)
    X, x = ms.model.mesh.X, r.final
    assert x[:, 0] == pytest.approx(X[:, 0] * (1 + u_closed(40.0, t_off=30.0)), abs=1e-7)
    assert x[:, 1] == pytest.approx(X[:, 1], abs=1e-7)
    # the frames between steps are the integrator's quadratic interpolation: close, not exact
    lit = [u_closed(t, t_off=30.0) for t in r.times]
    right = ms.model.mesh.node_set("right_bottom")[0]
    assert r.positions[:, right, 0] == pytest.approx(20.0 * (1 + np.array(lit)), rel=1e-4)


def test_studyctl_plugins_lists_the_example_with_its_origin():
    res = CliRunner().invoke(studyctl, ["--plugins", str(EXAMPLES), "plugins", "--json"])
    assert res.exit_code == 0, res.output
    mats = {m["name"]: m["source"] for m in json.loads(res.stdout)["materials"]}
    assert str(EXAMPLES / "light_contraction.py") in mats["light_contraction"]
    assert "entry point of fourdp" in mats["hydrogel"]


def test_bad_example_input_is_one_line_exit_2(tmp_path):
    """The plugin's own check (t_off before t_on) is one line naming file and field."""
    model = tmp_path / "lce.toml"
    model.write_text(MODEL.format(intensity=100.0, extra="t_on = 5.0\nt_off = 2.0"))
    res = CliRunner().invoke(studyctl, ["--plugins", str(EXAMPLES), "simulate", str(model),
                                        "-o", str(tmp_path / "r.h5")])
    assert res.exit_code == 2
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and "materials.lce.t_off" in err and str(model) in err


def test_study_file_names_its_plugin_and_workers_load_it(tmp_path, monkeypatch):
    """``plugins = ["light_contraction.py"]`` in a study (relative to it), run in a worker
    process: the design finds the intensity that shortens the strip to 17.5 mm, which the
    closed form inverts to I = I_half u_eq/(u_sat − u_eq), u_eq = u/(1 − e^(−T/τ))."""
    shutil.copy(EXAMPLES / "light_contraction.py", tmp_path / "light_contraction.py")
    (tmp_path / "lce.toml").write_text(MODEL.format(intensity=100.0, extra=""))
    (tmp_path / "study.toml").write_text(textwrap.dedent("""
        [study]
        name = "lce"
        executor = "processes"
        workers = 1
        plugins = ["light_contraction.py"]

        [design]
        model = "lce.toml"
        metric = "chord_length"
        target = 17.5
        tolerance = 1e-6
        optimizer = { name = "bracket_root", xtol = 1e-9 }

        [[design.variables]]
        path = "materials.lce.intensity"
        bounds = [1.0, 1000.0]
    """))
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(studyctl, ["run", "study.toml", "--json"])
    assert res.exit_code == 0, res.output
    case = json.loads(res.stdout)["cases"][0]
    u = 17.5 / 20.0 - 1.0
    u_eq = u / (1.0 - math.exp(-40.0 / 5.0))
    assert case["optimum"][0] == pytest.approx(50.0 * u_eq / (-0.2 - u_eq), rel=1e-5)


# --- broken plugins are reported by name, never a crash of the host ----------------------

def fake_distribution(root: Path) -> Path:
    """An installed distribution with three fourdp entry points: one that fails to
    import, one whose register hook raises, one that works."""
    dist = root / "fake_fourdp_plugins-0.1.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: fake-fourdp-plugins\n"
                                   "Version: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[fourdp]\nbroken = fake_broken_mod\nraising = fake_raising_mod\n"
        "fine = fake_fine_mod\n")
    (root / "fake_broken_mod.py").write_text("import no_such_module_anywhere\n")
    (root / "fake_raising_mod.py").write_text(textwrap.dedent("""
        import fourdp
        @fourdp.hookimpl
        def fourdp_register_materials():
            raise RuntimeError("calibration table missing")
    """))
    (root / "fake_fine_mod.py").write_text(textwrap.dedent("""
        import fourdp
        class Fine(fourdp.Material):
            kind = "fine_gel"
        @fourdp.hookimpl
        def fourdp_register_materials():
            return [Fine]
    """))
    return root


def test_broken_entry_points_are_skipped_and_named(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(fake_distribution(tmp_path)))
    seen = []
    plugins = plugin_manager(on_failure=seen.append)
    failed = {f.name: f for f in plugins.failures}
    assert set(failed) == {"broken", "raising"} and seen == plugins.failures
    assert "failed to import: ModuleNotFoundError" in failed["broken"].reason
    assert "fake-fourdp-plugins" in failed["broken"].origin
    assert "raised in fourdp_register_materials: RuntimeError: calibration table missing" \
        in failed["raising"].reason
    assert "fine_gel" in plugins.materials and "hydrogel" in plugins.materials
    assert "entry point of fake-fourdp-plugins" in plugins.materials.sources["fine_gel"]


def test_studyctl_warns_in_one_line_per_broken_plugin_and_goes_on(tmp_path):
    root = fake_distribution(tmp_path)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(root)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    env.pop("FOURDP_PLUGINS", None)
    proc = subprocess.run([str(STUDYCTL), "plugins", "--json"], capture_output=True,
                          text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "fine_gel" in {m["name"] for m in json.loads(proc.stdout)["materials"]}
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 2 and "Traceback" not in proc.stderr
    assert any(line.startswith("warning: plugin broken") and "ModuleNotFoundError" in line
               for line in lines)
    assert any(line.startswith("warning: plugin raising") and "RuntimeError" in line
               for line in lines)


def test_a_named_plugin_whose_hook_raises_is_a_user_error(tmp_path):
    (tmp_path / "bad_hook.py").write_text(textwrap.dedent("""
        import fourdp
        @fourdp.hookimpl
        def fourdp_register_metrics():
            raise ValueError("no metric today")
    """))
    with pytest.raises(UserError, match="raised in fourdp_register_metrics: ValueError: "
                                        "no metric today") as exc:
        plugin_manager([tmp_path])
    assert "bad_hook.py" in str(exc.value) and "\n" not in str(exc.value)


def test_a_single_plugin_file_loads(tmp_path):
    """A .py file (not a directory) is a plugin path too (FOURDP_PLUGINS, a study's list)."""
    plugins = plugin_manager([EXAMPLES / "light_contraction.py"])
    assert "light_contraction" in plugins.materials


def test_a_study_naming_a_missing_plugin_is_one_line_exit_2(tmp_path):
    (tmp_path / "study.toml").write_text('[study]\nplugins = ["nowhere.py"]\ndesign = "d.toml"\n')
    res = CliRunner().invoke(studyctl, ["run", str(tmp_path / "study.toml")])
    assert res.exit_code == 2
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and "study.plugins" in err and "nowhere.py" in err


def test_model_file_names_its_plugin_file(tmp_path):
    """``plugins = ["light_contraction.py"]`` in a model file, relative to it, and the same
    file given to ``--plugins`` directly: both reach the closed-form chord."""
    shutil.copy(EXAMPLES / "light_contraction.py", tmp_path / "light_contraction.py")
    (tmp_path / "own.toml").write_text('plugins = ["light_contraction.py"]\n'
                                       + MODEL.format(intensity=100.0, extra=""))
    (tmp_path / "bare.toml").write_text(MODEL.format(intensity=100.0, extra=""))
    expected = 20.0 * (1 + u_closed(40.0))
    for args in (["simulate", str(tmp_path / "own.toml")],
                 ["--plugins", str(tmp_path / "light_contraction.py"), "simulate",
                  str(tmp_path / "bare.toml")]):
        res = CliRunner().invoke(studyctl, args + ["--json", "-o", str(tmp_path / "r.h5")])
        assert res.exit_code == 0, res.output
        assert json.loads(res.stdout)["chord_length"] == pytest.approx(expected, rel=1e-7)


def test_a_model_plugin_path_that_is_missing_is_one_line(tmp_path):
    (tmp_path / "own.toml").write_text('plugins = ["nowhere.py"]\n'
                                       + MODEL.format(intensity=100.0, extra=""))
    res = CliRunner().invoke(studyctl, ["simulate", str(tmp_path / "own.toml")])
    assert res.exit_code == 2
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and "plugins" in err and "nowhere.py" in err


def test_a_material_plugin_that_raises_is_named_not_a_crash(tmp_path):
    """A bug inside a material's ``from_table`` (here a ZeroDivisionError) is one line
    naming the material, its plugin file and the reason, exit 2 — not a traceback."""
    (tmp_path / "buggy.py").write_text(textwrap.dedent("""
        import fourdp
        class Buggy(fourdp.Material):
            kind = "buggy_gel"
            @classmethod
            def from_table(cls, name, table, base_dir):
                return 1 / 0
        @fourdp.hookimpl
        def fourdp_register_materials():
            return [Buggy]
    """))
    model = tmp_path / "m.toml"
    model.write_text(MODEL.format(intensity=1.0, extra="").replace(
        'model = "light_contraction"', 'model = "buggy_gel"'))
    res = CliRunner().invoke(studyctl, ["--plugins", str(tmp_path / "buggy.py"), "simulate",
                                        str(model)])
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "buggy_gel" in err and "buggy.py" in err and "ZeroDivisionError" in err
