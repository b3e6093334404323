"""`pzc schedule` beyond the enumeration's horizon (issue 11): step 1 of a `minimize
error` task longer than 26 steps goes to an exact route instead of crashing, and the
routes agree on the optimum (eq 4.17 has no horizon limit)."""
import json
import re
from pathlib import Path

import numpy as np
import pytest

import pzc.pipeline as api
from pzc.analysis.sensing.from_spec import stochastic_plant
from pzc.analysis.sensing.step_one import solve_step_one
from pzc.solvers.highs_oa import OuterApproximation
from pzc.cli import main

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "sensing.pzs"


def longer(steps: int, target: str = "0.1", samples: int = 200) -> str:
    """examples/sensing.pzs's `single` task with another horizon, target and sample count."""
    source = EXAMPLE.read_text(encoding="utf-8")
    header = source[:source.index("task single {")]
    task = re.search(r"task single \{.*?\n\}", source, re.S).group(0)
    task = (task.replace("steps    25", f"steps    {steps}")
            .replace("final    theta 0.1 rad", f"final    theta {target} rad")
            .replace("montecarlo 20000", f"montecarlo {samples}"))
    return header + task + "\n"


@pytest.fixture(scope="module")
def spec30(tmp_path_factory):
    path = tmp_path_factory.mktemp("long") / "single30.pzs"
    path.write_text(longer(30, "0.3"), encoding="utf-8")
    return path


def step_one(path, backend):
    spec = api.load(path)
    compiled = api.build(spec, "single")
    plant = stochastic_plant(spec, spec.tasks["single"], compiled.switched)
    return solve_step_one(compiled, plant, backend)


def schedule_json(path, capsys, *extra):
    code = main(["schedule", str(path), "--json", *extra])
    out = capsys.readouterr()
    assert code == 0, out.err
    return json.loads(out.out)["step1"]


def test_auto_runs_the_kdtree_search_and_says_why(spec30, capsys):
    s1 = schedule_json(spec30, capsys)
    assert (s1["backend"], s1["status"], s1["checked"]) == ("kdtree", "optimal", True)
    assert s1["solver"].startswith("kdtree")
    assert s1["route"].startswith("enumerate refused (enumeration too large for minimize error: 30 steps")
    assert s1["objective"] == pytest.approx(0.006756697002898, rel=1e-9)


def test_outer_approximation_and_osqp_branch_and_bound_agree_at_30_steps(spec30, capsys):
    """The exactness cross-check: the outer approximation through `pzc schedule`, the
    OSQP branch and bound and the KD-tree search give one optimum and one sequence."""
    oa = schedule_json(spec30, capsys, "--backend", "highs")
    assert (oa["backend"], oa["solver"], oa["status"]) == ("highs", "highs-oa", "optimal")
    assert oa["route"] == "chosen with --backend"
    bnb = step_one(spec30, "osqp")
    kd = step_one(spec30, "kdtree")
    assert bnb.solution.status.value == "optimal"
    assert bnb.solution.objective == pytest.approx(oa["objective"], rel=1e-9)
    assert kd.solution.objective == pytest.approx(oa["objective"], rel=1e-9)
    sequence = ["on" if v == 1 else "off" for v in bnb.levels]
    assert oa["sequence"] == sequence == ["on" if v == 1 else "off" for v in kd.levels]


def test_enumerate_beyond_its_limit_is_a_clear_refusal(spec30, capsys):
    code = main(["schedule", str(spec30), "--backend", "enumerate"])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    assert err.startswith("pzc: schedule: enumerate refused step 1: enumeration too large for "
                          "minimize error: 30 steps over 2 levels")
    assert "help: the default `--backend auto`" in err


def test_unknown_backend_is_a_usage_error_with_close_matches(spec30, capsys):
    assert main(["schedule", str(spec30), "--backend", "foo"]) == 2
    err = capsys.readouterr().err
    assert "unknown back end 'foo' for --backend: expected one of auto, kdtree, highs" in err
    assert main(["schedule", str(spec30), "--backend", "kdtre"]) == 2
    assert "did you mean 'kdtree'?" in capsys.readouterr().err


def test_kdtree_refuses_what_it_does_not_solve(capsys):
    """`energy_first` minimises energy with final boxes: not eq 4.7's search."""
    code = main(["schedule", str(EXAMPLE), "--task", "energy_first", "--backend", "kdtree"])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    assert "kdtree cannot solve step 1 of task 'energy_first': it minimises the final error only" in err


def test_api_rejects_an_unknown_step_one_backend():
    from pzc.analysis.sensing.schedule_task import schedule
    from pzc.diagnostics import PzcError

    with pytest.raises(PzcError, match="unknown step-1 back end 'highz'") as info:
        schedule(api.load(EXAMPLE), "single", backend="highz")
    assert info.value.diagnostics[0].help == "did you mean 'highs'?"


def test_outer_approximation_does_not_call_a_contradicted_bound_optimal():
    """A MILP bound above the exact value of a feasible point proves nothing."""
    oa = OuterApproximation.__new__(OuterApproximation)
    oa.ub_value, oa.lb_value = 2.06e-8, 6.31e-8   # measured on sensing.pzs `single`
    assert oa.bound_contradicted() and oa.gap_closed()  # the old test alone said "closed"
    oa.lb_value = 2.06e-8 * (1 - 1e-12)
    assert not oa.bound_contradicted()


@pytest.mark.slow
def test_the_printed_task_on_the_outer_approximation_is_not_claimed_optimal():
    """examples/sensing.pzs `single` (25 steps): HiGHS's MILP bound went above a feasible
    value (numerics at an objective 1e-8 of its free response); enumerate proves 6.16e-6."""
    spec = api.load(EXAMPLE)
    compiled = api.build(spec, "single")
    plant = stochastic_plant(spec, spec.tasks["single"], compiled.switched)
    exact = solve_step_one(compiled, plant, "enumerate").solution
    assert exact.status.value == "optimal" and exact.objective == pytest.approx(6.158111e-6, rel=1e-6)
    oa = solve_step_one(compiled, plant, "highs").solution
    assert oa.objective >= exact.objective * (1 - 1e-9)
    proved = oa.status.value == "optimal"
    assert not proved or oa.objective == pytest.approx(exact.objective, rel=1e-9), oa.message


@pytest.mark.slow
def test_forty_steps_run_the_kdtree_search(tmp_path, capsys):
    path = tmp_path / "single40.pzs"
    path.write_text(longer(40), encoding="utf-8")
    s1 = schedule_json(path, capsys)
    assert (s1["backend"], s1["status"]) == ("kdtree", "optimal")
    assert s1["objective"] == pytest.approx(3.7156060e-09, rel=1e-6)


@pytest.mark.slow
def test_three_routes_agree_at_36_steps(tmp_path):
    path = tmp_path / "single36.pzs"
    path.write_text(longer(36, "0.3"), encoding="utf-8")
    found = {b: step_one(path, b) for b in ("kdtree", "highs", "osqp")}
    values = [f.solution.objective for f in found.values()]
    assert all(f.solution.status.value == "optimal" for f in found.values())
    assert np.allclose(values, values[0], rtol=1e-9, atol=0)


def test_outer_approximation_at_32_steps_bypassing_the_kdtree(tmp_path, capsys):
    """`--backend highs` at 32 steps (target 0.3 rad): the outer approximation in the
    final residuals proves the KD-tree search's optimum, within its node budget."""
    path = tmp_path / "single32.pzs"
    path.write_text(longer(32, "0.3"), encoding="utf-8")
    oa = schedule_json(path, capsys, "--backend", "highs")
    assert (oa["solver"], oa["status"], oa["checked"]) == ("highs-oa", "optimal", True)
    kd = step_one(path, "kdtree").solution
    assert oa["objective"] == pytest.approx(kd.objective, rel=1e-9)
    found = step_one(path, "highs").solution
    assert found.info["nodes"] <= found.info["node_budget"] and found.info["residuals"] == 2


@pytest.mark.slow
def test_outer_approximation_at_45_steps_on_the_printed_target(tmp_path):
    """Beyond the KD-tree's 40 steps on the printed target (0.1 rad): the MILP's LP
    relaxation reaches the target until nearly every step is fixed, so the node budget
    ends the search: `feasible`, the gap said, the sequence re-simulates to the reported
    objective and the bound lies below it (the 40-step optimum is 3.7e-9)."""
    from pzc.solvers.final_error import FinalError

    path = tmp_path / "single45.pzs"
    path.write_text(longer(45), encoding="utf-8")
    found = step_one(path, "highs")
    sol = found.solution
    assert sol.status.value in ("optimal", "feasible"), sol.message
    spec = api.load(path)
    exact = FinalError(api.build(spec, "single").switched).sequence_error(found.levels)
    assert sol.objective == pytest.approx(exact, rel=1e-12)
    assert 0 <= sol.bound <= sol.objective
    if sol.status.value == "feasible":
        assert sol.info["limit"] == "nodes" and sol.message.startswith("node budget")
        assert sol.info["nodes"] >= sol.info["node_budget"] and sol.info["gap"] > 0
