"""Start-up stays light (issue 13 item 1, issue 16 item 4): which modules a process loads
for `import pzc`, `pzc check`, `pzc --help` and `pzc compile --json`, and the zero-order
hold that replaced scipy.signal's, on the examples' plants."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import EXAMPLES, ROOT

#: heavy modules that only a solve, the check of a sequence, a study or a plot needs
HEAVY = ("scipy.signal", "scipy.stats", "scipy.integrate", "scipy.optimize", "scipy.sparse",
         "networkx", "dask", "distributed", "pyomo", "cvxpy", "osqp", "highspy", "matplotlib")
#: the stages after the task types, and the studies
LATER_STAGES = ("pzc.lower", "pzc.certify", "pzc.check", "pzc.report", "pzc.pipeline",
                "pzc.analysis", "pzc.study")
#: what the CLI's argument parser loads to list the --backend choices by capability: the
#: registry's back-end classes (their solver libraries are imported only by a solve)
REGISTRY = ("pzc.solvers", "pzc.task")
#: `pzc --help` and `pzc explain` need no unit registry either
NOT_FOR_HELP = HEAVY + LATER_STAGES + ("pint", "pzc.semantic")
#: a compile of a level task solves, checks and reports without these: the check solves
#: the continuous model exactly (no scipy.integrate, pzc/check.py), the mode graph is
#: plain adjacency (no networkx, pzc/task/switched.py), no study or other back end
NOT_FOR_COMPILE = ("scipy.signal", "scipy.stats", "scipy.integrate", "scipy.optimize", "networkx",
                   "dask", "distributed", "pyomo", "cvxpy", "osqp", "matplotlib", "pzc.study")

#: Each probe is one fresh interpreter that runs its cases from the lightest to the
#: heaviest and lists the modules loaded after each: a list holds what every case so far
#: loaded, so a later case is only judged more strictly, never less. The library's load
#: of a spec runs apart from the CLI, whose argument parser asks the back-end registry
#: (pzc.solvers.names_with) for the --backend choices.
LIBRARY = r"""
import json, sys
out = {"import pzc": sorted(sys.modules)}
import pzc
pzc.load(sys.argv[1])
out["pzc.load"] = sorted(sys.modules)
import importlib.util
out["dask findable"] = importlib.util.find_spec("dask") is not None  # pint loaded with it hidden
print(json.dumps(out))
"""
CLI = r"""
import contextlib, io, json, sys
from pzc.cli import main

def run(*argv):
    with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
        main(list(argv))
    return sorted(sys.modules)

out = {"pzc explain": run("explain", "E-unit"), "pzc --help": run("--help")}
out["pzc check"] = run("check", sys.argv[1])
out["pzc compile --json"] = run("compile", "--json", sys.argv[1])
print(json.dumps(out))
"""


def loaded(modules: list[str], forbidden: tuple[str, ...]) -> list[str]:
    """The forbidden packages present, a package counting when any of its submodules is."""
    return sorted({f for f in forbidden for m in modules if m == f or m.startswith(f + ".")})


@pytest.fixture(scope="module")
def modules() -> dict:
    out = {}
    for probe in (LIBRARY, CLI):
        run = subprocess.run([sys.executable, "-c", probe, str(EXAMPLES / "brief.pzs")],
                             capture_output=True, text=True, cwd=ROOT, check=True)
        out.update(json.loads(run.stdout))
    return out


def test_import_and_load_run_only_the_parse_and_analyse_stages(modules):
    assert "pzc.semantic.analyser" in modules["pzc.load"]  # the probe really checked the spec
    assert loaded(modules["import pzc"], NOT_FOR_HELP + REGISTRY) == []
    assert loaded(modules["pzc.load"], HEAVY + LATER_STAGES + REGISTRY) == []


def test_dask_is_hidden_only_while_pint_loads(modules):
    """pzc.semantic.units hides Dask from pint's import-time probe and then restores it."""
    import importlib.util

    assert modules["dask findable"] == (importlib.util.find_spec("dask") is not None)


def test_pzc_check_loads_no_solver_signal_processing_or_study(modules):
    assert loaded(modules["pzc check"], HEAVY + LATER_STAGES) == []


def test_pzc_compile_loads_no_integrator_graph_library_or_other_back_end(modules):
    assert "pzc.check" in modules["pzc compile --json"]  # the probe really checked a sequence
    assert loaded(modules["pzc compile --json"], NOT_FOR_COMPILE) == []


def test_a_spec_is_checked_when_pint_cannot_make_its_definitions_cache(tmp_path):
    """pint's cache folder lives under XDG_CACHE_HOME; a path that cannot be a folder (a
    read-only or odd home) makes pint's cached registry fail, and the units are then
    parsed without the cache: the spec still checks."""
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    env = {**os.environ, "XDG_CACHE_HOME": str(blocker / "cache")}
    run = subprocess.run([sys.executable, "-m", "pzc", "check", str(EXAMPLES / "brief.pzs")],
                         capture_output=True, text=True, cwd=ROOT, env=env)
    assert (run.returncode, run.stderr) == (0, "")


def test_help_and_explain_load_no_unit_registry(modules):
    for case in ("pzc --help", "pzc explain"):
        assert loaded(modules[case], NOT_FOR_HELP) == [], case


def example_plants():
    """(name, continuous Ac, Bc, Ts, the plant pzc sampled) for every actuator of every
    example at every sample time a task of its file uses (given discrete matrices at their
    own rate have no continuous model and are left out)."""
    import pzc
    from pzc.task.discretize import plant_for

    for path in sorted(EXAMPLES.glob("*.pzs")):
        spec = pzc.load(path)
        for Ts in sorted({t.sample for t in spec.tasks.values()}):
            for name, act in spec.actuators.items():
                plant = plant_for(act, Ts)
                if plant.Ac is not None:
                    yield f"{path.name}:{name}@{Ts:g}", plant.Ac, plant.Bc, Ts, plant


def test_zoh_is_scipy_cont2discrete_on_the_examples_plants():
    """Eq 2.3 by the block-matrix exponential gives scipy.signal's numbers (to 1e-12
    relative; in fact bit for bit, as both exponentiate the same matrix)."""
    import scipy.signal

    plants = list(example_plants())
    assert len(plants) >= 10
    for name, Ac, Bc, Ts, plant in plants:
        n = Ac.shape[0]
        Ad, Bd, *_ = scipy.signal.cont2discrete((Ac, Bc.reshape(n, 1), np.eye(n), np.zeros((n, 1))),
                                                Ts, method="zoh")
        np.testing.assert_allclose(plant.A, Ad, rtol=1e-12, atol=1e-12 * np.abs(Ad).max(), err_msg=name)
        np.testing.assert_allclose(plant.B, Bd[:, 0], rtol=1e-12, atol=1e-12 * np.abs(Bd).max(),
                                   err_msg=name)


def example_transfer_functions():
    import pzc
    from pzc.semantic import model

    for path in sorted(EXAMPLES.glob("*.pzs")):
        for name, act in pzc.load(path).actuators.items():
            if isinstance(act, model.TransferActuator):
                yield f"{path.name}:{name}", act.num, act.den


def test_canonical_form_is_scipy_tf2ss():
    """The realisation of a transfer function (eqs 2.15, 2.16) is scipy.signal.tf2ss's,
    bit for bit: on the examples' and on numerators with zeros and a denominator that is
    not monic."""
    import scipy.signal

    from pzc.task.discretize import controllable_canonical

    cases = list(example_transfer_functions())
    assert len(cases) >= 4
    cases += [("zeros", (2.0, 3.0), (1.0, 4.0, 5.0, 6.0)), ("not monic", (1.5, -2.0, 7.0), (2.0, 3.0, 5.0, 7.0)),
              ("first order", (4.0,), (0.5, 3.0))]
    for name, num, den in cases:
        Ac, Bc, Cc = controllable_canonical(np.asarray(num, float), np.asarray(den, float))
        A, B, C, D = scipy.signal.tf2ss(np.asarray(num, float), np.asarray(den, float))
        for ours, theirs in ((Ac, A), (Bc, B), (Cc, C)):
            assert ours.shape == theirs.shape and np.array_equal(ours, theirs), name
        assert not D.any(), name
