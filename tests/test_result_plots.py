"""``studyctl plot`` on a simulation result: the frames drawn are the ones asked for, the
colours are the elements' own values, the animation holds every output frame, and a 3D
result is drawn too; mistakes are one line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import fourdp
from fourdp.errors import UserError
from fourdp.viz.result_plots import element_field, frames_at, tip_names

ROOT = Path(__file__).resolve().parents[1]
STUDYCTL = Path(sys.executable).with_name("studyctl")


@pytest.fixture(scope="module")
def result_file(tmp_path_factory):
    """tests/data/small.toml (a clamped 20 mm bilayer) at 6 output times, 0–1 s."""
    out = tmp_path_factory.mktemp("plot") / "small.h5"
    spec = fourdp.load_model(ROOT / "tests" / "data" / "small.toml", fourdp.plugin_manager())
    result = spec.model.simulate(np.linspace(0.0, 1.0, 6), spec.options)
    result.write(out)
    return out, result


def test_frames_are_the_nearest_output_times_and_default_to_a_spread(result_file):
    ds = fourdp.open_result(result_file[0])
    assert frames_at(ds, [0.0, 0.41, 1.0]) == [0, 2, 5]
    assert frames_at(ds, None) == [0, 2, 3, 5]          # four, first and last included
    with pytest.raises(UserError, match="outside the result's times"):
        frames_at(ds, [2.0])


def test_element_colours_are_each_elements_mean_displacement(result_file):
    path, result = result_file
    ds = fourdp.open_result(path)
    conn = result.model.mesh.conn
    u = np.linalg.norm(result.positions[4] - result.model.mesh.X, axis=1)
    assert np.allclose(element_field(ds, "displacement", 4), u[conn].mean(axis=1),
                       rtol=0, atol=1e-12)
    assert np.array_equal(element_field(ds, "material", 0), result.model.element_material)
    assert {"right_top", "right_bottom", "left_top", "left_bottom"} <= set(tip_names(ds))


def test_plot_writes_the_shapes_the_trajectories_and_an_animation_of_every_frame(
        result_file, tmp_path):
    run = subprocess.run([str(STUDYCTL), "plot", str(result_file[0]), "--outdir", str(tmp_path),
                          "--times", "0,1", "--field", "material", "--animate",
                          str(tmp_path / "small.gif")], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    for name in ("small_shapes.png", "small_trajectories.png"):
        with Image.open(tmp_path / name) as im:
            assert im.size[0] > 300 and im.size[1] > 200
    with Image.open(tmp_path / "small.gif") as gif:
        assert gif.n_frames == 6                          # every output time
    assert "(6 frames)" in run.stdout


def test_a_3d_result_is_drawn(tmp_path):
    mesh = fourdp.strip_mesh(6.0, [("a", 1.0), ("b", 1.0)], nodes=(5, 3, 3), element="hex8",
                             width=2.0)
    model = fourdp.Model(mesh)
    model.set_subregion("a", fourdp.Material("a", E=10.0, nu=0.3))

    class Swelling(fourdp.Material):
        def stimulus_strain(self, t):
            return np.full(3, 0.02 * t)
    model.set_subregion("b", Swelling("b", E=1.0, nu=0.4, viscosity=0.01))
    model.simulate(times=[0.0, 0.5, 1.0]).write(tmp_path / "box.h5")
    run = subprocess.run([str(STUDYCTL), "plot", str(tmp_path / "box.h5")],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "box_shapes.png").stat().st_size > 1000


@pytest.mark.parametrize("args, words", [
    (["--animate", "out.txt"], ("--animate", ".gif or .mp4")),
    (["--times", "5"], ("--times", "outside")),
    (["--times", "a,b"], ("--times", "numbers")),
])
def test_a_mistake_is_one_line(result_file, tmp_path, args, words):
    run = subprocess.run([str(STUDYCTL), "plot", str(result_file[0]), "--outdir", str(tmp_path),
                          *args], capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and all(w in lines[0] for w in words), run.stderr


def test_times_on_a_design_record_is_a_mistake(tmp_path):
    design = ROOT / "studies" / "fig2_fixed.toml"
    record = tmp_path / "d.h5"
    subprocess.run([str(STUDYCTL), "design", str(design), "--output", str(record), "--json"],
                   capture_output=True, text=True, check=True)
    run = subprocess.run([str(STUDYCTL), "plot", str(record), "--times", "1"],
                         capture_output=True, text=True)
    assert run.returncode == 2 and "design record" in run.stderr
    ok = subprocess.run([str(STUDYCTL), "plot", str(record)], capture_output=True, text=True)
    assert ok.returncode == 0 and (tmp_path / "d_convergence.png").exists()
