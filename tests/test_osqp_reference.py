"""The osqp penalty method's exact reference solve (the optimality gap) can be switched
off, `--no-reference` / SolveOptions(reference=False), and its time is reported next to
the solve: `timings.reference_s` and `solver_info.reference_s` in JSON, "(+ exact
reference ... s)" in the text report (issue 11 item 6)."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

pytest.importorskip("osqp")

from mode_tasks import random_mode_task  # noqa: E402

import pzc.solvers.osqp as osqp_backend  # noqa: E402
import pzc.solvers.osqp_modes as osqp_modes  # noqa: E402
from pzc.solvers import SolveOptions, get_backend  # noqa: E402
from pzc.cli import main  # noqa: E402
from pzc.lower import lower  # noqa: E402
from pzc.ir import Status  # noqa: E402

TABLE21 = str(Path(__file__).resolve().parent.parent / "examples" / "table21.pzs")
LOOSE = ["compile", "--backend", "osqp", TABLE21, "--task", "loose"]


def never(*args, **kwargs):
    raise AssertionError("the exact reference solve ran although it was switched off")


def test_json_reports_the_reference_solve_and_its_time(capsys):
    assert main([*LOOSE, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    info, timings = doc["solver_info"], doc["timings"]
    assert info["reference"] == "enumerate" and info["gap"] == pytest.approx(0.0, abs=1e-9)
    assert timings["reference_s"] == info["reference_s"] and timings["reference_s"] >= 0.0
    assert set(timings) == {"parse_s", "compile_s", "build_s", "solve_s", "reference_s"}


def test_text_shows_the_reference_time_with_the_solve(capsys):
    assert main(LOOSE) == 0
    out = capsys.readouterr().out
    assert "  improved heuristic: 0 % above the optimum (enumerate)" in out
    assert re.search(r"^  time: parse [\d.]+ s, compile [\d.]+ s, solve [\d.]+ s "
                     r"\(\+ exact reference [\d.]+ s\)$", out, re.M)


def test_no_reference_skips_the_solve(capsys, monkeypatch):
    monkeypatch.setattr(osqp_backend, "_reference_gap", never)
    assert main([*LOOSE, "--no-reference", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["status"] == "feasible" and doc["checked"] is True
    assert doc["charges"] == 1 and doc["energy_J"] == pytest.approx(4.000533e-7, rel=1e-6)
    info = doc["solver_info"]
    assert info["reference"] == "off" and "gap" not in info and "reference_s" not in info
    assert "reference_s" not in doc["timings"]
    assert main([*LOOSE, "--no-reference"]) == 0
    out = capsys.readouterr().out
    assert "  improved heuristic: optimality gap not computed (exact reference solve off)" in out
    assert "exact reference " not in out.split("  time:")[1]


def test_mode_circuits_switch_the_reference_off_the_same_way(monkeypatch):
    task = random_mode_task(3, 4)
    ir = lower(task).ir
    on = get_backend("osqp").solve(ir, task, SolveOptions())
    assert on.status == Status.FEASIBLE and on.info["reference"] == "enumerate (exact DP)"
    assert on.info["reference_s"] >= 0.0
    monkeypatch.setattr(osqp_modes, "reference_gap", never)
    off = get_backend("osqp").solve(ir, task, SolveOptions(reference=False))
    assert off.status == Status.FEASIBLE and off.info["reference"] == "off"
    assert "gap" not in off.info and "reference_s" not in off.info
    assert off.objective == on.objective  # the method itself is unchanged
