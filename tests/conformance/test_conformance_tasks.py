"""Every registered back end on seeded random small tasks (on-off, Case 1, Case 2),
against brute force (conformance_tasks.py), with expectations by declared capability
(conformance_policy.py): an exact back end's optimum equals brute force and it calls
infeasible tasks ``infeasible``; a heuristic's answer is legal, re-simulates inside the
final box and is never better than the optimum. Every answer is re-simulated and priced
independently of the back end."""
from __future__ import annotations

from functools import lru_cache
from typing import Optional

import pytest

from conformance_policy import (BACKENDS, REPORTED, capabilities, check_status, check_value, is_exact,
                                solve)
from conformance_tasks import CASES, CI_CASES, SLOW_CASES, prepared
from pzc.ir import Status


def _pairs(cases) -> list[tuple[str, str]]:
    return [(b, c.name) for b in BACKENDS for c in cases if c.needs <= capabilities(b)]


CI = _pairs(CI_CASES)


@lru_cache(maxsize=None)
def run(backend: str, name: str) -> tuple[Status, Optional[float]]:
    """Solve case ``name`` with ``backend``, check everything, return (status, value)."""
    case, p = CASES[name], prepared(name)
    kind, ir = case.kind, p.lowered.ir
    sol = solve(backend, ir, p.task)
    check_status(backend, sol.status, feasible=p.optimum is not None)
    if not sol.status.has_solution:
        return sol.status, None
    answer = p.lowered.invert(sol)  # the sequence and the objective in physical units
    seq, reported = list(answer.levels), answer.objective
    kind.check_answer(p.task, seq)
    value, unit = kind.value(p.task, seq), kind.unit(p.task)
    check_value(backend, sol.status, value, p.optimum, unit, kind.maximize(p.task))
    assert REPORTED.close(reported, value, unit), f"{backend} reports {reported!r}, its answer is {value!r}"
    return sol.status, value


@pytest.mark.parametrize("backend,case", CI)
def test_task(backend, case):
    run(backend, case)


@pytest.mark.slow
@pytest.mark.parametrize("backend,case", _pairs(SLOW_CASES))
def test_task_sweep(backend, case):
    run(backend, case)


def test_ci_cases_are_mixed():
    """The CI set has feasible and infeasible tasks of each kind, and every case whose
    name says infeasible is infeasible by brute force."""
    feasible = {c.name: prepared(c.name).optimum is not None for c in CI_CASES}
    for c in CI_CASES:
        if c.name.startswith("infeasible-"):
            assert not feasible[c.name], c.name
    for kind in ("onoff", "levels3", "recovery", "error", "modes"):
        names = [n for n in feasible if kind in n]
        assert any(feasible[n] for n in names), kind
        assert not all(feasible[n] for n in names), kind


@pytest.mark.parametrize("backend", [b for b in BACKENDS if not is_exact(b)])
def test_heuristics_answer_most_feasible_cases(backend):
    """A heuristic may fail to find an answer, but the checks above must not be vacuous:
    it answers at least half of the feasible CI cases it is given."""
    mine = [c.name for c in CI_CASES if c.needs <= capabilities(backend)
            and prepared(c.name).optimum is not None]
    answered = [n for n in mine if run(backend, n)[0].has_solution]
    assert len(answered) >= len(mine) / 2, f"{backend} answered {len(answered)} of {len(mine)}"
