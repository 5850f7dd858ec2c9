"""``[[subregions]]`` in a model file: per-segment materials for material-distribution
designs. Reference: the element centroids of the structured strip (each segment's
elements lie in its box, the boxes tile the gel layer, later entries win)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import fourdp
from fourdp.design import paths
from fourdp.errors import UserError
from fourdp.modelfile import build_model, read_model_data

SOURCE = Path(__file__).resolve().parents[2] / "studies" / "material_distribution_model.toml"


@pytest.fixture(scope="module")
def plugins():
    return fourdp.plugin_manager()


def test_segments_take_their_boxes_of_the_gel_layer(plugins):
    model = build_model(read_model_data(SOURCE), SOURCE, plugins).model
    c = model.mesh.centroids()
    names = np.array([model.materials[i].name for i in model.element_material])
    gel = model.mesh.element_set("gel")
    assert set(names[gel]) == {f"seg{k}" for k in range(8)}            # tiles the layer
    assert set(names[model.mesh.element_set("tpu")]) == {"tpu"}
    for k in range(8):
        mine = np.flatnonzero(names == f"seg{k}")
        assert mine.size == 2                                          # 16 columns / 8
        assert np.all((c[mine, 0] > 7.5 * k) & (c[mine, 0] < 7.5 * (k + 1)))
        assert np.all(c[mine, 1] > 1.0)


def test_a_later_subregion_wins(plugins):
    data = read_model_data(SOURCE)
    data["subregions"].append({"material": "tpu", "elements": "gel"})
    model = build_model(data, SOURCE, plugins).model
    gel = model.mesh.element_set("gel")
    assert {model.materials[i].name for i in model.element_material[gel]} == {"tpu"}


@pytest.mark.parametrize("entry,message", [
    ({"material": "nope", "elements": "gel"}, "unknown material 'nope'"),
    ({"material": "tpu", "elements": {"box": [[100.0, 0.0], [110.0, 1.0]]}}, "selects no elements"),
    ({"material": "tpu", "elements": "nowhere"}, "unknown subregion 'nowhere'"),
])
def test_mistakes_name_the_field(plugins, entry, message):
    data = paths.with_values(read_model_data(SOURCE), {}, numbers_only=False)
    data["subregions"] = [entry]
    with pytest.raises(UserError) as exc:
        build_model(data, SOURCE, plugins)
    assert message in str(exc.value) and "subregions" in str(exc.value)
    assert "\n" not in str(exc.value)
