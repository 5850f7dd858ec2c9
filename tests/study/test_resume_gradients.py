"""Resume of a gradient-optimiser, two-objective case: the journal holds every metric and
the sensitivities of each evaluation, so a resumed ``least_squares`` run replays them
instead of simulating, and its record equals an uninterrupted run's.

Reference: the same study run once, serially and uninterrupted (``two_reference``); the
optimiser is deterministic and replayed values are the journal's exact float64s, so the
optimum, every metric and every jacobian must agree (the optimum to 1e-9, the rest bit
for bit).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from fourdp.design.designfile import load_design
from fourdp.design.loop import DesignSimulator, design_simulator
from fourdp.study import load_study, open_study, run_study

from .conftest import same_results
from .test_resume import StopAfter

STUDIES = Path(__file__).resolve().parents[2] / "studies"

STUDY = """[study]
name = "two"
design = "design_two_metrics.toml"
executor = "serial"
"""


def make_two(path: Path, plugins) -> Path:
    """studies/design_two_metrics.toml (least_squares on chord and angle) on an 11 × 5
    mesh, as a one-case study; its targets (16.5 mm, 72°, set for 31 × 9) are replaced by
    the two metrics of a forward run at (l, h) = (36, 2.1) mm on this mesh, rounded to
    1e-3, so that the case can be reached (as in tests/design/test_multi_objective.py)."""
    path.mkdir(parents=True, exist_ok=True)
    for name in ("fig2c_forward.toml", "materials.toml", "calibrated.toml"):
        shutil.copy(STUDIES / name, path / name)
    design = (STUDIES / "design_two_metrics.toml").read_text()
    design = design.replace('optimizer = "least_squares"\n',
                            'optimizer = "least_squares"\n\n[design.set]\n'
                            '"mesh.nodes" = [11, 5]\n', 1)
    assert '"mesh.nodes" = [11, 5]' in design
    (path / "design_two_metrics.toml").write_text(design)
    at = design_simulator(load_design(path / "design_two_metrics.toml", plugins), plugins)
    targets = [round(float(m), 3) for m in at([36.0, 2.1]).metrics]
    for old, new in zip(("target = 16.5", "target = 72.0"), targets):
        design = design.replace(old, f"target = {new!r}", 1)
    (path / "design_two_metrics.toml").write_text(design)
    (path / "two.toml").write_text(STUDY)
    return path / "two.toml"


def targets_of(study: Path) -> np.ndarray:
    return np.array([o.target for o in load_design(study.with_name(
        "design_two_metrics.toml")).objectives])


@pytest.fixture(scope="module")
def two_reference(tmp_path_factory, plugins):
    study = make_two(tmp_path_factory.mktemp("two_reference"), plugins)
    result = run_study(load_study(study, plugins), output=study.parent / "runs" / "two.h5")
    assert result.exit_code == 0 and result.simulated > 4       # done: both targets met
    result.targets = targets_of(study)
    return result


def test_journal_and_record_hold_every_metric_and_the_jacobians(two_reference):
    """Every evaluation of the uninterrupted run has both metrics and, as least_squares
    asks for them, d(metrics)/dx, dJ/dx and the residual jacobian, with named dims, the
    metric names as coordinates and units; dJ/dx is the chain rule of the recorded
    metrics and jacobian, 2 Σ r_i/s_i dD_i/dx (independent of the optimiser)."""
    ds = open_study(two_reference.output)
    n = int(ds.iterations)
    assert list(ds.quantity.values) == ["chord_fixed", "bending_angle"]
    assert list(ds.quantity_unit.values) == ["mm", "deg"]
    assert ds.metrics.dims == ("iteration", "quantity")
    assert ds.metric_jacobian.dims == ("iteration", "quantity", "variable")
    assert ds.objective_gradient.dims == ("iteration", "variable")
    assert ds.residual_jacobian.dims == ("iteration", "residual", "variable")
    assert json.loads(ds.metric_jacobian.attrs["units"]) == [["mm/mm", "mm/mm"],
                                                             ["deg/mm", "deg/mm"]]
    assert ds.metrics.attrs["units"] == '["mm", "deg"]'
    m, jac = ds.metrics.values[:n], ds.metric_jacobian.values[:n]
    assert not np.isnan(m).any() and not np.isnan(jac).any()
    np.testing.assert_array_equal(ds.metric.values[:n], m[:, 0])
    r = m - two_reference.targets
    np.testing.assert_allclose(ds.objective_gradient.values[:n],
                               2.0 * np.einsum("iq,iqv->iv", r, jac), rtol=1e-12)
    np.testing.assert_allclose(ds.residuals.values[:n], r, rtol=0, atol=1e-12)


def test_interrupted_least_squares_case_replays_values_and_gradients(two_reference, plugins,
                                                                    tmp_path, monkeypatch):
    """Ctrl-C after three evaluations, then run again: only the evaluations the journal
    does not hold are simulated — counted at the simulator itself (the runner's own count
    skips re-simulated duplicates of journaled rows, so it cannot tell) — and the record
    equals the uninterrupted one."""
    study = make_two(tmp_path, plugins)
    out = tmp_path / "runs" / "two.h5"
    first = run_study(load_study(study, plugins), output=out, reporter=StopAfter(3))
    assert first.interrupted and first.simulated == 3
    runs = []
    simulate = DesignSimulator.__call__
    monkeypatch.setattr(DesignSimulator, "__call__",
                        lambda self, x, gradient=False: runs.append(gradient) or
                        simulate(self, x, gradient))
    second = run_study(load_study(study, plugins), output=out)
    assert second.exit_code == 0 and second.resumed == 1
    total = len(two_reference.record.cases[0].rows)
    assert len(runs) == total - 3 and all(runs)        # the journaled three: replayed
    assert second.simulated == total - 3 and second.record.cases[0].final["replayed"] == 3
    ref, got = open_study(two_reference.output), open_study(out)
    np.testing.assert_allclose(got.optimum.values, ref.optimum.values, rtol=0, atol=1e-9)
    assert same_results(got, ref) == []
    for name in ("metrics", "metric_jacobian", "objective_gradient", "residuals",
                 "residual_jacobian"):
        np.testing.assert_array_equal(got[name].values, ref[name].values, err_msg=name)


def test_a_record_without_metric_vectors_still_reads(two_reference, tmp_path):
    """A study record written before the metric vector and jacobians were kept (here: the
    reference with those datasets deleted) reads as before, without them."""
    old = tmp_path / "old.h5"
    shutil.copy(two_reference.output, old)
    with h5py.File(old, "r+") as f:
        for name in ("metrics", "metric_jacobian", "objective_gradient", "residuals",
                     "residual_jacobian"):
            del f["cases/0000"][name]
    ds = open_study(old)
    assert "metrics" not in ds and "quantity" not in ds.dims
    ref = open_study(two_reference.output)
    np.testing.assert_array_equal(ds.metric.values, ref.metric.values)
