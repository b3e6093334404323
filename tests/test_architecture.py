"""Dependency direction: `import pzc` stays light, the IR imports nothing else from pzc,
back ends do not reach into the language front end."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "pzc"


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_import_pzc_does_not_import_solvers_or_modelling_layers():
    code = ("import sys, pzc; spec = pzc.loads(open('examples/brief.pzs').read()); "
            "bad = [m for m in ('pyomo', 'cvxpy', 'highspy', 'matplotlib') if m in sys.modules]; "
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], cwd=PKG.parent, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ""


def test_ir_imports_nothing_else_from_pzc():
    for f in (PKG / "ir").glob("*.py"):
        assert all(not m.startswith("pzc.") or m.startswith("pzc.ir") for m in imports_of(f)), f


def test_lower_stages_do_not_import_the_cli_or_report():
    for sub in ("solvers", "semantic", "task", "lower", "grammar", "ir"):
        for f in (PKG / sub).rglob("*.py"):
            mods = imports_of(f)
            assert not any(m in ("pzc.cli", "pzc.report", "pzc.pipeline", "pzc.certify") for m in mods), f


def test_report_receives_the_check_as_data():
    """The report builds a Result from the solution and the check's data: it runs no
    check, no diagnosis and no solver, so it imports neither analysis nor the pipeline."""
    for f in (PKG / "report").glob("*.py"):
        banned = ("pzc.analysis", "pzc.pipeline", "pzc.certify", "pzc.solvers", "pzc.cli")
        assert not any(m.startswith(banned) for m in imports_of(f)), f


def test_grammar_does_not_import_the_compiler():
    for f in (PKG / "grammar").glob("*.py"):
        assert not any(m.startswith(("pzc.semantic", "pzc.task", "pzc.lower")) for m in imports_of(f)), f
