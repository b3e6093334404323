"""Diagnostics: one data type for every user-facing error, rendered in one place.

Every stage reports problems as :class:`Diagnostic` values carrying a :class:`Span`
into the source. :class:`PzcError` carries one or more of them; the CLI renders them
(``file:line:col``, the source line with carets, ``expected``, ``help``) and exits 2.
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Iterable, Sequence

from pzc.codes import Code


@dataclass(frozen=True)
class Span:
    """A region of a source file; lines and columns are 1-based, end is exclusive."""

    file: str
    line: int
    column: int
    end_line: int
    end_column: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"


NO_SPAN = Span("<input>", 0, 0, 0, 0)


@dataclass(frozen=True)
class Diagnostic:
    code: Code  # stable identifier, rendered as error[E-unit] (pzc.codes, `pzc explain`)
    message: str
    span: Span = NO_SPAN
    text: str = ""  # the offending text
    expected: str = ""
    help: str = ""
    severity: str = "error"

    def __post_init__(self) -> None:  # a code given by name must be one of pzc.codes
        object.__setattr__(self, "code", Code(self.code))

    def to_dict(self) -> dict:
        return {
            "code": self.code.value,
            "severity": self.severity,
            "message": self.message,
            "file": self.span.file,
            "line": self.span.line,
            "column": self.span.column,
            "text": self.text,
            "expected": self.expected,
            "help": self.help,
        }


#: the exit codes of `pzc` (README, "Exit codes"): solved and verified, infeasible or no
#: answer, bad input or usage, internal error, and Ctrl-C (128 + SIGINT, as a shell reports it)
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class PzcError(Exception):
    """Bad input: carries diagnostics; the CLI renders them and exits with ``exit_code``
    (2; a method's refusal of good input, e.g. a search budget, sets 1)."""

    exit_code = EXIT_BAD_INPUT

    def __init__(self, diagnostics: Diagnostic | Sequence[Diagnostic]):
        if isinstance(diagnostics, Diagnostic):
            diagnostics = [diagnostics]
        self.diagnostics: list[Diagnostic] = list(diagnostics)
        #: source texts of spans outside the spec files, e.g. ``pzc sweep``'s PATH=VALUES
        #: arguments; the renderer shows their lines as it shows a file's
        self.sources: dict[str, str] = {}
        super().__init__("\n".join(d.message for d in self.diagnostics))

    @property
    def first(self) -> Diagnostic:
        return self.diagnostics[0]


#: the span of a Python API call's argument (there is no file to point into)
API_CALL = Span("<python call>", 0, 0, 0, 0)


def wrong_argument(message: str, text: str, expected: str, help: str = "") -> PzcError:
    """A Python API call given an argument it cannot take (a wrong type, a wrong count):
    a PzcError whose message says what was expected, raised before pzc works on it."""
    return PzcError(Diagnostic(Code.API_ARGUMENT, message, API_CALL, text=text, expected=expected,
                               help=help))


def type_name(value: object) -> str:
    """The type of ``value`` as a user knows it: ``str``, ``control.TransferFunction``."""
    kind = type(value)
    package = kind.__module__.split(".")[0]
    return kind.__qualname__ if package == "builtins" else f"{package}.{kind.__qualname__}"


def expect_type(value: object, kinds, what: str, expected: str, help: str = "") -> None:
    """Refuse an argument of the public API that is not one of ``kinds`` (a type or a
    tuple; None allowed only when listed) with a PzcError naming what was expected,
    before pzc works on it (no traceback from inside pzc)."""
    if not isinstance(value, kinds) or isinstance(value, bool) and bool not in _as_tuple(kinds):
        shown = repr(value)
        raise wrong_argument(f"{what}: expected {expected}, got {type_name(value)}", shown[:80] +
                             ("..." if len(shown) > 80 else ""), expected, help)


def _as_tuple(kinds) -> tuple:
    return kinds if isinstance(kinds, tuple) else (kinds,)


class UsageError(Exception):
    """A command line that cannot run (a bad flag value, an output path that cannot be
    written, an unknown back end): printed as ``pzc: error: MESSAGE``, exit 2."""


class Unanswered(Exception):
    """A command that ran and has no answer to give (a failed solve, a size it refuses):
    printed as ``pzc: MESSAGE``, exit 1."""


#: the command-line arguments an internal error names, and how: argument -> label
CRASH_NAMES = {"spec": "spec", "task": "task", "name": "block"}


def internal_error(exc: BaseException, arguments: dict, traceback: bool = False) -> str:
    """The one line of a bug of pzc's own (exit 3), naming what it ran on (the
    :data:`CRASH_NAMES` of the command's ``arguments``, e.g. the spec and the task; empty
    values are left out); with ``traceback`` (`pzc --debug`) or PZC_TRACEBACK=1 in the
    environment, the Python traceback of ``exc`` above it. The fuzz harness (fuzz/)
    fails on any input that gets here."""
    import os

    place = ", ".join(f"{label} {arguments[name]}" for name, label in CRASH_NAMES.items() if arguments.get(name))
    traceback = traceback or os.getenv("PZC_TRACEBACK") == "1"
    message = " ".join(str(exc).split())[:300]
    line = (f"pzc: internal error: {type(exc).__name__}: {message}" + (f" ({place})" if place else "")
            + "; please report it at the pzc issue tracker with the command and the spec; "
            "rerun with --debug for the traceback")
    if not traceback:
        return line
    import traceback as tb

    return "".join(tb.format_exception(type(exc), exc, exc.__traceback__)) + line


def explain_code(name: str) -> str:
    """`pzc explain`'s text for the code called ``name``; an unknown name is a usage
    error naming the codes spelled like it."""
    from pzc.codes import close_matches, explain, lookup

    code = lookup(name)
    if code is None:
        near = close_matches(name)
        raise UsageError(f"unknown diagnostic code {name!r}; " + (
            f"did you mean {' or '.join(near)}?" if near else "the codes are listed in docs/diagnostics.md"))
    return explain(code)


@dataclass
class DiagnosticSink:
    """Collects the diagnostics of one stage so a user sees all errors at once."""

    items: list[Diagnostic] = field(default_factory=list)

    def error(self, code: Code, message: str, span: Span = NO_SPAN, **kw) -> None:
        self.items.append(Diagnostic(code, message, span, **kw))

    def raise_if_any(self) -> None:
        if self.items:
            raise PzcError(self.items)


def suggest(word: str, candidates: Iterable[str]) -> str:
    """A 'did you mean' help text naming close matches, or an empty string."""
    matches = difflib.get_close_matches(word, list(candidates), n=3, cutoff=0.6)
    if not matches:
        return ""
    return "did you mean " + " or ".join(f"'{m}'" for m in matches) + "?"


def location(span: Span) -> str:
    """``file:line:col``; without a position the file alone, or ``pzc`` when there is no
    file either (a command-line problem), never a made-up ``<input>:0:0``."""
    if span.line > 0:
        return str(span)
    return span.file if span.file and span.file != NO_SPAN.file else "pzc"


def render(diag: Diagnostic, source: str | None = None) -> str:
    """Render a diagnostic as text: location, message, source line with carets, notes."""
    head = f"{location(diag.span)}: {diag.severity}[{diag.code}]: {diag.message}"
    lines = [head]
    if source is not None and diag.span.line > 0:
        src_lines = source.split("\n")  # lines as the parser counts them (\n only)
        if diag.span.line <= len(src_lines):
            text = src_lines[diag.span.line - 1]
            number = str(diag.span.line)
            pad = " " * len(number)
            width = 1
            if diag.span.end_line == diag.span.line:
                width = max(1, diag.span.end_column - diag.span.column)
            lines.append(f"{pad} |")
            lines.append(f"{number} | {text}")
            lines.append(f"{pad} | {' ' * (diag.span.column - 1)}{'^' * width}")
    if diag.expected:
        lines.append(f"  = expected: {diag.expected}")
    if diag.help:
        lines.append(f"  = help: {diag.help}")
    return "\n".join(lines)


def render_all(diags: Sequence[Diagnostic], sources: dict[str, str] | None = None) -> str:
    sources = sources or {}
    return "\n\n".join(render(d, sources.get(d.span.file)) for d in diags)


def span_text(source: str, span: Span) -> str:
    """The source text a span covers (its first line only), for ``Diagnostic.text``."""
    lines = source.split("\n")
    if not (0 < span.line <= len(lines)):
        return ""
    line = lines[span.line - 1]
    end = span.end_column - 1 if span.end_line == span.line else len(line)
    return line[span.column - 1:end]
