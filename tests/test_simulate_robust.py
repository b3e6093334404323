"""`pzc simulate` on a task with a `robust` line says that it simulates the nominal
sequence (issue 11 item 6): the receding loop optimises for the nominal parameters, so
its open loop on examples/robust.pzs `sim` is the one-charging nominal optimum, not the
two-charging robust sequence that `pzc compile` returns."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from pzc.cli import main

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
ROBUST, RECEDING = EXAMPLES / "robust.pzs", EXAMPLES / "receding.pzs"
NOTE = "the task has a `robust` line, but this simulates the nominal sequence"


def simulate_json(capsys, *args: str) -> tuple[int, dict]:
    code = main(["simulate", *args, "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_text_report_says_it_simulates_the_nominal_sequence(capsys):
    assert main(["simulate", str(ROBUST), "--task", "sim"]) == 0
    out = capsys.readouterr().out
    note = next(line for line in out.splitlines() if line.startswith("  note: "))
    assert note.startswith(f"  note: {NOTE}: the open loop and every re-solve use the nominal parameters")
    assert "`pzc compile`, docs/robust.md" in note


def test_json_notes_name_the_nominal_sequence(capsys):
    code, doc = simulate_json(capsys, str(ROBUST), "--task", "sim")
    assert code == 0 and len(doc["notes"]) == 1 and doc["notes"][0].startswith(NOTE)
    assert doc["open"]["charges"] == 1  # the nominal optimum; the robust sequence needs 2
    assert doc["open"]["energy_J"] == pytest.approx(400.1e-9, rel=1e-3)


def test_mode_circuit_robust_task_says_the_same(capsys):
    code, doc = simulate_json(capsys, str(ROBUST), "--task", "recovery")
    assert code == 0 and doc["resolver"].startswith("exact mode DP")
    assert len(doc["notes"]) == 1 and doc["notes"][0].startswith(NOTE)


def test_task_without_robust_line_has_no_note(capsys):
    code, doc = simulate_json(capsys, str(RECEDING), "--offset", "2V")
    assert code == 0 and doc["notes"] == []
    assert main(["simulate", str(RECEDING), "--offset", "2V"]) == 0
    assert "note:" not in capsys.readouterr().out
