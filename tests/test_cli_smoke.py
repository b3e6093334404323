"""One real `python -m pzc` process per command: the entry point, the exit code the
shell sees, and stdout read from file descriptor 1 itself (a banner that a C solver
prints there would break `pzc ... --json | jq`, and only a separate process shows it).
Everything else about the commands is tested in process with conftest's ``run_cli``."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

from conftest import EXAMPLES, ROOT

BRIEF = EXAMPLES / "brief.pzs"


def pzc(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pzc", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def test_compile_json_stdout_is_only_the_result_document():
    proc = pzc("compile", "--backend", "pyomo", BRIEF, "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)  # fails if a solver banner leaked onto stdout
    for key in ("task", "backend", "solver", "status", "objective", "energy_J", "charges",
                "sequence", "input_V", "states", "final", "checked", "timings"):
        assert key in doc
    assert doc["status"] == "optimal" and doc["checked"] is True
    assert len(doc["states"]) == 21 and len(doc["sequence"]) == 20
    # solver objective and dual bound are reported in joules, like the recount
    assert doc["solver_objective"] == pytest.approx(doc["objective"], rel=1e-9)
    assert doc["bound"] == pytest.approx(doc["objective"], rel=1e-6)
    assert set(doc["timings"]) >= {"parse_s", "compile_s", "solve_s"}
    assert proc.stderr == ""  # quiet by default: no HiGHS banner, no Pyomo warning


def test_solver_log_flag_shows_the_banner_on_stderr_only():
    proc = pzc("compile", "--backend", "pyomo", BRIEF, "--json", "-v")
    assert proc.returncode == 0, proc.stderr
    assert "Running HiGHS" in proc.stderr  # the once-per-process banner, and the solver log
    assert json.loads(proc.stdout)["status"] == "optimal"  # stdout still the document alone


def test_schema():
    proc = pzc("schema", "compile")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["title"] == "pzc compile --json"


def test_check():
    proc = pzc("check", BRIEF)
    assert proc.returncode == 0, proc.stderr
    assert "ok" in proc.stdout


def test_graph():
    proc = pzc("graph", BRIEF)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith('digraph "onoff"')


def test_lqr_json():
    proc = pzc("lqr", BRIEF, "--json", "--r", "100")
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout)
    assert any("on-off" in str(r.get("controller")) for r in rows)


def test_simulate_json_only_on_stdout_and_exit_0():
    proc = pzc("simulate", EXAMPLES / "receding.pzs", "--offset", "2V", "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["closed"]["final"]["y"] == pytest.approx(0.1003, abs=5e-5)
    assert doc["open"]["ok"] is False and doc["closed"]["ok"] is True
    assert len(doc["solves"]) == 22 and doc["fallbacks"] == []
    assert len(doc["closed"]["states"]) == 23 and doc["disturbance"]["offset_V"] == 2.0


def test_power_json():
    proc = pzc("power", EXAMPLES / "power.pzs", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["power"] == "thesis"


def test_gait_json():
    proc = pzc("gait", EXAMPLES / "tripod.pzs", "--name", "fast", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["source"] == "battery"


def test_schedule_json(tmp_path):
    small = tmp_path / "sensing.pzs"
    small.write_text((EXAMPLES / "sensing.pzs").read_text().replace("montecarlo 20000", "montecarlo 300"))
    proc = pzc("schedule", small, "--task", "single", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["step2"]["measurement_times"] == [16]


def test_sweep_json_only_on_stdout(tmp_path):
    out = tmp_path / "rows.csv"
    proc = pzc("sweep", EXAMPLES / "table21.pzs", "task.strict.horizon=1ms,2ms", "--workers", "1",
               "--json", "--out", out)
    assert proc.returncode == 1, proc.stderr  # 1 ms is infeasible: exit 1
    doc = json.loads(proc.stdout)  # fails if a banner or the progress bar reached stdout
    assert doc["points"] == 2 and doc["statuses"] == {"infeasible": 1, "optimal": 1}
    assert out.stat().st_size > 0


def test_codegen_writes_the_law(tmp_path):
    from test_codegen import SPEC

    spec = tmp_path / "small.pzs"
    spec.write_text(SPEC)
    proc = pzc("codegen", spec, "--task", "small", "--out", tmp_path / "law", "--format", "float32")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("law of task 'small' (receding, float32)")
    assert json.loads((tmp_path / "law" / "certificate.json").read_text())["exactness"]["final_box_met_share"] == 1.0


def test_python_dash_m_pzc_version():
    proc = pzc("--version")
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, f"pzc {version('pzc')}\n", "")


def test_the_installed_pzc_script_version():
    script = shutil.which("pzc", path=str(Path(sys.executable).parent)) or shutil.which("pzc")
    assert script, "the `pzc` console script is not installed beside this Python"
    proc = subprocess.run([script, "--version"], capture_output=True, text=True, timeout=60)
    assert (proc.returncode, proc.stdout) == (0, f"pzc {version('pzc')}\n")


def test_help_imports_no_solver_and_no_unit_library():
    """`pzc --help` builds the commands' names only: no solver registry, pint or numpy."""
    probe = ("import sys\nfrom pzc.cli import main\nassert main(['--help']) == 0\n"
             "print(sorted(m for m in ('numpy', 'scipy', 'pint', 'pzc.solvers', 'pzc.pipeline') "
             "if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[-1] == "[]"


def test_examples_copy_as_a_process(tmp_path):
    proc = pzc("examples", "--copy", tmp_path)
    assert proc.returncode == 0 and proc.stderr == "" and (tmp_path / "brief.pzs").exists()
    again = pzc("examples", "--copy", tmp_path)
    assert again.returncode == 2 and "add --force" in again.stderr
