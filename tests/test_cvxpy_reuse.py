"""Re-solves on the cvxpy back end canonicalise once (pzc.solvers.cvxpy.reusable_problem):
the second model of a structure is built with its bounds as cp.Parameters (DPP), later
ones only set the parameter values, and every answer equals a fresh solve."""
from __future__ import annotations

import numpy as np
import pytest

import pzc
import pzc.pipeline as api
from pzc.analysis.receding import Disturbance, run_receding
from pzc.analysis.receding.resolve_ir import RowShiftSolver, step_model
from pzc.solvers import SolveOptions, get_backend

cvxpy = pytest.importorskip("cvxpy")
from pzc.solvers import cvxpy as cvx  # noqa: E402  (after the skip)

RECEDING = "examples/receding.pzs"


@pytest.fixture
def canonicalisations(monkeypatch):
    """The number of times cvxpy runs its reduction chain on a problem (the slow path:
    a cached parametric problem skips it)."""
    from cvxpy.reductions.solvers.solving_chain import SolvingChain

    count = [0]
    apply = SolvingChain.apply

    def counted(self, problem, verbose=False):
        count[0] += 1
        return apply(self, problem, verbose)

    monkeypatch.setattr(SolvingChain, "apply", counted)
    cvx.forget_structures()
    yield count
    cvx.forget_structures()


def _shifted_models(root):
    """Three re-solve models of the receding example: bounds differ, structure not."""
    compiled = api.build(api.load(root / RECEDING))
    rm = RowShiftSolver(compiled, "cvxpy").rm
    shifts = [np.zeros(2), np.array([0.004, -3.0]), np.array([-0.002, 5.0])]
    return rm, [step_model(rm, [0] * k, d) for k, d in enumerate(shifts)]


def test_the_second_model_of_a_structure_is_dpp_and_the_third_reuses_it(root, canonicalisations):
    rm, models = _shifted_models(root)
    keys = {cvx.structure_key(m) for m in models}
    assert len(keys) == 1  # only bounds differ
    first, _, p1 = cvx.reusable_problem(models[0])
    second, _, p2 = cvx.reusable_problem(models[1])
    third, _, p3 = cvx.reusable_problem(models[2])
    assert (p1, p2, p3) == (False, True, True)
    assert first is not second and second is third and second.is_dpp()


def test_re_solves_equal_fresh_solves_and_canonicalise_once(root, canonicalisations):
    rm, models = _shifted_models(root)
    be = get_backend("cvxpy")
    reused = [be.solve(m, rm.task, SolveOptions()) for m in models]
    # one plain problem, then one parametric problem canonicalised once for the others
    assert canonicalisations[0] == 2
    assert [("reused_problem" in s.info) for s in reused] == [False, True, True]
    for model, sol in zip(models, reused):
        cvx.forget_structures()
        fresh = be.solve(model, rm.task, SolveOptions())
        assert sol.status == fresh.status
        assert sol.objective == pytest.approx(fresh.objective, rel=1e-9, abs=1e-12)
        assert np.array_equal(rm.lowered.invert(sol).levels, rm.lowered.invert(fresh).levels)


def test_receding_loop_on_cvxpy_canonicalises_twice_and_decides_as_highs(root, canonicalisations):
    compiled = api.build(api.load(root / RECEDING))
    dist = Disturbance(offset_V=2.0)
    on_cvxpy = run_receding(compiled, dist, "cvxpy")
    on_highs = run_receding(compiled, dist, "highs")
    assert not on_cvxpy.fallbacks and len(on_cvxpy.solves) == compiled.switched.steps
    assert canonicalisations[0] == 2  # 22 re-solves, one plain problem and one DPP problem
    assert np.array_equal(on_cvxpy.closed.levels, on_highs.closed.levels)
    assert on_cvxpy.closed.energy_J == pytest.approx(on_highs.closed.energy_J, rel=1e-9)


TIGHT = """
actuator leg { inertia 1.4e-12 kg*m^2 +- 10 %  damping 3.4e-11 N*m*s/rad +- 10 %
               stiffness 3.2e-6 N*m/rad +- 10 %  gain 8e-8 N*m/V  capacitance 1 nF }
circuit onoff { supply 20 V level off 0 V level on 20 V off -> on charge on -> off drain }
task tight { actuator leg circuit onoff sample 0.1 ms horizon 1 ms
             final theta 0.2 rad +- 0.005 rad minimize energy robust samples 100 }
"""


def test_robust_bisection_on_cvxpy_reuses_its_problem_and_finds_the_same_bracket(canonicalisations):
    """The tolerance bisection re-solves one robust model with scaled boxes: the same
    bracket as HiGHS (tests/test_robust.py), far fewer canonicalisations than solves."""
    solves = [0]
    real = cvx.CvxpyBackend.solve

    def counted(self, ir, task=None, options=SolveOptions()):
        solves[0] += 1
        return real(self, ir, task, options)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cvx.CvxpyBackend, "solve", counted)
        bracket = pzc.compile(api.loads(TIGHT), "tight", backend="cvxpy").robust["tolerance_bracket"]
    assert bracket["infeasible_at"] == 4.0
    assert bracket["feasible_at"] == pytest.approx(4 * 2 ** (1 / 256), rel=1e-12)
    assert solves[0] >= 9 and canonicalisations[0] <= solves[0] // 2
