"""The README's Python examples run (issue 17 item 8).

Every ```python block of README.md is either an interactive session (``>>>``), run as a
doctest, or a plugin file (its first line ``# path/to/file.py — ...``), written there and
loaded. They run in one directory that holds what the README's commands before them
produce: ``runs/table1.h5`` from ``studyctl run studies/table1.toml`` (the real Table 1;
the hopeless case's fallback search capped as in tests/study/test_table1.py, which does
not change any other case).
"""

from __future__ import annotations

import doctest
import re
import shutil
from pathlib import Path

import pytest

import fourdp
from fourdp.study import load_study, run_study

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TABLE1 = ("table1.toml", "table1_design.toml", "table1_model.toml", "materials.toml",
          "calibrated.toml")


def python_blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", README.read_text(encoding="utf-8"),
                      re.M | re.S)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("readme")
    for name in TABLE1:
        shutil.copy(ROOT / "studies" / name, d / name)
    study = d / "table1.toml"
    study.write_text(study.read_text() + '\n[study.set]\n"design.optimizer" = '
                     '{ name = "bracket_root", max_evaluations = 14 }\n')
    (d / "runs").mkdir()
    run_study(load_study(study, fourdp.plugin_manager()), output=d / "runs" / "table1.h5",
              executor="processes", workers=2)
    return d


def test_the_readme_has_sessions_and_a_plugin_file():
    blocks = python_blocks()
    assert sum(">>>" in b for b in blocks) >= 2
    assert all(">>>" in b or re.match(r"# [\w/]+\.py ", b) for b in blocks), \
        "a ```python block is neither a >>> session nor a '# file.py' plugin file"


@pytest.mark.parametrize("k", range(len(python_blocks())))
def test_readme_python_block_runs(k, workdir, monkeypatch):
    monkeypatch.chdir(workdir)
    monkeypatch.delenv("FOURDP_PLUGINS", raising=False)
    block = python_blocks()[k]
    if ">>>" in block:
        test = doctest.DocTestParser().get_doctest(block, {}, f"README.md python block {k}",
                                                  str(README), 0)
        runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE)
        runner.run(test)
        assert runner.failures == 0, f"{runner.failures} of {runner.tries} examples failed"
        return
    path = workdir / re.match(r"# ([\w/]+\.py) ", block).group(1)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(block, encoding="utf-8")
    plugins = fourdp.plugin_manager([path.parent])
    kinds = re.findall(r'kind = "(\w+)"', block)
    assert kinds and all(kind in plugins.materials for kind in kinds)
    assert not plugins.warnings
