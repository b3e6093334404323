"""The osqp penalty method's exact reference solve (the optimality gap, computed above the
back end by :func:`pzc.certify.reference_gap`) can be switched off, `--no-reference` /
SolveOptions(reference=False), and its time is reported next to the solve:
`timings.reference_s` and `solver_info.reference_s` in JSON, "(+ exact reference ... s)"
in the text report (issue 11 item 6), on both kinds of task."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

pytest.importorskip("osqp")

import pzc.certify as certify  # noqa: E402
from pzc.cli import main  # noqa: E402

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
TABLE21 = str(EXAMPLES / "table21.pzs")
LOOSE = ["compile", "--backend", "osqp", TABLE21, "--task", "loose"]
#: the 3.3.4 least-energy task at 0.2 ms (10 steps instead of 20: the penalty method and
#: its exact reference run three times per test, and the property is the same)
COARSE = (EXAMPLES / "recovery_dynamic.pzs").read_text().replace(
    "task least_energy {\n    actuator leg\n    circuit  recovery\n    sample   0.1 ms",
    "task least_energy {\n    actuator leg\n    circuit  recovery\n    sample   0.2 ms")
#: per kind: the command (a spec file, or the text of one), its answer's (chargings,
#: energy) and the exact solver of the gap
KINDS = {
    "levels": (LOOSE, (1, 4.000533e-7), "enumerate"),
    "modes": (["compile", "--backend", "osqp", COARSE, "--task", "least_energy"],
              (2, 7.708935786e-7), "enumerate (exact DP)"),
}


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


@pytest.mark.parametrize("kind", KINDS)
def test_no_reference_skips_the_solve(capsys, monkeypatch, tmp_path, kind):
    command, (charges, energy), reference = KINDS[kind]
    if command[3] == COARSE:
        spec = tmp_path / "recovery_dynamic_coarse.pzs"
        spec.write_text(COARSE)
        command = [*command[:3], str(spec), *command[4:]]
    assert main([*command, "--json"]) == 0
    on = json.loads(capsys.readouterr().out)
    assert on["solver_info"]["reference"] == reference and on["solver_info"]["reference_s"] >= 0.0
    monkeypatch.setattr(certify, "_finite_state_gap", never)
    monkeypatch.setattr(certify, "_circuit_gap", never)
    assert main([*command, "--no-reference", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["status"] == "feasible" and doc["checked"] is True
    assert doc["charges"] == charges and doc["energy_J"] == pytest.approx(energy, rel=1e-6)
    assert doc["energy_J"] == on["energy_J"]  # the method itself is unchanged
    info = doc["solver_info"]
    assert info["reference"] == "off" and "gap" not in info and "reference_s" not in info
    assert "reference_s" not in doc["timings"]
    assert main([*command, "--no-reference"]) == 0
    out = capsys.readouterr().out
    assert "  improved heuristic: optimality gap not computed (exact reference solve off)" in out
    assert "exact reference " not in out.split("  time:")[1]
