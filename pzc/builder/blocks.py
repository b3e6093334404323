"""Block objects -> the parser's syntax tree, with spans at the Python call site.

A block renders each keyword argument to its ``.pzs`` line (:mod:`pzc.builder.render`),
parses the block with the grammar of the text language and replaces every span of the
tree with the position of the argument that wrote it (:mod:`pzc.builder.site`).
:func:`spec` puts built blocks and the blocks of ``.pzs`` files into one tree and runs
the analyser on it, so a built spec is checked exactly as a loaded one.
"""
from __future__ import annotations

import os
import time
from dataclasses import fields as dataclass_fields, is_dataclass, replace

from pzc.builder.render import field_lines
from pzc.builder.site import CallSite, call_site, source_lines, span_text
from pzc.codes import Code
from pzc.diagnostics import Diagnostic, PzcError, Span, expect_type
from pzc.grammar import ast
from pzc.grammar.parser import parse
from pzc.semantic import model
from pzc.semantic.analyser import Analyser


class Block:
    """One declaration of the language: ``kind`` (actuator, circuit, task, power, gait),
    ``name`` and its fields as keyword arguments (the language's keywords)."""

    kind = ""

    def __init__(self, name: str, /, **fields):
        expect_type(name, str, f"pzc.{type(self).__name__}(name)", f"the {self.kind}'s name, a str")
        self.name = name
        self.fields = fields
        self.site: CallSite = call_site(self.kind, name)

    def __repr__(self) -> str:
        shown = ", ".join(f"{k}={v!r}" for k, v in self.fields.items())
        return f"pzc.{type(self).__name__}({self.name!r}{', ' if shown else ''}{shown})"

    def to_pzs(self) -> str:
        """The block as ``.pzs`` text (one field a line, in the order given)."""
        return self._text([line for line, _, _ in self._lines()])

    def syntax(self) -> ast.Block:
        """The parser's syntax tree of this block, every span at the Python argument."""
        lines = self._lines()
        text = self._text([line for line, _, _ in lines])
        try:
            (block,) = parse(text, "<built>").blocks
        except PzcError as err:
            raise self._moved(err, lines) from None
        fields = tuple(_respan(f, self._line_span(f.span.line, lines)) for f in block.fields)
        name = replace(block.name, span=self.site.name_span())
        return ast.Block(block.kind, name, fields, self.site.span)

    def _text(self, lines: list[str]) -> str:
        body = "".join(f"    {line}\n" for line in lines)
        return f"{self.kind} {self.name} {{\n{body}}}\n"

    def _lines(self) -> list[tuple[str, str, object]]:
        """(pzs line, keyword, item) per field line; the item picks an element of a
        dict or list argument (None: the whole argument)."""
        out = []
        for key, value in self.fields.items():
            try:
                out.extend((line, key, item) for line, item in field_lines(key, value))
            except (TypeError, ValueError) as err:
                span = self.site.argument_span(key)
                raise PzcError(Diagnostic(
                    Code.API_ARGUMENT, f"{self.kind} '{self.name}': {key}={value!r:.60}: {err}", span,
                    text=self.site.text(span) or repr(value)[:80],
                    expected="the field's .pzs text (\"1 nF\"), a number, a pint quantity, or the dict "
                    "or list docs/python.md shows for it")) from None
        return out

    def _line_span(self, line: int, lines) -> Span:
        """The Python position of the field on line ``line`` of the rendered block."""
        if not 2 <= line < len(lines) + 2:
            return self.site.span
        _, key, item = lines[line - 2]
        return self.site.argument_span(key, item)

    def _moved(self, err: PzcError, lines) -> PzcError:
        """A syntax error of the rendered text, moved to the argument that wrote it: the
        name when the block does not parse without fields, else the first field line that
        does not parse alone (a bad value may show only at the next line's first token)."""
        try:
            parse(self._text([]), "<built>")
        except PzcError:
            span = self.site.name_span()
            return PzcError([replace(d, span=span, text=self.site.text(span) or d.text,
                                     message=f"{d.message} (in the name of {self.kind} '{self.name}')")
                             for d in err.diagnostics])
        for line, key, item in lines:
            try:
                parse(self._text([line]), "<built>")
            except PzcError as alone:
                span = self.site.argument_span(key, item)
                return PzcError([replace(d, span=span, text=self.site.text(span) or d.text,
                                         message=f"{d.message} (in `{line}` of {self.kind} '{self.name}')")
                                 for d in alone.diagnostics])
        return PzcError([replace(d, span=self.site.span, message=f"{d.message} (in {self.kind} "
                                 f"'{self.name}')") for d in err.diagnostics])


class Actuator(Block):
    """``actuator NAME { ... }``: physical (inertia, damping, stiffness, gain), transfer
    (transfer, output) or discrete (A, B, sample, states), with capacitance, leakage."""

    kind = "actuator"

    @classmethod
    def from_control(cls, system, /, name: str = "plant", *, capacitance=None, leakage=None,
                     output="rad", states=None, **fields) -> "Actuator":
        """An actuator from a python-control ``StateSpace`` or ``TransferFunction`` (SISO,
        input in volts): see :func:`pzc.builder.control.actuator_fields`."""
        from pzc.builder.control import actuator_fields

        made = actuator_fields(system, output=output, states=states)
        electrical = {k: v for k, v in (("capacitance", capacitance), ("leakage", leakage)) if v is not None}
        return cls(name, **made, **electrical, **fields)


class Circuit(Block):
    """``circuit NAME { ... }``: supply, levels and edges (or nodes and modes), initial."""

    kind = "circuit"


class Task(Block):
    """``task NAME { ... }``: actuator, circuit, sample, horizon/steps, start, final,
    the objective and the other task fields of docs/language.md."""

    kind = "task"


class Power(Block):
    """``power NAME { ... }`` (docs/power.md)."""

    kind = "power"


class Gait(Block):
    """``gait NAME { ... }`` (docs/power.md)."""

    kind = "gait"


def _respan(node, span: Span):
    """``node`` with every Span inside it replaced by ``span``."""
    if isinstance(node, tuple):
        return tuple(_respan(x, span) for x in node)
    if not is_dataclass(node):
        return node
    changes = {}
    for f in dataclass_fields(node):
        value = getattr(node, f.name)
        changes[f.name] = span if isinstance(value, Span) else _respan(value, span)
    return replace(node, **changes)


class _Analyser(Analyser):
    """The analyser on a tree whose spans point into several files (``.pzs`` files and
    Python scripts): a diagnostic's offending text is read from the span's own file."""

    def __init__(self, source: str, file: str, texts: dict[str, list[str]]):
        super().__init__(source, file)
        self.texts = texts

    def text(self, span: Span) -> str:
        if span.file == self.file:
            return super().text(span)
        return span_text(self.texts.get(span.file) or source_lines(span.file), span)


def spec(*parts) -> model.Spec:
    """The checked Spec of built blocks (:class:`Actuator`, :class:`Circuit`,
    :class:`Task`, ...) and of the declarations of ``.pzs`` files given by path, in one
    namespace: a task built in Python may use an actuator of a file and the other way
    round. Raises PzcError with every problem found, as :func:`pzc.load` does."""
    from pzc.grammar.source import check_size, read_spec

    t0 = time.perf_counter()
    blocks, texts, files = [], {}, []
    for i, part in enumerate(parts):
        if isinstance(part, Block):
            blocks.append(part.syntax())
            continue
        expect_type(part, (str, os.PathLike), f"pzc.spec(argument {i + 1})",
                    "a pzc.Actuator/Circuit/Task/Power/Gait or the path of a .pzs file")
        text, name = read_spec(part)
        check_size(text, name)
        blocks.extend(parse(text, name).blocks)
        texts[name] = text.split("\n")
        files.append((name, text))
    file, source = files[0] if len(files) == 1 else ("<python>", "")
    analysed = _Analyser(source, file, texts).spec(ast.Spec(tuple(blocks), file))
    return replace(analysed, parse_s=time.perf_counter() - t0)  # as pzc.loads reports it


__all__ = ["Actuator", "Block", "Circuit", "Gait", "Power", "Task", "spec"]
