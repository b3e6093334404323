"""The infeasibility diagnosis (pzc/diagnose.py) on both kinds of switched task.

The same properties for a level circuit (Case 1) and a circuit with a state (Case 2):
the reachable range of every boxed final signal (exact for finite-state tasks, an outer
bound otherwise), the shortest feasible horizon (issue 11 item 6; thesis 3.3.6), and the
messages and numbers of the report. examples/table21.pzs `too_short` is the loose
Fig 2.4 box at 1 ms (12 steps, 1.2 ms, is the shortest horizon that meets it);
examples/two_actuators.pzs `too_short` is section 3.3.6 at 1 ms (15 steps)."""
from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import brute
import mode_tasks
import pzc
import pzc.pipeline as api
import pzc.diagnose
from conftest import EXAMPLES
from pzc.cli import main
from pzc.diagnose import diagnose, final_range, reachable_ranges
from pzc.report import render_text

TABLE21 = EXAMPLES / "table21.pzs"

CONSTANT_MODES = """
actuator leg {
    inertia     1.4e-12 kg*m^2
    damping     2.7e-10 N*m*s/rad
    stiffness   4.4e-6 N*m/rad
    gain        2.8e-8 N*m/V
    capacitance 1 nF
}
circuit modes {
    supply 20 V
    node u
    mode off drain  { u = 0 V }
    mode half hold  { u = 10 V }
    mode on  charge { u = supply }
    initial off
}
task t {
    actuator leg
    circuit  modes
    sample   0.1 ms
    steps    6
    final    theta 0.05 rad +- 0.001 rad
    final    omega 0 rad/s +- 1 rad/s
    minimize energy
}
"""


def level_task():
    return brute.make_task(7, [(0, 0.0, 1.0), (1, 0.0, 1.0)], graph=brute.three_level_graph(), x0=[0.01, -2.0])


def range_task(kind):
    if kind == "levels":
        return level_task()
    if kind == "constant modes":  # a mode circuit whose maps are all constant
        return api.build(api.loads(CONSTANT_MODES), "t").switched
    return mode_tasks.seven_mode_task(steps=4, objective="energy", charge_limit=None)


def brute_finals(task) -> np.ndarray:
    """S x(N) of the first load over every legal sequence, from the task's maps."""
    load = task.loads[0]
    phi, free = task.input_map(load), task.free_response(load)
    seqs = [s for s in itertools.product(range(len(task.modes)), repeat=task.steps) if task.legal(s)]
    return np.array([free + phi @ task.run(s)[:, load.node] for s in seqs])


@pytest.mark.parametrize("kind", ["levels", "constant modes", "circuit"])
def test_the_reachable_range_is_exact_when_finite_state_and_an_outer_bound_otherwise(kind):
    task = range_task(kind)
    finals = brute_finals(task)
    rows = reachable_ranges(task)
    assert [r["signal"] for r in rows] == ["theta", "omega"]
    for signal, row in enumerate(rows):
        lo, hi = finals[:, signal].min(), finals[:, signal].max()
        if task.is_finite_state:
            assert (row["reach_min"], row["reach_max"]) == pytest.approx((lo, hi), rel=1e-12, abs=1e-15)
            assert final_range(task, task.loads[0], signal) == (row["reach_min"], row["reach_max"])
        else:
            assert row["reach_min"] <= lo + 1e-12 and row["reach_max"] >= hi - 1e-12


#: (spec, steps asked, shortest, summary, help lines, tolerance factor) per kind
INFEASIBLE = {
    "levels": ("table21.pzs", 10, 12,
               "each final box is reachable on its own, but no single sequence meets all of them at once",
               ["the shortest feasible horizon is 12 steps (1.2 ms); use `horizon 1.2 ms`",
                "or widen the tolerances by 2.88x"], 2.883149),
    "circuit": ("two_actuators.pzs", 10, 15,
                "no sequence can reach theta, leg2.omega (outside the range reachable at this horizon)",
                ["the shortest feasible horizon is 15 steps (1.5 ms); use `horizon 1.5 ms`"], None),
}


@pytest.mark.parametrize("kind", list(INFEASIBLE))
def test_the_diagnosis_names_the_shortest_horizon(kind):
    spec, steps, shortest_steps, summary, helps, factor = INFEASIBLE[kind]
    r = pzc.compile(pzc.load(EXAMPLES / spec), task="too_short")
    assert r.status == "infeasible" and r.steps == steps
    d = r.diagnosis
    assert set(d) == {"summary", "signals", "tolerance_factor", "smallest_tolerance",
                      "shortest_horizon", "help"}
    assert d["shortest_horizon"] == {"steps": shortest_steps, "horizon_s": pytest.approx(shortest_steps * 1e-4),
                                     "searched_to": 20, "note": ""}
    assert d["summary"] == summary and d["help"] == helps
    assert d["tolerance_factor"] == (None if factor is None else pytest.approx(factor, rel=1e-5))
    assert all(isinstance(row["line"], int) and row["line"] > 0 for row in d["signals"])
    assert diagnose(api.build(pzc.load(EXAMPLES / spec), "too_short").switched) == d


def test_two_actuators_ranges_are_pinned():
    rows = {r["signal"]: r for r in pzc.compile(pzc.load(EXAMPLES / "two_actuators.pzs"),
                                                task="too_short").diagnosis["signals"]}
    assert rows["theta"]["reach_max"] == pytest.approx(0.14399347488477188, rel=1e-12)
    assert rows["leg2.omega"]["reach_max"] == pytest.approx(-30.652640203200576, rel=1e-12)
    assert rows["leg2.theta"]["reach_min"] == pytest.approx(-0.01970659539990971, rel=1e-12)


def at_horizon(ms: str):
    """table21 `too_short` with its horizon replaced."""
    text = TABLE21.read_text()
    block = text[text.index("task too_short"):]
    assert "horizon  1 ms" in block
    return pzc.loads(text[:text.index("task too_short")] + block.replace("horizon  1 ms", f"horizon  {ms} ms"),
                     file="table21.pzs")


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
