"""The .pzs abstract syntax tree: frozen dataclasses, each with the Span of its text.

Spans (and the verbatim text of numbers) are excluded from equality, so two trees
compare equal when they mean the same thing wherever they were written; this is what
the parse -> print -> parse round trip relies on.

A block is a kind ("actuator", "circuit", "task"), a name and an ordered tuple of
:class:`Field` values; which fields are allowed, required or duplicated is a semantic
question answered in :mod:`pzc.compiler.semantic`, not here.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Union

from pzc.diagnostics import NO_SPAN, Span


def _span() -> Span:
    return field(default=NO_SPAN, compare=False, repr=False)


@dataclass(frozen=True)
class Name:
    text: str
    span: Span = _span()


@dataclass(frozen=True)
class Number:
    """A literal number; ``text`` is how it was written (kept for messages and printing)."""

    value: float
    text: str = field(default="", compare=False)
    span: Span = _span()


@dataclass(frozen=True)
class UnitFactor:
    """One named unit raised to ``power``; a factor after '/' has a negated power."""

    name: str
    power: float = 1
    span: Span = _span()


@dataclass(frozen=True)
class Unit:
    factors: tuple[UnitFactor, ...]
    span: Span = _span()


@dataclass(frozen=True)
class Quantity:
    value: Number
    unit: Unit
    span: Span = _span()


# ---- rational expressions in s (transfer functions) ------------------------------


@dataclass(frozen=True)
class Num:
    value: float
    text: str = field(default="", compare=False)
    span: Span = _span()


@dataclass(frozen=True)
class Var:
    name: str
    span: Span = _span()


@dataclass(frozen=True)
class BinOp:
    op: str  # one of + - * /
    left: "Expr"
    right: "Expr"
    span: Span = _span()


@dataclass(frozen=True)
class Neg:
    operand: "Expr"
    span: Span = _span()


@dataclass(frozen=True)
class Pow:
    base: "Expr"
    exponent: "Expr"
    span: Span = _span()


Expr = Union[Num, Var, BinOp, Neg, Pow]


@dataclass(frozen=True)
class Array:
    """``[a, b, ...]``; items are Numbers or nested Arrays (shape checked later)."""

    items: tuple[Union[Number, "Array"], ...]
    span: Span = _span()


# ---- composite field values ------------------------------------------------------


@dataclass(frozen=True)
class StateDecl:
    name: Name
    unit: Unit
    span: Span = _span()


@dataclass(frozen=True)
class LevelDecl:
    name: Name
    voltage: Quantity
    span: Span = _span()


@dataclass(frozen=True)
class EdgeDecl:
    source: Name
    target: Name
    kind: Name
    span: Span = _span()


@dataclass(frozen=True)
class StartItem:
    signal: Name
    value: Quantity
    span: Span = _span()


@dataclass(frozen=True)
class FinalDecl:
    signal: Name
    target: Quantity
    tolerance: Quantity
    span: Span = _span()


@dataclass(frozen=True)
class LimitDecl:
    what: Name
    count: Number
    span: Span = _span()


Value = Union[
    Quantity, Unit, Expr, Array, Name, Number, LevelDecl, EdgeDecl, FinalDecl, LimitDecl,
    tuple,  # states: tuple[StateDecl, ...]; start: tuple[StartItem, ...]
]


@dataclass(frozen=True)
class Field:
    """``key value``. Keys: the keyword (``inertia``, ``level``, ``final`` ...), or
    ``edge`` for ``A -> B kind`` lines."""

    key: str
    value: Value
    span: Span = _span()
    key_span: Span = _span()


BLOCK_KINDS = ("actuator", "circuit", "task")


@dataclass(frozen=True)
class Block:
    kind: str  # one of BLOCK_KINDS
    name: Name
    fields: tuple[Field, ...]
    span: Span = _span()

    def all(self, key: str) -> tuple[Field, ...]:
        return tuple(f for f in self.fields if f.key == key)

    def get(self, key: str) -> Field | None:
        found = self.all(key)
        return found[0] if found else None


@dataclass(frozen=True)
class Spec:
    blocks: tuple[Block, ...]
    file: str = field(default="<input>", compare=False)
