"""Passes as reductions, and the chain that applies them and inverts their solutions.

A pass (:class:`Pass`) reduces a lowered model to an equivalent, larger one:

    accepts(lowered) -> bool              does its input hold what it needs?
    apply(lowered)   -> (lowered, data)   the new model (never changing its input) and the
                                          data its inverse needs
    invert(solution, data) -> solution    a solution of its output as one of its input

:class:`Chain` applies its passes in order, refusing (:class:`NotAccepted`) a pass whose
input it does not accept, keeps each pass's inverse data and inverts in reverse order,
so the last reduction (scaling) is undone first and the first (the indicators) last.
The idea is cvxpy's Reduction/Chain; the code is pzc's own.

A solution enters ``invert`` as the back end returned it (an :class:`pzc.ir.Solution` on
the scaled IR, or, from a structured solver that never saw the IR, on the task in
physical units with ``levels`` set and no ``x``) and leaves as the task-level solution:
``x`` unscaled, ``objective`` and ``bound`` in physical units, ``levels`` the level or
mode index per step and ``state`` the circuit state c(0..N-1) where the model has one.
This is the only place where scaling and decoding are undone
(:meth:`Lowered.invert`).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Iterable, Protocol

import numpy as np

from pzc.ir import Block, IRModel, Solution
from pzc.lower.layout import Layout, set_facts

if TYPE_CHECKING:
    from pzc.task.switched import SwitchedTask


class NotAccepted(ValueError):
    """A pass was given a model it does not accept (a missing prerequisite)."""

    def __init__(self, pass_name: str, why: str):
        super().__init__(f"pass {pass_name!r} does not accept this model: {why}")
        self.pass_name, self.why = pass_name, why


@dataclass(frozen=True)
class Lowered:
    """The task, the IR built so far, the layout facts passes hand to each other, and the
    trail of (pass, inverse data) that :meth:`invert` undoes."""

    task: "SwitchedTask"
    ir: IRModel
    layout: Layout = field(default_factory=Layout)
    trail: tuple[tuple["Pass", Any], ...] = ()

    def with_(self, ir: IRModel | None = None, **facts) -> "Lowered":
        """A copy with a new IR and/or layout facts set (unknown names: TypeError)."""
        return replace(self, ir=self.ir if ir is None else ir,
                       layout=set_facts(self.layout, facts))

    @property
    def passes(self) -> tuple[str, ...]:
        """Names of the passes that changed the IR, in order (as the IR records them)."""
        return self.ir.passes

    def invert(self, solution: Solution) -> Solution:
        """The task-level solution of a back end's solution of ``self.ir``."""
        passes = [p for p, _ in self.trail]
        return Chain(passes).invert(solution, [data for _, data in self.trail])


class Pass(Protocol):
    name: str

    def accepts(self, lowered: Lowered) -> bool: ...

    def apply(self, lowered: Lowered) -> tuple[Lowered, Any]: ...

    def invert(self, solution: Solution, inverse_data: Any) -> Solution: ...


class Reduction:
    """Base of pzc's passes: ``accepts`` from the layout facts named in ``requires``
    (and :meth:`refusal` for other conditions), and an identity ``invert`` for the many
    passes that only add rows or columns no decoded quantity depends on."""

    name: str = ""
    requires: tuple[str, ...] = ()  # Layout fields that must be set

    def refusal(self, lowered: Lowered) -> str:
        """Why this pass does not accept ``lowered`` ('' when it does)."""
        missing = [f for f in self.requires if getattr(lowered.layout, f) is None]
        if not missing:
            return ""
        return "it needs " + ", ".join(f"Layout.{f} (set by {lowered.layout.producer(f)})"
                                       for f in missing)

    def accepts(self, lowered: Lowered) -> bool:
        return not self.refusal(lowered)

    def invert(self, solution: Solution, inverse_data: Any) -> Solution:
        return solution


class BothKinds(Reduction):
    """A pass that writes one reformulation for both kinds of switched task.

    It is set up for one kind (``finite_state``: every A_m = 0, thesis Case 1; else a
    circuit with a continuous state) and refuses the other. Its pass, block and note
    names are the ones each kind's IR has always carried (``names``: the finite-state
    name first), so the goldens of both kinds pin the merge byte for byte."""

    names: tuple[str, str] = ("", "")  # (finite-state task, circuit)

    def __init__(self, finite_state: bool):
        self.finite_state = bool(finite_state)
        self.name = self.names[0 if self.finite_state else 1]

    @property
    def kind(self) -> str:
        return "finite-state task" if self.finite_state else "circuit with a continuous state"

    def refusal(self, lowered: Lowered) -> str:
        task = lowered.task
        if getattr(task, "is_finite_state", None) != self.finite_state:
            return f"it was set up for a {self.kind}"
        return super().refusal(lowered)


class Chain:
    """An ordered list of passes, applied forward and inverted in reverse."""

    def __init__(self, passes: Iterable[Pass]):
        self.passes = tuple(passes)

    def apply(self, lowered: Lowered) -> tuple[Lowered, list]:
        """(the reduced model, each pass's inverse data in order)."""
        inverses = []
        for p in self.passes:
            if not p.accepts(lowered):
                why = p.refusal(lowered) if hasattr(p, "refusal") else "its input check failed"
                raise NotAccepted(p.name, why or "its input check failed")
            lowered, data = p.apply(lowered)
            inverses.append(data)
        return lowered, inverses

    def invert(self, solution: Solution, inverses: list) -> Solution:
        for p, data in reversed(list(zip(self.passes, inverses))):
            solution = p.invert(solution, data)
        return solution

    def lower(self, lowered: Lowered) -> Lowered:
        """:meth:`apply`, with the passes and their inverse data appended to the result's
        trail, so ``result.invert(solution)`` undoes this chain and any before it."""
        out, inverses = self.apply(lowered)
        return replace(out, trail=lowered.trail + tuple(zip(self.passes, inverses)))


def has_values(solution: Solution) -> bool:
    """Does the solution carry IR values a pass can decode?"""
    return solution.x is not None and solution.status.has_solution


def decode_sequence(solution: Solution, indicators: Block) -> Solution:
    """The inverse of an indicator pass: the level (mode) index per step from the values
    of its one-hot binaries, unless a structured solver already gave the sequence."""
    if solution.levels is not None or not has_values(solution):
        return solution
    grid = np.asarray(solution.x)[indicators.slice].reshape(indicators.shape)
    return replace(solution, levels=np.argmax(grid, axis=1))
