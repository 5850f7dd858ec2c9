"""Progress of a running study: one line per running case and one for the whole study.

:class:`Reporter` is the interface (and the silent default); :class:`RichProgress` draws
on stderr with rich — the study's bar (cases ended / all), a line per running case with
its iteration, design point and metric, and one printed line per case as it ends.
"""

from __future__ import annotations

import json

from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, SpinnerColumn, TextColumn, \
    TimeElapsedColumn


class Reporter:
    """Told about the run by the runner; subclasses draw it."""

    def begin(self, record, todo: int, executor: str) -> None:
        pass

    def event(self, case, event: dict) -> None:
        pass

    def end(self) -> None:
        pass


class RichProgress(Reporter):
    def __init__(self, console: Console | None = None):
        self.console = console or Console(stderr=True)
        self.progress: Progress | None = None
        self.tasks: dict[str, int] = {}

    def begin(self, record, todo, executor):
        self.record = record
        m = record.manifest
        header = record.cases[0].info["header"] if record.cases else {}
        self.names = json.loads(header.get("variable_names", "[]"))
        self.metric = header.get("metric_name", "metric")
        self.progress = Progress(SpinnerColumn(), TextColumn("{task.description}"),
                                 BarColumn(bar_width=24), MofNCompleteColumn(),
                                 TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
                                 console=self.console, transient=True)
        self.progress.start()
        ended = sum(c.status in ("done", "failed") for c in record.cases)
        self.overall = self.progress.add_task(
            f"[bold]{escape(m['name'])}[/] cases", total=len(record.cases), completed=ended,
            info=f"{executor}; {todo} to run")

    def event(self, case, event):
        if self.progress is None:
            return
        kind = event.get("t")
        key = case.key
        if kind == "start" and key not in self.tasks:
            self.tasks[key] = self.progress.add_task(f"  {escape(case.label)}", total=None,
                                                     info="starting")
        elif kind == "eval" and key in self.tasks:
            names, metric = _names(case, self.names, self.metric)
            x = ", ".join(f"{n} = {v:.5g}" for n, v in zip(names, event["x"]))
            self.progress.update(self.tasks[key], completed=event["i"] + 1,
                                 info=f"it {event['i']}: {x} → {metric} = "
                                      f"{event['metric']:.5g}")
        elif kind in ("done", "failed"):
            if key in self.tasks:
                self.progress.remove_task(self.tasks.pop(key))
            self.progress.advance(self.overall)
            self.progress.console.print(_ending(case, event,
                                                *_names(case, self.names, self.metric)))

    def end(self):
        if self.progress is not None:
            self.progress.stop()
            self.progress = None


def _names(case, names, metric):
    """The case's own variable and metric names (the stages of a chain differ)."""
    header = case.info.get("header", {})
    return (json.loads(header["variable_names"]) if "variable_names" in header else names,
            header.get("metric_name", metric))


def _ending(case, event, names, metric) -> str:
    outcome = event.get("outcome") or {}
    if event["t"] == "done":
        x = json.loads(outcome["optimum"])
        point = ", ".join(f"{n} = {v:.6g}" for n, v in zip(names, x))
        return (f"[green]✓[/] {escape(case.label)}: {point}, {metric} = "
                f"{outcome['optimum_metric']:.6g} ({outcome['simulations']} simulations)")
    return (f"[red]✗[/] {escape(case.label)}: {event.get('failure', 'failed')}: "
            f"{escape(event.get('reason', ''))}")
