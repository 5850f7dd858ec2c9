"""The model-file loader: what it builds, how includes merge, where errors point."""

from pathlib import Path

import tomllib

import numpy as np
import pytest

import fourdp
from fourdp.modelfile import build_model, load_model, read_model_data

STUDIES = Path(__file__).resolve().parents[1] / "studies"

GEOMETRY = """\
[model]
name = "small"
[geometry]
length = 20.0
layers = [ { name = "tpu", thickness = 1.0, material = "tpu" },
           { name = "gel", thickness = 1.0, material = "gel" } ]
[mesh]
nodes = [11, 5]
"""
MATERIALS = """\
[materials.tpu]
model = "elastomer"
E = 12.0
nu = 0.3
[materials.gel]
model = "hydrogel"
E = 0.3
nu = 0.45
u_inf = 0.1
tau = 2.0
"""
TIME = """\
[time]
end = 1.0
frames = 3
"""
SMALL = GEOMETRY + MATERIALS + TIME


@pytest.fixture(scope="module")
def plugins():
    return fourdp.plugin_manager()


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_fig2b_file_builds_the_papers_bilayer(plugins):
    spec = load_model(STUDIES / "fig2b_forward.toml", plugins)
    mesh = spec.model.mesh
    assert spec.name == "fig2b_forward"
    assert mesh.grid_shape == (31, 9) and mesh.family.name == "quad9"
    assert np.ptp(mesh.X, axis=0) == pytest.approx([73.81, 4.0])
    gel = spec.model.materials[spec.model.element_material[mesh.element_sets["gel"][0]]]
    # the calibrated strain (studies/calibrated.toml) overrides the assumed estimate, and
    # lies within 0.5% of the cross-code reference 0.307 on 31 × 9 nodes (SPEC §4)
    calibrated = tomllib.loads((STUDIES / "calibrated.toml").read_text())["materials"]["gel"]
    assert gel.kind == "hydrogel" and gel.u_inf == pytest.approx([calibrated["u_inf"]] * 3)
    assert calibrated["u_inf"] == pytest.approx(0.307, rel=5e-3)
    assert spec.times == pytest.approx(np.linspace(0.0, 20.0, 11))
    assert spec.options.integrator == "implicit" and not spec.model.constraints.groups


def test_defaults(tmp_path, plugins):
    spec = load_model(write(tmp_path / "m.toml", SMALL.replace('name = "small"\n', "")),
                      plugins)
    assert spec.name == "m"                       # the file name when [model] has none
    assert spec.model.plane == "strain" and spec.model.width == 1.0
    assert spec.options == fourdp.SolverOptions()
    assert spec.model.mesh.family.name == "quad9"


def test_include_is_merged_and_this_file_wins(tmp_path, plugins):
    (tmp_path / "lib").mkdir()
    write(tmp_path / "lib" / "mats.toml", MATERIALS)
    main = 'include = ["lib/mats.toml"]\n' + GEOMETRY + "[materials.gel]\nE = 0.25\n" + TIME
    spec = load_model(write(tmp_path / "m.toml", main), plugins)
    gel = next(m for m in spec.model.materials if m.name == "gel")
    assert gel.E == 0.25                          # overridden here
    assert gel.nu == 0.45 and gel.tau == 2.0      # the rest from the included file


def test_error_in_included_file_names_that_file(tmp_path, plugins):
    write(tmp_path / "mats.toml", MATERIALS.replace("nu = 0.45", "nu = 0.5"))
    main = 'include = ["mats.toml"]\n' + GEOMETRY + TIME
    with pytest.raises(fourdp.UserError) as err:
        load_model(write(tmp_path / "m.toml", main), plugins)
    assert err.value.file == str(tmp_path / "mats.toml")
    assert err.value.field == "materials.gel.nu"
    assert err.value.line == 8


def test_include_cycle_is_an_error(tmp_path):
    write(tmp_path / "a.toml", 'include = ["b.toml"]\n')
    write(tmp_path / "b.toml", 'include = ["a.toml"]\n')
    with pytest.raises(fourdp.UserError, match="cycle"):
        read_model_data(tmp_path / "a.toml")


def test_data_can_be_changed_by_path_and_rebuilt(tmp_path, plugins):
    """What a design study does: read once, change a value, build again."""
    path = write(tmp_path / "m.toml", SMALL)
    data = read_model_data(path)
    data["geometry"]["length"] = 30.0
    data["geometry"]["layers"][1]["thickness"] = 2.0
    data["materials"]["gel"]["E"] = 0.5
    spec = build_model(data, path, plugins)
    assert np.ptp(spec.model.mesh.X, axis=0) == pytest.approx([30.0, 3.0])
    assert next(m for m in spec.model.materials if m.name == "gel").E == 0.5
    data["materials"]["gel"]["E"] = -1.0
    with pytest.raises(fourdp.UserError) as err:
        build_model(data, path, plugins)
    assert (err.value.file, err.value.field) == (str(path), "materials.gel.E")


def test_constraints_loads_and_times(tmp_path, plugins):
    text = SMALL.replace("[time]\nend = 1.0\nframes = 3\n", """\
[[constraints]]
kind = "fix"
nodes = { box = [[0.0, 0.0], [2.0, 2.0]] }
[[constraints]]
kind = "prescribe"
nodes = "right_top"
axis = "y"
table = [[0.0, 0.0], [1.0, -0.5]]
[[constraints]]
kind = "tie"
nodes = "right_bottom"
with = "left_top"
axes = ["x"]
[[loads]]
kind = "gravity"
g = [0.0, -9810.0]
[[loads]]
kind = "force"
nodes = "top"
force = [0.0, -0.001]
[time]
times = [0.0, 0.5, 2.0]
""")
    spec = load_model(write(tmp_path / "m.toml", text), plugins)
    model = spec.model
    assert [g.kind for g in model.constraints.groups] == ["fix", "prescribe", "tie"]
    fixed = model.fixed_nodes()
    assert fixed.size == 2 * 5 and np.all(model.mesh.X[fixed] <= 2.0 + 1e-12)
    assert model.constraints.groups[1].history(0.5) == pytest.approx(-0.25)
    assert model.loads.gravity == pytest.approx([0.0, -9810.0])
    assert len(model.loads.nodal) == 1
    assert spec.times == pytest.approx([0.0, 0.5, 2.0])


@pytest.mark.parametrize("old, new, field, message", [
    ("[mesh]", "[mesh]\nelements = \"tri3\"", "mesh.elements", "allowed here: element, nodes"),
    ("frames = 3", "frames = 3\ntimes = [0.0, 1.0]", "time.end", "not both"),
    ("[time]", "[[constraints]]\nkind = \"prescribe\"\nnodes = \"right\"\naxis = \"y\"\n"
     "value = 1.0\ntable = [[0, 0], [1, 1]]\n[time]", "constraints[0]", "either value"),
    ("[time]", "[[constraints]]\nkind = \"tie\"\nnodes = \"left\"\nwith = \"top\"\n[time]",
     "constraints[0]", "equal, non-zero size"),
    ("[time]", "[[loads]]\nkind = \"gravity\"\ng = [0, -1]\n[[loads]]\nkind = \"gravity\"\n"
     "g = [0, -1]\n[time]", "loads[1].kind", "only one gravity"),
    ('{ name = "gel", thickness', '{ name = "tpu", thickness', "geometry.layers[1].name",
     "used twice"),
    ("[time]", "[solver]\nmax_newton = 0\n[time]", "solver.max_newton", "must be >= 1"),
])
def test_bad_values_name_their_field(tmp_path, plugins, old, new, field, message):
    path = write(tmp_path / "m.toml", SMALL.replace(old, new, 1))
    with pytest.raises(fourdp.UserError, match=message) as err:
        load_model(path, plugins)
    assert err.value.file == str(path)
    assert err.value.field == field
