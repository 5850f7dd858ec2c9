"""The gripper grasp (issue 18, item 4): the paper's EAP fingers close on a rigid cylinder
with Coulomb friction, the cylinder is pulled out along them, and the peak force they
resist it with — the holding force — is designed for (studies/gripper_grasp*.toml).

Checked here on a coarser mesh (21 × 11 per finger): equilibrium — the holder's clamp
reactions carry what the contact terms put on the fingers (the constraints' reactions
against the penalty forces, two code paths); the friction bound — the
friction the object feels never exceeds μ × the normal force; the figure's arrows sum
to the obstacle's force; and a design for a holding force reaches it.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

import fourdp
from fourdp.design.designfile import load_design
from fourdp.design.loop import design_simulator, run_design
from fourdp.design.record import open_design
from fourdp.modelfile import build_model, read_model_data

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "studies" / "gripper_grasp_model.toml"
COARSE = [21, 11]
MU = 0.5


@pytest.fixture(scope="module")
def grasp():
    plugins = fourdp.plugin_manager()
    data = read_model_data(MODEL)
    data["mesh"]["nodes"] = COARSE
    spec = build_model(data, MODEL, plugins)
    result = spec.model.simulate(spec.times, spec.options)
    return spec.model, result, plugins


def test_the_holder_carries_what_the_object_puts_on_the_fingers(grasp):
    model, result, _ = grasp
    u, t = result.displacements[-1].ravel(), float(result.times[-1])
    contact = sum(term.evaluate(u, t)[0] for term in model.terms).reshape(-1, 2)
    on_fingers = -contact.sum(axis=0)                  # what the terms push them with
    clamp = result.reactions.reshape(-1, 2).sum(axis=0)
    assert np.linalg.norm(on_fingers) > 0.05           # N: the grasp holds something
    # the reactions (what the supports carry) come from the residual one Newton update
    # before the converged state, so they agree to the Newton tolerance, not round-off
    assert clamp == pytest.approx(on_fingers, abs=1e-4 * np.linalg.norm(on_fingers))


def test_friction_never_exceeds_mu_times_the_normal_force(grasp):
    model, _, _ = grasp
    obstacle = model.terms[0]
    assert obstacle.kind == "rigid_circle" and obstacle.mu == MU
    pulled = [e for e in obstacle.history if e["time"] > 90.0]
    assert pulled and all(np.linalg.norm(e["friction_force"]) <= MU * e["normal_force"]
                          * (1 + 1e-9) for e in pulled)
    assert pulled[-1]["slipping"].size > 0 and pulled[-1]["sticking"].size == 0
    peak = max(e["force"][0] for e in obstacle.history)          # on the fingers, along x
    metric = fourdp.plugin_manager().metrics.get("obstacle_force")()
    assert metric.evaluate(np.zeros((1, 1, 2)), model)[0] == pytest.approx(peak, rel=1e-12)


def test_the_grasp_figure_draws_the_contact_forces(tmp_path):
    path = ROOT / "docs" / "examples" / "render_grasp.py"
    spec = importlib.util.spec_from_file_location("render_grasp", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.render(str(MODEL), str(tmp_path / "grasp.png"), nodes=COARSE)
    assert (tmp_path / "grasp.png").stat().st_size > 20_000
    assert out["nodes_in_contact"] >= 4
    assert out["arrows_sum_N"] == pytest.approx(out["contact_force_N"], rel=1e-12)
    assert out["holding_force_N"] > 0.05


def test_a_design_reaches_a_holding_force(tmp_path):
    """The shortest finger for 0.06 N (1.5 × a 4 g object): bracketed on [22, 32] mm."""
    design = tmp_path / "grasp.toml"
    design.write_text((ROOT / "studies" / "gripper_grasp_design.toml").read_text()
                      .replace('model = "gripper_grasp_model.toml"',
                               f'model = "{MODEL.as_posix()}"')
                      .replace("target = 0.0736", "target = 0.06")
                      .replace('"time.frames" = 2', f'"time.frames" = 2\n"mesh.nodes" = {COARSE}'),
                      encoding="utf-8")
    plugins = fourdp.plugin_manager()
    spec = load_design(design, plugins)
    outcome = run_design(spec, plugins, tmp_path / "grasp.h5")
    assert outcome.reached
    assert outcome.metric == pytest.approx(0.06, abs=2e-4)
    assert 22.0 < outcome.x[0] < 28.0
    # every evaluation recorded the grasp at its peak beside the holding force: the object
    # pulled part of its 3 mm, and squeezed at least as hard as the hold needs (F ≤ μN + N:
    # friction plus the normal forces' components along the pull where the fingers wrap)
    ds = open_design(tmp_path / "grasp.h5")
    names = list(ds.quantity.values)
    assert names == ["obstacle_force", "obstacle_travel", "obstacle_normal_force",
                     "obstacle_slipping"]
    assert list(ds.quantity_role.values) == ["objective"] + ["recorded"] * 3
    m = ds.metrics.values
    force, travel, normal, slipping = m.T
    assert np.all((travel > 0) & (travel < 3.0))
    assert np.all(force <= (MU + 1) * normal * (1 + 1e-9)) and np.all(normal > 0)
    assert np.all(slipping == np.round(slipping)) and np.all(slipping >= 0)


def _hold(weight: float):
    """studies/gripper_hold_model.toml (coarser mesh) with the object's weight (N)."""
    data = read_model_data(ROOT / "studies" / "gripper_hold_model.toml")
    data["mesh"]["nodes"] = COARSE
    data["terms"][0]["load"] = [[90.0, 0.0, 0.0], [93.0, weight, 0.0]]
    spec = build_model(data, ROOT / "studies" / "gripper_hold_model.toml", fourdp.plugin_manager())
    return spec.model, spec


def test_a_free_5g_object_is_held_by_the_contact_alone():
    """The object let go at 90 s, a free body with its 5 g weight (0.049 N): held — the
    contact carries exactly its weight, it sags along the fingers a fraction of a mm, it
    does not move sideways (the fingers are mirror images), and no node's friction passes
    μ × its normal force."""
    W = 0.00981 * 5
    model, spec = _hold(W)
    model.simulate(spec.times, spec.options)
    last = model.terms[0].history[-1]
    assert last["force"] == pytest.approx([W, 0.0], abs=1e-9 * W)    # on the fingers
    assert 0.0 < last["offset"][0] < 1.0 and abs(last["offset"][1]) < 1e-9
    assert np.linalg.norm(last["friction_force"]) <= MU * last["normal_force"] * (1 + 1e-9)


def test_a_free_20g_object_is_lost_where_its_weight_passes_the_hold():
    """With 20 g (0.196 N, ramped over 3 s) there is no equilibrium once the weight passes
    what the grasp holds: the run stops there, saying so, at a weight above the 5 g that
    is held and below the 20 g."""
    heavy = 0.00981 * 20
    model, spec = _hold(heavy)
    with pytest.raises(fourdp.SolverError, match="nothing holds the free body") as lost:
        model.simulate(spec.times, spec.options)
    lost_at = heavy * (lost.value.time - 90.0) / 3.0
    assert 0.00981 * 5 < lost_at < heavy


def test_a_second_design_variable_sets_the_object_deeper_for_a_stronger_grasp(tmp_path):
    """studies/gripper_grasp_depth_design.toml (coarser mesh; CMA-ES with a budget of 4,
    which it spends as two generations of 4): finger length and the object's distance
    from the holder, for the largest holding force (a target beyond reach, so "not
    reached"). The record keeps both variables (mm) per evaluation; the object moved in
    the model (the field ``terms[0].center[0]``); and the best grasp found holds more
    than the same finger with the object where the one-variable study puts it (24 mm; a
    separate simulation)."""
    design = tmp_path / "depth.toml"
    design.write_text((ROOT / "studies" / "gripper_grasp_depth_design.toml").read_text()
                      .replace('model = "gripper_grasp_model.toml"',
                               f'model = "{MODEL.as_posix()}"')
                      .replace("population = 6, max_evaluations = 48",
                               'population = 4, max_evaluations = 4, executor = "serial"')
                      .replace('"time.frames" = 2', f'"time.frames" = 2\n"mesh.nodes" = {COARSE}'),
                      encoding="utf-8")
    plugins = fourdp.plugin_manager()
    spec = load_design(design, plugins)
    outcome = run_design(spec, plugins, tmp_path / "depth.h5")
    ds = open_design(tmp_path / "depth.h5")
    assert list(ds.variable.values) == ["length", "center[0]"]
    assert json.loads(ds.variable.attrs["units"]) == ["mm", "mm"]
    assert ds.sizes["iteration"] == outcome.simulations >= 4 and not outcome.reached
    l, a = outcome.x
    assert 22.0 <= l <= 32.0 and 10.0 <= a <= 28.0
    sim = design_simulator(spec, plugins)
    assert sim.model_at([l, a]).model.terms[0].center[0] == pytest.approx(a)
    at_24 = sim([l, 24.0]).metrics[0]
    assert outcome.metric == pytest.approx(ds.metric.values.max()) and outcome.metric > at_24
