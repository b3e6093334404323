"""The suite covers every registered back end, and every back end declares what the
suite needs to choose its cases (conformance_policy.py)."""
from __future__ import annotations

import pytest

from conformance_policy import BACKENDS, capabilities, is_exact, takes_ir
from conformance_tasks import CI_CASES, prepared
from pzc.solvers import REGISTRY, get_backend
from pzc.solvers.base import CAPABILITIES
from test_conformance_ir import CASES as IR_CASES
from test_conformance_spec import SPECS
from test_conformance_tasks import CI as TASK_CASES


def test_every_registered_backend_is_in_the_suite():
    assert set(BACKENDS) == set(REGISTRY)
    for backend in REGISTRY:
        tasks = [c for b, c in TASK_CASES if b == backend]
        assert any(prepared(c).optimum is not None for c in tasks), backend
        assert any(prepared(c).optimum is None for c in tasks), backend
        if takes_ir(backend):
            assert any(b == backend for b, _ in IR_CASES), backend
    assert SPECS  # test_conformance_spec runs every back end on each


@pytest.mark.parametrize("backend", BACKENDS)
def test_backend_declarations(backend):
    be = get_backend(backend)
    assert be.name == backend
    caps = capabilities(backend)
    assert caps and caps <= set(CAPABILITIES)
    assert not {"exact", "relaxation"} <= caps, "a relaxation heuristic proves nothing"
    assert "integer" in caps  # every pzc task has binary switch decisions
    assert be.available() and be.requires and be.default_solver and be.description


def test_the_suite_has_exact_and_heuristic_back_ends():
    """Both sets of expectations are exercised (today: four exact, one heuristic)."""
    assert any(is_exact(b) for b in BACKENDS) and not all(is_exact(b) for b in BACKENDS)


def test_task_cases_cover_each_kind():
    kinds = {c.kind.__name__ for c in CI_CASES}
    assert kinds == {"LevelKind", "ModeKind"}
