"""Every ``studyctl`` command the README shows parses against the real command line
(issue 16): the commands and sub-commands exist, every option is one of theirs with a
value it accepts, and every study file it names is in the repository. Running them is
``make demo``'s and the tests' (each command has its own); this catches the README
drifting from the code — a renamed option, a moved command, a deleted study file.

README syntax: ``[--json]`` is optional (checked as given), ``a|b|c`` alternatives (each
is checked), upper-case placeholders stand for the user's files and numbers.
"""

from __future__ import annotations

import itertools
import re
import shlex
import warnings
from pathlib import Path

import click
import pytest

from fourdp.cli import studyctl

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
#: what a placeholder stands for where an option needs a value of its type
PLACEHOLDERS = {"N": "2", "σ": "0.05", "S": "1", "HOST": "localhost"}


def readme_commands() -> list[str]:
    """``studyctl …`` lines of the ```sh blocks, and inline `studyctl …` in the prose."""
    found = [line.split("#")[0].strip()
             for block in re.findall(r"^```sh\n(.*?)^```", README, re.M | re.S)
             for line in block.splitlines() if line.strip().startswith("studyctl ")]
    prose = re.sub(r"^```.*?^```", "", README, flags=re.M | re.S)
    found += [" ".join(span.split()) for span in re.findall(r"`(studyctl [^`]*)`", prose)]
    return list(dict.fromkeys(found))


def variants(command: str) -> list[list[str]]:
    """The argument lists a README command stands for: brackets dropped, one list per
    alternative of each ``a|b`` token, placeholders replaced."""
    tokens = shlex.split(command.replace("[", " ").replace("]", " "))[1:]
    choices = [t.split("|") if "|" in t and "://" not in t else [t] for t in tokens]
    return [[PLACEHOLDERS.get(t, t) for t in combo] for combo in itertools.product(*choices)]


def parse(args: list[str]) -> None:
    """Parse like ``studyctl ARGS`` without running anything: the group's options, then
    each (sub-)command's. A command named without its arguments (prose that mentions it)
    only needs to exist."""
    args = [a for a in args if a != "--help"]
    if not args:
        return
    ctx = studyctl.make_context("studyctl", list(args))
    command, rest = studyctl, unparsed(ctx)
    while isinstance(command, click.Group) and rest:
        name, command, rest = command.resolve_command(ctx, rest)
        try:
            ctx = command.make_context(name, list(rest), parent=ctx)
        except click.MissingParameter:
            return
        rest = unparsed(ctx) if isinstance(command, click.Group) else []


def unparsed(ctx: click.Context) -> list[str]:
    """What a group left for its sub-command (click 9 will have it all in ``args``)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return [*ctx.protected_args, *ctx.args]


COMMANDS = readme_commands()


def test_the_readme_shows_the_commands():
    assert len(COMMANDS) >= 30
    names = {c.split()[1] for c in COMMANDS if not c.split()[1].startswith("-")}
    assert {"simulate", "design", "run", "diagnose", "contours", "export"} <= names


@pytest.mark.parametrize("command", COMMANDS)
def test_a_readme_command_parses(command):
    for args in variants(command):
        try:
            parse(args)
        except click.UsageError as exc:
            pytest.fail(f"{command!r} ({' '.join(args)}): {exc.format_message()}")
    for path in re.findall(r"\bstudies/[\w./-]+", command):
        written = "--write-calibration" in command and command.endswith(path)
        assert written or (ROOT / path).exists(), path


@pytest.mark.parametrize("args", [["simulate", "a.toml", "--jsn"], ["contours", "stdy"],
                                  ["run", "s.toml", "--executor", "threads"],
                                  ["serve", "runs", "--port", "0"]])
def test_a_wrong_command_does_not_parse(args):
    with pytest.raises(click.UsageError):
        parse(args)


def dotted_names() -> list[str]:
    text = README + "".join(p.read_text(encoding="utf-8")
                            for p in sorted((ROOT / "docs").glob("*.md")))
    return sorted(set(re.findall(r"\bfourdp(?:\.[a-z_]+)+", text)))


@pytest.mark.parametrize("dotted", dotted_names())
def test_a_name_the_docs_give_exists(dotted):
    """``fourdp.x.y`` in the README and docs/ is a module or an attribute of one — at its
    new path (an old path only where the text says it moved)."""
    import importlib

    import fourdp
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        name = ".".join(parts[:k])
        if name in fourdp.MOVED:
            assert "moved" in README.lower() and f"`{name}` → `{fourdp.MOVED[name]}`" in README
            return
        try:
            obj = importlib.import_module(name)
            break
        except ModuleNotFoundError:
            continue
    for attr in parts[k:]:
        obj = getattr(obj, attr)
