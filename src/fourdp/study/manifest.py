"""The manifest's shape, checked wherever one is read.

A manifest (written by :meth:`fourdp.study.studyfile.StudySpec.manifest`, kept in the
run journal's ``manifest.json`` and in the HDF5 record) is what every reader —
``studyctl status``, ``table``, ``run`` resuming, :func:`fourdp.open_study` — takes the
study's name, axes and cases from. A file that parses but lacks what they rely on (an
edited, truncated or foreign JSON file) is refused in one line naming the first wrong
entry, instead of a ``KeyError`` deep in a reader.
"""

from __future__ import annotations

import json

from ..errors import UserError

FORMAT = "fourdp-study"

_NUMBER = (int, float)
#: what the readers index: key → type, a nested dict (a table of that shape), or a
#: one-entry list (a list whose every entry has that shape); other keys are free
_HEADER = {"variables": str, "variable_names": str, "variable_units": str,
           "metric_name": str, "target": _NUMBER}
_CASE = {"key": str, "index": [int], "coords": dict, "settings": dict, "label": str,
         "header": _HEADER, "n_nodes": int, "dim": int, "connectivity": list}
_SHAPE = {"format": str, "name": str, "study_file": str, "hash": str,
          "fourdp_version": str, "units": str, "files": [{"path": str, "sha256": str}],
          "axes": [{"name": str, "values": list, "units": str}], "cases": [_CASE]}
#: keys the readers use only when present
_OPTIONAL = {"created": str, "table": dict, "results": dict, "stages": [dict]}


def check_manifest(manifest, where: str) -> dict:
    """``manifest`` if it has the shape the readers rely on; else a :class:`UserError`
    on ``where`` (the file it came from)."""
    problem = _wrong(manifest, _SHAPE, "")
    if problem is None:
        problem = next(filter(None, (_wrong(manifest[k], s, k) for k, s in _OPTIONAL.items()
                                     if k in manifest)), None)
    if problem is None:
        problem = _inconsistent(manifest)
    if problem:
        raise UserError(f"not a valid study manifest: {problem}; it was not written by "
                        "`studyctl run` (or was edited) — run the study again with --restart",
                        file=where)
    return manifest


def _wrong(value, shape, path: str) -> str | None:
    """The first place where ``value`` differs from ``shape``, or None."""
    if isinstance(shape, dict):
        if not isinstance(value, dict):
            return f"{path or 'the manifest'} must be a JSON object, got {_short(value)}"
        for key, sub in shape.items():
            here = f"{path}.{key}" if path else key
            if key not in value:
                return f"{here!r} is missing"
            problem = _wrong(value[key], sub, here)
            if problem:
                return problem
        return None
    if isinstance(shape, list):
        if not isinstance(value, list):
            return f"{path!r} must be a list, got {_short(value)}"
        return next(filter(None, (_wrong(v, shape[0], f"{path}[{i}]")
                                  for i, v in enumerate(value))), None)
    if isinstance(value, bool) or not isinstance(value, shape):
        kind = "a number" if shape is _NUMBER else f"{'an' if shape is int else 'a'} " + {
            str: "string", int: "integer", dict: "JSON object", list: "list"}[shape]
        return f"{path!r} must be {kind}, got {_short(value)}"
    return None


def _inconsistent(m: dict) -> str | None:
    """What the shape cannot say: the format, and cases that fit the axes."""
    if m["format"] != FORMAT:
        return f"'format' is {m['format']!r}, not {FORMAT!r}"
    if not m["cases"]:
        return "'cases' is empty"
    sizes = [len(a["values"]) for a in m["axes"]]
    for i, c in enumerate(m["cases"]):
        if not c["key"].isdigit() or int(c["key"]) != i:
            return f"'cases[{i}].key' is {c['key']!r}, not case number {i}"
        if len(c["index"]) != len(sizes) or not all(
                0 <= k < n for k, n in zip(c["index"], sizes)):
            return f"'cases[{i}].index' {c['index']} does not fit the axes' sizes {sizes}"
        for key in ("variables", "variable_names", "variable_units"):
            try:
                ok = isinstance(json.loads(c["header"][key]), list)
            except ValueError:
                ok = False
            if not ok:
                return f"'cases[{i}].header.{key}' is not a JSON list"
    return None


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
