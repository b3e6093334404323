"""Spec bytes -> text, with the limits checked before anything is parsed.

A .pzs file is UTF-8 (a leading byte-order mark is allowed and dropped); line ends may be
``\\n``, ``\\r\\n`` or ``\\r`` and all become ``\\n``, the only line break that the parser
and the diagnostics count. A file that is not UTF-8 or is larger than
:data:`MAX_SOURCE_CHARS` is refused with a positioned diagnostic instead of being parsed
(the largest example is ~6 kB; the parser takes ~10-100 us per token, so a 64 KiB file
of one-character tokens takes up to ~3 s, and a 10 MB one would take minutes).
"""
from __future__ import annotations

from pathlib import Path

from pzc.diagnostics import Diagnostic, PzcError, Span, render_all
from pzc.codes import Code

MAX_SOURCE_CHARS = 64 * 1024
BOM = "\ufeff"


def normalise(text: str) -> str:
    """Drop a byte-order mark and make every line end ``\\n``."""
    if text.startswith(BOM):
        text = text[1:]
    return text.replace("\r\n", "\n").replace("\r", "\n")


def position(text: str, offset: int) -> tuple[int, int]:
    """1-based (line, column) of a character offset, counting ``\\n`` only."""
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


def decode(data: bytes, file: str) -> str:
    """The file's text; a byte that is not UTF-8 is an E-encoding error at its position."""
    try:
        return normalise(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        before = normalise(data[:exc.start].decode("utf-8", errors="replace"))
        line, col = position(before, len(before))
        raise PzcError(Diagnostic(
            Code.ENCODING, f"byte 0x{data[exc.start]:02x} is not UTF-8 text", Span(file, line, col, line, col + 1),
            text=data[exc.start:exc.end].decode("latin-1"), expected="a UTF-8 text file",
            help="save the file as UTF-8 (a .pzs file is text)")) from None


def check_size(text: str, file: str) -> None:
    """Refuse a source longer than MAX_SOURCE_CHARS before parsing it."""
    if len(text) <= MAX_SOURCE_CHARS:
        return
    head = text[:MAX_SOURCE_CHARS].rstrip()  # point at the last word within the limit
    at = len(head) - 1 if head else len(text) - len(text.lstrip())
    line, col = position(text, at)
    raise PzcError(Diagnostic(
        Code.LIMIT, f"the file has {len(text):,} characters, more than the {MAX_SOURCE_CHARS:,} pzc reads",
        Span(file, line, col, line, col + 1), text=text[at],
        expected=f"a spec of at most {MAX_SOURCE_CHARS:,} characters",
        help="split the file, or vary values with `pzc sweep` instead of writing out many tasks"))


def read(path: Path) -> str:
    """The text of a spec file (raises PzcError for a file that is not UTF-8)."""
    return decode(path.read_bytes(), str(path))


#: the file name of a spec read from standard input (``pzc check -``) in diagnostics
STDIN = "<stdin>"
_streamed: dict[str, str] = {}  # texts read from a stream, by name: diagnostics show their lines


def spec_name(path) -> str:
    """The name diagnostics give the spec at ``path``: ``<stdin>`` for ``-``."""
    return STDIN if str(path) == "-" else str(path)


def read_spec(path) -> tuple[str, str]:
    """(text, name) of the spec at ``path``, or of standard input for ``-``; a file
    that cannot be read is an E-io diagnostic without a position."""
    name = STDIN if str(path) == "-" else str(Path(path))
    try:
        return (_read_stdin() if name == STDIN else read(Path(path))), name
    except OSError as exc:
        raise PzcError(Diagnostic(Code.IO, f"cannot read {name}: {exc.strerror}",
                                  help="check the file name")) from None


def _read_stdin() -> str:
    import sys

    stream = getattr(sys.stdin, "buffer", None)  # bytes, decoded as a file's are
    text = decode(stream.read(), STDIN) if stream is not None else normalise(sys.stdin.read())
    _streamed[STDIN] = text
    return text


def for_display(path: Path) -> str:
    """The text of a file for rendering diagnostics: as :func:`read`, never raising."""
    return normalise(path.read_bytes().decode("utf-8", errors="replace"))


def display_text(name: str) -> str | None:
    """The text diagnostics at file ``name`` show their lines from, if it can be read."""
    if name in _streamed:
        return _streamed[name]
    path = Path(name)
    return for_display(path) if path.is_file() else None


def render_error(exc: PzcError) -> str:
    """The error's diagnostics with their source lines: the spec files' (or standard
    input's), and the texts the error carries for spans outside them (arguments)."""
    files = dict.fromkeys(d.span.file for d in exc.diagnostics)
    texts = {file: text for file in files if (text := display_text(file)) is not None}
    return render_all(exc.diagnostics, {**texts, **exc.sources})
