"""What the passes of a chain tell each other: one typed, frozen field per fact.

A pass reads the facts earlier passes set and sets its own through
:meth:`pzc.lower.chain.Lowered.with_`; an unknown name is a ``TypeError``, a fact not
yet set is ``None``, and :meth:`pzc.lower.chain.Reduction.refusal` names the pass that
should have set it (the ``by`` metadata below). The one chain (:mod:`pzc.lower.driver`)
uses the same fields on both kinds of switched task (finite-state, a level circuit;
circuits with a continuous state), so one fact has one name whichever circuit it comes
from.

Two facts that look alike are deliberately apart: ``plant_states`` (the actuator's
state x[k] of sparse dynamics, which the scaling pass scales by its magnitude) and
``circuit_state`` (node voltages c[k, i], which stay in volts: see
:mod:`pzc.lower.driver`).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Optional

import numpy as np
import scipy.sparse as sp

from pzc.ir import Block, IRModel

if TYPE_CHECKING:
    from pzc.task.bounds import ModeBounds


def _fact(by: str):
    """A layout fact, unset (None) until the pass named ``by`` sets it."""
    return field(default=None, metadata={"by": by})


@dataclass(frozen=True)
class Layout:
    # the switch sequence
    indicators: Optional[Block] = _fact("level-indicators / mode-indicators")
    """z[k, l] or w[k, m]: one binary per step and level (mode), exactly one 1 per step."""
    transitions: Optional[str] = _fact("a transitions pass")
    """"pairwise" or "edgeflow": how legal transitions are written."""
    edges: Optional[tuple] = _fact("transition-indicators / edge-flow / mode-edge-flow")
    """The edges behind ``edge_block``: (from, to, attributes of SwitchedTask.edges)."""
    edge_block: Optional[Block] = _fact("transition-indicators / edge-flow / mode-edge-flow")
    """e[k, j] or f[k, j]: the indicator of taking edge j into step k."""
    # the actuator's plant (fixed levels)
    dynamics: Optional[str] = _fact("condensed-dynamics / sparse-dynamics")
    """"condensed" (eq 2.7) or "sparse" (eq 2.3)."""
    final_map: Optional[tuple[sp.csr_matrix, np.ndarray]] = _fact("a dynamics pass")
    """(F, f0): the named signals at step N are F @ x + f0 (f0 completed by initial-state)."""
    plant_states: Optional[Block] = _fact("sparse-dynamics")
    """x[k-1] = plant state at step k; column-scaled by the scaling pass."""
    dynamics_rows: Optional[Block] = _fact("sparse-dynamics")
    """The rows x(k) - A x(k-1) - B u(k-1) = 0 (initial-state sets the first ones' side)."""
    # the circuit's continuous state (modes)
    bounds: Optional["ModeBounds"] = _fact("pzc.lower.driver.start")
    """Reachable modes and node boxes used for every M and variable bound."""
    circuit_state: Optional[Block] = _fact("circuit-state")
    """c[k, i] = voltage of node i in step k, in volts (never column-scaled)."""
    state_box: Optional[tuple[np.ndarray, np.ndarray]] = _fact("circuit-state")
    """(lo, hi) arrays (N, n) given to c."""
    products: Optional[Block] = _fact("products-hull / products-bigm / products-naive")
    """p[k, m, i] = w[k+1, m]·c_i(k), k = 0..N-2 (eq 3.19)."""
    product_box: Optional[tuple[np.ndarray, np.ndarray]] = _fact("products-*")
    """(lo, hi) arrays (N-1, M, n) used as m and M."""
    formulation: Optional[str] = _fact("products-*")
    """"hull", "bigm" or "naive"."""
    charge_rows: Optional[str] = _fact("charge-limit / mode-charge-limit")
    """How the supply closings are counted."""
    # the objective and the scaling
    objective_unit: Optional[str] = _fact("an objective pass")
    """"J", "V", "switches" or "error"."""
    unscaled: Optional[IRModel] = _fact("scaling")
    """The IR before scaling."""

    def producer(self, name: str) -> str:
        """The pass that sets the fact ``name`` (for refusals)."""
        return self.__dataclass_fields__[name].metadata.get("by", "?")


def set_facts(layout: Layout, facts: dict[str, Any]) -> Layout:
    """``layout`` with ``facts`` set; an unknown fact name is a TypeError.

    A shallow copy with the fields set, which is what ``dataclasses.replace`` does for
    this frozen dataclass without ``__post_init__`` (at a fifth of its cost: every
    pass sets facts, docs/performance.md)."""
    if not facts:
        return layout
    unknown = facts.keys() - Layout.__dataclass_fields__.keys()
    if unknown:
        raise TypeError(f"unknown layout fact(s) {sorted(unknown)}")
    new = copy.copy(layout)
    for name, value in facts.items():
        object.__setattr__(new, name, value)
    return new
