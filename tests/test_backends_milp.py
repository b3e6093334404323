"""What is particular to the MILP back ends (highs, pyomo, cvxpy): HiGHS's status table,
the outer-approximation route for quadratics, solver choice, quiet stdout, .lp/.mps
output and light imports. Their conformance on hand-solved models and tasks, with every
other registered back end, is tests/conformance.
"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from pzc.solvers import names_with
import scipy.sparse as sp

from conftest import ROOT
from ir_models import MODELS, general_integers, knapsack, miqp
from pzc.solvers import BackendRefused, BackendUnavailable, SolveOptions, get_backend
from pzc.ir import Status

#: the back ends built on HiGHS (their quadratic route and their HiGHS options)
#: the back ends that translate the IR and prove their answers (the MILP solvers)
IR_EXACT = names_with("exact", without=("task",))


def _solve(backend: str, ir, **kw):
    be = get_backend(backend)
    if not be.available():
        pytest.fail(f"required back end {backend} is not available")  # never skip silently
    return be.solve(ir, None, SolveOptions(**kw))


def test_highs_status_table_is_explicit_and_complete():
    import highspy

    from pzc.solvers.highs import STATUS_TABLE

    assert set(highspy.HighsModelStatus.__members__) <= set(STATUS_TABLE)


# ------------------------------------------------------------------ quadratic
@pytest.mark.parametrize("backend", IR_EXACT)
def test_mixed_integer_quadratic_by_outer_approximation(backend):
    """HiGHS has no MIQP: every HiGHS route runs the outer approximation of
    pzc.solvers.highs_oa (a general convex Q, no task); the optimum itself is checked
    by tests/conformance."""
    sol = _solve(backend, miqp())
    assert sol.status == Status.OPTIMAL and sol.solver == "highs-oa", sol.message
    assert sol.bound == pytest.approx(MODELS["miqp"].optimum, rel=1e-9)


def test_non_convex_quadratic_is_refused():
    ir = miqp().add_quadratic(-3.0 * sp.identity(2, format="csr"))
    with pytest.raises(BackendRefused, match="convex"):
        _solve("highs", ir)


# ------------------------------------------------------------------ solver choice
def test_unknown_pyomo_solver_says_how_to_install():
    with pytest.raises(BackendUnavailable, match="(?i)not available"):
        _solve("pyomo", knapsack(), solver="no_such_solver_xyz")


def test_unknown_cvxpy_solver_lists_installed():
    with pytest.raises(BackendUnavailable, match="HIGHS"):
        _solve("cvxpy", knapsack(), solver="NO_SUCH_SOLVER")


def test_cvxpy_second_solver_scipy_agrees():
    import cvxpy as cp

    if "SCIPY" not in cp.installed_solvers():
        pytest.skip("scipy's MILP interface is not visible to cvxpy here")
    sol = _solve("cvxpy", general_integers(), solver="SCIPY")
    assert sol.status == Status.OPTIMAL
    assert sol.objective == pytest.approx(MODELS["general_integers"].optimum)


def test_time_limit_is_accepted():
    for backend in IR_EXACT:
        sol = _solve(backend, knapsack(), time_limit=30.0)
        assert sol.status == Status.OPTIMAL
        assert sol.objective == pytest.approx(MODELS["knapsack"].optimum)


# ------------------------------------------------------------------ quiet stdout
def test_highs_banner_never_reaches_stdout():
    code = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        from pzc.solvers.quiet import fd_stdout_to_stderr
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
        from pzc.solvers.quiet import pyomo_log_to_stderr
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


@pytest.mark.parametrize("backend", IR_EXACT)
def test_backends_print_nothing_to_stdout(backend):
    code = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        sys.path.insert(0, {str(ROOT / "tests")!r})
        from ir_models import knapsack
        from pzc.solvers import get_backend, SolveOptions
        sol = get_backend({backend!r}).solve(knapsack(), None, SolveOptions())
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

    from pzc.solvers.emit import emit_model

    ir, objective = MODELS[model].build(), MODELS[model].optimum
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
    from pzc.solvers.emit import emit_model

    path = tmp_path / "k.lp"
    emit_model(knapsack(), str(path))
    text = path.read_text()
    assert "z_1_1" in text and "z_0_0" in text and "cap_0" in text


def test_emit_unknown_extension_lists_supported(tmp_path):
    from pzc.solvers.emit import emit_model

    with pytest.raises(ValueError, match=r"\.lp.*\.mps"):
        emit_model(knapsack(), str(tmp_path / "model.gms"))
    assert not list(tmp_path.iterdir())


def test_importing_backends_does_not_import_solvers():
    code = (
        f"import sys; sys.path.insert(0, {str(ROOT)!r});"
        "import pzc.solvers.highs, pzc.solvers.pyomo, pzc.solvers.cvxpy, "
        "pzc.solvers.emit, pzc.solvers.quiet;"
        "bad = [m for m in ('highspy', 'pyomo', 'cvxpy') if m in sys.modules];"
        "print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, env={**os.environ})
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
