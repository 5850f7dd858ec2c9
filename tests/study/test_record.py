"""The study record read as xarray: one case per (h, target), every iteration, units.

Reference: each case's optimum and iterations must be exactly what the inverse design
of that case alone gives (fourdp.design.loop.run_design on the same settings), since a
study only sweeps designs; the record is compared against such independent runs.
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
import xarray as xr

import fourdp
from fourdp.design.loop import run_design
from fourdp.study import load_study, open_study, study_status

from .conftest import make_dir


def test_sel_gives_the_case_and_it_equals_its_own_design(small_reference, plugins, tmp_path):
    ds = fourdp.open_study(small_reference)
    assert dict(ds.sizes)["h"] == 2 and dict(ds.sizes)["target"] == 2
    case = ds.sel(h=3, target=30)
    # the same case as a single design: h = 3 mm, bounds [20, 70], target 30 mm
    spec = load_study(make_dir(tmp_path / "one"), plugins)
    one = next(c for c in spec.cases if c.coords == {"h": 3.0, "target": 30.0})
    alone = run_design(spec.task(one).design_spec(plugins), plugins)
    assert str(case.status.values) == "done"
    assert float(case.optimum.sel(variable="length")) == alone.x[0]
    assert float(case.optimum_metric) == alone.metric
    assert abs(float(case.error)) <= 0.01
    assert int(case.simulations) == alone.simulations
    n = int(case.iterations)
    np.testing.assert_array_equal(case.metric.values[:n], [e.metric for e in alone.problem.history])
    np.testing.assert_array_equal(case.final_position.values[:n][-1],
                                  alone.problem.history[-1].positions)
    # padding to the longest case
    assert np.isnan(case.metric.values[n:]).all()
    assert case.design_value.dims == ("iteration", "variable")
    assert case.final_position.dims == ("iteration", "node", "axis")


def test_units_and_names_come_from_the_schema(small_reference):
    ds = open_study(small_reference)
    assert ds.h.attrs["units"] == "mm" and ds.h.attrs["path"].endswith("layers[1].thickness")
    assert ds.target.attrs["units"] == "mm"                 # guessed: the metric's unit
    assert ds.metric.attrs["units"] == "mm" and ds.optimum.attrs["units"] == "mm"
    assert ds.final_position.attrs["units"] == "mm"
    assert ds.wall_time.attrs["units"] == "s"
    assert ds.status.attrs["long_name"].startswith("case status")
    assert ds.attrs["fourdp_version"] == fourdp.__version__
    assert "[[sweep.axes]]" in ds.attrs["study_file_text"]
    assert ds.attrs["complete"] == 1 and ds.attrs["cases_done"] == 4


def test_file_is_self_describing(small_reference):
    """The HDF5 file holds the study's files' text and hash, and each case group is a
    design record that fourdp.design.record reads on its own."""
    from fourdp.design.record import read_iterations
    with h5py.File(small_reference, "r") as f:
        assert f.attrs["format"] == "fourdp-study"
        paths = sorted(f["files"][k].attrs["path"] for k in f["files"])
        assert paths == ["calibrated.toml", "materials.toml", "small.toml",
                         "small_design.toml", "table1_model.toml"]
        texts = {f["files"][k].attrs["path"]: f["files"][k][()].decode() for k in f["files"]}
        assert 'name = "small"' in texts["small.toml"]
        assert len(f.attrs["study_hash"]) == 64
        one = read_iterations(f["cases"]["0003"])
        assert one.sizes["iteration"] == int(f["cases"]["0003"].attrs["simulations"])
        assert json.loads(f["cases"]["0003"].attrs["coords"]) == {"h": 3.0, "target": 30.0}
    assert not small_reference.with_name("small.h5.journal").exists()   # complete: no journal


def test_netcdf_export_round_trips(small_reference, tmp_path):
    ds = open_study(small_reference)
    ds.to_netcdf(tmp_path / "small.nc")
    back = xr.open_dataset(tmp_path / "small.nc")
    np.testing.assert_array_equal(back.optimum.values, ds.optimum.values)
    assert list(back.status.values.ravel()) == list(ds.status.values.ravel())
    assert back.metric.attrs["units"] == "mm"
    assert float(back.sel(h=1, target=15).optimum_metric) == pytest.approx(15, abs=0.01)


def test_status_counts_and_json(small_reference):
    st = study_status(small_reference)
    assert st["counts"] == {"pending": 0, "running": 0, "done": 4, "failed": 0}
    assert st["complete"] and not st["live"] and st["read_from"] == "hdf5"
    assert st["iterations"] == sum(c["iterations"] for c in st["cases"]) > 4 * 4
    assert st["sessions"] == 1 and st["elapsed_s"] > 0


def test_histories_and_a_study_without_axes(tmp_path, plugins):
    """``histories = true`` keeps every output time of every simulation; its last frame is
    the recorded final shape. A study with no axes is one case (no sweep dims)."""
    from fourdp.study import run_study
    study = make_dir(tmp_path, '[study]\ndesign = "small_design.toml"\nexecutor = "serial"\n'
                     'histories = true\n[study.set]\n"model.time.frames" = 3\n'
                     '"design.target" = 30.0\n')
    out = tmp_path / "h.h5"
    assert run_study(load_study(study, plugins), output=out).exit_code == 0
    ds = open_study(out)
    assert ds.status.dims == () and str(ds.status.values) == "done"
    assert ds.history_position.dims == ("iteration", "time", "node", "axis")
    n = int(ds.iterations)
    np.testing.assert_array_equal(ds.history_time.values[:n], [[0.0, 10.0, 20.0]] * n)
    np.testing.assert_array_equal(ds.history_position.values[:n, -1], ds.final_position.values[:n])
    assert ds.history_position.attrs["units"] == "mm"
    # and it survives the file: the snapshot re-read gives the same histories
    from fourdp.study.record import read, to_dataset
    again = to_dataset(read(out))
    np.testing.assert_array_equal(again.history_position.values, ds.history_position.values)
