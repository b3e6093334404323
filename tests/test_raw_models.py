"""The raw models (issue 15 item 4): Compiled.to_pyomo / to_cvxpy in physical units with
named blocks, finish_from on a user-modified model, and the --emit header."""
from __future__ import annotations

import re

import pytest

import pzc
from tests.conftest import EXAMPLES, ROOT, run_cli

pyo = pytest.importorskip("pyomo.environ")
cp = pytest.importorskip("cvxpy")

#: thesis Case 2 (recovery_dynamic.pzs) on a 10-step horizon and a looser target
CASE2 = (EXAMPLES / "recovery_dynamic.pzs").read_text(encoding="utf-8").replace(
    "horizon  2 ms", "horizon  1 ms").replace("theta 0.14 rad +- 0.001 rad", "theta 0.05 rad +- 0.01 rad")

SUPPLY_V = 20.0  # examples/brief.pzs

CASES = {  # name -> (spec, task, optimum in physical units, the raw objective's unit)
    "on-off": (lambda: pzc.load(EXAMPLES / "brief.pzs"), None, 4.000533333333e-07, "nJ"),
    "levels (Case 1)": (lambda: pzc.load(EXAMPLES / "recovery_micro.pzs"), None, 4.0e-07, "nJ"),
    "circuit (Case 2)": (lambda: pzc.loads(CASE2), "dynamic", 18.5446789300676, "V"),
}


def _solve_pyomo(compiled):
    model = compiled.to_pyomo()
    return model, compiled.finish_from(model, pyo.SolverFactory("highs").solve(model))


def _solve_cvxpy(compiled, extra=lambda v: []):
    problem = compiled.to_cvxpy()
    problem = cp.Problem(problem.objective, problem.constraints + extra(problem.var_dict))
    problem.solve(solver=cp.HIGHS)
    return problem, compiled.finish_from(problem)


@pytest.mark.parametrize("case", CASES)
def test_both_raw_models_solve_to_the_optimum_in_physical_units(case):
    spec, task, optimum, unit = CASES[case]
    compiled = pzc.build(spec(), task)
    factor = {"nJ": 1e-9, "V": 1.0}[unit]
    model, from_pyomo = _solve_pyomo(compiled)
    problem, from_cvxpy = _solve_cvxpy(compiled)
    assert model.objective.doc == f"in {unit}"
    for raw, result in ((pyo.value(model.objective), from_pyomo), (problem.value, from_cvxpy)):
        assert raw * factor == pytest.approx(optimum, rel=1e-6)
        assert result.status == "optimal" and result.ok and result.checked
        assert result.objective == pytest.approx(optimum, rel=1e-6)
        assert result.solver_info["raw_model"]["max_violation"] < 1e-6


def test_components_are_the_named_ir_blocks():
    compiled = pzc.build(pzc.load(EXAMPLES / "brief.pzs"))
    model, problem = compiled.to_pyomo(), compiled.to_cvxpy()
    assert [v.name for v in model.component_objects(pyo.Var)] == ["z", "e"]
    assert [c.name for c in model.component_objects(pyo.Constraint)] == ["one_level", "product", "final"]
    assert model.z.doc == "z[k,l] = 1 when the circuit is at level l in step k (pass level-indicators)"
    assert len(model.z) == 40 and model.z[3, 1].is_binary()
    assert sorted(problem.var_dict) == ["e", "z"] and problem.var_dict["z"].shape == (20, 2)
    model.z[0, 0].value, model.z[0, 1].value = 0, 1  # on in step 0: the node is at the supply
    assert pyo.value(model.node_V[0, 0]) == SUPPLY_V
    circuit = pzc.build(pzc.loads(CASE2), "dynamic")
    assert [v.name for v in circuit.to_pyomo().component_objects(pyo.Var)] == ["w", "c", "p", "closing"]
    assert circuit.to_cvxpy().var_dict["p"].shape == (9 * 7 * 2,)


def test_an_added_constraint_changes_the_optimum_and_the_check_verifies_it():
    compiled = pzc.build(pzc.load(EXAMPLES / "brief.pzs"))
    model = compiled.to_pyomo()
    model.pulse = pyo.Constraint(expr=model.z[2, 1] == 1)
    model.gap = pyo.Constraint(expr=model.z[3, 1] == 0)
    result = compiled.finish_from(model, pyo.SolverFactory("highs").solve(model))
    assert result.status == "optimal" and result.ok and result.charges == 2
    assert result.sequence[2:4] == ["on", "off"]
    assert result.energy_J == pytest.approx(pyo.value(model.objective) * 1e-9, rel=1e-9)
    assert result.energy_J > 1.9 * 4.0005e-07
    _, from_cvxpy = _solve_cvxpy(compiled, lambda v: [v["z"][2, 1] == 1, v["z"][3, 1] == 0])
    assert from_cvxpy.charges == 2 and from_cvxpy.sequence[2:4] == ["on", "off"] and from_cvxpy.ok


def test_an_unsolved_model_reads_back_as_unknown_without_a_sequence():
    compiled = pzc.build(pzc.load(EXAMPLES / "brief.pzs"))
    result = compiled.finish_from(compiled.to_pyomo())
    assert result.status == "unknown" and not result.ok and result.sequence == []


def test_the_docs_example_runs_as_written(capsys):
    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    section = text.split("## The raw models", 1)[1].split("\n## ", 1)[0]
    (code,) = re.findall(r"```python\n(.*?)```", section, re.S)
    exec(compile(code, "docs/api.md", "exec"), {})
    first, second = capsys.readouterr().out.splitlines()
    assert first.split()[1:] == ["optimal", "2", "True"] and float(first.split()[0]) == pytest.approx(800.08)
    assert float(second.split()[0]) == pytest.approx(800.0667, rel=1e-4) and second.split()[1] == "2"


HEADER = """\
{m} pzc model of task 'step': 60 variables, 42 rows, minimise the objective
{m} objective: {objective}
{m} variables: block[shape] kind, what an element is (the pass that made it);
{m}   element (i, j) of block B is named B_i_j in .lp/.mps files, B[i,j] in .ir
{m}   z[20,2] binary, z[k,l] = 1 when the circuit is at level l in step k (level-indicators)
{m}   e[20,1] continuous, e[k,j] >= indicator of taking edge j into step k (transition-indicators)
"""
SCALED = ("scaled, J = 4e-07 * objective (pzc compile --emit-unscaled FILE writes it unscaled)\n"
          "{m} rows: divided by powers of two; columns unscaled")
UNSCALED = ("unscaled, in J\n"
            "{m}   (in J, HiGHS stops short of the optimum of nJ energies: solve the scaled model)")


@pytest.mark.parametrize("name,option,mark,objective", [
    ("m.ir", "--emit", "#", SCALED), ("m.lp", "--emit", "\\", SCALED),
    ("m.mps", "--emit", "*", SCALED), ("m.lp", "--emit-unscaled", "\\", UNSCALED),
])
def test_emit_heads_the_file_with_the_blocks_and_the_scaling(tmp_path, name, option, mark, objective):
    path = tmp_path / name
    code, _, err = run_cli("compile", EXAMPLES / "brief.pzs", option, path)
    assert code == 0, err
    text = path.read_text(encoding="utf-8")
    header = HEADER.format(m=mark, objective=objective.format(m=mark))
    assert text.startswith(header)
    if name.endswith((".lp", ".mps")):  # the comments keep the file readable by a solver
        highspy = pytest.importorskip("highspy")
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        assert h.readModel(str(path)) == highspy.HighsStatus.kOk

