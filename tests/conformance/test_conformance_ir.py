"""Every back end that solves a bare IR model, on every hand-solved model its declared
capabilities admit (tests/ir_models.py), with tolerances by capability
(conformance_policy.py)."""
from __future__ import annotations

import numpy as np
import pytest

from ir_models import MODELS
from conformance_policy import (BACKENDS, EXACT, GAP, PRIMAL, REPORTED, capabilities, check_status,
                                check_value, solve, takes_ir)
from pzc.ir import Status

CASES = [(b, m) for b in BACKENDS if takes_ir(b) for m in MODELS
         if MODELS[m].needs <= capabilities(b)]


@pytest.mark.parametrize("model", sorted(MODELS))
def test_hand_solution_is_right(model):
    """The worked-out optimum is a feasible point of the model with that objective."""
    case = MODELS[model]
    if case.optimum is None:
        return
    ir = case.build()
    assert ir.max_violation(case.x) <= 1e-12
    assert EXACT.close(ir.objective_value(case.x), case.optimum)


@pytest.mark.parametrize("backend,model", CASES)
def test_ir_model(backend, model):
    case = MODELS[model]
    ir = case.build()
    sol = solve(backend, ir, None)
    check_status(backend, sol.status, feasible=case.optimum is not None)
    if case.optimum is None:
        assert sol.x is None and sol.objective is None
        return
    if not sol.status.has_solution:  # a heuristic that found nothing
        return
    assert ir.max_violation(sol.x) <= PRIMAL.atol
    value = ir.objective_value(sol.x)
    assert REPORTED.close(sol.objective, value), (sol.objective, value)
    check_value(backend, sol.status, value, case.optimum, 1.0, maximize=ir.sense == "max")
    if sol.status == Status.OPTIMAL:
        np.testing.assert_allclose(sol.x, case.x, rtol=PRIMAL.rtol, atol=PRIMAL.atol)
        assert EXACT.close(sol.objective, case.optimum)
        if ir.is_mip and sol.bound is not None:
            assert GAP.close(sol.bound, case.optimum)
    assert sol.solver and sol.build_s >= 0 and sol.solve_s >= 0
