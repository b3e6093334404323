"""Where in the user's Python a block was built: the call's file, line and column, and
the position of each keyword argument (and of each item of a dict or list literal).

The call is the first frame outside pzc; Python 3.11's instruction positions give the
call expression's span, and the file's own syntax tree (module ``ast``) the spans of its
arguments. Without a source file (``python -c``, a REPL line) every span is
``<KIND NAME>`` at the frame's line, so a diagnostic still names the object.
"""
from __future__ import annotations

import ast as pyast
import linecache
import sys
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from pzc.diagnostics import Span

PACKAGE = str(Path(__file__).resolve().parent.parent)  # frames inside pzc are not the call


def source_lines(file: str) -> list[str]:
    """The lines of a Python source (linecache: files, and IPython cells it registered)."""
    return linecache.getlines(file)


@dataclass(frozen=True)
class CallSite:
    span: Span
    arguments: dict = field(default_factory=dict)  # keyword -> (Span, {item: Span})
    name: Span | None = None

    def argument_span(self, key: str, item=None) -> Span:
        whole, items = self.arguments.get(key, (self.span, {}))
        return items.get(item, whole)

    def name_span(self) -> Span:
        return self.name or self.span

    def text(self, span: Span) -> str:
        return span_text(source_lines(span.file), span)


def span_text(lines: list[str], span: Span) -> str:
    """The text of ``span`` in ``lines`` (its first line only), "" outside them."""
    if not 0 < span.line <= len(lines):
        return ""
    line = lines[span.line - 1].rstrip("\n")
    return line[span.column - 1:span.end_column - 1 if span.end_line == span.line else len(line)]


def call_site(kind: str, name: str) -> CallSite:
    """The CallSite of the pzc call running now, as the user wrote it."""
    frame = sys._getframe(1)
    while frame is not None and str(Path(frame.f_code.co_filename).resolve()).startswith(PACKAGE + "/"):
        frame = frame.f_back
    if frame is None:  # pragma: no cover - pzc called from inside pzc only
        return CallSite(Span(f"<{kind} {name}>", 0, 0, 0, 0))
    file, line = frame.f_code.co_filename, frame.f_lineno
    if not source_lines(file):
        return CallSite(Span(f"<{kind} {name}>", line, 1, line, 1))
    call = _call_node(file, _instruction_position(frame))
    if call is None:
        return CallSite(Span(file, line, 1, line, 1))
    return CallSite(_span(file, call), _argument_spans(file, call),
                    _span(file, call.args[0]) if call.args else None)


def _instruction_position(frame) -> tuple:
    """(line, 0-based column, end line, end column) of the frame's current call
    expression; the column parts None when Python does not know them."""
    import inspect

    positions = inspect.getframeinfo(frame, context=0).positions
    if positions is None or positions.lineno is None or positions.col_offset is None:
        return frame.f_lineno, None, None, None
    return positions.lineno, positions.col_offset, positions.end_lineno, positions.end_col_offset


def _call_node(file: str, where: tuple):
    """The ast.Call spanning exactly ``where`` (``pzc.Circuit(...)`` in
    ``pzc.Circuit(...).syntax()`` starts where the outer call does, and ends earlier);
    without columns, the outermost call starting on that line; or None."""
    line, column, end_line, end_column = where
    calls = [n for n in pyast.walk(_module(file, "".join(source_lines(file))))
             if isinstance(n, pyast.Call) and n.lineno == line]
    if column is None:
        return min(calls, key=lambda n: n.col_offset, default=None)
    return next((n for n in calls if (n.col_offset, n.end_lineno, n.end_col_offset) ==
                 (column, end_line, end_column)), None)


@lru_cache(maxsize=32)
def _module(file: str, text: str) -> pyast.Module:
    try:
        return pyast.parse(text, file)
    except SyntaxError:  # an edited file: positions fall back to the frame's line
        return pyast.Module(body=[], type_ignores=[])


def _span(file: str, node) -> Span:
    return Span(file, node.lineno, node.col_offset + 1, node.end_lineno, node.end_col_offset + 1)


def _argument_spans(file: str, call: pyast.Call) -> dict:
    """keyword -> (span of its value, spans of the items of a dict or list literal)."""
    out = {}
    for kw in call.keywords:
        if kw.arg is None:
            continue
        value, items = kw.value, {}
        if isinstance(value, pyast.Dict):
            items = {k.value: _span(file, v) for k, v in zip(value.keys, value.values)
                     if isinstance(k, pyast.Constant)}
        elif isinstance(value, (pyast.List, pyast.Tuple)):
            items = {i: _span(file, v) for i, v in enumerate(value.elts)}
        out[kw.arg] = (_span(file, value), items)
    return out
