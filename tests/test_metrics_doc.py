"""docs/metrics.md has a section for every registered metric, listing exactly the options
its ``from_table`` accepts (issue 17 item 8)."""

from __future__ import annotations

import re
from pathlib import Path

import fourdp
from fourdp.config import Table
from fourdp.errors import UserError

DOC = Path(__file__).resolve().parents[1] / "docs" / "metrics.md"


class Asking(Table):
    """An empty options table that notes every option a metric looks for."""

    def __init__(self):
        super().__init__({}, file="design.toml", prefix="design.metric")
        self.asked: set[str] = set()

    def __contains__(self, key):
        self.asked.add(key)
        return super().__contains__(key)

    def raw(self, key, *default):
        self.asked.add(key)
        return super().raw(key, *default)


def accepted_options(cls) -> set[str]:
    table = Asking()
    try:
        cls.from_table(table)
    except UserError:            # e.g. shape_distance without points: asked all the same
        pass
    return table.asked


def documented(text: str) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    current = None
    for line in text.splitlines():
        heading = re.match(r"^## `(\w+)`\s*$", line)
        if heading:
            current = heading.group(1)
            out[current] = set()
        elif line.startswith("#"):
            current = None
        elif current and (row := re.match(r"^\| `(\w+)` \|", line)):
            out[current].add(row.group(1))
    return out


def test_every_metric_and_option_is_documented_and_nothing_else():
    metrics = fourdp.plugin_manager().metrics
    docs = documented(DOC.read_text(encoding="utf-8"))
    assert set(docs) == set(metrics.names())
    for name in metrics.names():
        assert docs[name] == accepted_options(metrics.get(name)), name
