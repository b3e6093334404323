"""Quiet by default (issue 16, item 2) for the two commands that had been missed: `pzc lqr`
(its on-off solve and its Riccati designs) and `pzc simulate --law DIR` (the Python exact
loop it compares against). Nothing reaches the terminal; what a library warned is in
the JSON (validated against the shipped schema) and one text line per warning, with
where it happened. The solver noise is the `noisy_highs` fixture of tests/test_quiet.py.
The last test validates a generated law's real `--law` document (`$defs/law` of the
simulate schema)."""
from __future__ import annotations

import json
import warnings

import jsonschema
import numpy as np
import pytest

import pzc
from test_quiet import INACCURATE, NOISE, noisy_highs, run_main  # noqa: F401  (noisy_highs: a fixture)
from pzc.analysis import lqr
from pzc.report.schemas import schema

ABORTED = {"source": "pyomo", "message": "Loading a SolverResults object with an aborted status"}
ACCURACY = {"source": "cvxpy", "message": INACCURATE}
ILL = "Ill-conditioned matrix (rcond=1e-17): result may not be accurate."


def valid(doc, command: str):
    jsonschema.validate(doc, schema(command), cls=jsonschema.Draft202012Validator)
    return doc


@pytest.fixture
def ill_conditioned_riccati(monkeypatch):
    """scipy's Riccati solver as usual, after warning from inside scipy as its linear
    algebra does on an ill-conditioned solve (scipy.linalg.LinAlgWarning)."""
    import scipy.linalg

    solve = scipy.linalg.solve_discrete_are

    def warning(*args, **kwargs):
        library = "/venv/lib/python3.11/site-packages/scipy/linalg/_basic.py"
        warnings.warn_explicit(ILL, scipy.linalg.LinAlgWarning, library, 1)
        return solve(*args, **kwargs)

    monkeypatch.setattr(scipy.linalg, "solve_discrete_are", warning)


def test_lqr_on_off_solve_is_quiet_and_its_warnings_are_on_its_row(noisy_highs, capfd):
    code, out, err = run_main(capfd, "lqr", "examples/brief.pzs", "--r", "1,100", "--json")
    assert code == 0 and err == ""
    rows = valid(json.loads(out), "lqr")
    assert [row["controller"] for row in rows] == ["lqr", "lqr", "on-off"]
    assert rows[-1]["warnings"] == [ABORTED, ACCURACY]
    assert [row["warnings"] for row in rows[:-1]] == [[], []]  # the designs warned nothing
    code, out, err = run_main(capfd, "lqr", "examples/brief.pzs", "--r", "1,100")
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert f"  warning (cvxpy) in the on-off solve: {INACCURATE}" in lines
    assert f"  warning (pyomo) in the on-off solve: {ABORTED['message']}" in lines
    assert lines[3].startswith("on-off") and len(lines) == 6  # header, 3 rows, 2 warnings
    assert not any(text in out for text in NOISE[:3])


def test_lqr_design_warnings_are_per_row_and_once_per_message_in_the_text(ill_conditioned_riccati, capfd):
    code, out, err = run_main(capfd, "lqr", "examples/brief.pzs", "--r", "1,100", "--json")
    assert code == 0 and err == ""
    rows = valid(json.loads(out), "lqr")
    assert [row["warnings"] for row in rows] == [[{"source": "scipy", "message": ILL}]] * 2 + [[]]
    code, out, err = run_main(capfd, "lqr", "examples/brief.pzs", "--r", "1,100")
    assert code == 0 and err == ""
    assert out.splitlines()[-1] == f"  warning (scipy) in the LQR design at r = 1, 100: {ILL}"


def test_lqr_with_solver_log_shows_it_all_on_stderr_and_captures_nothing(noisy_highs, capfd):
    with pytest.warns(UserWarning, match="Solution may be inaccurate"):  # not caught by pzc
        code, out, err = run_main(capfd, "lqr", "-v", "examples/brief.pzs", "--r", "100", "--json")
    assert code == 0
    assert all(row["warnings"] == [] for row in valid(json.loads(out), "lqr"))
    assert "BANNER-ON-FD1" in err and "BANNER-ON-FD2" in err


def test_one_warning_line_names_the_designs_and_the_on_off_solve():
    """The text merges a (source, message) raised by designs and the solve into one line."""
    study = lqr.LqrStudy(task="t", rows=[], r0=1.0)
    warned = ({"source": "scipy", "message": "m"},)
    study.rows = [type("Row", (), {"r": 10.0, "warnings": warned})()]
    study.onoff_warnings = warned
    assert study.warning_lines() == ["  warning (scipy) in the LQR design at r = 10 and the on-off solve: m"]


class ReplayLaw:
    """A stand-in for the host-built C law (pzc.codegen.toolchain.HostLaw): it decides the
    given sequence, so the law loop runs without a compiler."""

    sequence: list = []

    def __init__(self, law_dir, scale=None):
        self.compiled = pzc.build(pzc.load("examples/receding.pzs"), "plus2")
        from pzc.codegen.closed_loop import law_state_names

        self.state_names = law_state_names(self.compiled.switched)
        self.steps = self.compiled.switched.steps

    def decide(self, k, x):
        return int(self.sequence[k]), [int(m) for m in self.sequence[k:]]

    def close(self):
        pass


@pytest.fixture
def replay_law(tmp_path, monkeypatch):
    """A law directory (the header of tests/codegen_fixture.py: a double law) whose law
    replays the exact loop's closed sequence."""
    import codegen_fixture as fx
    from pzc.analysis.receding import run_receding
    from pzc.codegen import toolchain

    from pzc.analysis.closed_loop import disturbance

    compiled = pzc.build(pzc.load("examples/receding.pzs"), "plus2")
    spec_disturbance = disturbance(compiled, None, None, None, "highs")  # the task's +2 V
    ReplayLaw.sequence = list(np.asarray(run_receding(compiled, spec_disturbance, "highs").closed.levels, int))
    monkeypatch.setattr(toolchain, "HostLaw", ReplayLaw)
    return fx.write_law(tmp_path / "law")


def test_simulate_law_reports_the_exact_loops_warnings(replay_law, noisy_highs, capfd):
    """`pzc simulate --law DIR`: the Python exact loop's re-solves are captured; their
    warnings are the JSON's `exact_closed.warnings` (as `pzc simulate`'s, with the steps)
    and a line under the exact loop's line of the text."""
    args = ("simulate", "examples/receding.pzs", "--task", "plus2", "--backend", "highs", "--law",
            str(replay_law))
    code, out, err = run_main(capfd, *args, "--json")
    assert code == 0 and err == "", out
    doc = json.loads(out)
    steps = list(range(doc["law_loop"]["steps"]))
    assert doc["exact_closed"]["warnings"] == [{**ABORTED, "steps": steps}, {**ACCURACY, "steps": steps}]
    valid(doc, "simulate")  # $defs/law, its law_loop against $defs/loop
    without = {**doc, "exact_closed": {k: v for k, v in doc["exact_closed"].items() if k != "warnings"}}
    for broken in (without, doc["law_loop"] | {"warnings": None}, {k: v for k, v in doc.items() if k != "steps"}):
        with pytest.raises(jsonschema.ValidationError):
            valid(broken, "simulate")
    code, out, err = run_main(capfd, *args)
    assert code == 0 and err == ""
    lines = out.splitlines()
    exact = next(i for i, line in enumerate(lines) if line.startswith("  Python exact closed loop:"))
    at = ", ".join(map(str, steps))
    assert lines[exact + 1:exact + 3] == [f"    warning (pyomo) at step(s) {at}: {ABORTED['message']}",
                                          f"    warning (cvxpy) at step(s) {at}: {INACCURATE}"]
    assert not any(text in out for text in NOISE[:3])


def test_a_generated_laws_loop_json_validates(tmp_path):
    """The real `pzc simulate --law` document (the small family of
    tests/test_codegen_onboard.py, built with the host gcc) against `pzc schema simulate`,
    nominal and at an offset where both loops fall back (exit 1)."""
    from conftest import run_cli
    from pzc.codegen import generate
    from test_codegen_onboard import SPEC

    (tmp_path / "small.pzs").write_text(SPEC)
    generate(tmp_path / "small.pzs", "small", tmp_path / "law", fmt="double", points=200)
    for offset, want in (("0V", 0), ("0.5V", 1)):
        code, out, err = run_cli("simulate", tmp_path / "small.pzs", "--task", "small", "--json",
                                 f"--offset={offset}", "--law", tmp_path / "law")
        doc = valid(json.loads(out), "simulate")
        assert code == want and doc["exact_closed"]["warnings"] == [], err
