"""The diagnostic codes (pzc.codes): each documented, each raised somewhere, none spelled
as a string at a call site, and `pzc explain` for every one."""
from __future__ import annotations

import re

import pytest

from conftest import ROOT, run_cli
from pzc.codes import Code, close_matches, explain
from pzc.diagnostics import Diagnostic

DOC = ROOT / "docs" / "diagnostics.md"
ROW = re.compile(r"^\| `(?P<code>E-[a-z-]+)` \| (?P<stage>\w+) \| (?P<text>.*) \|$")


def documented() -> dict[str, tuple[str, str]]:
    return {m["code"]: (m["stage"], m["text"]) for line in DOC.read_text(encoding="utf-8").splitlines()
            if (m := ROW.match(line))}


def package_sources() -> dict[str, str]:
    return {str(p.relative_to(ROOT)): p.read_text(encoding="utf-8") for p in (ROOT / "pzc").rglob("*.py")
            if p.name != "codes.py"}


def test_docs_list_every_code_with_its_stage_and_explanation():
    assert documented() == {c.value: (c.stage.value, c.explanation) for c in Code}


def test_every_code_is_raised_somewhere():
    text = "\n".join(package_sources().values())
    assert [c.name for c in Code if not re.search(rf"\bCode\.{c.name}\b", text)] == []


def test_no_call_site_spells_a_code_as_a_string():
    spelled = [(path, m.group(0)) for path, text in package_sources().items()
               for m in re.finditer(r"""["']E-[a-z]+(?:-[a-z]+)*["']""", text)]
    assert spelled == []


def test_a_diagnostic_takes_only_known_codes():
    assert Diagnostic("E-overdamped", "x").code is Code.OVERDAMPED
    with pytest.raises(ValueError):
        Diagnostic("E-value", "no longer a code")


def test_codes_render_as_their_name():
    assert f"error[{Code.LEVEL_CYCLE}]" == "error[E-level-cycle]" and str(Code.RANGE) == "E-range"
    assert Diagnostic(Code.SIGN, "x").to_dict()["code"] == "E-sign"


@pytest.mark.parametrize("code", list(Code), ids=[c.value for c in Code])
def test_explain_every_code(code):
    status, out, err = run_cli("explain", code.value)
    assert (status, err) == (0, "") and out == explain(code) + "\n"
    assert out.startswith(f"{code.value} ({code.stage} stage): ")


def test_explain_an_unknown_code_names_close_matches():
    status, out, err = run_cli("explain", "E-overdamp")
    assert (status, out) == (2, "") and "unknown diagnostic code 'E-overdamp'" in err
    assert "did you mean E-overdamped?" in err
    assert close_matches("overdamped") == ["E-overdamped"]
    status, _, err = run_cli("explain", "zzzz")
    assert status == 2 and "docs/diagnostics.md" in err


def test_a_back_end_refusal_is_a_diagnostic_with_help_exit_1():
    status, out, err = run_cli("compile", "examples/table21.pzs", "--backend", "osqp", "--solver", "foo")
    assert (status, out) == (1, "")
    head, help_line = err.strip().split("\n")
    assert head == ("examples/table21.pzs: error[E-refused]: osqp: the osqp back end has the "
                    "methods 'improved', 'faithful'; got 'foo'")
    assert help_line.startswith("  = help: back ends that prove their answers: highs, ")


def test_a_missing_solver_is_a_diagnostic_naming_what_to_install_exit_1():
    status, out, err = run_cli("compile", "examples/table21.pzs", "--backend", "highs", "--solver", "scip")
    assert (status, out) == (1, "")
    assert err.startswith("examples/table21.pzs: error[E-unavailable]: highs: the highs back end only runs HiGHS")
    assert "= help: without --solver the highs back end runs highs" in err and "pzc[solvers]" in err


def test_solver_choices_come_from_the_registry_by_capability():
    from pzc.cli.parser import make_parser
    from pzc.solvers import REGISTRY, names_with

    sub = make_parser()._subparsers._group_actions[0].choices
    backend = {name: next(a for a in p._actions if a.dest == "backend").choices
               for name, p in sub.items() if name in ("compile", "sweep", "simulate")}
    # "auto" (the default) is not a back end: pzc.solvers.choose picks one of the others
    assert backend["compile"] == backend["sweep"] == ["auto"] + list(REGISTRY)
    assert backend["simulate"] == ["auto"] + names_with("exact", without=("task",)) == [
        "auto", "highs", "pyomo", "cvxpy"]
    with pytest.raises(ValueError):
        names_with("fast")
