"""Lark errors -> ``E-syntax`` diagnostics in the user's words.

Lark reports terminal names (``RBRACE``, ``__ANON_0``); users wrote ``}`` and ``->``.
This module turns the set of expected terminals into plain words, points the span at
the offending token, and adds a ``help`` line for the common mistakes: a misspelled
field keyword, a missing unit, a missing ``}``.
"""
from __future__ import annotations

import re

from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken
from lark.lexer import PatternStr

from pzc.diagnostics import Diagnostic, Span, suggest
from pzc.codes import Code

#: Field keywords of each block, for "did you mean" help on a misspelled field.
BLOCK_KEYWORDS = {
    "actuator": ("inertia", "damping", "stiffness", "gain", "capacitance", "leakage",
                 "transfer", "output", "A", "B", "sample", "states"),
    "circuit": ("supply", "level", "initial", "storage", "inductance", "resistance", "diode",
                "node", "mode", "next"),
    "task": ("actuator", "circuit", "sample", "horizon", "steps", "start", "final",
             "minimize", "maximize", "limit", "energy", "disturbance", "robust", "weight",
             "sensor", "measurements", "updates", "delay", "montecarlo"),
    "power": ("storage", "window", "loss", "load", "light", "solar", "battery", "gait", "converter"),
    "gait": ("power", "rate", "length", "move"),
}
TOP_KEYWORDS = ("actuator", "circuit", "task", "power", "gait")
#: the kinds of a level circuit's edge (pzc.semantic.model.EDGE_KINDS; the grammar
#: stage names them without importing the compiler)
EDGE_KIND_WORDS = "charge, drain, transfer, return"
_KINDLESS_EDGE = re.compile(r"^(\s*)([^\s#]+\s*->\s*[^\s#]+)\s*(#.*)?$")

_WORDS = {"NAME": "a name", "NUMBER": "a number", "$END": "the end of the file"}
_UNIT_EXAMPLES = "a unit (e.g. V, ms, rad/s, N*m/rad)"
_WORD_RE = re.compile(r"[A-Za-z_\u00b5\u03bc\u03a9][A-Za-z0-9_\u00b5\u03bc\u03a9]*")


def _terminal_text(name: str) -> str:
    """The text a terminal stands for ('}' for RBRACE), or '' when it is a pattern."""
    from pzc.grammar.parser import _lark  # late: parser imports this module

    for term in _lark().terminals:
        if term.name == name and isinstance(term.pattern, PatternStr):
            return term.pattern.value
    return ""


def _terminal_name(text: str) -> str:
    """The lark name of the terminal for a literal ('__ANON_0' for '->' today); looked up
    so that adding a literal to the grammar cannot silently renumber it."""
    from pzc.grammar.parser import _lark  # late: parser imports this module

    for term in _lark().terminals:
        if isinstance(term.pattern, PatternStr) and term.pattern.value == text:
            return term.name
    return ""


def describe_expected(names) -> str:
    """Plain words for a set of lark terminal names."""
    words, keywords, punct = [], [], []
    for name in sorted(set(names)):
        if name in _WORDS:
            words.append(_WORDS[name])
            continue
        text = _terminal_text(name)
        if not text:
            continue
        (keywords if text[0].isalpha() else punct).append(text)
    parts = []
    if keywords:
        parts.append("a keyword (" + ", ".join(keywords) + ")")
    parts += words
    parts += [f"'{p}'" for p in punct]
    if len(parts) <= 1:
        return parts[0] if parts else "something else"
    return "one of: " + ", ".join(parts)


def _expected_keywords(names) -> list[str]:
    texts = (_terminal_text(n) for n in names if n not in _WORDS)
    return [t for t in texts if t and t[0].isalpha()]


def _offset(source: str, line: int, column: int) -> int:
    lines = source.split("\n")  # lark counts lines by \n only
    return sum(len(s) + 1 for s in lines[: line - 1]) + column - 1


def _previous_word(source: str, line: int, column: int):
    """The word just before (line, column), with its Span start, or None."""
    before = source[: _offset(source, line, column)]
    match = re.search(r"([A-Za-z_\u00b5\u03bc\u03a9][A-Za-z0-9_\u00b5\u03bc\u03a9]*)\s*$", before)
    if not match:
        return None
    start = match.start(1)
    row = before.count("\n", 0, start) + 1
    col = start - (before.rfind("\n", 0, start) + 1) + 1
    return match.group(1), row, col


def _previous_char(source: str, line: int, column: int) -> str:
    before = source[: _offset(source, line, column)].rstrip()
    return before[-1:] if before else ""


def _end_span(source: str, file: str) -> Span:
    """The position just after the last non-blank character (where EOF errors point)."""
    text = source.rstrip()
    line = text.count("\n") + 1
    col = len(text) - (text.rfind("\n") + 1) + 1
    return Span(file, line, col, line, col + 1)


def _enclosing_block(source: str, line: int, column: int) -> str:
    """The kind of the innermost open block before a position ('' at top level)."""
    before = re.sub(r"#[^\n]*", "", source[: _offset(source, line, column)])
    depth, kind = 0, ""
    for match in re.finditer(r"\b(actuator|circuit|task|power|gait)\s+\w+\s*\{|\{|\}", before):
        if match.group(1):
            depth, kind = 1, match.group(1)
        elif match.group(0) == "}":
            depth = max(0, depth - 1)
    return kind if depth else ""


def translate(err: UnexpectedInput, source: str, file: str) -> Diagnostic:
    """One E-syntax diagnostic for a lark error."""
    if isinstance(err, UnexpectedToken):
        return _unexpected_token(err, source, file)
    if isinstance(err, UnexpectedCharacters):
        return _unexpected_chars(err, source, file)
    span = _end_span(source, file)
    return Diagnostic(Code.SYNTAX, "unexpected end of file", span, text="end of file",
                      expected=describe_expected(getattr(err, "expected", ()) or ()))


def _unexpected_chars(err: UnexpectedCharacters, source: str, file: str) -> Diagnostic:
    line, col = err.line, err.column
    word = _WORD_RE.match(source, _offset(source, line, col))
    text = word.group(0) if word else source[_offset(source, line, col)]
    span = Span(file, line, col, line, col + len(text))
    expected = describe_expected(err.allowed or ())
    help_ = ""
    if word:
        help_ = suggest(text, _expected_keywords(err.allowed or ()))
    shown = text if text.isprintable() else f"character U+{ord(text[0]):04X}"  # e.g. a NUL or NEL
    return Diagnostic(Code.SYNTAX, f"unexpected '{text}'" if text.isprintable() else f"unexpected {shown}",
                      span, text=text, expected=expected, help=help_)


def _unexpected_token(err: UnexpectedToken, source: str, file: str) -> Diagnostic:
    tok = err.token
    expected_names = set(err.expected or ())
    if tok.type == "$END":
        return _at_eof(expected_names, source, file)
    text = str(tok)
    span = Span(file, tok.line, tok.column, tok.end_line, tok.end_column)
    expected = describe_expected(expected_names)
    block = _enclosing_block(source, tok.line, tok.column)
    if expected_names == {"NAME"} and _previous_char(source, tok.line, tok.column)[:1].isdigit():
        return Diagnostic(Code.SYNTAX, f"a unit is missing before '{text}'", span, text=text,
                          expected=_UNIT_EXAMPLES,
                          help="every quantity carries a unit, e.g. `sample 0.1 ms`")
    if tok.type == "NUMBER":
        missing = _missing_unit(source, file, tok, block)
        if missing:
            return missing
    kindless = _edge_without_kind(tok, source, file) if block == "circuit" else None
    if kindless is not None:
        return kindless
    if expected_names == {_terminal_name("->")} and block == "circuit":
        return _unit_eaten_keyword(err, source, file) or _misspelled_circuit_field(err, source, file) or Diagnostic(
            Code.SYNTAX, f"unexpected '{text}'", span, text=text, expected="'->'")
    help_ = ""
    if tok.type == "NAME" or text[:1].isalpha():
        keywords = _expected_keywords(expected_names)
        help_ = suggest(text, keywords)
        if help_:
            return Diagnostic(Code.SYNTAX, f"unknown field '{text}'", span, text=text,
                              expected=expected, help=help_)
    if text in TOP_KEYWORDS and "RBRACE" in expected_names:
        help_ = "a '}' is missing: close the previous block before starting a new one"
    return Diagnostic(Code.SYNTAX, f"unexpected '{text}'", span, text=text,
                      expected=expected, help=help_)


def _edge_without_kind(tok, source: str, file: str):
    """``off -> on`` without its kind: newlines mean nothing to the grammar, so the parser
    takes the next line's first name as the kind and stops at that line's ``->`` (or at
    the block's ``}``). Blame the edge line that has no kind."""
    lines = source.split("\n")
    if str(tok) == "->":
        prev = _previous_word(source, tok.line, tok.column)
        if prev is None or lines[prev[1] - 1][: prev[2] - 1].strip():
            return None  # the word before '->' does not start its line
        row = prev[1] - 1
    elif str(tok) == "}":
        row = tok.line if not lines[tok.line - 1][: tok.column - 1].strip() else tok.line + 1
        row -= 1
    else:
        return None
    while row >= 1 and not re.sub(r"#.*", "", lines[row - 1]).strip():
        row -= 1  # blank and comment-only lines
    match = _KINDLESS_EDGE.match(lines[row - 1]) if row >= 1 else None
    if match is None:
        return None
    col = len(match.group(1)) + 1
    edge = match.group(2)
    return Diagnostic(Code.SYNTAX, f"the edge `{edge}` has no kind",
                      Span(file, row, col, row, col + len(edge)), text=edge,
                      expected=f"an edge kind ({EDGE_KIND_WORDS}) after the target level",
                      help=f"e.g. `{edge} charge`")


def _at_eof(expected_names, source: str, file: str) -> Diagnostic:
    span = _end_span(source, file)
    help_ = ""
    if "RBRACE" in expected_names:
        help_ = "a block is not closed: add '}'"
    return Diagnostic(Code.SYNTAX, "unexpected end of file", span, text="end of file",
                      expected=describe_expected(expected_names), help=help_)


def _misspelled_circuit_field(err: UnexpectedToken, source: str, file: str):
    """``levle on 20 V`` parses as the start of an edge; blame the first word."""
    prev = _previous_word(source, err.token.line, err.token.column)
    if prev is None:
        return None
    word, line, col = prev
    help_ = suggest(word, BLOCK_KEYWORDS["circuit"])
    if not help_:
        return None
    span = Span(file, line, col, line, col + len(word))
    return Diagnostic(Code.SYNTAX, f"unknown field '{word}'", span, text=word,
                      expected="a circuit field (supply, level, initial) or an edge `A -> B kind`",
                      help=help_)


def _unit_eaten_keyword(err: UnexpectedToken, source: str, file: str):
    """``level i1 9.6 <newline> level i2 12.4 V``: 'level' became the unit of 9.6 and
    'i2' the start of an edge; blame the missing unit before the keyword."""
    prev = _previous_word(source, err.token.line, err.token.column)
    if prev is None:
        return None
    kw = _previous_word(source, prev[1], prev[2])
    if kw is None or kw[0] not in BLOCK_KEYWORDS["circuit"] or not _previous_char(source, kw[1], kw[2]).isdigit():
        return None
    word, line, col = kw
    return Diagnostic(Code.SYNTAX, f"a unit is missing before '{word}'", Span(file, line, col, line, col + len(word)),
                      text=word, expected=_UNIT_EXAMPLES,
                      help="every quantity carries a unit, e.g. `level on 20 V`")


def _missing_unit(source: str, file: str, tok, block: str):
    """``sample 0.1 <newline> horizon 2 ms`` reads 'horizon' as the unit of 0.1."""
    prev = _previous_word(source, tok.line, tok.column)
    if prev is None or prev[0] not in BLOCK_KEYWORDS.get(block, ()):
        return None
    word, line, col = prev
    span = Span(file, line, col, line, col + len(word))
    return Diagnostic(Code.SYNTAX, f"a unit is missing before '{word}'", span, text=word,
                      expected=_UNIT_EXAMPLES,
                      help="every quantity carries a unit, e.g. `sample 0.1 ms`")
