"""The .pzs abstract syntax tree: frozen dataclasses, each with the Span of its text.

Spans (and the verbatim text of numbers) are excluded from equality, so two trees
compare equal when they mean the same thing wherever they were written; this is what
the parse -> print -> parse round trip relies on.

A block is a kind ("actuator", "circuit", "task"), a name and an ordered tuple of
:class:`Field` values; which fields are allowed, required or duplicated is a semantic
question answered in :mod:`pzc.semantic.analyser`, not here.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Union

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


@dataclass(frozen=True)
class Volts:
    """A quantity inside an expression (``0 V``, ``500 mV``): mode maps only."""

    value: Num
    unit: str
    span: Span = _span()


Expr = Union[Num, Var, BinOp, Neg, Pow, Volts]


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
class ComputedLevel:
    """``level NAME after ACTION from SOURCE``: a voltage the recovery loop produces."""

    name: Name
    action: Name  # transfer | return
    source: Name
    span: Span = _span()


@dataclass(frozen=True)
class NodeDecl:
    """``node NAME [capacitance]``: a capacitor voltage of a Case-2 circuit."""

    name: Name
    capacitance: Optional[Quantity] = None
    span: Span = _span()


@dataclass(frozen=True)
class Assign:
    """``node = affine expression`` inside a mode (right-hand side: values at k-1)."""

    target: Name
    expr: "Expr"
    span: Span = _span()


@dataclass(frozen=True)
class Exchange:
    """``exchange A B``: the resonant transfer from node A to node B (eqs 3.6-3.9)."""

    source: Name
    target: Name
    span: Span = _span()


@dataclass(frozen=True)
class ModeDecl:
    name: Name
    kind: Name
    statements: tuple[Union[Assign, Exchange], ...]
    span: Span = _span()


@dataclass(frozen=True)
class NextDecl:
    """``next A -> B, C``: the modes that may follow mode A."""

    source: Name
    targets: tuple[Name, ...]
    span: Span = _span()


@dataclass(frozen=True)
class ActuatorRef:
    """``actuator NAME [at NODE]``."""

    name: Name
    node: Optional[Name] = None
    span: Span = _span()


@dataclass(frozen=True)
class FinalObjective:
    """``maximize final NODE`` / ``minimize final NODE`` (eq 3.20)."""

    node: Name
    span: Span = _span()


@dataclass(frozen=True)
class DisturbanceDecl:
    """``disturbance offset Q`` / ``disturbance noise SIG Q, ...`` / ``disturbance seed N``."""

    what: str  # offset | noise | seed
    value: object  # Quantity, tuple[StartItem, ...] or Number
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
    owner: Optional[Name] = None  # the actuator, in tasks with several
    spread: Optional[Quantity] = None  # ``+- SD``: standard deviation of a Gaussian start


@dataclass(frozen=True)
class SensorDecl:
    """``sensor SIG NOISE``: SIG is measured, with Gaussian noise of std NOISE (eq 4.1)."""

    signal: Name
    noise: Quantity
    span: Span = _span()
    owner: Optional[Name] = None


@dataclass(frozen=True)
class FinalDecl:
    """``final SIG TARGET +- TOL`` (a box), or ``final SIG TARGET`` (a target only, for
    ``minimize error``: tolerance None)."""

    signal: Name
    target: Quantity
    tolerance: Optional[Quantity]
    span: Span = _span()
    owner: Optional[Name] = None  # the actuator, in tasks with several


@dataclass(frozen=True)
class WeightDecl:
    """``weight SIG Q``: the weight of (SIG(N) - target)² in ``minimize error``."""

    signal: Name
    value: Quantity
    span: Span = _span()
    owner: Optional[Name] = None


@dataclass(frozen=True)
class Setting:
    """``NAME NUMBER`` inside a ``robust`` line (``starts 8``, ``samples 1000``)."""

    name: Name
    value: Number
    span: Span = _span()


@dataclass(frozen=True)
class RobustDecl:
    """``robust`` [settings]: design for every system in the actuator's ranges."""

    settings: tuple[Setting, ...] = ()
    span: Span = _span()


@dataclass(frozen=True)
class Pair:
    """``NAME VALUE`` inside a ``solar``, ``battery`` or ``gait`` line of a power block."""

    name: Name
    value: Union[Quantity, Number]
    span: Span = _span()


@dataclass(frozen=True)
class GroupDecl:
    """``solar cells 32, ideality 1.1, ...``: the settings of one power component."""

    pairs: tuple[Pair, ...]
    span: Span = _span()


@dataclass(frozen=True)
class ParamRange:
    """An uncertain actuator field (thesis 2.5.1), written one of four ways:

    ``NOMINAL +- P %`` (percent set), ``NOMINAL +- AMOUNT`` (spread set),
    ``LO .. HI`` (nominal None: the midpoint), ``NOMINAL in LO .. HI``.
    ``shared_unit`` records ``LO .. HI UNIT`` (one unit written after HI)."""

    nominal: Optional[Quantity] = None
    percent: Optional[Number] = None
    spread: Optional[Quantity] = None
    lo: Optional[Quantity] = None
    hi: Optional[Quantity] = None
    shared_unit: bool = False
    span: Span = _span()


@dataclass(frozen=True)
class FamilyItem:
    """``SIG LO .. HI`` inside a ``family`` block: the range of one state of the box."""

    signal: Name
    bounds: ParamRange  # lo and hi only
    span: Span = _span()
    owner: Optional[Name] = None  # the actuator, in tasks with several


@dataclass(frozen=True)
class MarginItem:
    """``SIG QTY`` (or ``offset QTY``) of a ``margin`` line in a ``family`` block: how far a
    disturbance may move that state (or offset the plant's input) in one step."""

    signal: Name
    value: Quantity
    span: Span = _span()
    owner: Optional[Name] = None  # the actuator, in tasks with several


@dataclass(frozen=True)
class FamilyDecl:
    """``family { SIG LO .. HI; ...; margin SIG QTY, ... }``: the box of states an on-board
    law must handle at its first decision, and the per-step disturbance margin of the tube
    of the later decisions."""

    items: tuple[FamilyItem, ...]
    span: Span = _span()
    margins: tuple[MarginItem, ...] = ()


@dataclass(frozen=True)
class LimitDecl:
    what: Name
    count: Number
    span: Span = _span()


Value = Union[
    Quantity, Unit, Expr, Array, Name, Number, LevelDecl, EdgeDecl, FinalDecl, LimitDecl,
    ComputedLevel, NodeDecl, ModeDecl, NextDecl, ActuatorRef, FinalObjective, DisturbanceDecl,
    WeightDecl, RobustDecl, ParamRange, SensorDecl, GroupDecl, FamilyDecl,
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


BLOCK_KINDS = ("actuator", "circuit", "task", "power", "gait")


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
