"""Hydrogel strain tables given inline (``table = [[t, u], ...]``) read as the same CSV
would, with one-line errors for bad rows."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import fourdp
from fourdp.modelfile import build_model

PLUGINS = fourdp.plugin_manager()


def _data(**gel):
    return {
        "geometry": {"length": 10.0, "layers": [{"name": "a", "thickness": 1.0,
                                                 "material": "gel"}]},
        "mesh": {"nodes": [5, 3]},
        "materials": {"gel": {"model": "hydrogel", "E": 0.3, "nu": 0.45,
                              "swelling": "table", **gel}},
        "time": {"end": 1.0},
    }


def test_an_inline_table_is_the_csv_table(tmp_path):
    """Two columns (isotropic) and four (u_x, u_y, u_z) inline give the strains and rates
    of the same rows in a CSV file; the table holds its last value."""
    rows = [[0.0, 0.0], [1.0, 0.05], [3.0, 0.08]]
    (tmp_path / "u.csv").write_text("time,u\n" + "\n".join(f"{t},{u}" for t, u in rows))
    inline = build_model(_data(table=rows), tmp_path / "m.toml", PLUGINS).model.materials[0]
    csv = build_model(_data(file="u.csv"), tmp_path / "m.toml", PLUGINS).model.materials[0]
    for t in (0.0, 0.5, 2.0, 5.0):
        assert np.allclose(inline.stimulus_strain(t), csv.stimulus_strain(t))
        assert np.allclose(inline.stimulus_strain_rate(t), csv.stimulus_strain_rate(t))
    assert np.allclose(inline.stimulus_strain(2.0), 0.065)
    four = [[0.0, 0.0, 0.0, 0.0], [2.0, 0.1, 0.05, 0.02]]
    gel = build_model(_data(table=four, delay=0.5), tmp_path / "m.toml",
                      PLUGINS).model.materials[0]
    assert np.allclose(gel.stimulus_strain(1.0), [0.05, 0.025, 0.01])
    assert np.allclose(gel.eigenstrain(1.5)[0], [0.05 + 0.5 * 0.05 ** 2, 0.025 + 0.5 * 0.025 ** 2,
                                                 0.01 + 0.5 * 0.01 ** 2])


@pytest.mark.parametrize("fields,message", [
    ({"table": [[0.0, 0.0], [1.0, 0.1]], "file": "u.csv"}, "not both"),
    ({}, "either file"),
    ({"table": [[0.0, 0.0]]}, "at least two rows"),
    ({"table": [[0.0, 0.0], [1.0, 0.1, 0.1]]}, "at least two rows"),
    ({"table": [[0.0, 0.0], [1.0, 0.1, 0.1, 0.1]]}, "same number"),
    ({"table": [[0.0, 0.0], [0.0, 0.1]]}, "strictly increasing"),
    ({"table": [[0.0, 0.0], [1.0, -1.5]]}, "> -1"),
    ({"table": [[0.0, 0.0], [1.0, "x"]]}, "of numbers"),
])
def test_bad_inline_tables_are_one_line_errors(tmp_path, fields, message):
    with pytest.raises(fourdp.UserError, match=message) as err:
        build_model(_data(**copy.deepcopy(fields)), tmp_path / "m.toml", PLUGINS)
    assert "\n" not in str(err.value)
