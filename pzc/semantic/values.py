"""Parsing a variation written on the command line: ``PATH=VALUES``.

VALUES is a comma-separated list whose items are single values or inclusive ranges
``start:stop:step``. A quantity is a number and a unit (``56nH``, ``0.5 ms``,
``1.4e-12 kg*m^2``); a bare number takes the unit written last in its item (so
``1:3:0.5ms`` is 1 ms to 3 ms). Plain numbers (``steps``, ``limit charges``) are written
without a unit; names (``minimize``, ``circuit``) as names.

Every problem is a :class:`PzcError` whose span points into the argument text itself
(file ``ARG_FILE``), so the CLI can show the argument with carets under the mistake.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Optional, Union

from pzc.semantic import units
from pzc.diagnostics import Diagnostic, PzcError, Span
from pzc.grammar import ast
from pzc.grammar.printer import unit_text
from pzc.codes import Code

#: Pseudo file name of a variation argument in spans (rendered with the argument text).
ARG_FILE = "<sweep argument>"

#: Most values one variation may produce (a typo in a range step should not start 10^6 runs).
MAX_VALUES = 10_000

_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")
_NAME = re.compile(r"[A-Za-z_\u00b5\u03bc\u03a9][A-Za-z0-9_\u00b5\u03bc\u03a9]*")
_POWER = re.compile(r"\^\s*([+-]?\d+(\.\d*)?)")


@dataclass(frozen=True)
class Written:
    """One value as the user wrote it: an AST leaf (Quantity, Number or Name), its text."""

    node: Union[ast.Quantity, ast.Number, ast.Name]
    text: str


@dataclass(frozen=True)
class VariationText:
    """``PATH=VALUES`` split, with the column where VALUES starts (1-based)."""

    path: str
    path_span: Span
    values: tuple[Written, ...]
    argument: str


def arg_span(column: int, end: int, file: str = ARG_FILE) -> Span:
    return Span(file, 1, column, 1, max(end, column + 1))


def split_variation(argument: str, file: str = ARG_FILE) -> VariationText:
    """``PATH=VALUES`` -> path and the list of written values (ranges expanded)."""
    if "=" not in argument:
        raise PzcError(Diagnostic(
            Code.VARIATION, f"a variation is PATH=VALUES, got '{argument}'", arg_span(1, len(argument) + 1, file),
            text=argument, expected="e.g. task.strict.final.theta.tolerance=0.01rad,0.001rad",
            help="separate the spec path and its values with '='"))
    path, values = argument.split("=", 1)
    if not path.strip():
        raise PzcError(Diagnostic(Code.VARIATION, "a variation needs a spec path before '='",
                                  arg_span(1, 2, file), text=argument,
                                  expected="e.g. circuit.onoff.supply=10V,20V"))
    offset = len(path) + 2  # column of the first value character
    lead = len(path) - len(path.lstrip())
    pspan = arg_span(1 + lead, 1 + len(path.rstrip()), file)
    return VariationText(path.strip(), pspan, tuple(parse_values(values, offset, file)), argument)


def parse_values(text: str, offset: int, file: str) -> list[Written]:
    """The comma-separated values of a command-line argument starting at column
    ``offset`` of ``file``: quantities, plain numbers, names and start:stop:step ranges."""
    out: list[Written] = []
    col = offset
    for item in text.split(","):
        if not item.strip():
            raise PzcError(Diagnostic(Code.VARIATION, "empty value in the list", arg_span(col, col + 1, file),
                                      text=text, expected="values separated by single commas"))
        parts = item.split(":")
        if len(parts) == 1:
            out.append(_one(item, col, file, None))
        elif len(parts) == 3:
            out.extend(_range(parts, col, file))
        else:
            raise PzcError(Diagnostic(Code.VARIATION, f"a range is start:stop:step, got '{item.strip()}'",
                                      arg_span(col, col + len(item), file), text=item.strip(),
                                      expected="three parts, e.g. 1ms:3ms:0.5ms"))
        col += len(item) + 1
        if len(out) > MAX_VALUES:
            raise PzcError(Diagnostic(Code.VARIATION, f"more than {MAX_VALUES} values in one variation",
                                      arg_span(offset, col, file), text=text,
                                      expected="a coarser step"))
    return out


def _one(text: str, col: int, file: str, default_unit: Optional[ast.Unit]) -> Written:
    """One value: a quantity, a plain number (default_unit None) or a name."""
    lead = len(text) - len(text.lstrip())
    body = text.strip()
    start = col + lead
    span = arg_span(start, start + len(body), file)
    m = _NUMBER.match(body)
    if m is None:
        if _NAME.fullmatch(body):
            return Written(ast.Name(body, span), body)
        raise PzcError(Diagnostic(Code.VARIATION, f"cannot read '{body}' as a value", span, text=body,
                                  expected="a number with a unit (56nH, 0.5 ms), a plain number or a name"))
    number = ast.Number(float(m.group(0)), m.group(0).lstrip("+"),
                        arg_span(start, start + m.end(), file))
    rest = body[m.end():]
    if not rest.strip():
        if default_unit is None:
            return Written(number, body)
        unit = default_unit
        return Written(ast.Quantity(number, unit, span), f"{body}{unit_text(unit)}")
    unit = parse_unit(rest, start + m.end(), file)
    return Written(ast.Quantity(number, unit, span), body)


def parse_unit(text: str, col: int, file: str = ARG_FILE) -> ast.Unit:
    """Unit text (``nH``, ``N*m/rad``, ``kg*m^2``) -> ast.Unit with spans in the argument."""
    factors = []
    i = len(text) - len(text.lstrip())
    first = True
    while i < len(text):
        sign = 1
        if not first:
            op = text[i]
            if op not in "*/":
                break
            sign = -1 if op == "/" else 1
            i += 1
            i += len(text[i:]) - len(text[i:].lstrip())
        m = _NAME.match(text, i)
        if m is None:
            break
        power: float = 1
        end = m.end()
        p = _POWER.match(text, end)
        if p is not None:
            power = float(p.group(1))
            power = int(power) if power.is_integer() else power
            end = p.end()
        factors.append(ast.UnitFactor(m.group(0), sign * power, arg_span(col + i, col + end, file)))
        i = end + len(text[end:]) - len(text[end:].lstrip())
        first = False
    if i < len(text) or not factors:
        bad = text[i:].strip() or text.strip()
        raise PzcError(Diagnostic(Code.UNIT, f"cannot read the unit at '{bad}'",
                                  arg_span(col + i, col + len(text.rstrip()), file), text=bad,
                                  expected="a unit such as V, ms, nH, rad, N*m/rad, kg*m^2"))
    return ast.Unit(tuple(factors), arg_span(factors[0].span.column, factors[-1].span.end_column, file))


def _range(parts: list[str], col: int, file: str) -> list[Written]:
    """start:stop:step (inclusive of stop within rounding), in the unit of the start."""
    cols, c = [], col
    for p in parts:
        cols.append(c)
        c += len(p) + 1
    # a bare number takes the unit written last in the range (1:3:0.5ms)
    last_unit = None
    for p, pc in zip(reversed(parts), reversed(cols)):
        w = _one(p, pc, file, None)
        if isinstance(w.node, ast.Quantity):
            last_unit = w.node.unit
            break
    written = [_one(p, pc, file, last_unit) for p, pc in zip(parts, cols)]
    span = arg_span(col, c - 1, file)
    if any(isinstance(w.node, ast.Name) for w in written):
        raise PzcError(Diagnostic(Code.VARIATION, "a range needs numbers", span, text=":".join(parts),
                                  expected="start:stop:step, e.g. 1ms:3ms:0.5ms"))
    start, stop, step = (w.node for w in written)
    if isinstance(start, ast.Number):  # plain numbers (steps 10:40:10)
        a, b, d = start.value, stop.value, step.value
        unit = None
    else:
        unit = start.unit
        target = units.si_text(units.resolve(unit))
        factor = units.si_factor(units.resolve(unit))
        a = start.value.value
        b = units.to_si(stop, target, "the range's stop") / factor
        d = units.to_si(step, target, "the range's step") / factor
    if d == 0 or not math.isfinite(d):
        raise PzcError(Diagnostic(Code.VARIATION, "the range's step is zero", written[2].node.span,
                                  text=parts[2].strip(), expected="a non-zero step"))
    count = (b - a) / d
    if count < -1e-9:
        raise PzcError(Diagnostic(Code.VARIATION, "the range's step goes away from its stop",
                                  written[2].node.span, text=parts[2].strip(),
                                  expected=f"a step of sign {'+' if b >= a else '-'}"))
    n = int(math.floor(count + 1e-9)) + 1
    if n > MAX_VALUES:
        raise PzcError(Diagnostic(Code.VARIATION, f"the range has {n} values (at most {MAX_VALUES})",
                                  span, text=":".join(parts), expected="a coarser step"))
    out = []
    for k in range(n):
        v = float(f"{a + k * d:.12g}")  # 1 + 3*0.5 is 2.5, not 2.5000000000000004
        text = _fmt(v)
        if unit is None:
            out.append(Written(ast.Number(v, text, span), text))
        else:
            out.append(Written(ast.Quantity(ast.Number(v, text, span), unit, span),
                               text + unit_text(unit)))
    return out


def _fmt(v: float) -> str:
    return str(int(v)) if v.is_integer() and abs(v) < 1e15 else repr(v)
