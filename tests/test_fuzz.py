"""The fuzz harness's short budget (CI) and the last-resort guard of the CLI.

The long budget runs on demand: ``python -m fuzz.run --count 10000 --seed 1 --workers 2``
(docs/reliability.md). Here: a few hundred seeded mutations of the examples in-process
through the API and `pzc check`, the front-end crash classes found by fuzzing, one short
run of the runner itself (worker processes, classification), and a Hypothesis test on
specs drawn from the grammar.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings

import pzc.pipeline as api
import pzc.semantic.load as front
from pzc.cli import main
from pzc.diagnostics import PzcError

from fuzz.check import Budget, position_problem, run_input, source_lines
from fuzz.grammar import pzs_specs
from fuzz.mutate import argument_cases, mutated

ROOT = Path(__file__).resolve().parent.parent
BRIEF = (ROOT / "examples" / "brief.pzs").read_text(encoding="utf-8")


def _expect_refusal(tmp_path, data: bytes, code: str, message: str):
    """api.load refuses with one positioned diagnostic; `pzc check` exits 2 without a guard line."""
    path = tmp_path / "spec.pzs"
    path.write_bytes(data)
    with pytest.raises(PzcError) as info:
        api.load(path)
    for diag in info.value.diagnostics:
        assert position_problem(diag, str(path), source_lines(data)) == ""
    assert main(["check", str(path)]) == 2
    return next(d for d in info.value.diagnostics if d.code == code and message in d.message)


def test_guard_turns_an_unexpected_exception_into_one_line_and_exit_3(monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise KeyError("levels")

    monkeypatch.setattr(api, "load", broken)
    monkeypatch.setattr(front, "load", broken)  # `pzc check` runs the front stages alone
    assert main(["check", "examples/brief.pzs"]) == 3
    err = capsys.readouterr().err.strip()
    assert err == ("pzc: internal error: KeyError: 'levels' (spec examples/brief.pzs); please report "
                   "it at the pzc issue tracker with the command and the spec; rerun with --debug "
                   "for the traceback")
    assert main(["compile", "examples/brief.pzs", "--task", "step", "--debug"]) == 3
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and "in broken" in err
    assert err.strip().splitlines()[-1].startswith(
        "pzc: internal error: KeyError: 'levels' (spec examples/brief.pzs, task step);")


@pytest.mark.parametrize("data, code, message, line, col", [
    (b"# ok\nactuator a {\n  gain 1 \xff V\n}\n", "E-encoding", "byte 0xff is not UTF-8", 3, 10),
    (b"\xef\xbb\xbfactuator a { gain 1 V^1e309 }", "E-unit", "unit exponent 1e309", 1, 23),
    (("task t { steps 9223372036854775808 }").encode(), "E-limit", "more than the 2000", 1, 16),
    ("actuator a {\n gain 1 V\x85\n}".encode(), "E-syntax", "unexpected character U+0085", 2, 10),
])
def test_front_end_refusals_are_positioned(tmp_path, data, code, message, line, col):
    diag = _expect_refusal(tmp_path, data, code, message)
    assert (diag.span.line, diag.span.column) == (line, col)


@pytest.mark.parametrize("old, new, code, message", [
    ("horizon  2 ms", "horizon  1e308 s", "E-number", "horizon is 1e+308 s, outside the range"),
    ("sample   0.1 ms", "sample   1e-300 s", "E-number", "is 1e-300 s, outside the range"),
    ("horizon  2 ms", "horizon  9223372036854775808 ms", "E-limit", "the horizon has 9.22337e+19 steps"),
    ("sample   0.1 ms", "sample   1e-29 s", "E-limit", "the horizon has 2e+26 steps"),
    ("horizon  2 ms", "steps 100000", "E-limit", "the horizon has 100000 steps"),
])
def test_huge_horizons_are_refused_before_building(tmp_path, old, new, code, message):
    diag = _expect_refusal(tmp_path, BRIEF.replace(old, new).encode(), code, message)
    assert diag.span.line == (38 if code == "E-limit" or old.startswith("horizon") else 37)  # the line
    # of the value refused; a step count is refused at the horizon line


@pytest.mark.parametrize("expr", ["(" * 5000 + "s" + ")" * 5000, "-" * 5000 + "s", "+".join(["s"] * 5000)])
def test_deep_transfer_functions_hit_the_nesting_limit_or_parse(tmp_path, expr):
    spec = BRIEF.replace("transfer    64151", f"transfer    {expr} * 64151")
    path = tmp_path / "spec.pzs"
    path.write_text(spec, encoding="utf-8")
    try:
        api.load(path)
    except PzcError as exc:
        assert exc.first.code in ("E-limit", "E-number"), exc.first
        assert position_problem(exc.first, str(path), source_lines(spec.encode())) == ""


@pytest.mark.parametrize("example, old, new, code, message", [
    ("bimorph.pzs", "64151 / (s^2", "1e308 / (s^2", "E-transfer", "coefficients (denominator made monic) exceed 1e+30"),
    ("bimorph.pzs", "(s^2 + 14*s", "(1e-300*s^2 + 14*s", "E-transfer", "exceed 1e+30"),
    ("two_actuators.pzs", "{ u = 0 V,    us = 0 V }", "{ u = -1e308 V, us = 0 V }", "E-mode-map",
     "coefficients or constant exceed 1e+30"),
    ("two_actuators.pzs", "{ u = 0 V,    us = 0 V }", "{ u = 10^400 * us, us = 0 V }", "E-mode-map",
     "this power is out of range"),
    ("two_actuators.pzs", "{ u = 0 V,    us = 0 V }", "{ u = (-8)^0.5 * us, us = 0 V }", "E-mode-map",
     "this power is not a real number"),
])
def test_out_of_range_expressions_are_refused(tmp_path, example, old, new, code, message):
    """1e308 transfer coefficients reached HiGHS (pass_arrays); a 1e308 V mode map hung the solve."""
    text = (ROOT / "examples" / example).read_text(encoding="utf-8")
    assert old in text
    _expect_refusal(tmp_path, text.replace(old, new, 1).encode(), code, message)


def test_a_storage_with_millions_of_chargings_is_refused(tmp_path):
    """`storage 1e6 uF` made pzc power count 7e7 chargings one by one (over 30 s, then a ValueError)."""
    text = (ROOT / "examples" / "power.pzs").read_text(encoding="utf-8").replace("storage   1 uF", "storage   1e6 uF", 1)
    diag = _expect_refusal(tmp_path, text.encode(), "E-limit", "up to 7.41e+07 chargings")
    assert diag.text == "1e6 uF"


def test_long_files_are_refused_with_the_position_of_the_limit(tmp_path):
    diag = _expect_refusal(tmp_path, (BRIEF * 100).encode(), "E-limit", "more than the 65,536")
    assert diag.span.line > 1


def test_a_model_no_solver_takes_is_refused_at_compile(tmp_path, capsys):
    path = tmp_path / "spec.pzs"
    path.write_text(BRIEF.replace("1.4e-12 kg*m^2", "9223372036854775808 kg*m^2"), encoding="utf-8")
    assert main(["compile", str(path), "--task", "step"]) == 2
    err = capsys.readouterr().err
    assert "error[E-range]: task 'step' gives a model with a row bound of 1.1e+31 in 'final'" in err


def test_short_budget_of_mutated_examples_in_process(tmp_path):
    """200 seeded mutations through pzc.pipeline.load, `pzc check` and pzc.pipeline.build: only
    PzcError, only exits 0/1/2, every diagnostic positioned."""
    failures = []
    budget = Budget(tasks=2, solve_share=0.0, seed=11)
    for index in range(200):
        item = mutated(11, index)
        if len(item.data) > 70_000:  # the size limit's own test covers these; keep CI short
            continue
        outcome = run_input(item.data, tmp_path / "input.pzs", budget, index)
        if outcome.failed:
            failures.append((index, item.origin, outcome.klass, outcome.detail))
    assert failures == []


@settings(max_examples=150, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck))
@given(pzs_specs())
def test_grammar_drawn_specs_only_raise_positioned_diagnostics(text):
    try:
        api.loads(text, "drawn.pzs")
    except PzcError as exc:
        for diag in exc.diagnostics:
            assert position_problem(diag, "drawn.pzs", source_lines(text.encode("utf-8", "surrogatepass"))) == ""


def test_runner_classifies_and_saves(tmp_path):
    """The runner end to end, with worker processes: a tiny run writes its summary."""
    from fuzz.run import main as run_main

    code = run_main(["--count", "6", "--seed", "3", "--workers", "1", "--solve-share", "0",
                     "--no-arguments", "--out", str(tmp_path)])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["count"] == 6 and sum(summary["counts"].values()) == 6
    assert code == (1 if summary["failures"] else 0)
    assert summary["failures"] == []


@pytest.mark.parametrize("case", [c for c in argument_cases(0) if c.argv[0] != "schedule"],
                         ids=lambda c: c.origin)
def test_argument_cases_reach_no_guard(tmp_path, case):
    """The command-line inputs of issue 11 (fixed in pzc.cli and pzc.analysis.power): a
    message and exit 1 or 2, never the guard."""
    outcome = run_input(case.data, tmp_path / "spec.pzs", argv=case.argv)
    assert not outcome.failed, outcome.detail
