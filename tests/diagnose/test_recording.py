"""Recordings (SPEC §5): CSV and netCDF-4/HDF5 round trips, units, and one clear error
per kind of bad input (file, field, what is allowed)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import xarray as xr

from fourdp.diagnose import Recording, map_markers, read_recording
from fourdp.errors import UserError
from fourdp.fe.mesh import strip_mesh


def _recording(trials=1, missing=True) -> Recording:
    rng = np.random.default_rng(0)
    times = np.array([0.0, 0.5, 2.0])
    ref = np.array([[1.0, 2.0], [5.0, 2.0], [9.0, 0.0]])
    pos = ref[None, None] + rng.normal(scale=0.1, size=(trials, 3, 3, 2))
    if missing:
        pos[0, 1, 2] = np.nan                      # marker m3 not seen at t = 0.5 s
    return Recording(times, ["m1", "m2", "m3"], ref, pos, [f"t{i}" for i in range(trials)],
                     {"sample": "unit test"})


@pytest.mark.parametrize("trials", [1, 3])
def test_csv_round_trip_keeps_values_gaps_and_trials(tmp_path, trials):
    """Written and read back, every value (to repr precision), every gap and the trial
    labels survive; metadata lines come back as metadata."""
    rec = _recording(trials)
    back = read_recording(rec.write_csv(tmp_path / "r.csv"))
    assert back.markers == rec.markers
    assert back.trials == (rec.trials if trials > 1 else ["1"])     # one trial: no column
    assert np.array_equal(back.times, rec.times)
    assert np.array_equal(back.reference, rec.reference)
    assert np.array_equal(np.isnan(back.positions), np.isnan(rec.positions))
    assert np.allclose(back.positions, rec.positions, equal_nan=True, rtol=0, atol=0)
    assert back.metadata["sample"] == "unit test"
    assert back.n_observations == rec.n_observations == 2 * (9 * trials - 1)


@pytest.mark.parametrize("trials", [1, 2])
def test_hdf5_round_trip_and_xarray_reads_it_as_netcdf(tmp_path, trials):
    """The netCDF-4/HDF5 form (dims [trial,] time × marker) reads back identically, and
    xarray opens the same file with named dims (dimension scales)."""
    rec = _recording(trials)
    path = rec.write_hdf5(tmp_path / "r.nc")
    back = read_recording(path)
    assert back.markers == rec.markers
    assert back.trials == (rec.trials if trials > 1 else ["1"])     # one trial: no trial dim
    assert np.allclose(back.positions, rec.positions, equal_nan=True, rtol=0, atol=0)
    ds = xr.open_dataset(path, engine="h5netcdf")
    assert ds["x"].dims == (("trial",) if trials > 1 else ()) + ("time", "marker")
    assert np.allclose(ds["y"].values, rec.positions[..., 1] if trials > 1 else rec.positions[0, ..., 1],
                       equal_nan=True)


def test_units_are_converted_to_mm_and_s(tmp_path):
    """`# units: cm, min` scales coordinates by 10 and times by 60."""
    path = tmp_path / "r.csv"
    path.write_text("# units: cm, min\ntime,marker,X,Y,x,y\n0,a,1,0.2,1,0.2\n0.5,a,1,0.2,1.1,0.1\n")
    rec = read_recording(path)
    assert np.allclose(rec.times, [0.0, 30.0])
    assert np.allclose(rec.reference, [[10.0, 2.0]])
    assert np.allclose(rec.positions[0, 1, 0], [11.0, 1.0])


def test_a_single_frame_and_rows_grouped_by_marker_are_fine(tmp_path):
    """A final-shape-only recording has one frame; rows may come marker by marker
    (each marker's own times increase)."""
    path = tmp_path / "r.csv"
    path.write_text("time,marker,X,Y,x,y\n20,a,1,0,1.2,0.3\n20,b,2,0,2.3,0.5\n")
    assert read_recording(path).n_frames == 1
    path.write_text("time,marker,X,Y,x,y\n0,a,1,0,1,0\n1,a,1,0,1.1,0\n0,b,2,0,2,0\n1,b,2,0,2.1,0\n")
    rec = read_recording(path)
    assert rec.n_frames == 2 and rec.n_markers == 2 and rec.observed.all()


BAD = [
    ("time,marker,X,x,y\n0,a,1,1,0\n", "missing column 'Y'", "Y"),
    ("# units: mm, fortnight\ntime,marker,X,Y,x,y\n0,a,1,0,1,0\n", "unknown unit 'fortnight'", "units"),
    ("time,marker,X,Y,x,y\n1,a,1,0,1,0\n0.5,a,1,0,1,0\n", "does not increase", "time"),
    ("time,marker,X,Y,x,y\n0,a,1,0,1,0\n0,b,2,0,,\n1,a,1,0,1,0\n1,b,2,0,,\n", "'b' has no observation", "x"),
    ("time,marker,X,Y,x,y\n0,a,1,0,1,\n", "only some of x, y", "y"),
    ("time,marker,X,Y,x,y\n0,a,1,0,1,0\n1,a,1.5,0,1,0\n", "must not change", "X"),
    ("time,marker,X,Y,x,y\n0,a,1,0,one,0\n", "not a number", "x"),
    ("time,marker,X,Y,x,y\n,a,1,0,1,0\n", "every row needs a time", "time"),
]


@pytest.mark.parametrize("text, message, field", BAD)
def test_bad_csv_is_one_line_naming_file_and_field(tmp_path, text, message, field):
    """Each mistake gives one UserError line with the file, the field and the problem."""
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(UserError, match=message) as exc:
        read_recording(path)
    assert exc.value.file == str(path) and exc.value.field == field
    assert "\n" not in str(exc.value)


def test_bad_hdf5_names_the_missing_variable_and_non_increasing_time(tmp_path):
    path = tmp_path / "bad.h5"
    with h5py.File(path, "w") as f:
        f["time"] = [0.0, 1.0]
        f["x"] = np.zeros((2, 1))
        f["X"] = [1.0]
        f["Y"] = [0.0]
    with pytest.raises(UserError, match="missing variable 'y'"):
        read_recording(path)
    with h5py.File(path, "a") as f:
        f["y"] = np.zeros((2, 1))
        del f["time"]
        f["time"] = [1.0, 1.0]
    with pytest.raises(UserError, match="strictly increasing") as exc:
        read_recording(path)
    assert exc.value.field == "time"


def test_missing_file_and_marker_outside_the_part(tmp_path):
    """A marker whose reference coordinates lie outside the as-printed part is an error
    naming the marker and the part's extent (markers are mapped by X, Y)."""
    with pytest.raises(UserError, match="recording not found"):
        read_recording(tmp_path / "nope.csv")
    mesh = strip_mesh(10.0, [("a", 1.0), ("b", 1.0)], nodes=(11, 5))
    with pytest.raises(UserError, match=r"marker 'far' at \(12, 1\) mm is outside the part"):
        map_markers(mesh, np.array([[5.0, 1.0], [12.0, 1.0]]), ["near", "far"], "r.csv")
