"""The UI cases of tests/ui: read a case's inline expectations, run it, compare.

The annotation language is described in tests/ui/README.md. In short, inside a case
``<case>.pzs``:

    stiffness -3 N*m/rad        # error[E-sign]: stiffness must be positive
    final omega 0 rad
    #                   ^^^ error[E-dimension]: final value of 'omega'
    #! error[E-unknown-name]: no task named 'x'
    #$ pzc compile --task computed

- a trailing ``# error[CODE]: TEXT`` expects a diagnostic on that line;
- a comment line ``#  ^^^ error[CODE]: TEXT`` expects one on the line above it (the
  nearest line that is not a caret line), starting at the column of the first ``^``
  and underlined exactly as wide as the carets;
- ``#! error[CODE]: TEXT`` expects a diagnostic without a position (line 0);
- ``#$ pzc COMMAND ARGS`` is the command to run, the case file inserted after COMMAND
  (default ``pzc check``).

TEXT must occur in the diagnostic's message (the ``.stderr`` snapshot pins it whole).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from conftest import ROOT

UI = ROOT / "tests" / "ui"

_LABEL = r"(?P<severity>error|warning)\[(?P<code>[^\]]+)\]:\s*(?P<text>.*?)\s*$"
TRAILING = re.compile(r"^\s*[^#\s][^#]*#\s*" + _LABEL)  # code, then the comment
CARET = re.compile(r"^\s*#(?P<pad>\s*)(?P<carets>\^+)\s+" + _LABEL)
NO_POSITION = re.compile(r"^\s*#!\s*" + _LABEL)
COMMAND = re.compile(r"^\s*#\$\s*pzc\s+(?P<command>\S+)(?P<args>.*)$")

# what `pzc.diagnostics.render` prints: the head line, then the source line's carets
# (a diagnostic without a position shows the file alone, or `pzc`: line and column 0)
HEAD = re.compile(r"^(?P<file>[^:\s]+?)(?::(?P<line>\d+):(?P<column>\d+))?: "
                  r"(?P<severity>error|warning)\[(?P<code>[^\]]+)\]: (?P<message>.*)$")
UNDERLINE = re.compile(r"^\s*\| (?P<pad> *)(?P<carets>\^+)$")


@dataclass(frozen=True)
class Expected:
    """One inline expectation; ``column``/``width`` only from a caret line."""

    line: int
    severity: str
    code: str
    text: str
    column: Optional[int] = None
    width: Optional[int] = None
    source_line: int = 0  # where the annotation itself is written

    def matches(self, d: "Rendered") -> bool:
        return (d.line == self.line and d.severity == self.severity and d.code == self.code
                and self.text in d.message
                and (self.column is None or d.column == self.column)
                and (self.width is None or d.width == self.width))

    def __str__(self) -> str:
        where = f"{self.line}" + (f":{self.column}" if self.column is not None else "")
        return f"{where}: {self.severity}[{self.code}]: {self.text}"


@dataclass(frozen=True)
class Rendered:
    """One diagnostic as the CLI printed it."""

    line: int
    column: int
    severity: str
    code: str
    message: str
    width: Optional[int]

    def __str__(self) -> str:
        return f"{self.line}:{self.column}: {self.severity}[{self.code}]: {self.message}"


@dataclass(frozen=True)
class Case:
    name: str
    path: Path
    expected: tuple[Expected, ...]
    argv: tuple[str, ...]

    @property
    def stderr_path(self) -> Path:
        return self.path.with_suffix(".stderr")


def _shown(path: Path) -> str:
    """The path as the command gets it: relative to the repository root when inside it."""
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def read_case(path: Path) -> Case:
    lines = path.read_text(encoding="utf-8").splitlines()
    expected, argv, target = [], None, 0
    for number, text in enumerate(lines, start=1):
        if m := COMMAND.match(text):
            argv = (m["command"], _shown(path), *m["args"].split())
        elif m := NO_POSITION.match(text):
            expected.append(Expected(0, m["severity"], m["code"], m["text"], source_line=number))
        elif m := CARET.match(text):
            column = text.index("^") + 1
            expected.append(Expected(target, m["severity"], m["code"], m["text"], column,
                                     len(m["carets"]), number))
            continue  # a caret line never becomes the target of the next one
        elif m := TRAILING.match(text):
            expected.append(Expected(number, m["severity"], m["code"], m["text"], source_line=number))
        target = number
    if argv is None:
        argv = ("check", _shown(path))
    return Case(path.stem, path, tuple(expected), argv)


def all_cases() -> list[Case]:
    return [read_case(p) for p in sorted(UI.glob("*.pzs"))]


def parse_stderr(stderr: str) -> list[Rendered]:
    """The diagnostics in rendered CLI output, each with its underline width (if shown)."""
    found: list[dict] = []
    for text in stderr.splitlines():
        if m := HEAD.match(text):
            found.append({"line": int(m["line"] or 0), "column": int(m["column"] or 0),
                          "severity": m["severity"], "code": m["code"],
                          "message": m["message"], "width": None})
        elif (m := UNDERLINE.match(text)) and found and found[-1]["width"] is None:
            found[-1]["width"] = len(m["carets"])
    return [Rendered(**d) for d in found]


def unmatched(expected: tuple[Expected, ...], rendered: list[Rendered]):
    """(expectations no diagnostic meets, diagnostics no expectation names)."""
    left = list(rendered)
    missing = []
    for e in expected:
        hit = next((d for d in left if e.matches(d)), None)
        if hit is None:
            missing.append(e)
        else:
            left.remove(hit)
    return missing, left
