"""Dependency direction, enforced: every pzc package has a rank (``LAYERS``), and a module
may import its own package or a package of strictly lower rank, so data flows one way
(grammar -> semantic -> task -> lower -> ir <- solvers -> check -> pipeline -> studies ->
cli; docs/architecture.md). ``import pzc`` stays light."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "pzc"

#: rank of each top-level package or module of pzc (docs/architecture.md, "Layers")
LAYERS = {
    "codes": 0,
    "diagnostics": 1, "ir": 1,
    "grammar": 2, "physics": 2, "util": 2, "outputs": 2,
    "semantic": 3, "editors": 3,
    "task": 4, "builder": 4,  # the Python front end: builds the syntax tree, runs the analyser
    "lower": 5, "solvers": 5,
    "check": 6,
    "certify": 7, "diagnose": 7, "report": 7,
    "pipeline": 8,
    "analysis": 9,
    "study": 10,
    "codegen": 10,
    "lsp": 10,  # below cli, so `pzc lsp` (pzc.cli) may call pzc.lsp.main
    "cli": 11,
    "__init__": 12, "__main__": 12,
}


def layer(module: str) -> str:
    """'pzc.task.switched' -> 'task'; 'pzc' -> '__init__'."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def upward_imports(relpath: Path, source: str) -> list[str]:
    """Each import in ``source`` (the module at ``relpath`` under the repository) of a pzc
    package whose rank is not below the module's own, as 'file:line here -> there'."""
    here = layer(".".join(relpath.with_suffix("").parts))
    bad = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module == "pzc" and node.level == 0:
            mods = [f"pzc.{a.name}" for a in node.names]  # from pzc import certify
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            mods = [node.module]
        else:
            continue
        for m in (m for m in mods if m == "pzc" or m.startswith("pzc.")):
            there = layer(m)
            if there != here and LAYERS.get(there, 99) >= LAYERS.get(here, -1):
                bad.append(f"{relpath}:{node.lineno} {here} -> {there} ({m})")
    return bad


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_every_package_has_a_rank():
    tops = {p.stem if p.is_file() else p.name for p in PKG.iterdir()
            if (p.suffix == ".py" or (p / "__init__.py").exists())}
    assert tops - set(LAYERS) == set()


def test_no_module_imports_a_higher_layer():
    bad = [b for f in sorted(PKG.rglob("*.py"))
           for b in upward_imports(f.relative_to(PKG.parent), f.read_text())]
    assert bad == [], "imports against the layers:\n" + "\n".join(bad)


@pytest.mark.parametrize("here,source,found", [
    ("pzc/solvers/highs.py", "from pzc.lower.chain import Chain\n", "solvers -> lower"),
    ("pzc/task/switched.py", "def f():\n    import pzc.pipeline\n", "task -> pipeline"),
    ("pzc/report/__init__.py", "from pzc.analysis.receding import loop\n", "report -> analysis"),
    ("pzc/lower/chain.py", "import pzc\n", "lower -> __init__"),
    ("pzc/check.py", "from pzc import pipeline\n", "check -> pipeline"),
])
def test_an_upward_import_is_caught(here, source, found):
    """The rule itself: adding any of these imports would fail the test above."""
    assert [b for b in upward_imports(Path(here), source) if found in b]


def test_downward_and_own_package_imports_pass():
    ok = "from pzc.task.switched import SwitchedTask\nfrom pzc.lower.chain import Chain\n"
    assert upward_imports(Path("pzc/lower/passes/x.py"), ok) == []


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
            assert not any(m in ("pzc.cli", "pzc.report", "pzc.api") for m in mods), f


def test_grammar_does_not_import_the_compiler():
    for f in (PKG / "grammar").glob("*.py"):
        assert not any(m.startswith(("pzc.semantic", "pzc.task", "pzc.lower")) for m in imports_of(f)), f


def test_one_task_type_and_no_twin_modules():
    """Issue 12: the fixed-level and mode twins are gone and stay gone: no class or name
    DiscreteTask / ModeTask / is_modes anywhere in pzc, no module named *_modes*."""
    twins = [p.relative_to(PKG) for p in PKG.rglob("*.py") if "_modes" in p.stem]
    assert twins == []
    found = []
    for path in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            name = getattr(node, "name", None) or getattr(node, "id", None) or getattr(node, "attr", None)
            if name in ("DiscreteTask", "ModeTask", "is_modes"):
                found.append(f"{path.relative_to(PKG)}:{node.lineno}: {name}")
    assert found == []
