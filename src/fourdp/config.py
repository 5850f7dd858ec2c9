"""Reading TOML input with errors that name the file, the line and the field.

A :class:`Table` wraps one TOML table and remembers where it came from. Every read is
checked (type, range, allowed names) and every key read is ticked off, so that
:meth:`Table.finish` can reject misspelt or unknown fields instead of ignoring them.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any, Callable, Iterable

from .errors import UserError

_MISSING = object()


def load_toml(path: str | Path) -> "Table":
    """Parse a TOML file into a checked :class:`Table` (syntax errors become one line)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError("file not found", file=str(path)) from None
    except UnicodeDecodeError as exc:
        raise UserError(f"not UTF-8 text (byte {exc.start}: a binary file, or saved as UTF-16?);"
                        " TOML files must be UTF-8", file=str(path)) from None
    except OSError as exc:
        raise UserError(f"cannot read file ({exc.strerror})", file=str(path)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"not valid TOML: {exc}", file=str(path)) from None
    return Table(data, file=str(path), text=text)


class Table:
    """A TOML table with its origin, typed accessors and unknown-field detection."""

    def __init__(self, data: dict, *, file: str | None = None, prefix: str = "",
                 text: str | None = None):
        self.data = data
        self.file = file
        self.prefix = prefix
        self.text = text
        self._used: set[str] = set()

    # -- locating ------------------------------------------------------------------------
    def path(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def line_of(self, key: str) -> int | None:
        """Best-effort line number of ``key`` (tomllib keeps none).

        Searches the table's own section: from its header (the n-th ``[[a.b]]`` for
        ``a.b[n]``) to the next header. A table written inline (``x = { ... }`` or inside
        an inline array) has no header: then the line that assigns it is the answer.
        """
        if not self.text:
            return None
        lines = self.text.splitlines()
        start, end = 0, len(lines)
        if self.prefix:
            m = re.match(r"^(.*?)(?:\[(\d+)\])?$", self.prefix)
            head, index = m.group(1), int(m.group(2) or 0)
            head_re = re.compile(r"^\s*\[\[?\s*" + re.escape(re.sub(r"\[\d+\]", "", head))
                                 + r"\s*\]\]?\s*(#.*)?$")
            hits = [i for i, line in enumerate(lines) if head_re.match(line)]
            if len(hits) <= index:
                owner = re.sub(r"\[\d+\]", "", head).rsplit(".", 1)[-1]
                assign = re.compile(r"^\s*" + re.escape(owner) + r"\s*=")
                return next((i + 1 for i, line in enumerate(lines) if assign.match(line)), None)
            start = hits[index] + 1
        for j in range(start, len(lines)):
            if lines[j].lstrip().startswith("["):
                end = j
                break
        key_pattern = re.compile(r"^\s*\"?" + re.escape(key) + r"\"?\s*=")
        return next((i + 1 for i in range(start, end) if key_pattern.match(lines[i])), None)

    def error(self, key: str | None, message: str) -> UserError:
        field = self.path(key) if key is not None else (self.prefix or None)
        line = self.line_of(key) if key is not None else None
        return UserError(message, file=self.file, field=field, line=line)

    # -- reading -------------------------------------------------------------------------
    def __contains__(self, key: str) -> bool:
        return key in self.data

    def keys(self) -> Iterable[str]:
        return self.data.keys()

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        self._used.add(key)
        if key not in self.data:
            if default is _MISSING:
                raise self.error(key, "is required but missing")
            return default
        return self.data[key]

    def number(self, key: str, default: Any = _MISSING, *, positive: bool = False,
               nonnegative: bool = False, below: float | None = None,
               above: float | None = None) -> float:
        value = self.raw(key, default)
        if value is None:
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, f"must be finite, got {value!r}")
        if positive and value <= 0:
            raise self.error(key, f"must be > 0, got {value:g}")
        if nonnegative and value < 0:
            raise self.error(key, f"must be >= 0, got {value:g}")
        if below is not None and value >= below:
            raise self.error(key, f"must be < {below:g}, got {value:g}")
        if above is not None and value <= above:
            raise self.error(key, f"must be > {above:g}, got {value:g}")
        return value

    def integer(self, key: str, default: Any = _MISSING, *, minimum: int | None = None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be >= {minimum}, got {value}")
        return value

    def string(self, key: str, default: Any = _MISSING, *,
               choices: Iterable[str] | None = None) -> str:
        value = self.raw(key, default)
        if value is None:
            return value
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {value!r}")
        if choices is not None:
            choices = list(choices)
            if value not in choices:
                raise self.error(key, f"unknown value {value!r}; allowed: {', '.join(choices)}")
        return value

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {value!r}")
        return value

    def vector(self, key: str, default: Any = _MISSING, *, length: int | None = None,
               check: Callable[[float], bool] | None = None, what: str = "") -> list[float]:
        value = self.raw(key, default)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise self.error(key, f"must be a list of numbers, got {value!r}")
        if length is not None and len(value) != length:
            raise self.error(key, f"must have {length} entries, got {len(value)}")
        if check is not None and not all(check(float(v)) for v in value):
            raise self.error(key, f"every entry must be {what}, got {value!r}")
        return [float(v) for v in value]

    def table(self, key: str, default: Any = _MISSING) -> "Table":
        value = self.raw(key, default)
        if value is None:
            return None
        if not isinstance(value, dict):
            raise self.error(key, f"must be a table, got {value!r}")
        return Table(value, file=self.file, prefix=self.path(key), text=self.text)

    def tables(self, key: str, default: Any = _MISSING) -> list["Table"]:
        """An array of tables (``[[key]]``)."""
        value = self.raw(key, default)
        if isinstance(value, dict):
            value = [value]
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(key, "must be an array of tables ([[...]])")
        return [Table(v, file=self.file, prefix=f"{self.path(key)}[{i}]", text=self.text)
                for i, v in enumerate(value)]

    def finish(self, allowed_extra: Iterable[str] = ()) -> None:
        """Reject keys that were never read: a misspelt field must not pass silently."""
        extra = set(self.data) - self._used - set(allowed_extra)
        if extra:
            key = sorted(extra)[0]
            raise self.error(key, "unknown field; allowed here: "
                             + ", ".join(sorted(self._used | set(allowed_extra))))
