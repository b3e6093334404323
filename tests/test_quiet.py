"""Quiet by default (issue 16, item 2): what the solver libraries print or warn while a
back end runs never reaches the terminal; their warnings about the answer become the
Result's structured ``warnings`` (JSON and a text line). ``-v`` / ``--solver-log`` lets
everything through on stderr. (The real HiGHS banner, printed once per process, is
tested in a fresh process: tests/test_cli_smoke.py.)"""
from __future__ import annotations

import json
import logging
import os
import sys
import warnings

import pytest

from conftest import ROOT
from pzc.cli import main
from pzc.solvers.highs import HighsBackend

INACCURATE = ("Solution may be inaccurate. Try another solver, adjusting the solver settings, "
              "or solve with verbose=True for more information.")
NOISE = ("BANNER-ON-FD1", "BANNER-ON-FD2", "PYTHON-STDERR", "DEPRECATED: old call", "aborted status")


@pytest.fixture
def noisy_highs(monkeypatch):
    """HiGHS as usual, after printing and warning the way solver libraries do: C-level
    banners on fds 1 and 2, Python prints, Pyomo log records (one a deprecation), and
    warnings issued from inside a library (cvxpy's accuracy warning, a deprecation)."""
    solve = HighsBackend.solve

    def noisy(self, ir, task=None, options=None):
        os.write(1, b"BANNER-ON-FD1\n")
        os.write(2, b"BANNER-ON-FD2\n")
        print("PYTHON-STDERR", file=sys.stderr)
        logging.getLogger("pyomo.core").warning("DEPRECATED: old call")
        logging.getLogger("pyomo.core").warning("Loading a SolverResults object with an aborted status")
        library = "/venv/lib/python3.11/site-packages/cvxpy/problems/problem.py"
        warnings.warn_explicit(INACCURATE, UserWarning, library, 1)
        warnings.warn_explicit("old API", DeprecationWarning, library, 2)
        return solve(self, ir, task, options) if options is not None else solve(self, ir, task)

    monkeypatch.setattr(HighsBackend, "solve", noisy)


def run_main(capfd, *args):
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        code = main(list(args))
    finally:
        os.chdir(cwd)
    return code, *capfd.readouterr()


def test_solver_noise_stays_off_the_terminal_and_warnings_are_in_the_json(noisy_highs, capfd):
    code, out, err = run_main(capfd, "compile", "--backend", "highs", "examples/brief.pzs", "--json")
    assert code == 0
    doc = json.loads(out)  # stdout: the document alone
    assert doc["warnings"] == [
        {"source": "pyomo", "message": "Loading a SolverResults object with an aborted status"},
        {"source": "cvxpy", "message": INACCURATE}]
    assert err == ""  # none of the banners, prints, log records or paths
    assert "site-packages" not in out


def test_the_text_report_has_one_line_per_warning(noisy_highs, capfd):
    code, out, err = run_main(capfd, "compile", "--backend", "highs", "examples/brief.pzs")
    assert code == 0 and err == ""
    assert f"  warning (cvxpy): {INACCURATE}" in out.splitlines()
    assert not any(text in out for text in NOISE[:3])


@pytest.mark.parametrize("flag", ["-v", "--solver-log"])
def test_solver_log_flag_lets_everything_through_on_stderr(noisy_highs, capfd, flag):
    with pytest.warns(UserWarning, match="Solution may be inaccurate"):  # not caught by pzc
        code, out, err = run_main(capfd, "compile", "--backend", "highs", flag, "examples/brief.pzs", "--json")
    assert code == 0
    assert json.loads(out)["warnings"] == []  # nothing captured: it was all shown
    for text in ("BANNER-ON-FD1", "BANNER-ON-FD2", "PYTHON-STDERR", "MIP has"):  # and the HiGHS log
        assert text in err


def _without_steps(found):
    return [{k: v for k, v in w.items() if k != "steps"} for w in found]


def test_receding_re_solves_are_quiet_and_their_warnings_structured_per_step(noisy_highs, capfd):
    """`pzc simulate`: the loop calls the back end itself at every step (row shifts of one
    MILP, not pipeline.solve); each re-solve is captured, and each warning is listed once
    with the steps that raised it, in the JSON and as one text line."""
    code, out, err = run_main(capfd, "simulate", "examples/receding.pzs", "--task", "plus2",
                              "--backend", "highs", "--json")
    assert code == 0 and err == ""
    doc = json.loads(out)
    steps = list(range(doc["steps"]))
    assert doc["warnings"] == [
        {"source": "pyomo", "message": "Loading a SolverResults object with an aborted status", "steps": steps},
        {"source": "cvxpy", "message": INACCURATE, "steps": steps}]
    from pzc.report.schemas import schema
    import jsonschema

    jsonschema.validate(doc, schema("simulate"), cls=jsonschema.Draft202012Validator)
    code, out, err = run_main(capfd, "simulate", "examples/receding.pzs", "--task", "plus2", "--backend", "highs")
    assert code == 0 and err == ""
    at = ", ".join(map(str, steps))
    assert f"  warning (cvxpy) at step(s) {at}: {INACCURATE}" in out.splitlines()
    assert not any(text in out for text in NOISE[:3])


def test_receding_progress_stays_on_the_terminal_while_each_re_solve_is_captured(noisy_highs, capsys):
    """The capture is around each re-solve, not the command: the loop's progress (rich, on a
    copy of the terminal's fd 2) is drawn between the solves, and no banner reaches it."""
    from test_progress import terminal

    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        with terminal() as shown:
            assert main(["simulate", "examples/receding.pzs", "--task", "plus2", "--backend", "highs"]) == 0
            text = shown()
    finally:
        os.chdir(cwd)
    assert "receding horizon plus2: step 22/22" in text
    assert not any(noise in text for noise in NOISE[:3])
    assert capsys.readouterr().out.startswith("task plus2: receding horizon")  # stdout: the report alone


def test_schedule_milp_re_solves_are_quiet_and_their_warnings_structured(noisy_highs, capfd, monkeypatch,
                                                                        tmp_path):
    """`pzc schedule`: a remainder beyond the meet-in-the-middle search's reach is one
    `minimize error` task per sample on HiGHS (pzc.analysis.sensing.milp_resolve), solved
    outside pipeline.solve; made to happen here on a short task by lowering that reach."""
    import re

    from pzc.analysis.sensing_solve import meet_middle

    monkeypatch.setattr(meet_middle, "MAX_MITM_M", 2)
    text = (ROOT / "examples" / "sensing.pzs").read_text(encoding="utf-8")
    text = re.sub(r"montecarlo\s+\d+", "montecarlo 3", re.sub(r"steps\s+25", "steps 12", text))
    (tmp_path / "sensing.pzs").write_text(text, encoding="utf-8")
    code, out, err = run_main(capfd, "schedule", str(tmp_path / "sensing.pzs"), "--task", "single", "--json")
    assert code in (0, 1) and err == ""
    doc = json.loads(out)
    assert doc["step3"]["method"].startswith("milp (highs")
    update = doc["step3"]["update_times"]
    resolved = [w for w in doc["warnings"] if "steps" in w]
    assert resolved == [
        {"source": "pyomo", "message": "Loading a SolverResults object with an aborted status", "steps": update},
        {"source": "cvxpy", "message": INACCURATE, "steps": update}]
    from pzc.report.schemas import schema
    import jsonschema

    jsonschema.validate(doc, schema("schedule"), cls=jsonschema.Draft202012Validator)
    code, out, err = run_main(capfd, "schedule", str(tmp_path / "sensing.pzs"), "--task", "single")
    assert err == ""
    assert f"  warning (cvxpy) at update step(s) {update[0]}: {INACCURATE}" in out.splitlines()
    assert not any(text in out for text in NOISE[:3])


def test_the_diagnosis_of_an_infeasible_task_is_quiet_too(noisy_highs, capfd):
    """The diagnosis of an infeasible level task solves its tolerance factor on HiGHS after
    pipeline.solve (the enumeration answers the task itself, so HiGHS runs only there);
    captured the same way, its warnings join the Result's."""
    code, out, err = run_main(capfd, "compile", "examples/table21.pzs", "--task", "too_short",
                              "--backend", "enumerate", "--json")
    assert code == 1 and err == ""
    doc = json.loads(out)
    assert doc["status"] == "infeasible" and doc["diagnosis"]["tolerance_factor"] > 1
    assert {"source": "cvxpy", "message": INACCURATE} in doc["warnings"]
