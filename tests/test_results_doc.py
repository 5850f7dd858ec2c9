"""docs/results.md: its Python examples run as doctests on a fresh Fig. 2(b) result, and
a result file holds the mesh's node and element sets (issue 17 item 8)."""

from __future__ import annotations

import doctest
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import fourdp
from fourdp.cli import studyctl
from fourdp.errors import UserError
from fourdp.fe.results import element_set, node_set

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "results.md"


def python_blocks(path: Path) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", path.read_text(encoding="utf-8"), re.M | re.S)


@pytest.fixture(scope="module")
def fig2b(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("fig2b")
    for name in ("fig2b_forward.toml", "materials.toml", "calibrated.toml"):
        shutil.copy(ROOT / "studies" / name, d / name)
    return d


def test_the_pages_examples_run(fig2b, monkeypatch):
    monkeypatch.chdir(fig2b)
    result = CliRunner().invoke(studyctl, ["simulate", "fig2b_forward.toml"])
    assert result.exit_code == 0, result.output
    blocks = python_blocks(DOC)
    assert len(blocks) >= 4
    globs: dict = {}
    parser, runner = doctest.DocTestParser(), doctest.DocTestRunner(
        optionflags=doctest.NORMALIZE_WHITESPACE)
    for k, block in enumerate(blocks):
        test = parser.get_doctest(block, globs, f"results.md block {k}", str(DOC), 0)
        assert test.examples, f"block {k} has no >>> examples"
        runner.run(test, clear_globs=False)
        globs = test.globs                       # the page is one session
    assert runner.failures == 0, f"{runner.failures} of {runner.tries} examples failed"


def test_node_and_element_sets_round_trip_through_the_file(tmp_path):
    spec = fourdp.load_model(ROOT / "studies" / "table1_model.toml")
    spec.model.fix(spec.model.mesh.node_set("left"))        # anything: sets are what counts
    mesh = spec.model.mesh
    result = fourdp.Result(times=np.array([0.0]), positions=mesh.X[None], model=spec.model,
                           stats={}, integrator="implicit")
    ds = fourdp.open_result(result.write(tmp_path / "r.h5"))
    assert sorted(ds.node_set.values.tolist()) == sorted(mesh.node_sets)
    for name, nodes in mesh.node_sets.items():
        assert np.array_equal(node_set(ds, name), np.sort(nodes)), name
    for name, elements in mesh.element_sets.items():
        assert np.array_equal(element_set(ds, name), np.sort(elements)), name
    assert any(n.endswith("_top_right") for n in mesh.node_sets)    # the base's sets too
    with pytest.raises(UserError, match="unknown node set 'tip'; the result has: all, "):
        node_set(ds, "tip")


def test_the_documented_element_orders_are_the_meshes():
    """The local orders in the page's table: reference coordinates of the local nodes."""
    from fourdp.fe.elements import element_family
    ref = {name: element_family(name).ref_nodes for name in ("quad4", "quad9", "hex8", "hex27")}
    assert ref["quad4"].tolist() == [[-1, -1], [1, -1], [-1, 1], [1, 1]]
    for name, n in (("quad9", 3), ("hex27", 3), ("hex8", 2)):
        dim = ref[name].shape[1]
        for a, xi in enumerate(ref[name]):
            idx = [(a // n ** d) % n for d in range(dim)]          # a = i + n j + n² k
            expected = [i - 1 if n == 3 else 2 * i - 1 for i in idx]
            assert xi.tolist() == expected, (name, a)
    mesh = fourdp.strip_mesh(4.0, [("a", 2.0)], nodes=(3, 3), element="tri3")
    X = mesh.X
    assert mesh.conn[0].tolist() == [0, 1, 4] and mesh.conn[1].tolist() == [0, 4, 3]
    for tri in mesh.conn:                                           # counter-clockwise
        a, b, c = X[tri]
        assert (b - a)[0] * (c - a)[1] - (b - a)[1] * (c - a)[0] > 0
