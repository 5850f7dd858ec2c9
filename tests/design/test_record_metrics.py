"""Every metric and the sensitivities in the design record, in ``studyctl design``'s table,
and replayed by a seeded design problem.

References: the analytic two-metric problem of test_gradient_optimizers (an uninterrupted
run of the same optimiser is the reference of a seeded one); for the finite-element
design, a fresh forward run at the recorded point (the metrics) and central differences
of two forward runs (the recorded jacobian).
"""

from __future__ import annotations

import re
import shutil

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

import fourdp
from fourdp.cli import studyctl
from fourdp.design.designfile import load_design
from fourdp.design.record import OPTIONAL_ROWS, open_design

from .test_gradient_optimizers import optimizer, two_metric_problem
from .test_multi_objective import TWO, design_model, write


@pytest.fixture(scope="module")
def plugins():
    return fourdp.plugin_manager()


@pytest.mark.parametrize("name", ["lbfgsb", "slsqp", "least_squares"])
def test_a_seeded_gradient_optimiser_retraces_its_run_without_simulating(name):
    """Seeded with the first four evaluations of an uninterrupted run (metrics and
    jacobians), the same optimiser simulates only the rest and ends at the same point."""
    ref = two_metric_problem()
    x_ref = optimizer(name).run(ref).x
    assert len(ref.history) > 4
    p = two_metric_problem()
    p.seed(ref.history[:4])
    x = optimizer(name).run(p).x
    assert p.simulate.calls == len(ref.history) - 4 and p.replayed == 4
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12)
    for a, b in zip(p.history, ref.history):
        np.testing.assert_array_equal(a.gradient, b.gradient)


def test_a_point_recorded_without_then_with_its_jacobian_replays_in_that_order():
    """A value first, then the same point's gradient (two simulations in the original run):
    both come from the seeds; a gradient request never takes a record without one."""
    ref = two_metric_problem()
    x = np.array([1.3, 0.4])
    ref.evaluate(x)
    ref.value_and_gradient(x)
    p = two_metric_problem()
    p.seed(ref.history)
    p.evaluate(x)
    assert p.value_and_gradient(x)[1] == pytest.approx(ref.history[1].gradient)
    assert p.simulate.calls == 0 and p.replayed == 2 and len(p.history) == 2
    q = two_metric_problem()                         # seeded with the value only
    q.seed(ref.history[:1])
    q.value_and_gradient(x)
    assert q.simulate.calls == 1 and q.replayed == 0


def reachable(tmp_path, plugins, opt="least_squares"):
    """The two-objective design of test_multi_objective on 11 × 5 with targets drawn by a
    forward run at (l, h) = (36, 2.1) mm (rounded to 1e-3), so that they can be met."""
    spec = load_design(write(tmp_path, TWO.replace('"lbfgsb"', f'"{opt}"')), plugins)
    ms = design_model(spec, plugins, [36.0, 2.1])
    r = ms.model.simulate(ms.times, ms.options)
    text = (tmp_path / "design.toml").read_text()
    for o in spec.objectives:
        t = round(float(o.metric.evaluate(r.positions, ms.model)[-1]), 3)
        text = text.replace(f"target = {o.target!r}", f"target = {t!r}", 1)
    (tmp_path / "design.toml").write_text(text)
    return tmp_path / "design.toml"


def test_design_command_shows_every_metric_and_records_the_jacobians(tmp_path, plugins):
    path = reachable(tmp_path, plugins)
    rec = tmp_path / "rec.h5"
    result = CliRunner(env={"COLUMNS": "200"}).invoke(studyctl, ["design", str(path),
                                                                  "-o", str(rec)])
    assert result.exit_code == 0, result.output
    assert "chord_fixed (mm)" in result.output and "bending_angle (deg)" in result.output
    assert re.search(r"chord_fixed = [\d.]+ mm \(target [\d.]+\), "
                     r"bending_angle = [\d.]+ deg \(target [\d.]+\)", result.output)
    ds = open_design(rec)
    assert list(ds.quantity.values) == ["chord_fixed", "bending_angle"]
    assert ds.metric_jacobian.dims == ("iteration", "quantity", "variable")
    assert ds.metric_jacobian.attrs["units"] == '[["mm/mm", "mm/mm"], ["deg/mm", "deg/mm"]]'
    assert ds.objective_gradient.attrs["units"] == "1/mm"
    # the last row's metrics and jacobian, against forward runs at (and around) its point
    spec = load_design(path, plugins)
    x = ds.design_value.values[-1]

    def metrics(at):
        ms = design_model(spec, plugins, at)
        r = ms.model.simulate(ms.times, ms.options)
        return np.array([o.metric.evaluate(r.positions, ms.model)[-1] for o in spec.objectives])

    np.testing.assert_allclose(ds.metrics.values[-1], metrics(x), rtol=1e-12)
    # whole runs on their own adaptive steps: the step choice's dependence (~1e-4 here)
    # rides on the differences, so the jacobian is compared as a whole
    h = np.array([1e-3, 1e-4])
    fd = np.column_stack([(metrics(x + e) - metrics(x - e)) / (2 * hk)
                          for hk, e in zip(h, np.diag(h))])
    jac = ds.metric_jacobian.values[-1]
    assert np.linalg.norm(jac - fd) <= 2e-3 * np.linalg.norm(fd), (jac, fd)


def test_a_design_record_without_metric_vectors_still_reads(tmp_path, plugins):
    """A record written before the metric vector and jacobians were kept (a new one with
    those datasets deleted) reads as before, without them."""
    spec = load_design(write(tmp_path, TWO.replace(
        'optimizer = "lbfgsb"', '[design.optimizer]\nname = "nelder_mead"\nmax_evaluations = 3')),
        plugins)
    rec = tmp_path / "rec.h5"
    from fourdp.design.loop import run_design
    out = run_design(spec, plugins, rec)
    new = open_design(rec)
    assert list(out.summary(spec)["metrics"]) == ["chord_fixed", "bending_angle"]
    assert "metrics" in new and "metric_jacobian" not in new       # no gradients asked
    old = tmp_path / "old.h5"
    shutil.copy(rec, old)
    with h5py.File(old, "r+") as f:
        for name in OPTIONAL_ROWS.values():
            if name in f["design"]:
                del f["design"][name]
    ds = open_design(old)
    assert "metrics" not in ds and "quantity" not in ds.dims
    np.testing.assert_array_equal(ds.metric.values, new.metrics.values[:, 0])
