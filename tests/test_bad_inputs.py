"""The bad-input corpus (issue 17): each input is a shipped example file with one mistake.

Every one must exit with its documented code (2 a user error, 3 a solver failure), print
at most 3 lines with the error on one line naming the file (and the field where there is
one), show no traceback (``--debug`` does), print nothing on stdout (no live table's empty
frame) and leave the directory exactly as it was: no partial output, and an existing
record byte for byte untouched. The inputs are edits of the files in ``studies/``, each
asserting that the text it changes is there, so the corpus follows the format as it
changes.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import pytest
from click.testing import CliRunner

from fourdp.cli import studyctl
from fourdp.diagnose import read_recording
from fourdp.study import load_study

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
SHIPPED = ("fig2_fixed.toml", "fig2c_forward.toml", "fig2b_forward.toml", "materials.toml",
           "calibrated.toml", "table1.toml", "table1_design.toml", "table1_model.toml")
DESIGN = ["design", "fig2_fixed.toml", "-o", "rec.h5"]
SIMULATE = ["simulate", "fig2b_forward.toml"]
RUN = ["run", "table1.toml", "--executor", "serial"]
DIAGNOSE = ["diagnose", "diagnose_demo/model.toml", "one.csv", "--out", "report"]


# -- mistakes --------------------------------------------------------------------------

def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text(encoding="utf-8")
    assert old in text, f"{path.name} no longer holds {old!r}: update the corpus"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")


def utf16(path: Path) -> None:
    path.write_bytes(path.read_text(encoding="utf-8").encode("utf-16"))


def junk(path: Path) -> None:
    path.write_bytes(bytes(range(256)) * 4)


def design_set(d: Path, entries: str) -> None:
    edit(d / "fig2_fixed.toml", "[[design.variables]]",
         f"[design.set]\n{entries}\n\n[[design.variables]]")


def one_row(d: Path) -> None:
    """The demo recording's metadata, header and first data row only."""
    lines = (d / "diagnose_demo" / "recording.csv").read_text(encoding="utf-8").splitlines()
    header = next(i for i, ln in enumerate(lines) if ln.startswith("time,"))
    (d / "one.csv").write_text("\n".join(lines[:header + 2]) + "\n", encoding="utf-8")


def manifest(d: Path, change) -> None:
    """A run journal beside ``runs/t.h5`` whose manifest is table1's, changed."""
    m = load_study(d / "table1.toml").manifest()
    m = change(m)
    journal = d / "runs" / "t.h5.journal"
    (journal / "cases").mkdir(parents=True)
    (journal / "manifest.json").write_text(json.dumps(m), encoding="utf-8")


def without(key):
    def change(m):
        del m[key]
        return m
    return change


def case_entry(key, value):
    def change(m):
        m["cases"][0][key] = value
        return m
    return change


def header_entry(key, value):
    def change(m):
        m["cases"][0]["header"][key] = value
        return m
    return change


#: id → (make the mistake in d, command, exit code, what the line names, what it must not)
CORPUS = {
    # 1. a design value the model refuses: named at the design field, before anything opens
    "design: lower bound makes the length negative": (
        lambda d: edit(d / "fig2_fixed.toml", "bounds = [20.0, 60.0]", "bounds = [-10.0, 60.0]"),
        DESIGN, 2, ("fig2_fixed.toml:", "design.variables[0].bounds", "lower bound",
                    "geometry.length", "must be > 0"), ("fig2c_forward.toml",)),
    "design: upper bound makes nu 0.6": (
        lambda d: edit(d / "fig2_fixed.toml", 'path = "geometry.length"\nbounds = [20.0, 60.0]',
                       'path = "materials.gel.nu"\nbounds = [0.3, 0.6]'),
        DESIGN, 2, ("fig2_fixed.toml:", "design.variables[0].bounds", "upper bound",
                    "materials.gel.nu"), ("materials.toml",)),
    "design: [design.set] value the model refuses": (
        lambda d: design_set(d, '"time.frames" = 0'),
        DESIGN, 2, ("fig2_fixed.toml:", "design.set.time.frames", "must be >= 2"),
        ("fig2c_forward.toml",)),
    "design: [design.set] dotted key the model refuses": (
        lambda d: design_set(d, "mesh.nodes = [1, 9]"),
        DESIGN, 2, ("fig2_fixed.toml:", "design.set.mesh.nodes"), ()),
    "design: model file with frames = 0": (
        lambda d: edit(d / "fig2c_forward.toml", "frames = 11", "frames = 0"),
        DESIGN, 2, ("fig2c_forward.toml:", "time.frames", "must be >= 2"), ()),
    "design: solver fails at the first evaluation": (
        lambda d: edit(d / "fig2c_forward.toml", 'integrator = "implicit"',
                       'integrator = "implicit"\nmax_steps = 2'),
        DESIGN, 3, ("fig2_fixed.toml", "at length = ", "stopped at t ="), ()),
    "study: a zipped bound makes a case's length negative": (
        lambda d: edit(d / "table1.toml", "[[40.0, 90.0], [40.0, 70.0]",
                       "[[40.0, 90.0], [-40.0, 70.0]"),
        RUN, 2, ("table1.toml:", "sweep.axes", "h=2", "table1_design.toml:",
                 "design.variables[0].bounds", "lower bound"), ()),
    # 2. not UTF-8: model, included, study and design files
    "model file in UTF-16": (lambda d: utf16(d / "fig2b_forward.toml"), SIMULATE, 2,
                             ("fig2b_forward.toml:", "not UTF-8 text"), ()),
    "model file of binary junk": (lambda d: junk(d / "fig2b_forward.toml"), SIMULATE, 2,
                                  ("fig2b_forward.toml:", "not UTF-8 text"), ()),
    "included file in UTF-16": (lambda d: utf16(d / "calibrated.toml"), SIMULATE, 2,
                                ("calibrated.toml:", "not UTF-8 text"), ()),
    "included file of binary junk": (lambda d: junk(d / "materials.toml"), DESIGN, 2,
                                     ("materials.toml:", "not UTF-8 text"), ()),
    "design file in UTF-16": (lambda d: utf16(d / "fig2_fixed.toml"), DESIGN, 2,
                              ("fig2_fixed.toml:", "not UTF-8 text"), ()),
    "study file of binary junk": (lambda d: junk(d / "table1.toml"), RUN, 2,
                                  ("table1.toml:", "not UTF-8 text"), ()),
    "study's design file in UTF-16": (lambda d: utf16(d / "table1_design.toml"), RUN, 2,
                                      ("table1_design.toml:", "not UTF-8 text"), ()),
    # 3. a mesh beyond the machine's memory
    "mesh of 10^10 nodes": (
        lambda d: edit(d / "fig2b_forward.toml", "nodes = [31, 9]", "nodes = [100001, 100001]"),
        SIMULATE, 2, ("fig2b_forward.toml:", "mesh.nodes", "GB", "FOURDP_MAX_MEMORY_GB"), ()),
    "design on a mesh of 10^10 nodes": (
        lambda d: edit(d / "fig2c_forward.toml", "nodes = [31, 9]", "nodes = [100001, 100001]"),
        DESIGN, 2, ("fig2c_forward.toml:", "mesh.nodes", "GB"), ()),
    # 4. a journal manifest that parses but has the wrong shape
    "manifest of the format only (table)": (
        lambda d: manifest(d, lambda m: {"format": "fourdp-study"}),
        ["table", "runs/t.h5"], 2, ("manifest.json", "'name' is missing"), ()),
    "manifest of the format only (status)": (
        lambda d: manifest(d, lambda m: {"format": "fourdp-study"}),
        ["status", "runs/t.h5"], 2, ("manifest.json", "'name' is missing"), ()),
    "manifest that is a list": (lambda d: manifest(d, lambda m: []), ["status", "runs/t.h5"],
                                2, ("manifest.json", "must be a JSON object"), ()),
    "manifest without cases": (lambda d: manifest(d, without("cases")),
                               ["table", "runs/t.h5"], 2, ("manifest.json", "'cases'"), ()),
    "manifest of another format": (
        lambda d: manifest(d, lambda m: {**m, "format": "fourdp-design"}),
        ["status", "runs/t.h5"], 2, ("manifest.json", "'format'"), ()),
    "manifest case index beyond the axes": (
        lambda d: manifest(d, case_entry("index", [7, 0])), ["table", "runs/t.h5"], 2,
        ("manifest.json", "cases[0].index"), ()),
    "manifest case key not a number": (
        lambda d: manifest(d, case_entry("key", "first")), ["status", "runs/t.h5"], 2,
        ("manifest.json", "cases[0].key"), ()),
    "manifest case header variables not JSON": (
        lambda d: manifest(d, header_entry("variable_names", "length")),
        ["table", "runs/t.h5"], 2, ("manifest.json", "cases[0].header.variable_names"), ()),
    "manifest case n_nodes a string": (
        lambda d: manifest(d, case_entry("n_nodes", "279")), ["table", "runs/t.h5"], 2,
        ("manifest.json", "cases[0].n_nodes", "an integer"), ()),
    # 5. a recording too small to estimate anything
    "one-row recording": (one_row, DIAGNOSE, 2, ("one.csv", "1 tracked position"), ()),
    "one-row recording with --noise": (one_row, DIAGNOSE + ["--noise", "0.04"], 2,
                                       ("one.csv", "1 tracked position"), ()),
}


@pytest.fixture(scope="module")
def record(tmp_path_factory) -> bytes:
    """The bytes of a complete design record, the one a failed run writes over."""
    d = tmp_path_factory.mktemp("record")
    (d / "d.toml").write_text(f"""[design]
model = "{ROOT / 'tests' / 'data' / 'small.toml'}"
metric = "chord_length"
target = 19.0
tolerance = 0.01
optimizer = "bracket_root"
[[design.variables]]
path = "geometry.length"
bounds = [15.0, 25.0]
""", encoding="utf-8")
    result = CliRunner().invoke(studyctl, ["design", str(d / "d.toml"), "-o", str(d / "r.h5")])
    assert result.exit_code == 0, result.output
    return (d / "r.h5").read_bytes()


@pytest.fixture
def shipped(tmp_path, monkeypatch, record) -> Path:
    """The example files in a directory of their own (cwd), beside an existing record."""
    for name in SHIPPED:
        shutil.copy(STUDIES / name, tmp_path / name)
    shutil.copytree(STUDIES / "diagnose_demo", tmp_path / "diagnose_demo")
    (tmp_path / "rec.h5").write_bytes(record)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def snapshot(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("make, args, code, names, absent", CORPUS.values(), ids=CORPUS.keys())
def test_every_mistake_is_one_line_and_leaves_everything_as_it_was(
        shipped, record, make, args, code, names, absent):
    make(shipped)
    before = snapshot(shipped)
    result = CliRunner().invoke(studyctl, args)
    assert result.exit_code == code, result.output
    assert "Traceback" not in result.output and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert 1 <= len(lines) <= 3, result.stderr
    errors = [ln for ln in lines if ln.startswith("error: ")]
    assert len(errors) == 1, result.stderr
    for name in names:
        assert name in errors[0], (name, errors[0])
    for name in absent:
        assert name not in errors[0], (name, errors[0])
    assert snapshot(shipped) == before                 # nothing written, nothing left
    assert (shipped / "rec.h5").read_bytes() == record


def test_debug_shows_the_traceback(shipped):
    edit(shipped / "fig2_fixed.toml", "bounds = [20.0, 60.0]", "bounds = [-10.0, 60.0]")
    result = CliRunner().invoke(studyctl, ["--debug"] + DESIGN)
    assert result.exit_code == 2 and "Traceback" in result.stderr


def test_the_memory_limit_can_be_lowered_and_raised(shipped):
    """FOURDP_MAX_MEMORY_GB replaces the machine's memory in the size check, both ways;
    a value that is not a positive number is refused in one line."""
    from fourdp.modelfile import load_model
    edit(shipped / "fig2b_forward.toml", "nodes = [31, 9]", "nodes = [20001, 9]")
    low = CliRunner().invoke(studyctl, SIMULATE, env={"FOURDP_MAX_MEMORY_GB": "1"})
    assert low.exit_code == 2 and "FOURDP_MAX_MEMORY_GB = 1 (1.0 GB)" in low.stderr
    assert "180,009 quad9 nodes need about" in low.stderr
    bad = CliRunner().invoke(studyctl, SIMULATE, env={"FOURDP_MAX_MEMORY_GB": "lots"})
    assert bad.exit_code == 2 and "FOURDP_MAX_MEMORY_GB" in bad.stderr and \
        "positive number" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
    edit(shipped / "fig2b_forward.toml", "nodes = [20001, 9]", "nodes = [2001, 9]")
    assert load_model(shipped / "fig2b_forward.toml").model.mesh.n_nodes == 18009


def test_a_single_frame_of_several_markers_is_a_recording(shipped):
    """The minimum is two tracked positions: one frame of the demo's markers is enough
    (with --noise it can be diagnosed); so is one marker in repeated trials (the
    single-frame gripper, tests/diagnose/test_gripper_single_frame.py)."""
    lines = (shipped / "diagnose_demo" / "recording.csv").read_text().splitlines()
    frame = [ln for ln in lines if not ln[:1].isdigit() or ln.startswith("0.0,")]
    (shipped / "frame.csv").write_text("\n".join(frame) + "\n", encoding="utf-8")
    rec = read_recording(shipped / "frame.csv")
    assert rec.n_frames == 1 and rec.n_markers >= 2
    gripper = read_recording(STUDIES / "diagnose_gripper" / "recording.csv")
    assert gripper.n_frames == 1 and gripper.n_markers == 1 and gripper.n_trials == 6


def test_a_hdf5_record_with_a_wrong_shape_manifest_is_one_line(shipped):
    with h5py.File(shipped / "t.h5", "w") as f:
        f.attrs["format"] = "fourdp-study"
        f.create_dataset("manifest", data=json.dumps({"format": "fourdp-study", "cases": 1}))
    for command in ("table", "status"):
        result = CliRunner().invoke(studyctl, [command, "t.h5"])
        assert result.exit_code == 2, result.output
        line = result.stderr.strip()
        assert "\n" not in line and line.startswith("error: t.h5: not a valid study "
                                                    "manifest") and "'name' is missing" in line
