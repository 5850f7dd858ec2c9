"""Algorithm 1 end to end on a coarse real model (studies/fig2b_forward.toml copied into
tmp_path, 11 × 5 nodes, two output frames): optimisers agree, an unreachable target is
reported as such with the closest design, and the HDF5 record holds every simulation.

Reference for (a): the target chord is the metric SIMULATED at L* = 29 mm, so the optimum
is known — L* — and the chord is monotonic in L on [20, 40] mm for this strip (it curls
less than a half turn there; checked below at the bounds and L*).
"""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest

import fourdp
from fourdp.design.designfile import load_design
from fourdp.design.loop import design_simulator, run_design
from fourdp.design.record import open_design

STUDIES = Path(__file__).resolve().parents[2] / "studies"
L_STAR = 29.0
NODES = (11, 5)

DESIGN = """
[design]
name = "{name}"
model = "fig2b_forward.toml"
metric = "chord_length"
target = {target!r}
tolerance = {tolerance!r}
optimizer = "{optimizer}"

[design.set]
"mesh.nodes" = [{nx}, {ny}]
"time.frames" = 2

[[design.variables]]
path = "geometry.length"
bounds = [{lo!r}, {hi!r}]
"""


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("loop")
    for name in ("fig2b_forward.toml", "materials.toml", "calibrated.toml"):
        if (STUDIES / name).exists():
            shutil.copy(STUDIES / name, d / name)
    return d


@pytest.fixture(scope="module")
def plugins():
    return fourdp.plugin_manager()


def design(workdir, plugins, name, target, optimizer="bounded_scalar", bounds=(20.0, 40.0),
           tolerance=1e-3):
    path = workdir / f"{name}.toml"
    path.write_text(textwrap.dedent(DESIGN.format(
        name=name, target=float(target), tolerance=tolerance, optimizer=optimizer,
        nx=NODES[0], ny=NODES[1], lo=bounds[0], hi=bounds[1])).lstrip())
    return load_design(path, plugins)


@pytest.fixture(scope="module")
def target(workdir, plugins):
    """The chord the coarse model predicts at L* (and at the bounds, to check the bracket)."""
    spec = design(workdir, plugins, "probe", 0.0)
    simulate = design_simulator(spec, plugins)
    values = {x: simulate([x]).metrics[0] for x in (20.0, L_STAR, 40.0)}
    assert values[20.0] < values[L_STAR] < values[40.0]      # monotonic here: a bracket
    return values[L_STAR]


@pytest.fixture(scope="module")
def runs(workdir, plugins, target):
    out = {}
    for opt in ("bounded_scalar", "bracket_root"):
        spec = design(workdir, plugins, f"inside_{opt}", target, optimizer=opt)
        rec = workdir / f"{opt}.h5"
        out[opt] = (spec, run_design(spec, plugins, record_path=rec), rec)
    return out


def test_bounded_scalar_and_bracket_root_agree(runs, target):
    """Both find L* (whose simulated chord is the target) within 0.01 mm, both reach the
    target within its tolerance, and root bracketing needs fewer simulations (SPEC §3)."""
    (_, a, _), (_, b, _) = runs["bounded_scalar"], runs["bracket_root"]
    for out in (a, b):
        assert out.reached and out.converged
        assert abs(out.metric - target) <= 1e-3
        assert abs(out.x[0] - L_STAR) < 0.01
        assert out.simulations == out.problem.simulations == len(out.problem.history)
    assert abs(a.x[0] - b.x[0]) < 0.01
    assert b.simulations < a.simulations, (b.simulations, a.simulations)
    assert "root bracketed" in b.message


def test_target_out_of_reach(workdir, plugins):
    """A 10–20 mm strip cannot close (chord 0): reached is False and the message names
    the bounds, the closest design (the shortest strip) and its metric."""
    spec = design(workdir, plugins, "unreachable", 0.0, bounds=(10.0, 20.0), tolerance=0.01)
    out = run_design(spec, plugins)
    assert not out.reached
    assert out.best is min(out.problem.history, key=lambda e: e.objective)
    assert out.x[0] == pytest.approx(10.0, abs=1e-3)
    assert out.metric == out.best.metric > 5.0                # far from a ring
    summary = out.summary(spec)
    assert summary["reached"] is False and summary["converged"] is False
    msg = out.message
    assert "out of reach" in msg and "geometry.length in [10, 20]" in msg
    assert f"length = {out.x[0]:.6g}" in msg
    assert f"chord_length = {out.metric:.6g}" in msg


def test_record_file(runs):
    """The record (one row per simulation) opens as a Dataset with dims iteration /
    variable / node / axis and the units of fourdp.schema in attrs."""
    spec, out, rec = runs["bracket_root"]
    ds = open_design(rec)
    n = out.simulations
    n_el = ((NODES[0] - 1) // 2) * ((NODES[1] - 1) // 2)          # quad9 elements
    assert dict(ds.sizes) == {"iteration": n, "variable": 1, "node": NODES[0] * NODES[1],
                              "axis": 2, "element": n_el, "local_node": 9, "quantity": 1}
    assert ds["design_value"].dims == ("iteration", "variable")
    assert ds["final_position"].dims == ("iteration", "node", "axis")
    assert ds["metric"].dims == ("iteration",)
    assert ds["final_position"].attrs["units"] == "mm"
    assert ds["as_printed_position"].attrs["units"] == "mm"
    assert ds["metric"].attrs["units"] == "mm" and ds["wall_time"].attrs["units"] == "s"
    assert list(ds["variable"].values) == ["length"]
    assert list(ds["axis"].values) == ["x", "y"]
    hist = out.problem.history
    assert ds["design_value"].values[:, 0] == pytest.approx([e.x[0] for e in hist])
    assert ds["metric"].values == pytest.approx([e.metric for e in hist])
    np.testing.assert_array_equal(ds["metrics"].sel(quantity="chord_length"), ds["metric"])
    assert ds["metrics"].attrs["units"] == "mm" and "metric_jacobian" not in ds  # no gradients
    assert ds["objective"].values == pytest.approx([e.objective for e in hist])
    assert ds["final_position"].values[-1] == pytest.approx(hist[-1].positions)
    # each row's as-printed strip is that row's design: its length is the design value
    printed = ds["as_printed_position"].values
    assert np.ptp(printed[:, :, 0], axis=1) == pytest.approx(ds["design_value"].values[:, 0])
    assert np.all(ds["steps"].values > 0)
    assert ds.attrs["metric_name"] == "chord_length" and ds.attrs["optimizer"] == "bracket_root"
    assert ds.attrs["target"] == spec.target and bool(ds.attrs["reached"]) is True
    assert int(ds.attrs["simulations"]) == n
    assert "[design]" in ds.attrs["design_file"]
