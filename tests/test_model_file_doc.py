"""docs/model-file.md documents every field the model-file checker accepts, and nothing
else (issue 17 item 8).

The accepted fields come from watching the checker read a corpus of model files
(``tests/model_file_fields.py``: every file in ``studies/`` and variants taking every
branch); the documented ones are the backticked first cells of the tables under each
section heading of the page (``### `[mesh]` ``). A field the checker reads that the page
does not list — or one it lists that no model file can hold — fails here.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import fourdp
from model_file_fields import accepted

DOC = Path(__file__).resolve().parents[1] / "docs" / "model-file.md"


def documented(text: str) -> dict[str, set[str]]:
    """Section heading → the fields of the tables under it (headings without a
    backticked section name, such as "Node sets", end a section)."""
    sections: dict[str, set[str]] = {}
    current = None
    in_code = False
    for line in text.splitlines():
        if line.startswith("```"):
            in_code = not in_code
            continue
        if in_code:
            continue
        heading = re.match(r"^#{2,4} `([^`]+)`\s*$", line)
        if heading:
            current = heading.group(1)
            sections.setdefault(current, set())
            continue
        if line.startswith("#"):
            current = None
            continue
        row = re.match(r"^\| `(\w+)` \|", line)
        if row and current is not None:
            sections[current].add(row.group(1))
    return {k: v for k, v in sections.items() if v}


@pytest.fixture(scope="module")
def fields(tmp_path_factory) -> dict[str, set[str]]:
    return accepted(tmp_path_factory.mktemp("corpus"))


def test_every_accepted_field_is_documented_and_nothing_else(fields):
    docs = documented(DOC.read_text(encoding="utf-8"))
    problems = []
    for section in sorted(set(fields) | set(docs)):
        have, doc = fields.get(section, set()), docs.get(section, set())
        if have - doc:
            problems.append(f"{section}: accepted but not documented: {sorted(have - doc)}")
        if doc - have:
            problems.append(f"{section}: documented but not accepted: {sorted(doc - have)}")
    assert not problems, "\n".join(problems)


def test_every_built_in_material_and_term_kind_has_its_section(fields):
    plugins = fourdp.plugin_manager()
    docs = documented(DOC.read_text(encoding="utf-8"))
    for kind in plugins.materials.names():
        assert f'[materials.NAME] model = "{kind}"' in docs, kind
    for kind in plugins.terms.names():
        assert f'[[terms]] kind = "{kind}"' in docs, kind


def test_the_node_sets_the_page_names_exist():
    """The node-set names in the page's table are those a mesh has."""
    from fourdp.fe.mesh import Base
    text = DOC.read_text(encoding="utf-8")
    table = text[text.index("### Node sets and element sets"):text.index("## `[materials.NAME]`")]
    first_cells = [row.split("|")[1] for row in table.split("Element sets")[0].splitlines()
                   if row.startswith("| `")]
    names = {n.replace("<base>", "base") for cell in first_cells
             for n in re.findall(r"`([a-z_0-9<>]+)`", cell)}
    mesh = fourdp.strip_mesh(20.0, [("tpu", 1.0), ("gel", 1.0)], nodes=(11, 5),
                             base=Base("base", 5.0, 1.0, 2, 2))
    from fourdp.fe.bodies import mirrored_pair
    both = mirrored_pair(mesh, -2.0)
    box = fourdp.strip_mesh(20.0, [("tpu", 1.0)], nodes=(5, 3, 3), element="hex27", width=2.0)
    have = set(both.node_sets) | set(box.node_sets)
    assert names == have, (names ^ have)
