"""Chained studies (``[[stages]]``): the gripper's calibration feeds its design.

References: the paper's gripper numbers (Step 2: measured corner displacement 9.549 mm;
Step 3: l* = 33.3 mm, Fig. 5 a) and issue 5's independent plane-strain check (c_g ≈ 0.071,
l* ≈ 32.8 mm); for the chain itself, each stage solved again independently (Brent's
method on a direct simulation with the fed value) and the uninterrupted run's record
(resume must reproduce it bit for bit without recomputing a finished stage).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner
from scipy import optimize

from fourdp.cli import studyctl
from fourdp.design import paths
from fourdp.modelfile import build_model, read_model_data
from fourdp.study import load_study, open_study, run_study
from fourdp.study.progress import Reporter

from .conftest import STUDIES, same_results

CG_PATHS = [f"materials.eap_{k}.c_g" for k in range(1, 6)]
COARSE = '\n[study.set]\n"model.mesh.nodes" = [11, 11]\n"model.time.frames" = 2\n'


def chain_dir(tmp_path: Path, extra: str = COARSE) -> Path:
    """The gripper study and its files in a temporary directory, on a coarse mesh."""
    for f in STUDIES.glob("gripper_*.toml"):
        shutil.copy(f, tmp_path / f.name)
    text = (STUDIES / "gripper.toml").read_text()
    head, rest = text.split("[[stages]]", 1)
    (tmp_path / "gripper.toml").write_text(head + extra + "\n[[stages]]" + rest)
    return tmp_path / "gripper.toml"


@pytest.fixture(scope="module")
def coarse_reference(tmp_path_factory, plugins):
    study = chain_dir(tmp_path_factory.mktemp("chain"))
    spec = load_study(study, plugins)
    result = run_study(spec, output=study.parent / "runs" / "gripper.h5")
    assert result.exit_code == 0
    return study, result


def test_gripper_study_reproduces_the_paper(tmp_path):
    """`studyctl run studies/gripper.toml --json` (the full 31 × 21 model): c_g within 2% of
    the independent check's 0.071 (not the paper's 0.0484, whose definition differs), and
    l* within 3% of the paper's 33.3 mm and 0.5% of the independent 32.8 mm."""
    res = CliRunner().invoke(studyctl, ["run", str(STUDIES / "gripper.toml"), "--json",
                                        "-o", str(tmp_path / "gripper.h5")])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["c_g"] == pytest.approx(0.071, rel=0.02)
    assert out["l_star"] == pytest.approx(33.3, rel=0.03)
    assert out["l_star"] == pytest.approx(32.8, rel=0.005)
    assert out["results"]["c_g"]["paper"] == 0.0484
    assert out["results"]["l_star"]["relative_difference"] == pytest.approx(
        out["l_star"] / 33.3 - 1)
    status = CliRunner().invoke(studyctl, ["status", str(tmp_path / "gripper.h5"), "--json"])
    assert json.loads(status.stdout)["results"]["l_star"]["value"] == out["l_star"]
    ds = open_study(tmp_path / "gripper.h5")
    assert list(ds.stage.values) == ["calibrate", "design"]
    assert float(ds.optimum_metric.sel(stage="calibrate")) == pytest.approx(9.549, abs=1e-3)
    assert float(ds.optimum_metric.sel(stage="design")) == pytest.approx(16.0, abs=1e-3)


def test_the_design_stage_gets_the_calibrated_value(coarse_reference, plugins):
    """On the coarse mesh the calibrated c_g differs from the one the model files hold, so
    the design stage sees the chain's value only if the chain wrote it: the recorded inputs
    equal the calibration optimum, and l* equals Brent's root of d(l) − 16 mm simulated
    directly with that c_g (and the calibration's c_g gives d = 9.549 mm directly)."""
    study, result = coarse_reference
    c_g = result.results["c_g"]["value"]
    l_star = result.results["l_star"]["value"]
    stored = paths.get_number(read_model_data(study.parent / "gripper_model.toml"),
                              CG_PATHS[0])
    assert abs(c_g / stored - 1) > 0.01               # the coarse mesh calibrates apart
    design_case = result.record.cases[1]
    assert design_case.inputs == {p: c_g for p in CG_PATHS}

    data = paths.with_values(read_model_data(study.parent / "gripper_model.toml"),
                             {"mesh.nodes": [11, 11], "time.frames": 2}, numbers_only=False)
    spec = load_study(study, plugins)
    dspec = spec.task(spec.cases[1]).design_spec(plugins)
    metric = dspec.metric

    def d(c, length):
        ms = build_model(paths.with_values(data, {p: c for p in CG_PATHS}
                                           | {"geometry.length": length}),
                         study.parent / "gripper_model.toml", plugins)
        return metric.final(ms.model.simulate(ms.times, ms.options).positions, ms.model)

    assert d(c_g, 25.0) == pytest.approx(9.549, abs=2e-3)
    l_ref = optimize.brentq(lambda x: d(c_g, x) - 16.0, 25.0, 45.0, xtol=1e-5)
    assert l_star == pytest.approx(l_ref, abs=2e-3)


class StopAfter(Reporter):
    def __init__(self, n):
        self.n, self.seen = n, 0

    def event(self, case, event):
        if event.get("t") == "eval":
            self.seen += 1
            if self.seen >= self.n:
                raise KeyboardInterrupt


@pytest.mark.parametrize("stop_in", ["calibrate", "design"])
def test_interrupted_chain_resumes_without_recomputing(coarse_reference, plugins, tmp_path,
                                                       stop_in):
    """Ctrl-C in either stage, then run again: the finished stage is not simulated again,
    the unfinished one replays its journal, and the record equals the uninterrupted one."""
    study_ref, ref = coarse_reference
    n_cal = len(ref.record.cases[0].rows)
    stop = 3 if stop_in == "calibrate" else n_cal + 2
    study = chain_dir(tmp_path)
    spec = load_study(study, plugins)
    out = tmp_path / "runs" / "gripper.h5"
    first = run_study(spec, output=out, reporter=StopAfter(stop))
    assert first.interrupted and first.simulated == stop
    assert first.record.cases[1].status == ("pending" if stop_in == "calibrate" else "running")
    second = run_study(load_study(study, plugins), output=out)
    assert second.exit_code == 0
    total = sum(len(c.rows) for c in ref.record.cases)
    assert second.simulated == total - stop           # nothing done twice
    assert same_results(open_study(out), open_study(ref.output)) == []
    assert second.results["l_star"]["value"] == ref.results["l_star"]["value"]


def test_a_failed_stage_stops_the_chain(tmp_path, plugins):
    """A calibration whose bounds cannot reach 9.549 mm fails as out of reach; the design
    stage is recorded as failed "upstream", naming it, and the exit code is the root
    cause's (4, out of reach)."""
    study = chain_dir(tmp_path)
    cal = study.parent / "gripper_calibrate.toml"
    cal.write_text(cal.read_text().replace("bounds = [0.02, 0.15]", "bounds = [0.001, 0.002]"))
    result = run_study(load_study(study, plugins), output=tmp_path / "g.h5")
    cases = result.record.cases
    assert [c.status for c in cases] == ["failed", "failed"]
    assert cases[0].final["failure"] == "out_of_reach"
    assert cases[1].final["failure"] == "upstream" and "'calibrate'" in cases[1].final["reason"]
    assert len(cases[1].rows) == 0 and result.exit_code == 4
    assert result.results["l_star"]["value"] is None


@pytest.mark.parametrize("change,field,message", [
    ('inputs = { c_g = [', "stages[1].inputs.c_q", "not a result of an earlier stage"),
    ('outputs = { l_star = "geometry.length" }', "stages[1].outputs.l_star",
     "not a variable of gripper_design.toml"),
])
def test_bad_stage_is_one_line_exit_2(tmp_path, change, field, message):
    """An input that no earlier stage produces, an output that is not a variable of its
    stage's design: one line naming the file and field, exit code 2."""
    study = chain_dir(tmp_path)
    text = study.read_text()
    bad = change.replace("c_g", "c_q") if "inputs" in change else \
        change.replace("geometry.length", "geometry.width")
    study.write_text(text.replace(change, bad))
    res = CliRunner().invoke(studyctl, ["run", str(study), "-o", str(tmp_path / "x.h5")])
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in res.output
    assert str(study) in err and field in err and message in err
