"""The command line on charge-recovery circuits (thesis chapter III): JSON-only stdout
with the Case-2 fields, exit codes, `pzc graph` colours like Figs 3.3-3.5, `--plot`
with the storage voltage, and the formulation options giving one certified optimum."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

from conftest import EXAMPLES
from pzc.cli import main

MACRO, MICRO = EXAMPLES / "recovery_macro.pzs", EXAMPLES / "recovery_micro.pzs"
DYNAMIC, TWO = EXAMPLES / "recovery_dynamic.pzs", EXAMPLES / "two_actuators.pzs"
CU2 = 1e-9 * 20.0**2


def mu_200nh() -> float:
    """eq 3.6 for L = 200 nH, R = 2 Ω, two 1 nF capacitors in series."""
    L, R, ceq = 200e-9, 2.0, 0.5e-9
    alpha = R / (2 * L)
    return math.exp(-alpha * math.pi / math.sqrt(1 / (L * ceq) - alpha**2))


US_3_3_4 = 10 * (1 + mu_200nh() ** 3)  # three transfers: 16.2386 V


def compile_json(capfd, *args: str) -> tuple[int, dict]:
    """In process, capturing file descriptor 1 itself: a solver banner written there
    (HiGHS prints one in C) would make the JSON unreadable, as it would for `| jq`."""
    code = main(["compile", *args, "--json"])
    return code, json.loads(capfd.readouterr().out)


# ----------------------------------------------------------------- JSON and exits

def test_json_of_a_fixed_level_recovery_task(capfd):
    code, doc = compile_json(capfd, str(MACRO), "--task", "measured")
    assert code == 0
    assert doc["status"] == "optimal" and doc["checked"] is True
    assert doc["energy_convention"] == "quadratic" and doc["objective_name"] == "minimize energy"
    assert doc["charges"] == 1 and doc["energy_J"] == pytest.approx(CU2, rel=1e-9)
    assert doc["metrics"]["average_power_W"] == pytest.approx(CU2 / 20e-3, rel=1e-9)
    # fixed levels (Case 1): no circuit state, no big-M products, no DP certificate
    assert doc["circuit_nodes"] == [] and doc["circuit_V"] == []
    assert doc["bounds"] is None and doc["certificate"] is None
    assert set(doc["sequence"]) <= {"off", "on", "i1", "i2"} and len(doc["sequence"]) == 20


def test_json_of_the_dynamic_task_certified_by_the_dp(capfd):
    code, doc = compile_json(capfd, str(DYNAMIC), "--task", "dynamic", "--time-limit", "1")
    assert code == 0  # and nothing but the document on file descriptor 1 (compile_json)
    assert doc["status"] == "optimal" and doc["checked"] is True
    assert doc["objective_name"] == "maximize final us" and doc["objective_unit"] == "V"
    assert doc["objective"] == pytest.approx(US_3_3_4, rel=1e-9)
    assert doc["energy_convention"] == "quadratic" and doc["charges"] == 1
    assert doc["circuit_nodes"] == ["u", "us"] and len(doc["circuit_V"]) == 20
    assert doc["circuit_V"][-1][1] == pytest.approx(US_3_3_4, rel=1e-9)
    assert [row[0] for row in doc["circuit_V"]] == doc["input_V"]
    assert doc["metrics"]["average_power_W"] == pytest.approx(200e-6, rel=1e-9)
    assert doc["metrics"]["next_step_power_W"] == pytest.approx(86.64e-6, abs=0.01e-6)
    assert "enumerate" in doc["certificate"]["proved_by"]
    assert doc["certificate"]["exact"]["objective"] == pytest.approx(US_3_3_4, rel=1e-9)
    assert doc["bounds"]["source"] == "derived" and set(doc["bounds"]["nodes"]) == {"u", "us"}


def test_json_of_eq_3_12_on_a_dynamic_circuit_has_no_milp_bounds(capfd):
    code, doc = compile_json(capfd, str(TWO), "--task", "hot_start")
    assert code == 0 and doc["status"] == "optimal" and doc["checked"] is True
    assert doc["energy_convention"] == "quadratic"
    assert doc["energy_J"] == pytest.approx(852.135e-9, abs=0.01e-9)
    assert doc["bounds"] is None  # not lowered: the objective is not linear
    assert doc["certificate"]["milp"]["status"] == "not applicable"
    assert "mixed-integer linear program" in doc["certificate"]["milp"]["reason"]
    assert doc["certificate"]["proved_by"].startswith("enumerate")
    assert doc["circuit_V"][0][1] < 20.0  # us starts at 20 V and gives charge back at once


def test_infeasible_two_actuator_task_exits_1_with_the_shortest_horizon(capfd):
    code, doc = compile_json(capfd, str(TWO), "--task", "too_short")
    assert code == 1
    assert doc["status"] == "infeasible" and doc["sequence"] == []
    assert doc["diagnosis"]["shortest_horizon"]["steps"] == 15
    assert doc["diagnosis"]["shortest_horizon"]["horizon_s"] == pytest.approx(1.5e-3)
    theta = next(r for r in doc["diagnosis"]["signals"] if r["signal"] == "theta")
    assert theta["reach_max"] < theta["lo"]  # 0.149 rad is out of reach in 1 ms
    assert doc["certificate"]["exact"]["status"] == "infeasible"
    assert "enumerate" in doc["certificate"]["proved_by"]
    assert doc["bounds"]["source"] == "derived"  # drawn energy: lowered to a MILP
    assert doc["energy_convention"] == "drawn" and doc["objective_name"] == "minimize energy"


def test_infeasibility_proved_by_both_solvers_names_both(capfd):
    code, doc = compile_json(capfd, str(TWO), "--task", "too_short", "--backend", "highs")
    assert code == 1 and doc["certificate"]["milp"]["status"] == "infeasible"
    assert doc["certificate"]["exact"]["status"] == "infeasible"
    assert "highs" in doc["certificate"]["proved_by"]
    assert "enumerate" in doc["certificate"]["proved_by"]


def test_bad_circuit_unit_exits_2_with_position_and_nothing_on_stdout(tmp_path, capfd):
    bad = tmp_path / "bad.pzs"
    text = DYNAMIC.read_text()
    assert "inductance 200 nH" in text
    bad.write_text(text.replace("inductance 200 nH", "inductance 200 nF"))
    line = next(i for i, l in enumerate(bad.read_text().splitlines(), 1) if "200 nF" in l)
    assert main(["compile", str(bad), "--json"]) == 2
    out, err = capfd.readouterr()
    assert out == "" and not list(tmp_path.glob("*.png"))
    assert f"{bad}:{line}:20:" in err and "Traceback" not in err
    assert "'nF' cannot be converted to H" in err


# ------------------------------------------------------------------------- graph

EDGE = re.compile(r'^\s*"(\w+)" -> "(\w+)" \[(.*)\];$')


def edges(dot: str) -> dict:
    out = {}
    for line in dot.splitlines():
        m = EDGE.match(line)
        if m:
            out[(m[1], m[2])] = dict(re.findall(r'(\w+)="([^"]*)"', m[3]))
    return out


def test_graph_of_the_seven_mode_automaton(capfd):
    assert main(["graph", str(DYNAMIC)]) == 0
    dot = capfd.readouterr().out
    modes = re.findall(r'^\s*"(w\d)" \[shape=(\w+), label="w\d \((\w+)\)', dot, re.M)
    kinds = {name: kind for name, _, kind in modes}
    assert kinds == {"w1": "charge", "w2": "drain", "w3": "recover", "w4": "drain",
                     "w5": "hold", "w6": "charge", "w7": "drain"}
    assert dict((n, s) for n, s, _ in modes)["w2"] == "doublecircle"  # initial w2
    e = edges(dot)
    # any mode may follow any mode (3.1.2): the 49 edges are grouped through one hub
    assert len(e) == 7 and {a for a, _ in e} == {"hub1"} and '"hub1" [shape=ellipse' in dot
    assert 'label="from any mode"' in dot and '"legend" [shape=plaintext' in dot
    expected = {"charge": "red", "recover": "darkgreen", "drain": "blue", "hold": "black"}
    for (a, b), attrs in e.items():  # an edge has the colour of what taking its target does
        assert attrs["color"] == expected[kinds[b]], (a, b)
    # w3's map is the exchange of eqs 3.6-3.11: (1 - mu)/2 and (1 + mu)/2
    mu = mu_200nh()
    assert f"u := {(1 - mu) / 2:.4g} u + {(1 + mu) / 2:.4g} us" in dot


def test_graph_of_the_fixed_level_macro_circuit(capfd):
    assert main(["graph", str(MACRO), "--task", "measured"]) == 0
    e = edges(capfd.readouterr().out)
    kinds = {k: v["label"].split("\\n")[0] for k, v in e.items()}
    assert kinds[("on", "i1")] == "transfer" and kinds[("i1", "i2")] == "return"
    for (a, b), attrs in e.items():
        colour = {"charge": "red", "transfer": "darkgreen", "return": "darkgreen",
                  "drain": "blue", "hold": "black"}[kinds[(a, b)]]
        assert attrs["color"] == colour, (a, b)
    # eq 3.12 charging costs C·(20² - u²) from 0, 7 and 15.4 V
    charge = {k: v["label"] for k, v in e.items() if kinds[k] == "charge"}
    assert charge == {("off", "on"): "charge\\n400 nJ", ("i1", "on"): "charge\\n351 nJ",
                      ("i2", "on"): "charge\\n162.8 nJ"}


# -------------------------------------------------------------------------- plot

def test_plot_of_a_mode_task_draws_the_storage_voltage(tmp_path, capfd, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    drawn = {}
    original = Figure.savefig

    def spy(fig, *args, **kwargs):
        for ax in fig.axes:
            for line in ax.get_lines():
                drawn[line.get_label()] = list(line.get_ydata())
        return original(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", spy)
    png = tmp_path / "dynamic.png"
    assert main(["compile", str(DYNAMIC), "--task", "dynamic", "--json", "--time-limit", "1",
                 "--plot", str(png)]) == 0
    doc = json.loads(capfd.readouterr().out)
    data = png.read_bytes()
    assert data[:4] == b"\x89PNG" and len(data) > 20_000
    us = [row[1] for row in doc["circuit_V"]]
    assert drawn["us"] == pytest.approx(us + us[-1:])  # storage drawn as a step, Fig 3.11
    assert drawn["actuator"] == pytest.approx(doc["input_V"] + doc["input_V"][-1:])


# ----------------------------------------------------------- formulation options

def small_dynamic(tmp_path) -> Path:
    """Section 3.3.4's task at 0.8 ms with a box the 16.24 V optimum still meets, small
    enough for every MILP formulation to prove it in about a second."""
    text = DYNAMIC.read_text()
    old = ("horizon  2 ms\n    final    theta 0.14 rad +- 0.001 rad\n"
           "    final    omega 0 rad/s +- 1 rad/s\n    maximize final us")
    assert old in text
    path = tmp_path / "small.pzs"
    path.write_text(text.replace(old, "horizon  0.8 ms\n    final    theta 0.049 rad +- 0.002 rad\n"
                                 "    final    omega 64.55 rad/s +- 5 rad/s\n    maximize final us"))
    return path


FORMULATIONS = [["--products", "hull"], ["--products", "bigm"], ["--products", "naive"],
                ["--transitions", "pairwise"], ["--transitions", "edgeflow"]]


@pytest.mark.parametrize("option", FORMULATIONS, ids=lambda o: o[1])
def test_formulations_give_the_same_certified_optimum(option, tmp_path, capfd):
    code, doc = compile_json(capfd, str(small_dynamic(tmp_path)), "--task", "dynamic",
                             "--backend", "highs", "--time-limit", "30", *option)
    assert code == 0 and doc["status"] == "optimal" and doc["checked"] is True
    assert doc["formulation"][option[0][2:]] == option[1]
    assert doc["objective"] == pytest.approx(US_3_3_4, rel=1e-9) and doc["charges"] == 1
    cert = doc["certificate"]
    assert cert["exact"]["objective"] == pytest.approx(US_3_3_4, rel=1e-9)
    assert cert["milp"]["status"] == "optimal"  # each formulation proves it itself here
    assert cert["milp"]["objective"] == pytest.approx(US_3_3_4, rel=1e-6)
    assert cert["proved_by"] == "highs and enumerate (exact DP)"


@pytest.mark.slow
@pytest.mark.parametrize("products", ["hull", "bigm", "naive"])
@pytest.mark.parametrize("transitions", ["pairwise", "edgeflow"])
def test_every_formulation_pair_proves_the_optimum_without_the_dp(products, transitions,
                                                                    tmp_path, capfd):
    code, doc = compile_json(capfd, str(small_dynamic(tmp_path)), "--task", "dynamic",
                             "--no-certify", "--time-limit", "120", "--products", products,
                             "--transitions", transitions)
    assert code == 0 and doc["objective"] == pytest.approx(US_3_3_4, rel=1e-9)
    assert doc["certificate"]["proved_by"] == "highs"


def test_no_certify_reports_the_milp_alone(tmp_path, capfd):
    code, doc = compile_json(capfd, str(small_dynamic(tmp_path)), "--task", "dynamic",
                             "--no-certify", "--time-limit", "30")
    assert code == 0 and doc["status"] == "optimal" and doc["checked"] is True
    assert doc["objective"] == pytest.approx(US_3_3_4, rel=1e-9)
    cert = doc["certificate"]
    assert cert["proved_by"] == "highs"
    assert cert["exact"] == {"status": "not used", "reason": "switched off (--no-certify)"}
    assert "answer_from" not in cert
    assert doc["bound"] == pytest.approx(US_3_3_4, rel=1e-6)  # the MILP's own dual bound
