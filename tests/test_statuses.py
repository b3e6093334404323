"""Honest statuses (issue 11 items 3 and 4): a limit without a verified solution is
`time-limit` / `unknown` with no objective, never `feasible` or a blame of the
simulation; `certificate.milp` and `certificate.exact` are objects on every path; a
MILP and the exact DP agree within an absolute tolerance too; and the certificate's DP
decides by a count of expanded states, so a slow clock (a loaded machine) gives the same
certified answer, and a wall clock that does cut a search short is named in the result.
"""
from __future__ import annotations

import itertools
import json
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from pzc.solvers import names_with

import pzc
from mode_tasks import random_mode_task
from test_conformance_spec import spec_text
from pzc import certify, pipeline
from pzc.solvers import SolveOptions
from pzc.solvers.dp_circuit import SOLVER_NAME, solve_circuit
from pzc.cli import main
from pzc.ir import Solution, Status
from pzc.report.result import _status, check_failure_message

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
TWO, TABLE33 = EXAMPLES / "two_actuators.pzs", EXAMPLES / "table33.pzs"
DYNAMIC = EXAMPLES / "recovery_dynamic.pzs"
#: the back ends that translate the IR and prove their answers (the MILP solvers)
IR_EXACT = names_with("exact", without=("task",))


def short_task(tmp_path) -> str:
    """A 5-step recovery task (tests/conformance) HiGHS proves in a blink."""
    path = tmp_path / "short.pzs"
    path.write_text(spec_text("recovery-final"), encoding="utf-8")
    return str(path)


def compile_json(capfd, *args: str) -> tuple[int, dict]:
    code = main(["compile", *args, "--json"])
    return code, json.loads(capfd.readouterr().out)


# ------------------------------------------------- a limit without an incumbent

@pytest.mark.parametrize("backend", IR_EXACT)
def test_time_limit_without_incumbent_is_time_limit_with_no_objective(backend):
    """HiGHS stops at once with a zero time limit (deterministic). cvxpy used to hand
    back HiGHS's empty column values as `feasible`, objective 0.0, bound -inf."""
    r = pzc.compile(pzc.load(TWO), task="coordinated", backend=backend,
                    solve_options=SolveOptions(time_limit=0.0, certify=False))
    assert r.status == "time-limit" and not r.ok
    assert r.objective is None and r.sequence == [] and r.solver_objective is None
    assert r.message.startswith("highs: time limit reached before a feasible solution was found")
    assert "(--time-limit 0 s)" in r.message and "simulation" not in r.message
    milp = r.certificate["milp"]
    assert milp["status"] == "time-limit" and milp["objective"] is None
    assert milp["stopped_by"] == "--time-limit 0 s"


def test_cli_no_certify_time_limit_exits_1_with_an_honest_message(capsys):
    code = main(["compile", str(TWO), "--task", "coordinated", "--backend", "cvxpy",
                 "--no-certify", "--time-limit", "0"])
    out = capsys.readouterr().out
    assert code == 1
    assert out.splitlines()[0] == "task coordinated: time-limit  (backend cvxpy, solver highs)"
    assert ("highs: time limit reached before a feasible solution was found (--time-limit 0 s); "
            "exact DP: switched off (--no-certify)") in out
    assert "sequence" not in out and "independent simulation" not in out


def test_an_unverified_incumbent_at_a_limit_is_not_feasible():
    """The independent check rejects the incumbent a solver held at its time limit:
    `time-limit` (another limit: `unknown`), and the message says what happened."""
    rejected = SimpleNamespace(ok=False)
    at_time = Solution(Status.FEASIBLE, solver="highs", message="time limit reached",
                       info={"limit": "time"})
    assert _status(at_time, rejected) == "time-limit"
    assert _status(Solution(Status.FEASIBLE, info={"limit": "other"}), rejected) == "unknown"
    assert _status(Solution(Status.FEASIBLE), None) == "unknown"  # nothing to verify
    assert _status(at_time, SimpleNamespace(ok=True)) == "feasible"
    assert _status(Solution(Status.OPTIMAL), rejected) == "error"  # a proof the check refutes
    assert check_failure_message(at_time, ["theta"]) == (
        "highs: time limit reached; the sequence it had is not verified (the independent "
        "simulation puts theta outside the final box)")


# ------------------------------------------------- one JSON type for the certificate

@pytest.mark.parametrize("args", [
    ("--backend", "highs"), ("--backend", "highs", "--no-certify"), ("--backend", "enumerate"),
    ("--backend", "osqp"), ("--backend", "cvxpy", "--no-certify", "--time-limit", "0"),
])
def test_certificate_milp_and_exact_are_objects_on_every_path(capfd, tmp_path, args):
    code, doc = compile_json(capfd, short_task(tmp_path), *args)
    cert = doc["certificate"]
    assert isinstance(cert["milp"], dict) and isinstance(cert["milp"]["status"], str)
    assert isinstance(cert["exact"], dict) and isinstance(cert["exact"]["status"], str)
    if "--no-certify" in args:
        assert cert["exact"] == {"status": "not used", "reason": "switched off (--no-certify)"}
    if "enumerate" in args:
        assert cert["milp"] == {"status": "not used", "reason": "--backend enumerate"}
        assert cert["exact"]["status"] == "optimal"


def test_certificate_milp_is_an_object_when_no_milp_applies(tmp_path):
    """eq 3.12 on a dynamic circuit: the exact DP alone, `milp` says why not."""
    text = DYNAMIC.read_text(encoding="utf-8")
    quadratic = tmp_path / "quadratic.pzs"
    quadratic.write_text(text.replace("    minimize energy\n    energy   drawn",
                                      "    minimize energy\n    energy   quadratic"), encoding="utf-8")
    r = pzc.compile(pzc.load(quadratic), task="least_energy")
    assert r.status == "optimal" and r.checked
    assert r.certificate["milp"]["status"] == "not applicable"
    assert "mixed-integer linear program" in r.certificate["milp"]["reason"]
    assert r.certificate["exact"]["status"] == "optimal"


# ------------------------------------------------- agreement with an absolute tolerance

def _zero_optimum_task():
    """A random 6-step task maximising the final storage voltage whose optimum is 0 V."""
    task = random_mode_task(1, steps=6)
    assert task.objective == "final" and task.sense == "maximize"
    return task


@pytest.mark.parametrize("solver,proved", [("highs", 8.7e-14), ("cvxpy", 5.4e-12)])
def test_milp_and_dp_agree_on_an_optimum_of_zero(solver, proved):
    """The values the issue saw: the MILP proved 8.7e-14 V / 5.4e-12 V, the DP 0 V
    (relative tolerance alone called that a disagreement and reported `error`)."""
    task = _zero_optimum_task()
    cert = solve_circuit(task)
    assert cert.status is Status.OPTIMAL and cert.objective == 0.0
    milp = Solution(Status.OPTIMAL, objective=proved, bound=proved, solver=solver)
    sol, modes, info = certify.combine(task, milp, cert.levels, cert, "", "test")
    assert sol.status is Status.OPTIMAL and "disagreement" not in info
    assert info["proved_by"] == f"{solver} and {SOLVER_NAME}"


def test_a_real_disagreement_is_still_an_error():
    task = _zero_optimum_task()
    cert = solve_circuit(task)
    milp = Solution(Status.OPTIMAL, objective=0.5, bound=0.5, solver="highs")
    sol, _, info = certify.combine(task, milp, cert.levels, cert, "", "test")
    assert sol.status is Status.ERROR
    assert info["disagreement"] == "the MILP proved 0.5, the exact DP 0"


def test_zero_optimum_task_end_to_end_is_optimal():
    task = _zero_optimum_task()
    from pzc.lower import lower

    compiled = SimpleNamespace(switched=task, lowered=lower(task), lowering_note="")
    sol, _ = pipeline.solve(compiled, "highs", SolveOptions())
    info = sol.info["certificate"]
    assert sol.status is Status.OPTIMAL and info["exact"]["objective"] == 0.0
    assert abs(sol.objective) <= 1e-9


# ------------------------------------------------- messages that match what ran

def test_a_certificate_out_of_budget_in_a_highs_run_does_not_advise_highs(monkeypatch, tmp_path):
    monkeypatch.setattr(certify, "CERTIFICATE_MAX_EXPANDED", 100)
    r = pzc.compile(pzc.load(short_task(tmp_path)), backend="highs")
    assert r.status == "optimal" and r.certificate["proved_by"] == "highs"
    reason = r.certificate["exact"]["reason"]
    assert reason.startswith("mode enumeration of 'short' stopped: ")
    assert "(budget 100)" in reason and reason.endswith("; the MILP alone answers")
    assert "--backend" not in r.to_json()


def test_enumerate_cut_short_by_the_clock_advises_a_milp_and_more_time():
    from pzc.solvers import BackendRefused

    compiled = pzc.build(pzc.load(TABLE33), "recovery")
    with pytest.raises(BackendRefused) as err:
        pzc.solve(compiled, "enumerate", SolveOptions(time_limit=0.0))
    assert str(err.value).startswith("search cut short by --time-limit 0 s: mode enumeration "
                                     "of 'recovery' stopped: time limit of 0 s reached")
    assert str(err.value).endswith(
        "Use a MILP back end (`--backend highs`), give it more time with --time-limit or "
        "shorten the horizon")


# ------------------------------------------------- the DP's budget is deterministic

def _fake_clock(monkeypatch, step_s: float) -> None:
    """Every read of the clock advances it by ``step_s``: a machine so loaded that each
    step of the DP seems to take that long."""
    ticks = itertools.count()
    monkeypatch.setattr(time, "perf_counter", lambda: step_s * next(ticks))


def test_certificate_is_the_same_under_a_slow_clock(monkeypatch):
    """1 s per clock read: the old 5 s wall-clock budget gave up after five DP steps and
    returned the MILP's uncertified answer; the expansion budget certifies as when idle."""
    idle = pzc.compile(pzc.load(TABLE33), task="recovery", backend="highs")
    _fake_clock(monkeypatch, 1.0)
    busy = pzc.compile(pzc.load(TABLE33), task="recovery", backend="highs")
    for r in (idle, busy):
        assert r.status == "optimal" and r.checked
        assert r.certificate["exact"]["status"] == "optimal"
        assert SOLVER_NAME in r.certificate["proved_by"]
    assert busy.objective == idle.objective
    assert busy.certificate["exact"]["objective"] == idle.certificate["exact"]["objective"]
    assert busy.certificate["exact"]["nodes"] == idle.certificate["exact"]["nodes"]


def test_the_safety_time_limit_is_named_when_it_cuts_the_certificate_short(monkeypatch, tmp_path):
    spec = pzc.load(short_task(tmp_path))
    _fake_clock(monkeypatch, certify.SAFETY_TIME_LIMIT_S / 3)
    r = pzc.compile(spec, backend="highs")
    reason = r.certificate["exact"]["reason"]
    assert reason.startswith("search cut short by the safety time limit (600 s; no "
                             "--time-limit given): mode enumeration of 'short' stopped: "
                             "time limit of 600 s reached")
    assert r.status == "optimal" and r.certificate["proved_by"] == "highs"
