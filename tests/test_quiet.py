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
