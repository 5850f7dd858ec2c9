"""Several objectives, metric constraints and scaled variables in design files, and the
two new studies run on coarse meshes.

References: study (a)'s optimum is checked by an independent forward run at it (both
metrics within their tolerances) and against nelder_mead's count of simulations to the
same tolerance; study (b)'s target is drawn by a forward run at a known fraction
vector φ*, so the optimum is known (misfit 0 at φ*).
"""

from __future__ import annotations

import dataclasses
import textwrap
from pathlib import Path

import numpy as np
import pytest

import fourdp
from fourdp.design import paths
from fourdp.design.designfile import load_design
from fourdp.design.loop import run_design
from fourdp.errors import UserError

STUDIES = Path(__file__).resolve().parents[2] / "studies"

TWO = f"""
[design]
name = "two"
model = '{STUDIES / "fig2c_forward.toml"}'
optimizer = "lbfgsb"
[design.set]
"mesh.nodes" = [11, 5]
[[design.objectives]]
metric = "chord_fixed"
target = 16.5
tolerance = 0.01
[[design.objectives]]
metric = "bending_angle"
target = 72.0
scale = 2.0
tolerance = 0.01
[[design.variables]]
path = "geometry.length"
bounds = [25.0, 50.0]
initial = 40.0
[[design.variables]]
path = "geometry.layers[1].thickness"
bounds = [1.0, 4.0]
initial = 3.0
"""


@pytest.fixture(scope="module")
def plugins():
    return fourdp.plugin_manager()


def write(tmp_path, text) -> Path:
    path = tmp_path / "design.toml"
    path.write_text(textwrap.dedent(text).lstrip("\n"))
    return path


def error_of(tmp_path, text) -> UserError:
    path = write(tmp_path, text)
    with pytest.raises(UserError) as exc:
        load_design(path)
    assert "\n" not in str(exc.value) and str(path) in str(exc.value)
    return exc.value


def test_objectives_load(tmp_path):
    spec = load_design(write(tmp_path, TWO))
    assert [(o.name, o.target, o.scale, o.tolerance) for o in spec.objectives] == \
        [("chord_fixed", 16.5, 1.0, 0.01), ("bending_angle", 72.0, 2.0, 0.01)]
    assert spec.metric_name == "chord_fixed" and spec.target == 16.5   # the first one


@pytest.mark.parametrize("old,new,field", [
    ('optimizer = "lbfgsb"', 'optimizer = "lbfgsb"\nmetric = "chord_fixed"', "metric"),
    ('optimizer = "lbfgsb"', 'optimizer = "lbfgsb"\n[[design.constraints]]\n'
     'metric = "displacement"\nupper = 3.0', "constraints"),
    ('optimizer = "lbfgsb"', 'optimizer = "slsqp"\n[[design.constraints]]\n'
     'metric = "displacement"', "constraints"),
    ("scale = 2.0", "scale = -1.0", "scale"),
    ('initial = 40.0', 'initial = 40.0\nscale = 0.0', "scale"),
    ('optimizer = "lbfgsb"', '[design.optimizer]\nname = "cmaes"\nexecutor = "threads"',
     "executor"),
])
def test_mistakes_are_one_line_naming_the_field(tmp_path, old, new, field):
    err = error_of(tmp_path, TWO.replace(old, new, 1))
    assert field in str(err)


def test_a_scaled_variable_sets_scale_times_its_value(plugins):
    """The material-distribution variables are fractions: u_inf = φ·u∞ in the model."""
    spec = load_design(STUDIES / "material_distribution.toml", plugins)
    v = spec.variables[3]
    assert v.scale == pytest.approx(0.30729739) and (v.lower, v.upper) == (0.0, 1.0)
    from fourdp.design.loop import design_simulator
    model = design_simulator(spec, plugins).model_at(np.full(8, 0.25)).model
    gel = next(m for m in model.materials if m.name == "seg3")
    assert gel.u_inf[0] == pytest.approx(0.25 * 0.30729739)


def test_study_a_reaches_both_targets_with_fewer_simulations(tmp_path, plugins):
    """Study (a) at 11 × 5, targets drawn at (l, h) = (36, 2.1) mm on this mesh (so
    reachable): least_squares meets chord and angle within 0.01 (a fresh forward run at
    its optimum confirms both), and needs at least 5× fewer simulations than nelder_mead
    to first meet the same tolerances."""
    counts = {}
    for opt in ("least_squares", "nelder_mead"):
        spec = load_design(write(tmp_path, TWO.replace('"lbfgsb"', f'"{opt}"')), plugins)
        ms = design_model(spec, plugins, [36.0, 2.1])
        r = ms.model.simulate(ms.times, ms.options)
        spec.objectives = [dataclasses.replace(o, target=round(float(
            o.metric.evaluate(r.positions, ms.model)[-1]), 3)) for o in spec.objectives]
        out = run_design(spec, plugins)
        assert out.reached, out.message
        tol = [o.tolerance for o in spec.objectives]
        counts[opt] = next(i + 1 for i, ev in enumerate(out.problem.history)
                           if out.problem.reached(ev, tol))
        if opt == "least_squares":
            ms = design_model(spec, plugins, out.x)
            r = ms.model.simulate(ms.times, ms.options)
            for o in spec.objectives:
                assert abs(o.metric.evaluate(r.positions, ms.model)[-1] - o.target) <= o.tolerance
    assert 5 * counts["least_squares"] <= counts["nelder_mead"]


def design_model(spec, plugins, x):
    from fourdp.modelfile import build_model
    values = {p: v.scale * xi for v, xi in zip(spec.variables, x) for p in v.paths}
    return build_model(paths.with_values(spec.model_data, values), spec.model_source, plugins)


def test_study_b_least_squares_recovers_the_known_distribution(plugins):
    """The same, solved by least_squares on the per-point signed distances: the study's
    0.02 mm tolerance within 20 simulations, and φ* itself (to 1e-3) at its stop."""
    spec, phi, target = _coarse_b(plugins)
    spec.optimizer = plugins.optimizers.get("least_squares")(max_evaluations=60)
    out = run_design(spec, plugins)
    first = next(i + 1 for i, ev in enumerate(out.problem.history) if ev.metric < 0.02)
    assert first <= 20 and out.reached
    assert np.abs(out.x - phi).max() < 1e-3


def _coarse_b(plugins):
    """Study (b) on 17 × 5 nodes with its target drawn at φ* on that mesh."""
    spec = load_design(STUDIES / "material_distribution.toml", plugins)
    spec.model_data = paths.with_values(spec.model_data, {"mesh.nodes": [17, 5]},
                                        numbers_only=False)
    phi = np.array([0.0, 0.9, 0.0, 0.0, 0.0, 0.6, 0.6, 0.0])
    ms = design_model(spec, plugins, phi)
    r = ms.model.simulate(ms.times, ms.options)
    bottom = ms.model.mesh.node_set("bottom")
    bottom = bottom[np.argsort(ms.model.mesh.X[bottom, 0])]
    target = plugins.metrics.get("shape_distance")(points=r.final[bottom])
    assert target.evaluate(r.positions, ms.model)[-1] < 1e-12      # φ* is the optimum
    spec.objectives[0] = type(spec.objectives[0])("shape_distance", target, 0.0, 1.0, 0.02)
    spec.metric = target
    return spec, phi, target


def test_study_b_gradients_recover_a_known_distribution(plugins):
    """Study (b) on 17 × 5 nodes (one element per segment), target drawn at φ* (misfit 0
    there): in ~25 simulations L-BFGS-B takes the misfit from > 10 mm at φ = 0.5 to below
    0.5 mm (the full run reaches the 0.02 mm tolerance after ~95: bench/sensitivities.py)."""
    spec, _, _ = _coarse_b(plugins)
    spec.optimizer = plugins.optimizers.get("lbfgsb")(max_evaluations=25)
    out = run_design(spec, plugins)
    assert out.problem.history[0].metric > 10.0
    assert out.metric < 0.5
    assert out.simulations <= 30              # maxfun ends after the last line search


def test_a_gradient_optimiser_on_the_paper_integrator_is_one_line(tmp_path, plugins):
    """Sensitivities need the implicit integrator: the error names the design file, the
    optimizer field and the cause."""
    path = write(tmp_path, TWO.replace('"mesh.nodes" = [11, 5]',
                                       '"mesh.nodes" = [11, 5]\n"solver.integrator" = "paper"'))
    spec = load_design(path, plugins)
    with pytest.raises(UserError) as exc:
        run_design(spec, plugins)
    msg = str(exc.value)
    assert str(path) in msg and "optimizer" in msg and "implicit" in msg and "\n" not in msg
