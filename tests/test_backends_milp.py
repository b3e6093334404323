"""Conformance of the MILP back ends (highs, pyomo, cvxpy) on hand-built IR models.

Every model has an optimum worked out by hand (and is re-checked by the IR's own
objective and feasibility functions); every registered back end except the structured
``enumerate`` runs every model.
"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from pzc.backends import REGISTRY, BackendRefused, BackendUnavailable, SolveOptions, get_backend
from pzc.ir import INF, IRModel, Status, VarKind

MILP_BACKENDS = ["highs", "pyomo", "cvxpy"]
OWN_TESTS = {"enumerate": "structured brute-force solver, tested in its own module",
             "osqp": "relaxed penalty heuristic, tested in test_osqp_backend.py"}
ROOT = Path(__file__).resolve().parent.parent


# ------------------------------------------------------------------ models
def knapsack():
    """max 4a+5b+6c+8d s.t. 3a+4b+5c+6d <= 9, binary; written as min of the negative.
    Best: a+d (weight 9, value 12)."""
    ir = IRModel("knapsack")
    ir, _ = ir.add_vars("z", (2, 2), VarKind.BINARY, 0, 1, "test")
    ir, _ = ir.add_rows("cap", sp.csr_matrix([[3, 4, 5, 6]]), -INF, 9, "test")
    ir = ir.add_objective(-np.array([4.0, 5, 6, 8]))
    return ir, -12.0, np.array([1, 0, 0, 1.0])


def lp_equality_one_sided():
    """min x + 2y + 3w s.t. x + y + w == 4 (eq), x <= 1 (row, lo=-inf), y - w >= 1
    (row, hi=+inf), a free row, w >= 0.5 via a bound. x=1, w=0.5... but then y=2.5 and
    y - w = 2 >= 1: cost 1 + 5 + 1.5 = 7.5."""
    ir = IRModel("lp")
    ir, _ = ir.add_vars("x", 1, VarKind.CONTINUOUS, -INF, INF, "test")
    ir, _ = ir.add_vars("y", 1, VarKind.CONTINUOUS, 0, INF, "test")
    ir, _ = ir.add_vars("w", 1, VarKind.CONTINUOUS, 0.5, 10, "test")
    ir, _ = ir.add_rows("sum", sp.csr_matrix([[1, 1, 1]]), 4, 4, "test")
    ir, _ = ir.add_rows("cap", sp.csr_matrix([[1, 0, 0]]), -INF, 1, "test")
    ir, _ = ir.add_rows("gap", sp.csr_matrix([[0, 1, -1]]), 1, INF, "test")
    ir, _ = ir.add_rows("free", sp.csr_matrix([[1, 1, 0]]), -INF, INF, "test")
    ir = ir.add_objective(np.array([1.0, 2, 3]))
    return ir, 7.5, np.array([1.0, 2.5, 0.5])


def maximisation():
    """max 3x + 2y s.t. x + y <= 4, x + 3y <= 6, 0 <= x <= 3, y >= 0, ranged row
    1 <= x - y <= 2.5: vertex x=3, y=1 gives 11 (x - y = 2)."""
    ir = IRModel("max")
    ir, _ = ir.add_vars("x", 1, VarKind.CONTINUOUS, 0, 3, "test")
    ir, _ = ir.add_vars("y", 1, VarKind.CONTINUOUS, 0, INF, "test")
    ir, _ = ir.add_rows("r", sp.csr_matrix([[1, 1], [1, 3], [1, -1]]),
                        [-INF, -INF, 1], [4, 6, 2.5], "test")
    ir = ir.add_objective(np.array([3.0, 2]))
    from dataclasses import replace

    return replace(ir, sense="max"), 11.0, np.array([3.0, 1.0])


def infeasible():
    """binary a + b >= 3 cannot hold."""
    ir = IRModel("infeasible")
    ir, _ = ir.add_vars("u", 2, VarKind.BINARY, 0, 1, "test")
    ir, _ = ir.add_rows("need", sp.csr_matrix([[1, 1]]), 3, INF, "test")
    ir = ir.add_objective(np.array([1.0, 1.0]))
    return ir, None, None


def general_integers():
    """min -x - y, integers 0..10, 2x + 2y <= 7, x - y == 1 (eq): x=2, y=1 (-3); the LP
    relaxation (x=2.25, y=1.25, -3.5) is fractional, so integrality must be honoured."""
    ir = IRModel("integers")
    ir, _ = ir.add_vars("n", 2, VarKind.INTEGER, 0, 10, "test")
    ir, _ = ir.add_rows("cap", sp.csr_matrix([[2, 2]]), -INF, 7, "test")
    ir, _ = ir.add_rows("diff", sp.csr_matrix([[1, -1]]), 1, 1, "test")
    ir = ir.add_objective(np.array([-1.0, -1.0]))
    return ir, -3.0, np.array([2.0, 1.0])


def with_constant():
    """c0 = 10 plus a mixed model: binary u, continuous s; s >= 2 - 3u; min 1.5u + s.
    u=1, s=0 costs 1.5 < u=0, s=2 costs 2: optimum 11.5."""
    ir = IRModel("constant")
    ir, _ = ir.add_vars("u", 1, VarKind.BINARY, 0, 1, "test")
    ir, _ = ir.add_vars("s", 1, VarKind.CONTINUOUS, 0, 5, "test")
    ir, _ = ir.add_rows("link", sp.csr_matrix([[3, 1]]), 2, INF, "test")
    ir = ir.add_objective(np.array([1.5, 1.0]), constant=10.0)
    return ir, 11.5, np.array([1.0, 0.0])


CONFORMANCE = {
    "knapsack": knapsack,
    "lp_equality_one_sided": lp_equality_one_sided,
    "maximisation": maximisation,
    "general_integers": general_integers,
    "with_constant": with_constant,
}


def _solve(backend: str, ir, **kw):
    be = get_backend(backend)
    if not be.available():
        pytest.fail(f"required back end {backend} is not available")  # never skip silently
    return be.solve(ir, None, SolveOptions(**kw))


# ------------------------------------------------------------------ conformance
@pytest.mark.parametrize("model", sorted(CONFORMANCE))
@pytest.mark.parametrize("backend", MILP_BACKENDS)
def test_conformance(backend, model):
    ir, objective, x = CONFORMANCE[model]()
    assert ir.max_violation(x) <= 1e-12 and ir.objective_value(x) == pytest.approx(objective)
    sol = _solve(backend, ir)
    assert sol.status == Status.OPTIMAL, sol.message
    assert sol.objective == pytest.approx(objective, rel=1e-7, abs=1e-7)
    np.testing.assert_allclose(sol.x, x, rtol=1e-6, atol=1e-6)
    assert ir.max_violation(sol.x) <= 1e-7
    assert ir.objective_value(sol.x) == pytest.approx(objective, rel=1e-7, abs=1e-7)
    assert sol.solver
    assert sol.build_s >= 0 and sol.solve_s >= 0
    if ir.is_mip and sol.bound is not None:
        assert sol.bound == pytest.approx(objective, rel=1e-6, abs=1e-6)


def test_conformance_covers_every_registered_backend():
    missing = set(REGISTRY) - set(MILP_BACKENDS) - set(OWN_TESTS)
    assert not missing, f"back ends registered but not in the conformance suite: {missing}"
    assert set(MILP_BACKENDS) <= set(REGISTRY)


@pytest.mark.parametrize("backend", MILP_BACKENDS)
def test_backend_declarations(backend):
    be = get_backend(backend)
    assert be.name == backend
    assert "integer" in be.capabilities and "quadratic" not in be.capabilities
    assert be.available() and be.requires and be.default_solver and be.description


@pytest.mark.parametrize("backend", MILP_BACKENDS)
def test_infeasible_status(backend):
    ir, _, _ = infeasible()
    sol = _solve(backend, ir)
    assert sol.status == Status.INFEASIBLE
    assert sol.x is None and sol.objective is None


def test_highs_status_table_is_explicit_and_complete():
    import highspy

    from pzc.backends.highs import STATUS_TABLE

    assert set(highspy.HighsModelStatus.__members__) <= set(STATUS_TABLE)


# ------------------------------------------------------------------ quadratic
def _miqp():
    ir = IRModel("miqp")
    ir, _ = ir.add_vars("u", 2, VarKind.BINARY, 0, 1, "test")
    ir, _ = ir.add_rows("one", sp.csr_matrix([[1, 1]]), 1, INF, "test")
    return ir.add_quadratic(sp.identity(2, format="csr")).add_objective(np.array([0.0, 0.5]))


@pytest.mark.parametrize("backend", MILP_BACKENDS)
def test_mixed_integer_quadratic_by_outer_approximation(backend):
    """½(u1² + u2²) + ½u2 with u1 + u2 >= 1 binary: u = (1, 0), objective ½ (u = (0, 1)
    costs 1, both 1.5). HiGHS has no MIQP: every HiGHS route runs the outer
    approximation of pzc.backends.highs_oa (a general convex Q, no task)."""
    sol = _solve(backend, _miqp())
    assert sol.status == Status.OPTIMAL and sol.solver == "highs-oa", sol.message
    assert sol.objective == pytest.approx(0.5, rel=1e-12)
    assert np.allclose(sol.x, [1.0, 0.0]) and sol.bound == pytest.approx(0.5, rel=1e-9)


def test_non_convex_quadratic_is_refused():
    ir = _miqp().add_quadratic(-3.0 * sp.identity(2, format="csr"))
    with pytest.raises(BackendRefused, match="convex"):
        _solve("highs", ir)


@pytest.mark.parametrize("backend", MILP_BACKENDS)
def test_continuous_qp(backend):
    """min ½(x² + y²) - x - y... with Q = I and x + y >= 3: x = y = 1.5, objective
    ½·4.5 - 3 = -0.75."""
    ir = IRModel("qp")
    ir, _ = ir.add_vars("x", 2, VarKind.CONTINUOUS, -INF, INF, "test")
    ir, _ = ir.add_rows("s", sp.csr_matrix([[1, 1]]), 3, INF, "test")
    ir = ir.add_quadratic(sp.identity(2, format="csr")).add_objective(np.array([-1.0, -1.0]))
    sol = _solve(backend, ir)
    assert sol.status == Status.OPTIMAL, sol.message
    np.testing.assert_allclose(sol.x, [1.5, 1.5], atol=1e-5)
    assert sol.objective == pytest.approx(-0.75, abs=1e-6)


# ------------------------------------------------------------------ solver choice
def test_unknown_pyomo_solver_says_how_to_install():
    ir, _, _ = knapsack()
    with pytest.raises(BackendUnavailable, match="(?i)not available"):
        _solve("pyomo", ir, solver="no_such_solver_xyz")


def test_unknown_cvxpy_solver_lists_installed():
    ir, _, _ = knapsack()
    with pytest.raises(BackendUnavailable, match="HIGHS"):
        _solve("cvxpy", ir, solver="NO_SUCH_SOLVER")


def test_cvxpy_second_solver_scipy_agrees():
    import cvxpy as cp

    if "SCIPY" not in cp.installed_solvers():
        pytest.skip("scipy's MILP interface is not visible to cvxpy here")
    ir, objective, _ = general_integers()
    sol = _solve("cvxpy", ir, solver="SCIPY")
    assert sol.status == Status.OPTIMAL and sol.objective == pytest.approx(objective)


def test_time_limit_is_accepted():
    ir, objective, _ = knapsack()
    for backend in MILP_BACKENDS:
        sol = _solve(backend, ir, time_limit=30.0)
        assert sol.status == Status.OPTIMAL and sol.objective == pytest.approx(objective)


# ------------------------------------------------------------------ quiet stdout
def test_highs_banner_never_reaches_stdout():
    code = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        from pzc.backends.quiet import fd_stdout_to_stderr
        with fd_stdout_to_stderr():
            import highspy
            h = highspy.Highs()
            h.setOptionValue("output_flag", True)
            h.addVar(0, 1)
            h.changeColCost(0, 1.0)
            h.run()
            print("python print inside")
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout == ""
    assert "HiGHS" in out.stderr and "python print inside" in out.stderr


def test_pyomo_warnings_go_to_stderr_while_pzc_calls_pyomo():
    """Pyomo's own log handler writes to stdout; inside pzc's Pyomo calls a warning (here a
    deprecation, as Pyomo 6.11 gave for ``mixed_form``) lands on stderr, and the handler
    is back on the logger afterwards."""
    code = textwrap.dedent(
        f"""
        import logging, sys
        sys.path.insert(0, {str(ROOT)!r})
        from pyomo.common import log as pyomo_log
        from pyomo.common.deprecation import deprecation_warning
        from pzc.backends.quiet import pyomo_log_to_stderr
        with pyomo_log_to_stderr():
            with pyomo_log_to_stderr():
                deprecation_warning("old flag inside", version="6.11.0")
        assert pyomo_log.pyomo_handler in logging.getLogger("pyomo").handlers
        assert len(logging.getLogger("pyomo").handlers) == 1
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout == ""
    assert "old flag inside" in out.stderr


@pytest.mark.parametrize("backend", MILP_BACKENDS)
def test_backends_print_nothing_to_stdout(backend):
    code = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        sys.path.insert(0, {str(Path(__file__).resolve().parent)!r})
        from test_backends_milp import knapsack
        from pzc.backends import get_backend, SolveOptions
        sol = get_backend({backend!r}).solve(knapsack()[0], None, SolveOptions())
        sys.stderr.write(str(sol.status))
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout == ""
    assert "optimal" in out.stderr.lower()


# ------------------------------------------------------------------ emit
@pytest.mark.parametrize("ext", [".lp", ".mps"])
@pytest.mark.parametrize("model", ["knapsack", "maximisation", "with_constant"])
def test_emit_round_trip(tmp_path, ext, model):
    import highspy

    from pzc.backends.emit import emit_model

    ir, objective, _ = CONFORMANCE[model]()
    path = tmp_path / f"model{ext}"
    emit_model(ir, str(path))
    assert path.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    assert h.readModel(str(path)) != highspy.HighsStatus.kError
    h.run()
    assert h.getModelStatus() == highspy.HighsModelStatus.kOptimal
    assert h.getInfo().objective_function_value == pytest.approx(objective)


def test_emit_lp_has_readable_names(tmp_path):
    from pzc.backends.emit import emit_model

    ir, _, _ = knapsack()
    path = tmp_path / "k.lp"
    emit_model(ir, str(path))
    text = path.read_text()
    assert "z_1_1" in text and "z_0_0" in text and "cap_0" in text


def test_emit_unknown_extension_lists_supported(tmp_path):
    from pzc.backends.emit import emit_model

    ir, _, _ = knapsack()
    with pytest.raises(ValueError, match=r"\.lp.*\.mps"):
        emit_model(ir, str(tmp_path / "model.gms"))
    assert not list(tmp_path.iterdir())


def test_importing_backends_does_not_import_solvers():
    code = (
        f"import sys; sys.path.insert(0, {str(ROOT)!r});"
        "import pzc.backends.highs, pzc.backends.pyomo, pzc.backends.cvxpy, "
        "pzc.backends.emit, pzc.backends.quiet;"
        "bad = [m for m in ('highspy', 'pyomo', 'cvxpy') if m in sys.modules];"
        "print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, env={**os.environ})
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
