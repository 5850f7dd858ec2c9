"""Paper-style tables of a study: one row per case, the columns the study file asks for.

A ``[table]`` in the study file names its columns; each column's ``value`` is a sweep
axis name (its coordinate) or one of :data:`QUANTITIES`; ``header`` and ``format`` (a
Python format spec such as ``".2f"``) are optional. ``names`` gives symbols for the
variable and metric names in default headers and notes::

    [table]
    title = "Table 1"
    names = { length = "l", chord_fixed = "l_c" }
    columns = [ { value = "h", header = "h (mm)", format = ".0f" },
                { value = "optimum", format = ".2f" }, { value = "error" } ]

A ``note`` column is added whenever a case has not ended well ("out of reach: closest
l = 40 mm gives l_c = 17.88 mm (target 20 mm)", "solver failed: …", "pending"). The
``measured`` column is filled from a CSV of measurements (``--measured``): one column per
sweep axis plus ``measured``; '#' lines are comments; several rows for one case (repeated
samples) give mean ± sample standard deviation (n).

The same table prints on the terminal (rich), and writes as CSV (raw numbers, full
precision, plus status and note), as Markdown and as JSON (the dashboard, ``--json``).
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import Table
from ..errors import UserError

QUANTITIES = {
    "optimum": "the best design's variable (optimum.<name> when there are several)",
    "metric": "the simulated metric at the optimum",
    "target": "the case's target metric",
    "error": "simulated − target",
    "abs_error": "|simulated − target|",
    "simulations": "forward simulations the case used",
    "status": "pending, running, done or failed",
    "wall_time": "simulation wall time of the case (s)",
    "measured": "the measured value (studyctl table --measured CSV)",
}


def parse_table(tt: Table | None, axes) -> dict:
    """Check a ``[table]`` (or make the default one) into a JSON-ready dict."""
    names = [a.name for a in axes]
    if tt is None:
        return {"title": "", "names": {}, "columns": default_columns(axes)}
    title = tt.string("title", "")
    nt = tt.table("names", {})
    symbols = {k: nt.string(k) for k in list(nt.keys())}
    nt.finish()
    columns = []
    for ct in tt.tables("columns", []):
        value = ct.string("value")
        if not (value in names or value in QUANTITIES or value.startswith("optimum.")):
            raise ct.error("value", f"unknown column {value!r}; allowed: the sweep axes ("
                           + (", ".join(names) or "none") + ") or " + ", ".join(QUANTITIES))
        header = ct.string("header", None)
        fmt = ct.string("format", None)
        if fmt is not None:
            try:
                format(1.5, fmt)
            except ValueError:
                raise ct.error("format", f"not a Python format spec for numbers: {fmt!r} "
                               "(e.g. \".2f\", \".4g\", \"+.3e\")") from None
        ct.finish()
        columns.append({"value": value, "header": header, "format": fmt})
    tt.finish()
    return {"title": title, "names": symbols, "columns": columns or default_columns(axes)}


def default_columns(axes) -> list[dict]:
    cols = [{"value": a.name, "header": None, "format": None} for a in axes]
    if not any(a.path == "design.target" for a in axes):
        cols.append({"value": "target", "header": None, "format": None})
    for v in ("optimum", "metric", "error", "simulations"):
        cols.append({"value": v, "header": None, "format": None})
    return cols


@dataclass
class CaseTable:
    title: str
    headers: list[str]
    values: list[str]                     # what each column shows (axis or quantity)
    rows: list[list] = field(default_factory=list)      # raw values
    cells: list[list[str]] = field(default_factory=list)  # formatted
    status: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    measured_spread: list[tuple] = field(default_factory=list)   # (sd, n) per row

    @property
    def has_notes(self) -> bool:
        return any(self.notes)


def case_table(ds, spec: dict | None = None, measured: dict | None = None) -> CaseTable:
    """The table of a study Dataset (:func:`fourdp.open_study`)."""
    spec = spec or json.loads(ds.attrs.get("table", "{}")) or {}
    dims = json_dims(ds)
    axes = {d: ds[d] for d in dims}
    columns = list(spec.get("columns") or [{"value": d, "header": None, "format": None}
                                           for d in dims] + [
        {"value": v, "header": None, "format": None}
        for v in ("target", "optimum", "metric", "error", "simulations")])
    values = [c["value"] for c in columns]
    if measured is None:
        columns = [c for c in columns if c["value"] != "measured"]
    elif "measured" not in values:
        columns.append({"value": "measured", "header": None, "format": None})
    symbols = spec.get("names", {})
    sym = lambda n: symbols.get(n, n)     # noqa: E731
    var_names = [str(v) for v in ds["variable"].values]
    var_units = _units_list(ds["variable"].attrs.get("units", "[]"), len(var_names))
    metric, munit = ds.attrs.get("metric_name", "metric"), ds.attrs.get("metric_unit", "")

    def header(c) -> str:
        if c["header"]:
            return c["header"]
        v = c["value"]
        if v in axes:
            a = axes[v].attrs
            name = a.get("long_name") or v
            return f"{name} ({a['units']})" if a.get("units") else name
        if v.startswith("optimum"):
            name = v.split(".", 1)[1] if "." in v else var_names[0]
            unit = var_units[var_names.index(name)] if name in var_names else ""
            return f"optimal {sym(name)}" + (f" ({unit})" if unit else "")
        u = f" ({munit})" if munit else ""
        return {"metric": f"simulated {sym(metric)}{u}", "target": f"target {sym(metric)}{u}",
                "error": f"error{u}", "abs_error": f"|error|{u}", "simulations": "simulations",
                "status": "status", "wall_time": "time (s)",
                "measured": f"measured {sym(metric)}{u}"}[v]

    table = CaseTable(spec.get("title", "") or f"{ds.attrs.get('name', 'study')}",
                      [header(c) for c in columns], [c["value"] for c in columns])
    grid = tuple(ds.sizes[d] for d in dims)
    for idx in np.ndindex(*grid):
        case = ds.isel({d: i for d, i in zip(dims, idx)})
        coords = tuple(_plain(case[d].values) for d in dims)
        status = str(case["status"].values)
        m = measured.get(coords) if measured else None
        row, cells = [], []
        for c in columns:
            v = _value(case, c["value"], var_names, m, dims)
            row.append(v)
            cells.append(_format(v, c["format"], c["value"], m))
        table.rows.append(row)
        table.cells.append(cells)
        table.status.append(status)
        table.notes.append(_note(case, status, var_names, var_units, sym, metric, munit))
        table.measured_spread.append((m[1], m[2]) if m else (math.nan, 0))
    return table


def json_dims(ds) -> list[str]:
    return json.loads(ds.attrs["dims"]) if "dims" in ds.attrs else [
        d for d in ds["status"].dims]


def _units_list(raw: str, n: int) -> list[str]:
    try:
        units = json.loads(raw)
    except ValueError:
        units = [raw] * n
    return units if isinstance(units, list) else [units] * n


def _plain(v):
    v = np.asarray(v).item()
    return v


def _value(case, value: str, var_names: list[str], measured, dims: list[str]):
    if value in dims:
        return _plain(case[value].values)
    if value == "optimum" or value.startswith("optimum."):
        name = value.split(".", 1)[1] if "." in value else var_names[0]
        return float(case["optimum"].sel(variable=name).values)
    key = {"metric": "optimum_metric", "target": "design_target", "error": "error",
           "simulations": "simulations", "status": "status", "wall_time": "case_wall_time"}
    if value in key:
        return _plain(case[key[value]].values)
    if value == "abs_error":
        return abs(float(case["error"].values))
    if value == "measured":
        return measured[0] if measured else math.nan
    raise KeyError(value)


def _format(v, fmt: str | None, value: str, measured) -> str:
    if isinstance(v, str):
        return v
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if isinstance(v, (int, np.integer)) and fmt is None:
        return str(v)
    text = format(v, fmt or ".6g")
    if value == "measured" and measured and measured[2] > 1:
        text += f" ± {format(measured[1], fmt or '.3g')} (n={measured[2]})"
    return text


def _note(case, status, var_names, var_units, sym, metric, munit) -> str:
    if status == "done":
        return ""
    if status != "failed":
        return status
    failure = str(case["failure"].values)
    reason = str(case["reason"].values)
    if failure == "out_of_reach":
        x = case["optimum"].values
        point = ", ".join(f"{sym(n)} = {xi:.4g}" + (f" {u}" if u else "")
                          for n, xi, u in zip(var_names, x, var_units))
        return (f"out of reach: closest {point} gives {sym(metric)} = "
                f"{float(case['optimum_metric'].values):.4g} {munit} (target "
                f"{float(case['design_target'].values):g} {munit})").replace("  ", " ")
    if failure == "solver":
        return f"solver failed: {reason}"
    return f"{failure or 'failed'}: {reason}"


# -- measured values ---------------------------------------------------------------------

def read_measured(path: str | Path, ds) -> dict[tuple, tuple[float, float, int]]:
    """A CSV of measurements → {case coordinates: (mean, sd, n)}."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise UserError(f"cannot read ({exc.strerror or exc})", file=str(path)) from None
    dims = json_dims(ds)
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise UserError("no header line", file=str(path))
    reader = csv.reader(io.StringIO("\n".join(line for _, line in lines)))
    header = [h.strip() for h in next(reader)]
    missing = [d for d in dims if d not in header]
    if missing:
        raise UserError(f"needs a column for every sweep axis ({', '.join(dims)}); missing: "
                        f"{', '.join(missing)}", file=str(path), line=lines[0][0])
    others = [h for h in header if h not in dims]
    column = "measured" if "measured" in header else (others[0] if len(others) == 1 else None)
    if column is None:
        raise UserError("needs a 'measured' column (the measured values)", file=str(path),
                        line=lines[0][0])
    samples: dict[tuple, list[float]] = {}
    for (lineno, _), row in zip(lines[1:], reader):
        cells = dict(zip(header, (c.strip() for c in row)))
        if not cells.get(column):
            continue                                 # an empty cell: no observation
        coords = []
        for d in dims:
            coords.append(_match(ds[d].values, cells.get(d, ""), path, lineno, d))
        try:
            value = float(cells[column])
        except ValueError:
            raise UserError(f"{column} = {cells[column]!r} is not a number", file=str(path),
                            line=lineno, field=column) from None
        samples.setdefault(tuple(coords), []).append(value)
    out = {}
    for key, vals in samples.items():
        a = np.array(vals)
        out[key] = (float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else math.nan, a.size)
    return out


def _match(values, cell: str, path, lineno, dim):
    for v in values:
        v = _plain(v)
        if isinstance(v, str):
            if cell == v:
                return v
        else:
            try:
                if math.isclose(float(cell), float(v), rel_tol=1e-9, abs_tol=1e-12):
                    return v
            except ValueError:
                break
    raise UserError(f"{dim} = {cell!r} is not a value of the sweep (it has: "
                    + ", ".join(str(_plain(v)) for v in values) + ")", file=str(path),
                    line=lineno, field=dim)


# -- output ------------------------------------------------------------------------------

def _with_notes(table: CaseTable) -> tuple[list[str], list[list[str]]]:
    headers = list(table.headers)
    cells = [list(r) for r in table.cells]
    if table.has_notes:
        headers.append("note")
        for r, note in zip(cells, table.notes):
            r.append(note)
    return headers, cells


def to_rich(table: CaseTable):
    """The table for the terminal; notes as numbered footnotes under it (they are long)."""
    from rich.console import Group
    from rich.table import Table as RichTable
    from rich.text import Text
    t = RichTable(title=table.title)
    for h in table.headers + (["note"] if table.has_notes else []):
        t.add_column(h, justify="left" if h == "note" else "right")
    footnotes = []
    for r, status, note in zip(table.cells, table.status, table.notes):
        style = None if status == "done" else ("red" if status == "failed" else "yellow")
        mark = []
        if table.has_notes:
            if note:
                footnotes.append(note)
                mark = [f"({len(footnotes)})"]
            else:
                mark = [""]
        t.add_row(*r, *mark, style=style)
    return Group(t, *[Text(f"({i}) {n}") for i, n in enumerate(footnotes, 1)])


def to_markdown(table: CaseTable) -> str:
    headers, cells = _with_notes(table)
    esc = lambda s: str(s).replace("|", "\\|")      # noqa: E731
    lines = []
    if table.title:
        lines += [f"**{esc(table.title)}**", ""]
    lines.append("| " + " | ".join(esc(h) for h in headers) + " |")
    lines.append("|" + "|".join(":---" if h == "note" else "---:" for h in headers) + "|")
    for r in cells:
        lines.append("| " + " | ".join(esc(c) for c in r) + " |")
    return "\n".join(lines) + "\n"


def to_json(table: CaseTable) -> dict:
    """The table as one JSON-ready object: title, columns, one row per case (NaN: null)
    with its status and note."""
    return {"title": table.title, "columns": table.headers, "rows": [
        dict(zip(table.headers, [None if isinstance(v, float) and v != v else v
                                 for v in row]), status=st, note=note)
        for row, st, note in zip(table.rows, table.status, table.notes)]}


def to_csv(table: CaseTable) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    spread = "measured" in table.values and any(n > 1 for _, n in table.measured_spread)
    head = list(table.headers) + (["measured sd", "measured n"] if spread else []) + \
        ["status", "note"]
    w.writerow(head)
    for row, status, note, (sd, n) in zip(table.rows, table.status, table.notes,
                                          table.measured_spread):
        raw = ["" if isinstance(v, float) and math.isnan(v) else
               (repr(float(v)) if isinstance(v, float) else v) for v in row]
        extra = (["" if math.isnan(sd) else repr(sd), n] if spread else [])
        w.writerow(raw + extra + [status, note])
    return buf.getvalue()
