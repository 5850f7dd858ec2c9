"""Reading contours: every file of the PNIPAM/PDMS dataset, plain x,y files, errors."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from fourdp.contours import (descriptors, find_states, load_state, read_contour, read_kappa,
                             read_xy)
from fourdp.errors import UserError

from .conftest import TEST, TRAIN

KAPPA_COLUMNS = ["Curve Name", "Curve Length (um)", "Average Curvature (um-1)",
                 "Curvature Std (um-1)", "X-Coordinate (um)", "Y-Coordinate (um)",
                 "Point Curvature (um-1)", "Point Curvature Sign", "Red Intensity",
                 "Green Intensity", "Blue Intensity"]


def test_every_file_of_the_dataset_loads(dataset):
    files = sorted(dataset.rglob("*.csv"))
    assert len(files) == 15
    states = [s for folder in TRAIN + TEST for s in find_states(folder)]
    assert sorted(s.path for s in states) == files
    assert sorted({s.ratio for s in states}) == [1.0, 3.0, 5.0]
    assert sorted({s.temperature_C for s in states}) == [20.0, 30.0, 40.0, 50.0, 60.0]
    for state in states:
        with open(state.path, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
        assert rows[0] == KAPPA_COLUMNS, state.path
        n_rows = len(rows) - 1
        c = load_state(state)
        assert c.meta["points_in_file"] == n_rows
        assert len(c.points) == n_rows          # no repeated points in these exports
        assert 800 <= n_rows <= 3000
        # the README's 22-39 unit range, and Kappa's own Curve Length column
        assert 22.0 <= c.length <= 39.2, (state.name, c.length)
        assert c.length == pytest.approx(float(rows[1][1]), rel=5e-3)
        # the y-up turning angle equals Kappa's signed point curvature integrated
        theta = descriptors(c.points)["theta_deg"]
        assert theta == pytest.approx(c.file_turning_angle(), abs=0.05)
        assert c.meta["ratio"] == state.ratio


def test_sign_of_the_data_reverses_across_the_transition(dataset):
    """The convention the study relies on: cold (swollen) states turn clockwise."""
    for folder in TRAIN + TEST:
        thetas = {s.temperature_C: descriptors(load_state(s).points)["theta_deg"]
                  for s in find_states(folder)}
        assert thetas[20.0] < -150 and thetas[30.0] < -100
        assert thetas[50.0] > 50 and thetas[60.0] > 60


def test_scale_converts_image_units_to_mm(dataset):
    path = find_states(TRAIN[0])[0].path
    a, b = read_kappa(path), read_kappa(path, scale=0.25)
    assert b.length == pytest.approx(0.25 * a.length)
    assert b.file_turning_angle() == pytest.approx(a.file_turning_angle())
    assert np.allclose(b.curvature, a.curvature / 0.25)


def test_plain_xy_file(tmp_path):
    p = tmp_path / "trace.csv"
    p.write_text("# units: px\n# traced by hand\nx,y,extra\n0,0,a\n1,0,b\n2,1,c\n2,1,c\n3,3,d\n")
    c = read_xy(p, scale=2.0)
    assert c.meta["units"] == "px"
    assert len(c.points) == 4                       # the repeated point is dropped
    assert np.allclose(c.points[-1], [6.0, 6.0])
    flipped = read_contour(p, scale=2.0, y_down=True)
    assert np.allclose(flipped.points[:, 1], -c.points[:, 1])
    assert read_contour(p).meta["format"] == "xy"


@pytest.mark.parametrize("text, message", [
    ("a,b\n1,2\n3,4\n5,6\n", "header must have columns x and y"),
    ("x,y\n1,2\n3,oops\n5,6\n", "must be a number"),
    ("x,y\n1,2\n3,4\n", "at least 3 points"),
])
def test_plain_xy_errors_name_the_file(tmp_path, text, message):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(UserError) as err:
        read_xy(p)
    assert message in str(err.value) and "bad.csv" in str(err.value)


def test_kappa_errors(tmp_path):
    p = tmp_path / "two.csv"
    p.write_text('"Curve Name","X-Coordinate (um)","Y-Coordinate (um)"\n'
                 '"A",0,0\n"A",1,0\n"A",2,1\n"B",0,0\n"B",1,1\n"B",2,3\n')
    with pytest.raises(UserError, match="2 curves"):
        read_kappa(p)
    b = read_kappa(p, curve="B")
    assert np.allclose(b.points[:, 1], [0.0, -1.0, -3.0])     # y down -> y up
    with pytest.raises(UserError, match="no curve named"):
        read_kappa(p, curve="C")
    with pytest.raises(UserError, match="scale"):
        read_kappa(p, scale=0.0, curve="A")
    q = tmp_path / "noxy.csv"
    q.write_text("Curve Name,Length\nA,1\n")
    with pytest.raises(UserError, match="x-coordinate"):
        read_kappa(q)


def test_folders_must_name_ratio_and_temperatures(tmp_path):
    with pytest.raises(UserError, match="vs"):
        find_states(tmp_path)
    d = tmp_path / "X_2vs1"
    (d / "x_25C").mkdir(parents=True)
    (d / "x_25C" / "x_25C.csv").write_text("x,y\n0,0\n1,0\n2,1\n")
    (d / "notes.csv").write_text("x,y\n")
    states = find_states(d)
    assert [(s.ratio, s.temperature_C) for s in states] == [(2.0, 25.0)]
    assert states[0].temperature_K == pytest.approx(298.15)
