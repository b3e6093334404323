"""Shared test plumbing.

- ``ROOT`` (the repository) and ``EXAMPLES`` (its ``examples/`` folder), also as the
  fixtures ``root`` and ``examples``.
- ``run_cli(*args) -> (exit code, stdout, stderr)``: ``pzc.cli.main([...])`` in this
  process, from the repository root (so relative spec paths in messages read the same
  as from a shell there), with ``sys.stdout`` / ``sys.stderr`` captured. Prefer it to a
  subprocess: the one real ``python -m pzc`` process per command is in
  ``tests/test_cli_smoke.py``. What a C library writes to file descriptor 1 does not reach
  ``run_cli``'s stdout; to check that in process, call ``main`` under ``capfd``.
- ``--bless``: regenerate the snapshot files of ``tests/golden`` (IR texts) and
  ``tests/ui`` (rendered diagnostics) instead of comparing against them; each rewritten
  file's unified diff is printed for review (``pytest tests/golden tests/ui --bless -s``).

pzc is installed editable (``pip install -e .[test]``); the root is also put first on
``sys.path`` so the tests run from a plain checkout and always test this tree.
"""
from __future__ import annotations

import contextlib
import io
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"

sys.path.insert(0, str(ROOT))
# the conformance suite's case builders (conformance_policy, conformance_tasks, its specs)
# are shared with other tests, e.g. test_statuses.py
sys.path.insert(0, str(ROOT / "tests" / "conformance"))


def run_cli(*args: str) -> tuple[int, str, str]:
    """Run ``pzc ARGS`` in process from the repository root: (exit code, stdout, stderr)."""
    from pzc.cli import main

    out, err = io.StringIO(), io.StringIO()
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main([str(a) for a in args])
    finally:
        os.chdir(cwd)
    return code, out.getvalue(), err.getvalue()


def pytest_addoption(parser):
    parser.addoption("--bless", action="store_true", default=False,
                     help="rewrite the golden IR texts (tests/golden) and UI snapshots "
                     "(tests/ui) from the current code and print their diffs")


@pytest.fixture
def bless(request) -> bool:
    """True under ``--bless``: snapshot tests rewrite their files instead of comparing."""
    return bool(request.config.getoption("--bless"))


@pytest.fixture
def root() -> Path:
    return ROOT


@pytest.fixture
def examples() -> Path:
    return EXAMPLES
