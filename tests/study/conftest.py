"""Shared set-up of the study tests: a reduced study in a temporary directory.

The model is the paper's Table 1 bilayer (studies/table1_model.toml) on a coarse 11 × 5
grid with two output frames (~0.1 s per simulation): on that grid l_c grows monotonically
with l on [20, 70] mm (checked by the reference runs below), so bracket_root finds a
target in ~7 simulations and a target above the range is out of reach.
"""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path

import pytest

import fourdp

STUDIES = Path(__file__).resolve().parents[2] / "studies"

DESIGN = """
[design]
name = "small"
model = "table1_model.toml"
metric = { name = "chord_fixed", anchor = "fixed_part_top_right", tip = "right_bottom" }
target = 15.0
tolerance = 0.01
optimizer = "bracket_root"

[design.set]
"mesh.nodes" = [11, 5]
"time.frames" = 2

[[design.variables]]
path = "geometry.length"
bounds = [20.0, 70.0]
"""

SMALL = """
[study]
name = "small"
design = "small_design.toml"
executor = "serial"

[[sweep.axes]]
name = "h"
path = "model.geometry.layers[1].thickness"
values = [1.0, 3.0]
units = "mm"
zip = { "design.variables[0].bounds" = [[20.0, 60.0], [20.0, 70.0]] }

[[sweep.axes]]
name = "target"
path = "design.target"
values = [15.0, 30.0]

[table]
title = "Small table"
names = { length = "l", chord_fixed = "l_c" }
columns = [
    { value = "h", header = "h (mm)", format = ".0f" },
    { value = "target", format = ".0f" },
    { value = "optimum", format = ".3f" },
    { value = "metric", format = ".4f" },
    { value = "error", format = "+.1e" },
    { value = "simulations" },
    { value = "measured", format = ".2f" },
]
"""


def make_dir(path: Path, study: str = SMALL, design: str = DESIGN) -> Path:
    """A study directory: the Table 1 model and materials, a design and a study file."""
    path.mkdir(parents=True, exist_ok=True)
    for name in ("table1_model.toml", "materials.toml", "calibrated.toml"):
        shutil.copy(STUDIES / name, path / name)
    (path / "small_design.toml").write_text(textwrap.dedent(design))
    (path / "small.toml").write_text(textwrap.dedent(study))
    return path / "small.toml"


@pytest.fixture(scope="session")
def plugins():
    return fourdp.plugin_manager()


@pytest.fixture(scope="session")
def small_reference(tmp_path_factory, plugins):
    """The small study run once, serially and uninterrupted: the reference record."""
    from fourdp.study import load_study, run_study
    study = make_dir(tmp_path_factory.mktemp("reference"))
    spec = load_study(study, plugins)
    result = run_study(spec, output=study.parent / "runs" / "small.h5")
    assert result.exit_code == 0, result.record.counts()
    return result.output


def same_results(a, b) -> list[str]:
    """Names of the variables in which two study Datasets differ (wall times excluded)."""
    import numpy as np
    names = ["status", "failure", "optimum", "optimum_metric", "simulations", "reached",
             "design_value", "metric", "objective", "signed_metric", "steps",
             "newton_iterations", "final_position", "as_printed_position", "iterations"]
    differ = []
    for n in names:
        x, y = a[n].values, b[n].values
        if x.shape != y.shape or not (np.array_equal(x, y) if x.dtype == object
                                      else np.array_equal(x, y, equal_nan=True)):
            differ.append(n)
    return differ
