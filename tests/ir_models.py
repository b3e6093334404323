"""Hand-solved IR models for the conformance suite (tests/conformance) and the back ends' own
tests: each docstring works out the optimum, and the suite re-checks
it with the IR's own ``objective_value`` and ``max_violation`` before asking a solver.

``MODELS`` maps a name to an :class:`IRCase`; ``needs`` are the capabilities a back end
must declare to be given the model (``integer`` for any integer variable, ``quadratic``
for a quadratic objective). ``optimum`` None means infeasible.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Optional

import numpy as np
import scipy.sparse as sp

from pzc.ir import INF, IRModel, VarKind


@dataclass(frozen=True)
class IRCase:
    build: Callable[[], IRModel]
    optimum: Optional[float]  # None: infeasible
    x: Optional[np.ndarray]  # the (unique) optimal point
    needs: frozenset


def _rows(ir: IRModel, name: str, A, lo, hi) -> IRModel:
    ir, _ = ir.add_rows(name, sp.csr_matrix(A), lo, hi, "test")
    return ir


def _vars(ir: IRModel, name: str, shape, kind: VarKind, lo, hi) -> IRModel:
    ir, _ = ir.add_vars(name, shape, kind, lo, hi, "test")
    return ir


# ------------------------------------------------------------------ linear, integer
def knapsack() -> IRModel:
    """max 4a+5b+6c+8d s.t. 3a+4b+5c+6d <= 9, binary; written as min of the negative.
    Best: a+d (weight 9, value 12)."""
    ir = _vars(IRModel("knapsack"), "z", (2, 2), VarKind.BINARY, 0, 1)
    ir = _rows(ir, "cap", [[3, 4, 5, 6]], -INF, 9)
    return ir.add_objective(-np.array([4.0, 5, 6, 8]))


def lp_equality_one_sided() -> IRModel:
    """min x + 2y + 3w s.t. x + y + w == 4 (eq), x <= 1 (row, lo=-inf), y - w >= 1
    (row, hi=+inf), a free row, w >= 0.5 via a bound. x=1, w=0.5, then y=2.5 and
    y - w = 2 >= 1: cost 1 + 5 + 1.5 = 7.5."""
    ir = _vars(IRModel("lp"), "x", 1, VarKind.CONTINUOUS, -INF, INF)
    ir = _vars(ir, "y", 1, VarKind.CONTINUOUS, 0, INF)
    ir = _vars(ir, "w", 1, VarKind.CONTINUOUS, 0.5, 10)
    ir = _rows(ir, "sum", [[1, 1, 1]], 4, 4)
    ir = _rows(ir, "cap", [[1, 0, 0]], -INF, 1)
    ir = _rows(ir, "gap", [[0, 1, -1]], 1, INF)
    ir = _rows(ir, "free", [[1, 1, 0]], -INF, INF)
    return ir.add_objective(np.array([1.0, 2, 3]))


def maximisation() -> IRModel:
    """max 3x + 2y s.t. x + y <= 4, x + 3y <= 6, 0 <= x <= 3, y >= 0, ranged row
    1 <= x - y <= 2.5: vertex x=3, y=1 gives 11 (x - y = 2)."""
    ir = _vars(IRModel("max"), "x", 1, VarKind.CONTINUOUS, 0, 3)
    ir = _vars(ir, "y", 1, VarKind.CONTINUOUS, 0, INF)
    ir = _rows(ir, "r", [[1, 1], [1, 3], [1, -1]], [-INF, -INF, 1], [4, 6, 2.5])
    return replace(ir.add_objective(np.array([3.0, 2])), sense="max")


def general_integers() -> IRModel:
    """min -x - y, integers 0..10, 2x + 2y <= 7, x - y == 1 (eq): x=2, y=1 (-3); the LP
    relaxation (x=2.25, y=1.25, -3.5) is fractional, so integrality must be honoured."""
    ir = _vars(IRModel("integers"), "n", 2, VarKind.INTEGER, 0, 10)
    ir = _rows(ir, "cap", [[2, 2]], -INF, 7)
    ir = _rows(ir, "diff", [[1, -1]], 1, 1)
    return ir.add_objective(np.array([-1.0, -1.0]))


def with_constant() -> IRModel:
    """c0 = 10 plus a mixed model: binary u, continuous s; s >= 2 - 3u; min 1.5u + s.
    u=1, s=0 costs 1.5 < u=0, s=2 costs 2: optimum 11.5."""
    ir = _vars(IRModel("constant"), "u", 1, VarKind.BINARY, 0, 1)
    ir = _vars(ir, "s", 1, VarKind.CONTINUOUS, 0, 5)
    ir = _rows(ir, "link", [[3, 1]], 2, INF)
    return ir.add_objective(np.array([1.5, 1.0]), constant=10.0)


def facility_location() -> IRModel:
    """Two sites (open y1 costs 3, y2 costs 2, each serves at most 2 units), two customers
    of demand 1; shipping x_ij in [0, 1] costs 1, 4 (site 1 to customers 1, 2) and 3, 1
    (site 2). Site 1 alone: 3 + 1 + 4 = 8; both: 5 + 1 + 1 = 7; site 2 alone:
    2 + 3 + 1 = 6, the optimum. Every variable is bounded, and the LP relaxation
    (y = (½, ½), 4.5) is fractional, so the branching is what gives 6."""
    ir = _vars(IRModel("facility"), "y", 2, VarKind.BINARY, 0, 1)
    ir = _vars(ir, "x", (2, 2), VarKind.CONTINUOUS, 0, 1)  # x[site, customer]
    ir = _rows(ir, "demand", [[0, 0, 1, 0, 1, 0], [0, 0, 0, 1, 0, 1]], 1, 1)
    ir = _rows(ir, "capacity", [[-2, 0, 1, 1, 0, 0], [0, -2, 0, 0, 1, 1]], -INF, 0)
    return ir.add_objective(np.array([3.0, 2, 1, 4, 3, 1]))


def infeasible_binaries() -> IRModel:
    """binary a + b >= 3 cannot hold (even relaxed)."""
    ir = _vars(IRModel("infeasible"), "u", 2, VarKind.BINARY, 0, 1)
    ir = _rows(ir, "need", [[1, 1]], 3, INF)
    return ir.add_objective(np.array([1.0, 1.0]))


def infeasible_parity() -> IRModel:
    """integers 0..3 with 2a + 2b == 3: the left side is even, so no integer point; the
    LP relaxation (a + b = 1.5) is feasible, so only branching proves it."""
    ir = _vars(IRModel("parity"), "n", 2, VarKind.INTEGER, 0, 3)
    ir = _rows(ir, "odd", [[2, 2]], 3, 3)
    return ir.add_objective(np.array([1.0, 0.0]))


# ------------------------------------------------------------------ quadratic
def miqp() -> IRModel:
    """½(u1² + u2²) + ½u2 with u1 + u2 >= 1 binary: u = (1, 0), objective ½ (u = (0, 1)
    costs 1, both 1.5)."""
    ir = _vars(IRModel("miqp"), "u", 2, VarKind.BINARY, 0, 1)
    ir = _rows(ir, "one", [[1, 1]], 1, INF)
    return ir.add_quadratic(sp.identity(2, format="csr")).add_objective(np.array([0.0, 0.5]))


def continuous_qp() -> IRModel:
    """min ½(x² + y²) - x - y with x + y >= 3: x = y = 1.5, objective ½·4.5 - 3 = -0.75."""
    ir = _vars(IRModel("qp"), "x", 2, VarKind.CONTINUOUS, -INF, INF)
    ir = _rows(ir, "s", [[1, 1]], 3, INF)
    return ir.add_quadratic(sp.identity(2, format="csr")).add_objective(np.array([-1.0, -1.0]))


def minimize_error() -> IRModel:
    """The shape the ``error-objective`` pass gives (eq 2.9 with a weight): binaries z of
    three steps, a final signal s = 0.1 + 0.5 z1 + z2 + 2 z3 with target 2.2 and weight
    3, the error e = s - 2.2 a free column tied by an equality row, objective 3 e² =
    ½ e (6) e; a final box z1 + z2 >= 1. Allowed sums 0.5 z1 + z2 + 2 z3 are 0.5, 1,
    1.5, 2.5, 3, 3.5; the closest to 2.1 is 2.5 (z = (1, 0, 1), e = 0.4), objective
    3 · 0.16 = 0.48 (1.5 gives 3 · 0.36). Relaxed, e reaches 0."""
    ir = _vars(IRModel("error"), "z", 3, VarKind.BINARY, 0, 1)
    ir = _vars(ir, "e", 1, VarKind.CONTINUOUS, -INF, INF)
    ir = _rows(ir, "error", [[-0.5, -1, -2, 1]], 0.1 - 2.2, 0.1 - 2.2)
    ir = _rows(ir, "box", [[1, 1, 0, 0]], 1, INF)
    Q = sp.csr_matrix(([6.0], ([3], [3])), shape=(4, 4))
    return ir.add_quadratic(Q).add_objective(np.zeros(4))


INTEGER, QUADRATIC = frozenset({"integer"}), frozenset({"integer", "quadratic"})
MODELS: dict[str, IRCase] = {
    "knapsack": IRCase(knapsack, -12.0, np.array([1, 0, 0, 1.0]), INTEGER),
    "lp_equality_one_sided": IRCase(lp_equality_one_sided, 7.5, np.array([1.0, 2.5, 0.5]), frozenset()),
    "maximisation": IRCase(maximisation, 11.0, np.array([3.0, 1.0]), frozenset()),
    "general_integers": IRCase(general_integers, -3.0, np.array([2.0, 1.0]), INTEGER),
    "with_constant": IRCase(with_constant, 11.5, np.array([1.0, 0.0]), INTEGER),
    "facility_location": IRCase(facility_location, 6.0, np.array([0, 1, 0, 0, 1, 1.0]), INTEGER),
    "infeasible_binaries": IRCase(infeasible_binaries, None, None, INTEGER),
    "infeasible_parity": IRCase(infeasible_parity, None, None, INTEGER),
    "miqp": IRCase(miqp, 0.5, np.array([1.0, 0.0]), QUADRATIC),
    "continuous_qp": IRCase(continuous_qp, -0.75, np.array([1.5, 1.5]), frozenset({"quadratic"})),
    "minimize_error": IRCase(minimize_error, 0.48, np.array([1.0, 0, 1, 0.4]), QUADRATIC),
}
