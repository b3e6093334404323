"""An infeasible fixed-level (Case-1) task names the shortest feasible horizon, as the
mode-circuit diagnosis does (issue 11 item 6): examples/table21.pzs `too_short` is the
loose Fig 2.4 box at 1 ms; 12 steps (1.2 ms) is the shortest horizon that meets it."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

import pzc
import pzc.diagnose
from pzc.cli import main
from pzc.report import render_text

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
TABLE21 = EXAMPLES / "table21.pzs"


def at_horizon(ms: str):
    """table21 `too_short` with its horizon replaced."""
    text = TABLE21.read_text()
    block = text[text.index("task too_short"):]
    assert "horizon  1 ms" in block
    return pzc.loads(text[:text.index("task too_short")] + block.replace("horizon  1 ms", f"horizon  {ms} ms"),
                     file="table21.pzs")


def test_case1_diagnosis_names_the_shortest_horizon():
    r = pzc.compile(pzc.load(TABLE21), task="too_short")
    assert r.status == "infeasible" and r.steps == 10
    shortest = r.diagnosis["shortest_horizon"]
    assert shortest["steps"] == 12 and shortest["horizon_s"] == pytest.approx(1.2e-3)
    assert shortest["searched_to"] == 20 and shortest["note"] == ""
    assert r.diagnosis["help"][0] == "the shortest feasible horizon is 12 steps (1.2 ms); use `horizon 1.2 ms`"


@pytest.mark.parametrize("backend", ["highs", "enumerate"])
def test_the_named_horizon_is_feasible_and_one_step_less_is_not(backend):
    ok = pzc.compile(at_horizon("1.2"), task="too_short", backend=backend)
    assert ok.status == "optimal" and ok.checked and ok.steps == 12
    short = pzc.compile(at_horizon("1.1"), task="too_short", backend=backend)
    assert short.status == "infeasible" and short.steps == 11


def test_cli_text_and_json_name_the_shortest_horizon(capsys):
    assert main(["compile", str(TABLE21), "--task", "too_short"]) == 1
    out = capsys.readouterr().out
    assert "help: the shortest feasible horizon is 12 steps (1.2 ms); use `horizon 1.2 ms`" in out
    assert "help: or widen the tolerances by 2.88x" in out
    assert main(["compile", str(TABLE21), "--task", "too_short", "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["status"] == "infeasible"
    assert doc["diagnosis"]["shortest_horizon"]["steps"] == 12
    assert doc["diagnosis"]["shortest_horizon"]["horizon_s"] == pytest.approx(1.2e-3)


def test_unreachable_at_any_horizon_says_the_search_found_none(capsys):
    """A box beyond what 20 V can ever hold (the static gain is G/k = 0.025 rad/V, so at
    most 0.5 rad) has no feasible horizon; the report says how far it looked."""
    text = TABLE21.read_text().replace("final    theta 0.3 rad +- 0.03 rad\n    final    omega 0 rad/s +- 50 rad/s\n"
                                       "    minimize energy\n}\n", "final    theta 2 rad +- 0.03 rad\n"
                                       "    final    omega 0 rad/s +- 50 rad/s\n    minimize energy\n}\n")
    r = pzc.compile(pzc.loads(text, file="table21.pzs"), task="too_short")
    assert r.status == "infeasible"
    assert r.diagnosis["shortest_horizon"] == {"steps": None, "horizon_s": None, "searched_to": 20,
                                               "note": "no horizon up to 20 steps meets the boxes"}
    assert r.diagnosis["help"][-1].endswith(", or lengthen the horizon")
    assert ("shortest feasible horizon: not found (no horizon up to 20 steps meets the boxes)"
            in render_text(r))


def test_the_search_stops_at_its_own_work_budget_and_says_so(monkeypatch):
    """The search's budget is a count of paths, not a clock: with it lowered below what 12
    steps need (2**6 half paths over 2 levels), the same task stops there, deterministically,
    and the note names the refusal without a compile's advice."""
    monkeypatch.setattr(pzc.diagnose, "DIAGNOSIS_MAX_HALF_PATHS", 2**4)
    r = pzc.compile(pzc.load(TABLE21), task="too_short")
    shortest = r.diagnosis["shortest_horizon"]
    assert r.status == "infeasible" and shortest["steps"] is None
    assert shortest["note"].startswith("the exact search for a feasible horizon stopped: enumeration too large")
    assert "--backend" not in shortest["note"]
