"""``studyctl export``: the files meshio reads back hold the result's displacements to
round-off, the fields obey their closed forms (free swelling: E = ε⁴ᴰ = u + u²/2 and no
stress at rest; von Mises by its formula), the elements are VTK's (every mid-edge, face and
centre node where VTK's documented lists put it), and a time series has every frame."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np
import pytest

import fourdp
from fourdp.records.export import VTK_ORDER

ROOT = Path(__file__).resolve().parents[1]
STUDYCTL = Path(sys.executable).with_name("studyctl")
U = 0.05                                   # the free swelling strain of the tests


class Swelling(fourdp.Material):
    """A swelling ramped to U over 0.1 s, then held."""

    def stimulus_strain(self, t):
        return np.full(3, U * min(t / 0.1, 1.0))


def _free_swelling(tmp_path, dim: int, element: str):
    """A free block of one material swelling to U, long after the ramp (at rest): the
    result file and the model."""
    nodes = (5, 3) if dim == 2 else (5, 3, 3)
    kw = {} if dim == 2 else {"width": 2.0}
    mesh = fourdp.strip_mesh(6.0, [("gel", 2.0)], nodes=nodes, element=element, **kw)
    model = fourdp.Model(mesh, **({"plane": "stress"} if dim == 2 else {}))
    model.set_subregion("gel", Swelling("gel", E=1.0, nu=0.3, viscosity=0.01))
    path = tmp_path / f"free_{element}.h5"
    model.simulate(times=[0.0, 0.05, 0.1, 2.0, 4.0]).write(path)
    return path, model


def _model_file(tmp_path) -> tuple[Path, Path]:
    """tests/data/small.toml run by studyctl simulate (a clamped bilayer, quad9)."""
    out = tmp_path / "small.h5"
    subprocess.run([str(STUDYCTL), "simulate", str(ROOT / "tests" / "data" / "small.toml"),
                    "--output", str(out)], check=True, capture_output=True)
    return ROOT / "tests" / "data" / "small.toml", out


def test_xdmf_holds_the_results_displacements_and_the_free_strain_law(tmp_path):
    model_file, result = _model_file(tmp_path)
    run = subprocess.run([str(STUDYCTL), "export", str(result), "--out", str(tmp_path / "x")],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    ds = fourdp.open_result(result)
    with meshio.xdmf.TimeSeriesReader(str(tmp_path / "x" / "small_fields.xdmf")) as reader:
        points, cells = reader.read_points_cells()
        assert cells[0].type == "quad9" and len(cells[0].data) == ds["connectivity"].shape[0]
        assert np.allclose(points[:, :2], ds["reference_position"].values, atol=1e-12)
        assert reader.num_steps == ds["time"].size
        for k in range(reader.num_steps):
            t, point, cell = reader.read_data(k)
            assert t == pytest.approx(float(ds["time"][k]))
            assert np.allclose(point["displacement"][:, :2], ds["displacement"].values[k],
                               rtol=0, atol=1e-12)
            assert set(cell) >= {"material", "green_lagrange_strain", "free_strain",
                                 "pk2_stress", "cauchy_stress", "von_mises"}
            gel = cell["material"][0] == 1
            # hydrogel of small.toml: u(t) = 0.1 (1 − e^(−t/2 s)), ε⁴ᴰ = u + u²/2 (SPEC §2)
            u = 0.1 * (1.0 - np.exp(-t / 2.0))
            e4 = cell["free_strain"][0].reshape(-1, 3, 3)
            assert np.allclose(e4[gel, 0, 0], u + u * u / 2, rtol=1e-12, atol=1e-15)
            assert np.allclose(e4[~gel], 0.0)
            s = cell["cauchy_stress"][0].reshape(-1, 3, 3)
            vm = np.sqrt(0.5 * ((s[:, 0, 0] - s[:, 1, 1]) ** 2 + (s[:, 1, 1] - s[:, 2, 2]) ** 2
                                + (s[:, 2, 2] - s[:, 0, 0]) ** 2)
                         + 3 * (s[:, 0, 1] ** 2 + s[:, 1, 2] ** 2 + s[:, 0, 2] ** 2))
            assert np.allclose(cell["von_mises"][0], vm, rtol=1e-12, atol=1e-15)
    assert np.abs(vm).max() > 1e-3                       # the clamped bilayer is stressed


@pytest.mark.parametrize("dim, element", [(2, "quad9"), (2, "quad4"), (3, "hex8"),
                                          (3, "hex27")])
def test_free_swelling_at_rest_has_the_free_strain_and_no_stress(tmp_path, dim, element):
    from fourdp.records.export import frame_fields
    path, model = _free_swelling(tmp_path, dim, element)
    ds = fourdp.open_result(path)
    t, point, cell = frame_fields(ds, model)[-1]
    green = U + U * U / 2
    E = cell["green_lagrange_strain"]
    assert np.allclose(E[:, :dim, :dim], green * np.eye(dim), rtol=0, atol=1e-8)
    assert np.abs(cell["pk2_stress"]).max() < 1e-7 and np.abs(cell["von_mises"]).max() < 1e-7


@pytest.mark.parametrize("element, dim", [("quad9", 2), ("quad4", 2), ("hex8", 3),
                                          ("hex27", 3)])
def test_nodes_are_where_vtk_puts_them(element, dim):
    """VTK's lists (vtkBiQuadraticQuad, vtkTriQuadraticHexahedron): corners counter-
    clockwise from below, mid-edges on edges (0,1), (1,2), (2,3), (3,0), (4,5), (5,6),
    (6,7), (7,4), (0,4), (1,5), (2,6), (3,7), face centres x−, x+, y−, y+, z−, z+."""
    kw = {} if dim == 2 else {"width": 2.0}
    mesh = fourdp.strip_mesh(6.0, [("a", 2.0)], nodes=(5, 5) if dim == 2 else (5, 5, 5),
                             element=element, **kw)
    rng = np.random.default_rng(3)
    X = mesh.X + 0.05 * rng.standard_normal(mesh.X.shape)    # no symmetry to hide behind
    _, order = VTK_ORDER[element]
    P = X[mesh.conn[:, order]]
    if dim == 2:
        c = P[:, :4]
        area = 0.5 * np.sum(c[:, :, 0] * np.roll(c[:, :, 1], -1, axis=1)
                            - np.roll(c[:, :, 0], -1, axis=1) * c[:, :, 1], axis=1)
        assert np.all(area > 0)                               # counter-clockwise
        if element == "quad9":
            X0 = mesh.X[mesh.conn[:, order]]
            for m, (a, b) in enumerate([(0, 1), (1, 2), (2, 3), (3, 0)]):
                assert np.allclose(X0[:, 4 + m], (X0[:, a] + X0[:, b]) / 2)
            assert np.allclose(X0[:, 8], X0[:, :4].mean(axis=1))
        return
    c = P[:, :8]
    vol = np.einsum("ei,ei->e", np.cross(c[:, 1] - c[:, 0], c[:, 3] - c[:, 0]),
                    c[:, 4] - c[:, 0])
    assert np.all(vol > 0)                                    # 4–7 above 0–3, CCW
    if element == "hex27":
        X0 = mesh.X[mesh.conn[:, order]]
        edges = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4),
                 (0, 4), (1, 5), (2, 6), (3, 7)]
        for m, (a, b) in enumerate(edges):
            assert np.allclose(X0[:, 8 + m], (X0[:, a] + X0[:, b]) / 2), m
        faces = [(0, 3, 7, 4), (1, 2, 6, 5), (0, 1, 5, 4), (3, 2, 6, 7), (0, 1, 2, 3),
                 (4, 5, 6, 7)]
        for m, f in enumerate(faces):
            assert np.allclose(X0[:, 20 + m], X0[:, list(f)].mean(axis=1)), m
        assert np.allclose(X0[:, 26], X0[:, :8].mean(axis=1))


def test_vtu_series_lists_every_frame_in_a_pvd(tmp_path):
    model_file, result = _model_file(tmp_path)
    run = subprocess.run([str(STUDYCTL), "export", str(result), "--format", "vtu", "--out",
                          str(tmp_path / "v"), "--model", str(model_file)],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    ds = fourdp.open_result(result)
    sets = ET.parse(tmp_path / "v" / "small_fields.pvd").getroot().findall(".//DataSet")
    assert [float(s.get("timestep")) for s in sets] == pytest.approx(list(ds["time"].values))
    last = meshio.read(tmp_path / "v" / sets[-1].get("file"))
    assert last.cells[0].type == "quad9"
    assert np.allclose(last.point_data["displacement"][:, :2], ds["displacement"].values[-1],
                       atol=1e-12)
    assert last.cell_data["cauchy_stress"][0].shape == (ds["connectivity"].shape[0], 9)


def test_a_result_without_its_model_file_is_one_line(tmp_path):
    result, _ = _free_swelling(tmp_path, 2, "quad9")           # made here: no model file
    run = subprocess.run([str(STUDYCTL), "export", str(result)], capture_output=True, text=True)
    assert run.returncode == 2
    assert run.stderr.strip().count("\n") == 0 and "--model" in run.stderr
    other = tmp_path / "other.h5"
    other.write_bytes(b"not hdf5")
    run = subprocess.run([str(STUDYCTL), "export", str(other)], capture_output=True, text=True)
    assert run.returncode == 2 and "neither a simulation result" in run.stderr
    assert run.stderr.strip().count("\n") == 0


def test_the_readme_rendering_draws_the_exported_field(tmp_path):
    """docs/examples/render_export.py (the README's PNG) colours each element by the
    exported cell field of the last frame."""
    import importlib.util
    _, result = _model_file(tmp_path)
    subprocess.run([str(STUDYCTL), "export", str(result), "--out", str(tmp_path)], check=True,
                   capture_output=True)
    spec = importlib.util.spec_from_file_location("render_export",
                                                  ROOT / "docs" / "examples" / "render_export.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    xdmf = str(tmp_path / "small_fields.xdmf")
    drawn = example.render(xdmf, "von_mises", str(tmp_path / "vm.png"))
    with meshio.xdmf.TimeSeriesReader(xdmf) as reader:
        reader.read_points_cells()
        _, _, cell = reader.read_data(reader.num_steps - 1)
    assert np.array_equal(drawn, cell["von_mises"][0])
    assert (tmp_path / "vm.png").stat().st_size > 5000


def test_a_design_record_exports_every_evaluation_with_its_design_values(tmp_path):
    """Fig. 2(c) designed (studyctl design): one .vtu per evaluation, the as-printed part
    displaced to its final shape, its length, metric and objective on every element."""
    from fourdp.design.record import open_design
    record = tmp_path / "fig2c.h5"
    subprocess.run([str(STUDYCTL), "design", str(ROOT / "studies" / "fig2_fixed.toml"),
                    "--output", str(record), "--json"], check=True, capture_output=True)
    run = subprocess.run([str(STUDYCTL), "export", str(record), "--out", str(tmp_path / "d")],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    ds = open_design(record)
    sets = ET.parse(tmp_path / "d" / "fig2c_fields.pvd").getroot().findall(".//DataSet")
    assert [int(float(s.get("timestep"))) for s in sets] == list(ds["iteration"].values)
    for k, entry in enumerate(sets):
        m = meshio.read(tmp_path / "d" / entry.get("file"))
        assert m.cells[0].type == "quad9"
        assert np.allclose(m.points[:, :2], ds["as_printed_position"].values[k], atol=1e-12)
        assert np.allclose(m.points[:, :2] + m.point_data["displacement"][:, :2],
                           ds["final_position"].values[k], atol=1e-12)
        assert np.all(m.cell_data["length"][0] == ds["design_value"].values[k, 0])
        assert np.all(m.cell_data["metric"][0] == float(ds["metric"][k]))


def test_the_3d_gripper_exports_every_field_on_triquadratic_hexahedra(tmp_path):
    """studies/gripper3d_model.toml (hex27) on a coarse 13 × 11 × 5 grid: the XDMF series
    holds every field for every output time, the displacements to round-off."""
    from fourdp.design import paths
    from fourdp.records.export import export
    from fourdp.modelfile import build_model, read_model_data
    source = ROOT / "studies" / "gripper3d_model.toml"
    spec = build_model(paths.with_values(read_model_data(source), {"mesh.nodes": [13, 11, 5]},
                                         numbers_only=False), source)
    spec.model.simulate(spec.times, spec.options).write(tmp_path / "gripper.h5")
    ds = fourdp.open_result(tmp_path / "gripper.h5")
    xdmf, _ = export(ds, spec.model, tmp_path, "gripper")
    with meshio.xdmf.TimeSeriesReader(str(xdmf)) as reader:
        points, cells = reader.read_points_cells()
        assert cells[0].type == "hexahedron27"
        assert np.allclose(points, ds["reference_position"].values, atol=1e-12)
        assert reader.num_steps == ds["time"].size
        t, point, cell = reader.read_data(reader.num_steps - 1)
    assert np.allclose(point["displacement"], ds["displacement"].values[-1], atol=1e-12)
    for name in ("green_lagrange_strain", "free_strain", "pk2_stress", "cauchy_stress"):
        assert cell[name][0].shape == (len(cells[0].data), 9), name
    assert cell["von_mises"][0].shape == (len(cells[0].data),)
    assert np.abs(cell["cauchy_stress"][0]).max() > 0 and np.all(np.isfinite(cell["von_mises"][0]))


def test_a_study_record_exports_each_cases_evaluations_with_its_sweep_values(tmp_path):
    """Table 1 (studyctl run, 6 cases): per case a .pvd of its evaluations, the meshes of
    different h unpadded, each element carrying h and the target."""
    record = tmp_path / "t1.h5"
    subprocess.run([str(STUDYCTL), "run", str(ROOT / "studies" / "table1.toml"), "--output",
                    str(record), "--json"], capture_output=True)        # exit 4: one out of reach
    run = subprocess.run([str(STUDYCTL), "export", str(record), "--out", str(tmp_path / "s")],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    ds = fourdp.open_study(record)
    for i, h in enumerate(ds["h"].values):
        for j, target in enumerate(ds["target"].values):
            case = ds.isel(h=i, target=j)
            done = np.flatnonzero(~np.isnan(case["design_value"].values[:, 0]))
            pvd = tmp_path / "s" / f"t1_{case['case'].item()}_fields.pvd"
            sets = ET.parse(pvd).getroot().findall(".//DataSet")
            assert len(sets) == done.size
            m = meshio.read(pvd.parent / sets[-1].get("file"))
            n = m.points.shape[0]
            assert np.allclose(m.points[:, :2], case["as_printed_position"].values[done[-1]][:n])
            assert not np.isnan(m.points).any()
            assert np.all(m.cell_data["h"][0] == h) and np.all(m.cell_data["target"][0] == target)
            assert np.all(m.cell_data["length"][0] == case["design_value"].values[done[-1], 0])


def test_a_contact_term_exports_the_gap_of_every_node_it_watches(tmp_path):
    """small.toml with a rigid floor 0.3 mm below: gap_rigid_plane = (x − p)·n at every
    node (all watched), the part's current positions from the result."""
    text = (ROOT / "tests" / "data" / "small.toml").read_text(encoding="utf-8")
    model_file = tmp_path / "floor.toml"
    model_file.write_text(text + '\n[[terms]]\nkind = "rigid_plane"\npoint = [0.0, -0.3]\n'
                          'normal = [0.0, 1.0]\nstiffness = 50.0\n', encoding="utf-8")
    result = tmp_path / "floor.h5"
    subprocess.run([str(STUDYCTL), "simulate", str(model_file), "--output", str(result)],
                   check=True, capture_output=True)
    run = subprocess.run([str(STUDYCTL), "export", str(result), "--out", str(tmp_path / "x")],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    ds = fourdp.open_result(result)
    with meshio.xdmf.TimeSeriesReader(str(tmp_path / "x" / "floor_fields.xdmf")) as reader:
        reader.read_points_cells()
        _, point, _ = reader.read_data(reader.num_steps - 1)
    y = ds["position"].values[-1][:, 1]
    assert np.allclose(point["gap_rigid_plane"], y + 0.3, rtol=0, atol=1e-12)
    assert point["gap_rigid_plane"].min() < 0.05       # the tip comes down to the floor
