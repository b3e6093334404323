"""Spec paths: ``KIND.NAME.FIELD[.LABEL...][.ATTRIBUTE]`` naming one value in the AST.

    circuit.onoff.supply                  a field whose value is a quantity
    task.strict.horizon                   (or steps, a plain number)
    task.strict.final.theta.tolerance     a labelled field (final, start, level, node):
    task.strict.final.theta.target        the label is the written name, then the part
    task.strict.start.theta               (the only quantity of a start item needs none)
    circuit.onoff.level.on                the voltage of level 'on'
    task.strict.limit.charges             the count of `limit charges N`
    task.strict.minimize                  a name (energy, switches)

Resolution is generic over the frozen AST dataclasses (a field's value, or each item
of a tuple value, is labelled by its :class:`ast.Name` attributes and varied through
its Quantity/Number attributes), so fields added to the language later are reachable
without changes here. Editing is functional: :func:`apply` returns a new tree built
with :func:`dataclasses.replace`; the new leaf keeps the spans of the old one, so a
semantic error in a sweep point points at the line the sweep varies.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional, Union

from pzc.semantic import units
from pzc.diagnostics import Diagnostic, PzcError, Span, suggest
from pzc.grammar import ast
from pzc.semantic.values import Written
from pzc.codes import Code

Leaf = Union[ast.Quantity, ast.Number, ast.Name]
_LEAVES = (ast.Quantity, ast.Number)


@dataclass(frozen=True)
class Target:
    """Where a path points: block and field index, tuple item, attributes to the leaf."""

    path: str
    block: int
    field: int
    item: Optional[int]
    attrs: tuple[str, ...]
    leaf: Leaf
    block_kind: str
    block_name: str

    @property
    def kind(self) -> str:
        """'quantity', 'number' or 'name'."""
        return {ast.Quantity: "quantity", ast.Number: "number"}.get(type(self.leaf), "name")

    @property
    def si_unit(self) -> str:
        """The SI unit of the varied field ('' for numbers and names)."""
        if self.kind != "quantity":
            return ""
        return units.si_text(units.resolve(self.leaf.unit))

    def where(self) -> str:
        return f"{self.block_kind} '{self.block_name}'"


def _segment_spans(path: str, span: Span) -> list[Span]:
    out, col = [], span.column
    for seg in path.split("."):
        out.append(Span(span.file, span.line, col, span.line, col + max(1, len(seg))))
        col += len(seg) + 1
    return out


def _err(code: str, message: str, span: Span, text: str, expected: str = "", help: str = "") -> PzcError:
    return PzcError(Diagnostic(code, message, span, text=text, expected=expected, help=help))


def _names(node) -> list[str]:
    """The labels of a composite AST value: its non-empty ast.Name attributes."""
    if not dataclasses.is_dataclass(node) or isinstance(node, _LEAVES + (ast.Name,)):
        return []
    return [getattr(node, f.name).text for f in dataclasses.fields(node)
            if isinstance(getattr(node, f.name), ast.Name)]


def _leaf_attrs(node) -> list[str]:
    """Attributes of a composite value that hold a variable quantity or number."""
    return [f.name for f in dataclasses.fields(node) if isinstance(getattr(node, f.name), _LEAVES)]


def resolve(tree: ast.Spec, path: str, span: Span) -> Target:
    """The value ``path`` names in ``tree``; a PzcError with suggestions when none."""
    segs = path.split(".")
    spans = _segment_spans(path, span)
    kinds = sorted({b.kind for b in tree.blocks} | set(ast.BLOCK_KINDS))
    if any(not s for s in segs):
        raise _err(Code.PATH, f"empty part in the spec path '{path}'", span, path,
                   expected="KIND.NAME.FIELD..., e.g. task.strict.horizon")
    if segs[0] not in kinds:
        raise _err(Code.PATH, f"a spec path starts with a block kind, not '{segs[0]}'", spans[0],
                   segs[0], expected="one of: " + ", ".join(kinds), help=suggest(segs[0], kinds))
    kind = segs[0]
    blocks = [(i, b) for i, b in enumerate(tree.blocks) if b.kind == kind]
    names = [b.name.text for _, b in blocks]
    if len(segs) < 2:
        raise _err(Code.PATH, f"say which {kind}: the path needs a name after '{kind}'", span, path,
                   expected=f"{kind}.NAME.FIELD", help=("declared: " + ", ".join(names)) if names else "")
    found = [(i, b) for i, b in blocks if b.name.text == segs[1]]
    if not found:
        hint = suggest(segs[1], names) or (("declared: " + ", ".join(names)) if names
                                           else f"the spec declares no {kind}")
        raise _err(Code.PATH, f"no {kind} named '{segs[1]}'", spans[1], segs[1],
                   expected=f"the name of a declared {kind}", help=hint)
    bi, block = found[0]
    keys = list(dict.fromkeys(f.key for f in block.fields if f.key != "edge"))
    if len(segs) < 3:
        raise _err(Code.PATH, f"say which field of {kind} '{block.name.text}'", span, path,
                   expected="one of: " + ", ".join(keys))
    key = segs[2]
    fields = [(fi, f) for fi, f in enumerate(block.fields) if f.key == key]
    if not fields:
        raise _err(Code.PATH, f"{kind} '{block.name.text}' has no field '{key}'", spans[2], key,
                   expected="one of the fields it writes: " + ", ".join(keys),
                   help=suggest(key, keys) or "a sweep varies values the spec writes; "
                                              "add the field to the spec first")
    # candidates: (field index, item index or None, node)
    cands = []
    for fi, f in fields:
        if isinstance(f.value, tuple):
            cands += [(fi, ii, item) for ii, item in enumerate(f.value)]
        else:
            cands.append((fi, None, f.value))
    rest = segs[3:]
    rest_spans = spans[3:]
    labelled = any(_names(node) for _, _, node in cands)
    used = 0
    if labelled:
        while used < len(rest):
            narrowed = [c for c in cands if rest[used] in _names(c[2])]
            if not narrowed:
                break
            cands, used = narrowed, used + 1
        labels = sorted({n for _, _, node in cands for n in _names(node)})
        if used == 0:
            if not rest:
                raise _err(Code.PATH, f"say which '{key}' of {kind} '{block.name.text}'", spans[2], key,
                           expected=f"{path}.NAME with NAME one of: " + ", ".join(labels))
            raise _err(Code.PATH, f"no '{key}' for '{rest[0]}' in {kind} '{block.name.text}'",
                       rest_spans[0], rest[0], expected="one of: " + ", ".join(labels),
                       help=suggest(rest[0], labels))
        if len(cands) > 1:
            raise _err(Code.PATH, f"'{'.'.join(segs[:3 + used])}' matches {len(cands)} values",
                       spans[2 + used], segs[2 + used], expected="one more name to tell them apart: "
                       + ", ".join(sorted({n for _, _, c in cands for n in _names(c)} - set(rest[:used]))))
    elif len(cands) > 1:
        raise _err(Code.PATH, f"{kind} '{block.name.text}' writes '{key}' {len(cands)} times", spans[2], key,
                   expected="a field written once")
    fi, ii, node = cands[0]
    attrs: list[str] = []
    rest, rest_spans = rest[used:], rest_spans[used:]
    while not isinstance(node, _LEAVES + (ast.Name,)):
        if not dataclasses.is_dataclass(node):
            raise _err(Code.PATH, f"'{key}' of {kind} '{block.name.text}' cannot be varied", spans[2], key,
                       expected="a quantity, a plain number or a name",
                       help="matrices, expressions and lists are not swept")
        options = _leaf_attrs(node) + [f.name for f in dataclasses.fields(node)
                                       if dataclasses.is_dataclass(getattr(node, f.name))
                                       and not isinstance(getattr(node, f.name), (ast.Name, Span))
                                       and f.name not in _leaf_attrs(node)]
        here = ".".join(segs[:len(segs) - len(rest)])
        if not rest:
            if len(options) == 1:
                attrs.append(options[0])
                node = getattr(node, options[0])
                continue
            if not options:
                raise _err(Code.PATH, f"'{here}' holds no value to vary", span, path,
                           expected="a path to a quantity, a plain number or a name")
            raise _err(Code.PATH, f"say which part of '{here}'", span, path,
                       expected="one of: " + ", ".join(f"{here}.{o}" for o in options))
        if rest[0] not in options:
            raise _err(Code.PATH, f"'{here}' has no part '{rest[0]}'", rest_spans[0], rest[0],
                       expected="one of: " + ", ".join(options) if options else "nothing more",
                       help=suggest(rest[0], options))
        attrs.append(rest[0])
        node = getattr(node, rest[0])
        rest, rest_spans = rest[1:], rest_spans[1:]
    if rest:
        here = ".".join(segs[:len(segs) - len(rest)])
        raise _err(Code.PATH, f"'{here}' is a single value; nothing is inside it", rest_spans[0],
                   rest[0], expected=f"the path {here}")
    return Target(path, bi, fi, ii, tuple(attrs), node, kind, block.name.text)


def check_value(target: Target, written: Written) -> Union[float, str]:
    """The value in SI (float), or the name; a wrong kind or dimension is a PzcError
    at the value's position in the argument."""
    node = written.node
    if target.kind == "quantity":
        if not isinstance(node, ast.Quantity):
            raise _err(Code.DIMENSION, f"{target.path} needs a quantity with a unit, got '{written.text}'",
                       node.span, written.text, expected=f"a quantity in {target.si_unit}",
                       help=f"write e.g. {written.text}{units.unit_text(target.leaf.unit)}")
        units.resolve(node.unit)  # unknown unit factors: E-unit at their position
        si = units.to_si(node, target.si_unit, target.path)
        return float(f"{si:.15g}")  # 56 nH is 5.6e-08 H, not 5.6000000000000005e-08
    if target.kind == "number":
        if not isinstance(node, ast.Number):
            raise _err(Code.DIMENSION, f"{target.path} is a plain number, got '{written.text}'",
                       node.span, written.text, expected="a number without a unit")
        return float(node.value)
    if not isinstance(node, ast.Name):
        raise _err(Code.VARIATION, f"{target.path} is a name, got '{written.text}'", node.span,
                   written.text, expected="a name, e.g. " + target.leaf.text)
    return node.text


def _respan(leaf: Leaf, old: Leaf) -> Leaf:
    """The new leaf with the spans of the one it replaces."""
    if isinstance(leaf, ast.Quantity):
        unit = ast.Unit(tuple(dataclasses.replace(f, span=old.unit.span) for f in leaf.unit.factors),
                        old.unit.span)
        return ast.Quantity(dataclasses.replace(leaf.value, span=old.value.span), unit, old.span)
    return dataclasses.replace(leaf, span=old.span)


def _set(node, attrs: tuple[str, ...], leaf):
    if not attrs:
        return leaf
    return dataclasses.replace(node, **{attrs[0]: _set(getattr(node, attrs[0]), attrs[1:], leaf)})


def apply(tree: ast.Spec, target: Target, written: Written) -> ast.Spec:
    """A new tree with the target's value replaced by ``written`` (``tree`` unchanged)."""
    leaf = _respan(written.node, target.leaf)
    block = tree.blocks[target.block]
    field = block.fields[target.field]
    if target.item is None:
        value = _set(field.value, target.attrs, leaf)
    else:
        items = list(field.value)
        items[target.item] = _set(items[target.item], target.attrs, leaf)
        value = tuple(items)
    fields = list(block.fields)
    fields[target.field] = dataclasses.replace(field, value=value)
    blocks = list(tree.blocks)
    blocks[target.block] = dataclasses.replace(block, fields=tuple(fields))
    return dataclasses.replace(tree, blocks=tuple(blocks))


def names_used(block: ast.Block) -> set[str]:
    """Every name written in a block (its references to actuators and circuits among them)."""
    out: set[str] = set()

    def walk(node):
        if isinstance(node, ast.Name):
            out.add(node.text)
        elif isinstance(node, tuple):
            for x in node:
                walk(x)
        elif dataclasses.is_dataclass(node) and not isinstance(node, type):
            for f in dataclasses.fields(node):
                walk(getattr(node, f.name))

    for f in block.fields:
        walk(f.value)
    return out
