"""Plugins that return nonsense (issue 17, item 6): one line naming the plugin and where.

The same corpus style as ``tests/test_bad_inputs.py``: each case is a shipped example file
(``studies/``) edited to use a plugin from ``BAD`` — a hydrogel, a term and a metric that
return a scalar, the wrong length, a NaN at some time, or raise, as ``BAD_MODE`` says —
run through ``studyctl``. Every one must exit 2 with one ``error:`` line naming the
plugin's file, the plugin, the method and the time (or frame), print nothing on stdout,
show no traceback (``--debug`` does) and leave the directory as it was. Candidates are
checked by :mod:`fourdp.plugins.checks` directly (their call sites are in
``fourdp.diagnose``).
"""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import fourdp
from fourdp.diagnose import candidates
from fourdp.plugins import checks as plugin_checks
from fourdp.cli import studyctl
from fourdp.errors import UserError
from fourdp.plugins.checks import PluginError

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
SHIPPED = ("fig2b_forward.toml", "fig2c_forward.toml", "fig2_fixed.toml", "materials.toml",
           "calibrated.toml")

BAD = '''
"""Plugins that misbehave as the BAD_MODE environment variable says."""
import os

import numpy as np

import fourdp
from fourdp_plugins.hydrogel import Hydrogel
from fourdp_plugins.metrics import BendingAngle


def mode():
    return os.environ.get("BAD_MODE", "")


class BadGel(Hydrogel):
    kind = "bad_gel"

    def stimulus_strain(self, t):
        u = super().stimulus_strain(t)
        m = mode()
        if m == "scalar":
            return float(u[0])
        if m == "two":
            return u[:2]
        if m == "four":
            return np.append(u, 0.0)
        if m == "list":
            return [0.1, "x", 0.1]
        if m == "nan_at_output" and t >= 10.0:
            return np.array([u[0], np.nan, u[2]])
        if m == "nan_between" and 2.5 < t < 3.5:
            return np.array([u[0], np.nan, u[2]])
        if m == "raise" and t > 3.0:
            raise ZeroDivisionError("u_inf / 0")
        return u

    def stimulus_strain_rate(self, t):
        r = super().stimulus_strain_rate(t)
        if mode() == "rate_inf" and t > 2.0:
            return np.array([np.inf, r[1], r[2]])
        return r

    def moduli(self, t):
        m = mode()
        if m == "moduli_negative" and t > 4.0:
            return -self.E, self.nu, self.viscosity
        if m == "moduli_scalar":
            return self.E
        if m == "moduli_nan" and t > 1.0:
            return self.E, float("nan"), self.viscosity
        return super().moduli(t)


class BadTerm(fourdp.Term):
    kind = "bad_term"

    @classmethod
    def from_table(cls, table, select_nodes):
        table.finish()
        return cls()

    def evaluate(self, u, t):
        n, m = u.size, mode()
        R = np.zeros(n)
        rows = cols = np.zeros(0, np.int64)
        vals = np.zeros(0)
        if m == "term_short":
            R = np.zeros(n - 1)
        if m == "term_nan" and t > 1.0:
            R[3] = np.nan
        if m == "term_index":
            rows, cols, vals = np.array([n]), np.array([0]), np.array([1.0])
        if m == "term_negative_index":
            rows, cols, vals = np.array([0]), np.array([-1]), np.array([1.0])
        if m == "term_float_index":
            rows, cols, vals = np.array([0.0]), np.array([0.0]), np.array([1.0])
        if m == "term_vals_inf":
            rows, cols, vals = np.array([0]), np.array([0]), np.array([np.inf])
        if m == "term_ragged":
            rows, cols, vals = np.array([0, 1]), np.array([0]), np.array([1.0])
        if m == "term_residual_only":
            return R
        if m == "term_raise":
            raise KeyError("contact pair")
        return R, rows, cols, vals


class BadAngle(BendingAngle):
    name = "bad_angle"

    def evaluate(self, positions, model):
        theta = super().evaluate(positions, model)
        m = mode()
        if m == "metric_scalar":
            return float(theta[-1])
        if m == "metric_short":
            return theta[:-1]
        if m == "metric_nan":
            return np.where(np.arange(theta.size) == theta.size - 1, np.nan, theta)
        if m == "metric_raise":
            raise IndexError("no tip")
        return theta


@fourdp.hookimpl
def fourdp_register_materials():
    return [BadGel]


@fourdp.hookimpl
def fourdp_register_terms():
    return [BadTerm]


@fourdp.hookimpl
def fourdp_register_metrics():
    return [BadAngle]
'''


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text(encoding="utf-8")
    assert old in text, f"{path.name} no longer holds {old!r}: update the corpus"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")


def bad_gel(d: Path) -> None:
    edit(d / "materials.toml", 'model = "hydrogel"', 'model = "bad_gel"')


def bad_term(d: Path) -> None:
    (d / "fig2b_forward.toml").write_text((d / "fig2b_forward.toml").read_text()
                                          + '\n[[terms]]\nkind = "bad_term"\n')


def bad_metric(d: Path) -> None:
    edit(d / "fig2_fixed.toml", 'metric = "bending_angle"', 'metric = "bad_angle"')


SIMULATE = ["--plugins", "bad.py", "simulate", "fig2b_forward.toml"]
DESIGN = ["--plugins", "bad.py", "design", "fig2_fixed.toml", "-o", "rec.h5"]
GEL = ("material 'gel'", 'model = "bad_gel"', "class BadGel")

#: id → (mistake, BAD_MODE, command, what the line names)
CORPUS = {
    "stimulus_strain returns a scalar": (
        bad_gel, "scalar", SIMULATE, GEL + ("stimulus_strain(t = 0 s)", "a scalar",
                                            "3 finite numbers")),
    "stimulus_strain returns 2 numbers": (
        bad_gel, "two", SIMULATE, GEL + ("stimulus_strain(t = 0 s)", "3 finite numbers")),
    "stimulus_strain returns 4 numbers": (
        bad_gel, "four", SIMULATE, GEL + ("stimulus_strain(t = 0 s)", "3 finite numbers")),
    "stimulus_strain returns a list with a string": (
        bad_gel, "list", SIMULATE, GEL + ("stimulus_strain(t = 0 s)", "'x'")),
    "stimulus_strain NaN at an output time": (
        bad_gel, "nan_at_output", SIMULATE, GEL + ("stimulus_strain(t = 10 s)", "nan")),
    "stimulus_strain NaN between output times": (
        bad_gel, "nan_between", SIMULATE, GEL + ("stimulus_strain(t = 2.", "nan")),
    "stimulus_strain raises": (
        bad_gel, "raise", SIMULATE, GEL + ("stimulus_strain(t = ", "raised ZeroDivisionError: "
                                           "u_inf / 0")),
    "stimulus_strain_rate infinite": (
        bad_gel, "rate_inf", SIMULATE, GEL + ("stimulus_strain_rate(t = ", "inf")),
    "moduli negative E": (
        bad_gel, "moduli_negative", SIMULATE, GEL + ("moduli(t = ", "E = -0.3", "> 0")),
    "moduli a scalar": (
        bad_gel, "moduli_scalar", SIMULATE, GEL + ("moduli(t = 0 s)", "a scalar 0.3",
                                                   "(E, nu, viscosity)")),
    "moduli NaN nu": (bad_gel, "moduli_nan", SIMULATE, GEL + ("moduli(t = ", "nu = nan")),
    "term residual of the wrong length": (
        bad_term, "term_short", SIMULATE, ("term 'bad_term'", "evaluate(u, t = ",
                                           "residual", "shape", "one per dof")),
    "term residual NaN": (
        bad_term, "term_nan", SIMULATE, ("term 'bad_term'", "evaluate(u, t = ", "residual R",
                                         "nan")),
    "term row index beyond the dofs": (
        bad_term, "term_index", SIMULATE, ("term 'bad_term'", "rows from 558 to 558",
                                           "[0, 558)")),
    "term negative col index": (
        bad_term, "term_negative_index", SIMULATE, ("term 'bad_term'", "cols from -1")),
    "term float indices": (
        bad_term, "term_float_index", SIMULATE, ("term 'bad_term'", "dtype float64",
                                                 "integer")),
    "term tangent value infinite": (
        bad_term, "term_vals_inf", SIMULATE, ("term 'bad_term'", "tangent values", "inf")),
    "term triplets of different lengths": (
        bad_term, "term_ragged", SIMULATE, ("term 'bad_term'", "one length")),
    "term returns only the residual": (
        bad_term, "term_residual_only", SIMULATE, ("term 'bad_term'", "(R, rows, cols, "
                                                   "values)")),
    "term raises": (
        bad_term, "term_raise", SIMULATE, ("term 'bad_term'", "raised KeyError")),
    "metric returns a scalar": (
        bad_metric, "metric_scalar", DESIGN, ("metric 'bad_angle'", "evaluate(positions of "
                                              "11 frames", "a scalar", "shape (11,)")),
    "metric returns one value too few": (
        bad_metric, "metric_short", DESIGN, ("metric 'bad_angle'", "shape (11,)")),
    "metric NaN in the last frame": (
        bad_metric, "metric_nan", DESIGN, ("metric 'bad_angle'", "nan at frame 10 of 11 "
                                           "(t = 20 s)")),
    "metric raises": (
        bad_metric, "metric_raise", DESIGN, ("metric 'bad_angle'", "raised IndexError: no tip")),
}


@pytest.fixture
def shipped(tmp_path, monkeypatch) -> Path:
    """The example files and the bad plugins in a directory of their own (cwd)."""
    for name in SHIPPED:
        shutil.copy(STUDIES / name, tmp_path / name)
    (tmp_path / "bad.py").write_text(BAD, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("FOURDP_PLUGINS", raising=False)
    return tmp_path


def snapshot(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*"))
            if p.is_file() and "__pycache__" not in p.parts}


@pytest.mark.parametrize("make, mode, args, names", CORPUS.values(), ids=CORPUS.keys())
def test_a_plugin_returning_nonsense_is_one_line_naming_it(shipped, make, mode, args, names):
    make(shipped)
    before = snapshot(shipped)
    result = CliRunner().invoke(studyctl, args, env={"BAD_MODE": mode})
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert 1 <= len(lines) <= 3, result.stderr
    errors = [ln for ln in lines if ln.startswith("error: ")]
    assert len(errors) == 1, result.stderr
    line = errors[0]
    assert line.startswith(f"error: {shipped / 'bad.py'}: "), line     # the plugin's file
    for name in names:
        assert name in line, (name, line)
    assert snapshot(shipped) == before


def test_the_same_plugins_behaving_run(shipped):
    """The corpus's plugins are fine without BAD_MODE: the errors are the modes'."""
    bad_gel(shipped)
    bad_term(shipped)
    result = CliRunner().invoke(studyctl, SIMULATE + ["--json"], env={"BAD_MODE": ""})
    assert result.exit_code == 0, result.output


def test_debug_shows_the_plugins_traceback(shipped):
    bad_gel(shipped)
    result = CliRunner().invoke(studyctl, ["--debug"] + SIMULATE, env={"BAD_MODE": "raise"})
    assert result.exit_code == 2
    assert "Traceback" in result.stderr and "ZeroDivisionError: u_inf / 0" in result.stderr


def test_a_delayed_material_names_the_stimulus_time(shipped):
    """With ``delay`` the plugin is asked at t − delay: the line says both."""
    bad_gel(shipped)
    edit(shipped / "materials.toml", "tau = 2.0", "tau = 2.0\ndelay = 1.0")
    result = CliRunner().invoke(studyctl, SIMULATE, env={"BAD_MODE": "nan_at_output"})
    assert result.exit_code == 2
    assert "stimulus_strain(t = 10 s; model time 11 s, delay 1 s)" in result.stderr \
        or "stimulus_strain(t = 11 s; model time 12 s, delay 1 s)" in result.stderr, \
        result.stderr


# -- the checks themselves -----------------------------------------------------------------

class Gel(fourdp.Material):
    """A material whose stimulus strain is a function; its rate is the base class's."""

    kind = "test_gel"

    def __init__(self, strain):
        super().__init__("g", E=1.0, nu=0.3)
        self._strain = strain

    def stimulus_strain(self, t):
        return self._strain(t)


def test_material_at_returns_the_checked_values():
    E, nu, c, eps, rate = plugin_checks.material_at(Gel(lambda t: [0.1, 0.2, 0.0]), 1.0)
    assert (E, nu, c) == (1.0, 0.3, 0.0)
    assert np.allclose(eps, [0.105, 0.22, 0.0]) and np.allclose(rate, 0.0)


def test_a_default_rate_of_a_bad_strain_names_the_inherited_method():
    """NaN only just after t: the central-difference rate (the base class's) is at fault."""
    gel = Gel(lambda t: np.full(3, np.nan if t > 1.0 else 0.1))
    with pytest.raises(PluginError) as exc:
        plugin_checks.material_at(gel, 1.0)
    msg = str(exc.value)
    assert "stimulus_strain_rate(t = 1 s) (inherited from fourdp.stimuli.materials.Material)" in msg
    assert msg.startswith(__file__)


def test_an_overridden_eigenstrain_is_checked_too():
    class Odd(Gel):
        def eigenstrain(self, t):
            return np.zeros(2), np.zeros(3)
    with pytest.raises(PluginError, match=r"eigenstrain\(t = 0 s\) returned \[0 0\]|"
                       r"eigenstrain\(t = 0 s\) returned \[0\. 0\.\]"):
        plugin_checks.material_at(Odd(lambda t: np.zeros(3)), 0.0)


def test_a_user_error_from_a_plugin_passes_unchanged():
    def strain(t):
        raise UserError("calibration table ends at 5 s", file="gel.csv")
    with pytest.raises(UserError) as exc:
        plugin_checks.material_at(Gel(strain), 6.0)
    assert not isinstance(exc.value, PluginError) and str(exc.value).startswith("gel.csv")


def test_metric_gradient_and_residual_shapes(tmp_path):
    spec = fourdp.load_model(ROOT / "tests" / "data" / "small.toml")
    model = spec.model
    P = model.mesh.X[None].repeat(3, axis=0)
    nn, dim = model.mesh.X.shape

    class M(fourdp.Metric):
        name = "m"

        def evaluate(self, positions, model):
            return np.zeros(len(positions))

        def gradient(self, positions, model):
            return np.zeros((nn, dim + 1))

        def residuals(self, positions, model):
            return np.array([0.0, np.inf])

        def residuals_gradient(self, positions, model):
            return np.zeros((3, nn, dim))

    m = M()
    assert plugin_checks.metric_call(m, "evaluate", P, model).shape == (3,)
    with pytest.raises(PluginError, match=rf"gradient.*shape \({nn}, {dim}\)"):
        plugin_checks.metric_call(m, "gradient", P, model)
    with pytest.raises(PluginError, match="residuals.*returned inf"):
        plugin_checks.metric_call(m, "residuals", P, model)
    with pytest.raises(PluginError, match=rf"shape \(2, {nn}, {dim}\)"):
        plugin_checks.metric_call(m, "residuals_gradient", P, model, rows=2)


def test_candidate_parameters_and_apply_are_checked():
    from fourdp.diagnose import Parameter

    class Cand:
        name = "odd"

        def __init__(self, params, out):
            self._params, self._out = params, out

        def parameters(self, ctx):
            return self._params

        def apply(self, data, values, ctx):
            return self._out(data)

    good = [Parameter("g", "mm/s²", 0.0, 2.0, 1.0)]
    assert candidates.candidate_parameters(Cand(good, dict), None) == good
    for params, match in (([], "non-empty list"), ("g", "non-empty list"),
                          ([good[0], good[0]], "name 'g' twice"),
                          ([Parameter("g", "", 0.0, 2.0, 3.0)], "lower <= start <= upper"),
                          ([Parameter("g", "", 0.0, np.inf, 1.0)], "finite")):
        with pytest.raises(PluginError, match=match) as exc:
            candidates.candidate_parameters(Cand(params, dict), None)
        assert "candidate 'odd' (class Cand): parameters(ctx)" in str(exc.value)
        assert str(exc.value).startswith(__file__)
    data = {"geometry": {}, "mesh": {}, "materials": {}}
    assert candidates.candidate_apply(Cand(good, lambda d: d), data, {"g": 1.0}, None) is data
    with pytest.raises(PluginError, match=r"apply\(data, \{g = 1\}, ctx\) returned None; it "
                       r"must return the model's tables"):
        candidates.candidate_apply(Cand(good, lambda d: None), data, {"g": 1.0}, None)
    with pytest.raises(PluginError, match="without mesh"):
        candidates.candidate_apply(Cand(good, lambda d: {"geometry": {}, "materials": {}}),
                                      data, {"g": 1.0}, None)

    def boom(d):
        raise RuntimeError("no such table")
    with pytest.raises(PluginError, match="apply.*raised RuntimeError: no such table"):
        candidates.candidate_apply(Cand(good, boom), data, {"g": 1.0}, None)


def test_a_plugin_file_loaded_from_a_path_is_named(tmp_path):
    """One-file plugins are not in sys.modules: their file comes from their functions."""
    (tmp_path / "p.py").write_text(textwrap.dedent('''
        import fourdp
        class G(fourdp.Material):
            kind = "g_file"
            def stimulus_strain(self, t):
                return 1.0
        @fourdp.hookimpl
        def fourdp_register_materials():
            return [G]
    '''))
    cls = fourdp.plugin_manager([tmp_path]).materials.get("g_file")
    assert plugin_checks.plugin_file(cls("x", E=1.0, nu=0.3)) == str(tmp_path / "p.py")


# -- plugin loading (item 7) ---------------------------------------------------------------

FOAM = '''
import fourdp

class Foam(fourdp.Material):
    kind = "foam"

@fourdp.hookimpl
def fourdp_register_materials():
    return [Foam]
'''

FORGOTTEN = '''
import fourdp

class Cork(fourdp.Material):
    kind = "cork"

def fourdp_register_materials():          # no @fourdp.hookimpl: pluggy never sees it
    return [Cork]
'''


@pytest.fixture
def myplugins(tmp_path, monkeypatch) -> Path:
    d = tmp_path / "myplugins"
    d.mkdir()
    (d / "foam.py").write_text(FOAM, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("FOURDP_PLUGINS", raising=False)
    return d


def listed(result) -> list[str]:
    import json
    assert result.exit_code == 0, result.output
    return [row["name"] for row in json.loads(result.stdout)["materials"]]


@pytest.mark.parametrize("args, env", [
    (["--plugins", "myplugins"], "{abs}"),                         # relative + absolute
    (["--plugins", "myplugins/foam.py"], "{abs}/foam.py"),
    (["--plugins", "myplugins", "--plugins", "./myplugins/foam.py"], ""),   # dir + its file
    (["--plugins", "myplugins/../myplugins"], "{abs}/"),
])
def test_one_plugin_file_reached_twice_is_loaded_once(myplugins, args, env):
    result = CliRunner().invoke(studyctl, args + ["plugins", "--json"],
                                env={"FOURDP_PLUGINS": env.format(abs=myplugins)})
    assert listed(result).count("foam") == 1


def test_a_study_naming_a_plugin_the_environment_loaded_too(myplugins, monkeypatch):
    """A study's ``plugins = [...]`` (resolved against the study) plus FOURDP_PLUGINS."""
    monkeypatch.setenv("FOURDP_PLUGINS", "myplugins")
    base = fourdp.plugin_manager()
    again = base.with_paths([myplugins / "foam.py", myplugins / ".." / "myplugins"])
    assert again is base and "foam" in base.materials


@pytest.mark.parametrize("args, env, field", [
    (["--plugins", "nope"], "", "--plugins"),
    ([], "nope", "FOURDP_PLUGINS"),
    ([], f"myplugins{__import__('os').pathsep}nope", "FOURDP_PLUGINS"),
    ([], "myplugins/foam.txt", "FOURDP_PLUGINS"),
])
def test_a_plugin_path_that_does_not_exist_is_refused_alike(myplugins, args, env, field):
    (myplugins / "foam.txt").write_text("not a plugin")
    result = CliRunner().invoke(studyctl, args + ["plugins"], env={"FOURDP_PLUGINS": env})
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and result.stdout == ""
    bad = env.split(__import__("os").pathsep)[-1] if env else "nope"
    assert lines[0] == (f"error: {bad}: field '{field}': not found: give a plugin directory "
                        "or a .py file"), lines[0]


def test_a_plugin_file_that_registers_no_hook_is_a_warning_naming_it(myplugins, caplog):
    """One warning line naming the file (on the fourdp.plugins logger: stderr when logging
    is not set up, as in studyctl), once per process; the rest loads."""
    import subprocess
    import sys
    cork = myplugins / "cork.py"
    cork.write_text(FORGOTTEN, encoding="utf-8")
    line = (f"warning: plugin file {cork.resolve()} registers no hook: no function in it is "
            "decorated @fourdp.hookimpl and named after a hook of fourdp.plugins.hookspecs (e.g. "
            "fourdp_register_materials); it adds nothing")
    with caplog.at_level("WARNING", logger="fourdp.plugins"):
        plugins = fourdp.plugin_manager([myplugins])
        fourdp.plugin_manager([myplugins]).with_paths([cork])
    assert plugins.warnings == [line] and "foam" in plugins.materials
    assert [r.getMessage() for r in caplog.records] == [line]
    studyctl_script = Path(sys.executable).parent / "studyctl"
    out = subprocess.run([str(studyctl_script), "--plugins", "myplugins", "plugins", "--json"], capture_output=True, text=True,
                         env={**__import__("os").environ, "FOURDP_PLUGINS": ""})
    assert out.returncode == 0, out.stderr
    assert out.stderr.strip().splitlines() == [line]
    assert "foam" in out.stdout and "cork" not in out.stdout
