"""`minimize error` on SCIP through Pyomo and cvxpy (a real MIQP solver), where
pyscipopt is installed; skipped otherwise. Must equal the exact enumeration."""
from pathlib import Path

import pytest

import pzc
from pzc.solvers import SolveOptions

pytest.importorskip("pyscipopt")
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("task", ["settle", "settle_box", "recovery"])
@pytest.mark.parametrize("backend, solver", [("pyomo", "scip_direct"), ("cvxpy", "SCIP")])
def test_scip_equals_enumerate(task, backend, solver):
    spec = pzc.load(ROOT / "examples" / "error.pzs")
    ref = pzc.compile(spec, task=task, backend="enumerate")
    got = pzc.compile(spec, task=task, backend=backend, solve_options=SolveOptions(solver=solver))
    assert got.status == "optimal" and got.checked
    assert got.objective == pytest.approx(ref.objective, rel=1e-6)
