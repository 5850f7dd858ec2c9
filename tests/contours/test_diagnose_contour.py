"""Diagnosis on traced contours (issue 9 item 4): a synthetic photo with a concealed
effect (the reference: the value put in), the geometric contact checks against closed
forms, and the PNIPAM/PDMS states (skipped without the dataset)."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from click.testing import CliRunner

import fourdp
from fourdp.contours import geometry, strip_line
from fourdp.diagnose import ModelContext
from fourdp.cli.diagnose import diagnose_command
from fourdp.diagnose.contour import (_end_gaps, is_contour_file, load_contour_study,
                                     run_contour_study, self_crossings)
from fourdp.modelfile import build_model, read_model_data

from .conftest import REPO

MODEL = REPO / "studies" / "pnipam_pdms_model.toml"
STUDY = REPO / "studies" / "diagnose_pnipam" / "diagnose.toml"
TRUE_SCALE = 1.25
SIGMA = 0.01


def _model_file(tmp_path, nodes):
    path = tmp_path / "state.toml"
    path.write_text(f'include = ["{MODEL.as_posix()}"]\n[geometry]\nlength = 30.0\n'
                    f"[mesh]\nnodes = [{nodes[0]}, {nodes[1]}]\n", encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def photo(tmp_path_factory):
    """A "photo" of the 1:1 strip at 20 °C whose free strain is 25% above the model's,
    simulated on a finer mesh, traced along its convex face, mirrored, turned and moved
    in the image, with σ = 0.01 tracing noise."""
    tmp = tmp_path_factory.mktemp("contour")
    plugins = fourdp.plugin_manager()
    source = _model_file(tmp, (61, 9))
    data = read_model_data(source)
    spec = build_model(data, source, plugins)
    ctx = ModelContext(data, source, spec, plugins, ["pnipam"], 1.0, 1.0)
    true = plugins.candidates.get("swelling_scale")().apply(copy.deepcopy(data),
                                                           {"scale": TRUE_SCALE}, ctx)
    tspec = build_model(true, source, plugins)
    result = tspec.model.simulate(tspec.times, tspec.options)
    line = geometry.resample(strip_line(result.final, tspec.model, "convex"), 400)
    a = np.radians(35.0)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    pts = (line * [1.0, -1.0]) @ R.T + [120.0, 40.0]
    pts += SIGMA * np.random.default_rng(5).standard_normal(pts.shape)
    csv = tmp / "photo.csv"
    csv.write_text("# units: image units\nx,y\n" + "".join(f"{x:.9g},{y:.9g}\n" for x, y in pts),
                   encoding="utf-8")
    return _model_file(tmp, (31, 5)), csv, tmp


def test_a_concealed_strain_error_is_found_on_a_contour_without_markers(photo):
    """`studyctl diagnose MODEL CONTOUR.csv --noise σ`: the x,y file is recognised as a
    contour (no marker identity); after registration (mirror, rotation, translation) the
    strain scale error is recovered within 3% of the value put in, the RMS distance drops
    to the noise (the coarser model mesh adds a little), and no contact is claimed."""
    model, csv, tmp = photo
    assert is_contour_file(csv) and not is_contour_file(REPO / "tests" / "data" /
                                                        "recordings" / "compliance.csv")
    out = tmp / "report"
    result = CliRunner().invoke(diagnose_command, [str(model), str(csv), "--noise", str(SIGMA),
                                                   "--candidates", "swelling_scale",
                                                   "--budget", "10", "--json", "--out", str(out)])
    assert result.exit_code == 0, result.output
    j = json.loads(result.stdout)
    assert j["explanation"] == "swelling_scale"
    assert abs(j["parameters"]["scale"]["value"] / TRUE_SCALE - 1) < 0.03
    assert j["rms_before"] > 10 * SIGMA and j["rms_after"] < 2 * SIGMA
    assert not j["contact"]["missing"]
    for name in ("report.md", "overlay.png", "curvature.png", "distance.png"):
        assert (out / name).is_file()


def test_a_contour_needs_the_tracing_accuracy(photo):
    """Without --noise: one line naming the field (exit 2 through the CLI's error)."""
    model, csv, _ = photo
    result = CliRunner().invoke(diagnose_command, [str(model), str(csv)])
    assert result.exit_code != 0 and "--noise" in str(result.exception)


def test_self_crossing_and_touching_ends_against_closed_forms():
    """The nodal cubic (t² − 1, t³ − t), t ∈ [−1.5, 1.5], crosses itself once, at t = ±1
    (symmetric in arc length: s/L and 1 − s/L); the arc t ∈ [−0.9, 0.9] does not. A
    360° circle's ends coincide (gap 0); on a 300° arc an end's nearest point beyond 10% of
    the length along it is 30° of arc back, 2R sin 15° away."""
    def cubic(a):
        t = np.linspace(-a, a, 601)
        return np.column_stack([t * t - 1, t ** 3 - t])

    cross = self_crossings(cubic(1.5))
    assert len(cross) == 1 and abs(cross[0][0] + cross[0][1] - 1.0) < 0.01
    P = cubic(1.5)
    s = geometry.arclength(P) / geometry.arclength(P)[-1]
    k = int(np.argmin(np.abs(np.linspace(-1.5, 1.5, 601) + 1.0)))
    assert abs(cross[0][0] - s[k]) < 0.01
    assert self_crossings(cubic(0.9)) == []
    R = 5.0

    def arc(deg):
        t = np.radians(np.linspace(0.0, deg, 401))
        return np.column_stack([R * np.sin(t), R * (1 - np.cos(t))])

    assert min(g for _, g, _ in _end_gaps(arc(360.0), 0.1)) < 1e-9
    # on the 300° arc the nearest part beyond 10% of the length along it is 30° back
    assert abs(min(g for _, g, _ in _end_gaps(arc(300.0), 0.1)) - 2 * R * np.sin(np.radians(15))) \
        < 1e-3


@pytest.fixture(scope="module")
def pnipam(tmp_path_factory):
    from .conftest import DATA
    if not DATA.is_dir():
        pytest.skip(f"the PNIPAM/PDMS dataset is not at {DATA}")
    cs = load_contour_study(STUDY)
    cs.states, cs.candidates, cs.budget = ["c_20C", "e_60C"], ["swelling_scale"], 6
    cs.out = tmp_path_factory.mktemp("pnipam")
    return {d.name.split(" ")[0]: d for d in run_contour_study(cs)}, cs.out


def test_the_ring_at_20C_is_reported_as_contact_left_out(pnipam):
    """The dataset's README: the 1:1 strip at 20 °C closes into a ring whose ends touch.
    The report notices the contact; the 5:1 strip at 60 °C (an open curl) has none."""
    results, out = pnipam
    ring, open_curl = results["c_20C"], results["e_60C"]
    assert ring.contact.measured_touch and ring.contact.missing
    assert ring.contact.measured_gap < 2 * ring.thickness
    assert "Contact left out of the model" in ring.verdict
    assert not open_curl.contact.missing
    assert "Contact left out" not in open_curl.verdict
    for name in ("report.md", "overlay.png", "curvature.png"):
        assert (out / "c_20C" / name).is_file()
    text = (out / "c_20C" / "report.md").read_text(encoding="utf-8")
    assert "What one photo per state cannot decide" in text


def test_non_uniform_curvature_is_located_where_the_tracer_saw_it(pnipam):
    """e_60C (5:1 at 60 °C) curls more in its middle than near its ends. Reference: the
    Kappa file's own point curvature (the tracer's spline), averaged over each third of
    the length. The diagnosis calls the curvature non-uniform, finds the same third the
    most curved, and ranks causes by their signature along the strip."""
    from fourdp.contours.io import read_kappa
    results, _ = pnipam
    d = results["e_60C"]
    c = read_kappa(d.contour.source)
    u = c.arclength / c.length
    k = np.abs(c.curvature)
    by_third = [k[(u >= a) & (u < b)].mean() for a, b in ((0, 1 / 3), (1 / 3, 2 / 3), (2 / 3, 1.01))]
    if d.nominal.simulated.reversed:            # the thirds run along the model's strip
        by_third = by_third[::-1]
    mine = [abs(m) for _, m, _ in d.curvature.thirds]
    assert not d.curvature.uniform
    assert int(np.argmax(mine)) == int(np.argmax(by_third))
    assert d.curvature.signatures and "not uniform" in d.verdict
