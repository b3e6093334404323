"""The command line: exit codes, JSON-only stdout, diagnostics without tracebacks, files
(in process; the real-process checks are in test_cli_smoke.py)."""
from __future__ import annotations

import json

import pytest

from conftest import EXAMPLES
from pzc.cli import main

BRIEF = EXAMPLES / "brief.pzs"


def test_bad_unit_exits_2_with_position_and_no_traceback(tmp_path, capsys):
    bad = tmp_path / "bad.pzs"
    bad.write_text(BRIEF.read_text().replace("3.2e-6 N*m/rad", "3.2e-6 N*m/s"))
    assert main(["compile", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:5:24:" in err and "Traceback" not in err
    assert "N*m/rad" in err


def test_unknown_task_and_backend_are_usage_errors(capsys):
    assert main(["compile", str(BRIEF), "--task", "stpe"]) == 2
    assert "did you mean 'step'" in capsys.readouterr().err
    assert main(["compile", str(BRIEF), "--backend", "gurobi-direct"]) == 2


def test_missing_file_is_bad_input(capsys):
    assert main(["check", "no/such/file.pzs"]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_infeasible_task_exits_1_with_a_diagnosis(tmp_path, capsys):
    spec = tmp_path / "far.pzs"
    spec.write_text(BRIEF.read_text().replace("theta 0.3 rad +- 0.03 rad", "theta 1.5 rad +- 0.03 rad"))
    assert main(["compile", str(spec), "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["status"] == "infeasible"
    theta = next(r for r in doc["diagnosis"]["signals"] if r["signal"] == "theta")
    assert theta["reach_max"] < 1.47  # the box [1.47, 1.53] lies beyond the reachable range
    assert "theta" in doc["diagnosis"]["summary"]


def test_smallest_tolerance_factor_makes_the_task_feasible(tmp_path, capsys):
    text = BRIEF.read_text().replace("+- 0.03 rad", "+- 0.00001 rad").replace("+- 50 rad/s", "+- 0.01 rad/s")
    spec = tmp_path / "tight.pzs"
    spec.write_text(text)
    assert main(["compile", str(spec), "--json", "--backend", "enumerate"]) == 1
    factor = json.loads(capsys.readouterr().out)["diagnosis"]["tolerance_factor"]
    assert factor > 1
    widened = text.replace("+- 0.00001 rad", f"+- {0.00001 * factor * 1.001} rad").replace(
        "+- 0.01 rad/s", f"+- {0.01 * factor * 1.001} rad/s")
    spec.write_text(widened)
    assert main(["compile", str(spec), "--json", "--backend", "enumerate"]) == 0


def test_check_graph_emit_and_plot(tmp_path, capsys):
    assert main(["check", str(BRIEF)]) == 0
    assert "ok" in capsys.readouterr().out
    assert main(["graph", str(BRIEF)]) == 0
    dot = capsys.readouterr().out
    assert dot.startswith('digraph "onoff"') and '"off" -> "on" [label="charge\\n400 nJ"' in dot
    lp, png, ir = tmp_path / "m.lp", tmp_path / "p.png", tmp_path / "m.ir"
    assert main(["compile", str(BRIEF), "--emit", str(lp), "--plot", str(png)]) == 0
    assert lp.stat().st_size > 0 and png.read_bytes()[:4] == b"\x89PNG"
    assert main(["compile", str(BRIEF), "--emit", str(ir)]) == 0
    assert ir.read_text().startswith("model step:")


@pytest.mark.parametrize("option", [["--transitions", "edgeflow"], ["--dynamics", "sparse"],
                                    ["--backend", "cvxpy"]])
def test_formulation_options_give_the_same_optimum(option, capsys):
    assert main(["compile", str(BRIEF), "--json", *option]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["charges"] == 1 and doc["energy_J"] == pytest.approx(4.000533333e-7, rel=1e-8)


def test_lqr_command_reports_both_controllers(capsys):
    assert main(["lqr", str(BRIEF), "--json", "--r", "1,100,10000"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 4 and any("on-off" in str(r.get("controller")) for r in rows)


def test_unscaled_model_is_still_verified_but_never_better(capsys):
    """Raw SI costs (4e-7 J) sit inside HiGHS's tolerances, so the unscaled model can
    return a worse sequence (docs/performance.md); it is still re-verified."""
    assert main(["compile", str(BRIEF), "--json"]) == 0
    scaled = json.loads(capsys.readouterr().out)
    main(["compile", str(BRIEF), "--json", "--no-scaling"])
    raw = json.loads(capsys.readouterr().out)
    if raw["status"] in ("optimal", "feasible"):
        assert raw["checked"] is True
        assert raw["energy_J"] >= scaled["energy_J"] * (1 - 1e-12)
