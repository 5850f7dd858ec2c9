"""Model fields named by path: ``geometry.length``, ``geometry.layers[1].thickness``.

A design variable, a sweep axis and a calibration parameter are all a path into the
model file's merged tables plus a number; changing the value and rebuilding the model
is the whole mechanism (the mesh keeps its node counts and stretches with the length).
"""

from __future__ import annotations

import copy
import re

from ..errors import UserError

_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_\-]*)((?:\[\d+\])*)$")


def parse(path: str) -> list[str | int]:
    """``a.b[2].c`` → ["a", "b", 2, "c"]."""
    keys: list[str | int] = []
    for part in path.split("."):
        m = _PART.match(part)
        if not m:
            raise UserError(f"malformed path {path!r} (expected e.g. geometry.layers[1].thickness)")
        keys.append(m.group(1))
        keys.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return keys


def get(data: dict, path: str):
    """The value at ``path``; an error names the first key that does not exist."""
    node = data
    walked = []
    for key in parse(path):
        if isinstance(key, int):
            if not isinstance(node, list) or key >= len(node):
                raise UserError(f"path {path!r} does not exist: {'.'.join(walked) or 'top'} "
                                f"has no entry [{key}]")
        elif not isinstance(node, dict) or key not in node:
            here = sorted(node) if isinstance(node, dict) else []
            raise UserError(f"path {path!r} does not exist: no {key!r} in "
                            f"{'.'.join(map(str, walked)) or 'the model file'}"
                            + (f" (it has: {', '.join(here)})" if here else ""))
        node = node[key]
        walked.append(str(key))
    return node


def get_number(data: dict, path: str) -> float:
    value = get(data, path)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise UserError(f"path {path!r} holds {value!r}, not a number")
    return float(value)


def with_values(data: dict, values: dict, numbers_only: bool = True) -> dict:
    """A deep copy of ``data`` with each existing path set to its value (origins kept for
    errors). Design variables are numbers; fixed overrides (``[design.set]``) may be any
    TOML value."""
    new = copy.deepcopy(data)
    for path, value in values.items():
        keys = parse(path)
        if numbers_only:
            get_number(new, path)
            value = float(value)
        else:
            get(new, path)
        node = new
        for key in keys[:-1]:
            node = node[key]
        node[keys[-1]] = value
    return new
