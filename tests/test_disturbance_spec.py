"""Disturbances written in the spec (`disturbance offset|noise|seed` task lines) for
`pzc simulate`: parsed with positions, equal to the same disturbance given on the
command line, and overridden by command-line flags."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

import pzc
from pzc.cli import main
from pzc.semantic.analyser import analyse
from pzc.diagnostics import PzcError
from pzc.grammar.parser import parse
from pzc.grammar.printer import to_text

SPEC = Path(__file__).resolve().parent.parent / "examples" / "receding.pzs"


def simulate_json(capfd, *args) -> dict:
    code = main(["simulate", str(SPEC), "--json", *args])
    out = capfd.readouterr().out
    return code, json.loads(out)


def test_spec_lines_are_checked_and_kept():
    task = pzc.load(SPEC).tasks["noisy"]
    d = task.disturbance
    assert d.offset == 0.0 and d.seed == 7
    assert [(sv.signal, sv.value) for sv in d.noise] == [("y", 0.002), ("ydot", 2.0)]
    assert pzc.load(SPEC).tasks["minus4"].disturbance.offset == -4.0
    assert pzc.load(SPEC).tasks["closed"].disturbance.offset == 0.0


def test_round_trip_of_disturbance_lines():
    tree = parse(SPEC.read_text(encoding="utf-8"))
    assert parse(to_text(tree)) == tree


def test_spec_offset_equals_the_command_line_offset(capfd):
    code_spec, from_spec = simulate_json(capfd, "--task", "minus4")
    code_cli, from_cli = simulate_json(capfd, "--task", "closed", "--offset=-4V")
    assert code_spec == code_cli == 0
    assert from_spec["disturbance"] == from_cli["disturbance"] == {
        "offset_V": -4.0, "noise_std": None, "seed": None}
    for loop in ("open", "closed"):
        assert from_spec[loop]["final"] == from_cli[loop]["final"]
    assert from_spec["closed"]["final"]["y"] == pytest.approx(0.0918, abs=5e-5)


def test_command_line_overrides_the_spec(capfd):
    _, doc = simulate_json(capfd, "--task", "plus2", "--offset=-4V")
    assert doc["disturbance"]["offset_V"] == -4.0
    _, doc = simulate_json(capfd, "--task", "noisy", "--seed", "8")
    assert doc["disturbance"]["seed"] == 8 and doc["disturbance"]["noise_std"] == [0.002, 2.0]


def test_spec_noise_is_reproducible_and_feedback_helps(capfd):
    _, a = simulate_json(capfd, "--task", "noisy")
    _, b = simulate_json(capfd, "--task", "noisy")
    assert a["closed"]["final"] == b["closed"]["final"]
    assert a["open"]["ok"] is False and a["closed"]["ok"] is True  # ydot 35.7 vs 5.1 rad/s


TASK = """
actuator a {{ transfer 1.9656e4 / (s^2 + 193.2*s + 3.12e6) output rad capacitance 1 nF }}
circuit c {{ supply 20 V level off 0 V level on 20 V off -> on charge on -> off drain }}
task t {{
    actuator a
    circuit  c
    sample   0.1 ms
    steps    5
    final    y 0.01 rad +- 0.01 rad
    minimize energy
    {line}
}}
"""


@pytest.mark.parametrize("line,code,col,message", [
    ("disturbance offset 2 rad", "E-dimension", 26, "wrong unit for the input offset"),
    ("disturbance noise y -0.1 rad", "E-sign", 25, "a standard deviation cannot be negative"),
    ("disturbance noise theta 0.1 rad", "E-unknown-name", 23, "unknown signal 'theta'"),
    ("disturbance seed 1.5", "E-whole", 22, "seed 1.5 is not a whole number >= 0"),
])
def test_bad_disturbance_lines_have_positions(line, code, col, message):
    with pytest.raises(PzcError) as info:
        analyse(TASK.format(line=line), "d.pzs")
    d = info.value.diagnostics[0]
    assert (d.code, d.span.line) == (code, 11) and d.span.column == col
    assert d.message.startswith(message)


def test_duplicate_disturbance_line():
    src = TASK.format(line="disturbance offset 1 V\n    disturbance offset 2 V")
    with pytest.raises(PzcError) as info:
        analyse(src, "d.pzs")
    d = info.value.diagnostics[0]
    assert (d.code, d.span.line, d.span.column) == ("E-duplicate", 12, 5)
    assert d.help == "the first is at line 11"
