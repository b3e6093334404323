"""Bad charge-recovery input (thesis chapter III): each error pinned to its code, line,
column, offending text, expected and help, in the style of test_language_errors.py.

Two base specs: ``MODES`` (a Case-2 circuit with nodes u, us and modes, eqs 3.16-3.18)
and ``LEVELS`` (a Case-1 circuit whose intermediate levels are computed from the
recovery loop, Fig 3.3). Each test swaps one line and checks the diagnostics.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pzc.pipeline as api
from conftest import run_cli
from pzc.cli import main
from pzc.task.from_circuit import mode_task
from pzc.physics.recovery import RecoveryLoop
from pzc.semantic.analyser import analyse
from pzc.diagnostics import PzcError
from tests.test_language_errors import diags, one, where  # the same pinning helpers

LEG = """\
    inertia     1.4e-12 kg*m^2
    damping     2.7e-10 N*m*s/rad
    stiffness   4.4e-6 N*m/rad
    gain        2.8e-8 N*m/V
    capacitance 1 nF
"""

# line numbers below are those of this text (the circuit starts at line 15)
MODES = f"""\
actuator leg {{
{LEG}}}
actuator leg2 {{
{LEG}}}
circuit rec {{
    supply     20 V
    inductance 200 nH
    resistance 2 Ohm
    node u
    node us 1 nF
    mode w1 charge  {{ u = supply, us = 0 V }}
    mode w2 drain   {{ u = 0 V, us = 0 V }}
    mode w3 recover {{ exchange u us }}
    mode w5 hold    {{ }}
    initial w2
}}
task t {{
    actuator leg
    circuit  rec
    sample   0.1 ms
    horizon  1 ms
    final    theta 0.1 rad +- 0.01 rad
    final    omega 0 rad/s +- 1 rad/s
    minimize energy
}}
"""

LEVELS = f"""\
actuator leg {{
{LEG}}}
circuit fixed {{
    supply     20 V
    storage    1 nF
    inductance 1 mH
    resistance 354.3 Ohm
    level off 0 V
    level on  20 V
    level i1  after transfer from on
    level i2  after return from i1
    off -> on  charge
    on  -> off drain
    on  -> i1  transfer
    i1  -> off drain
    i1  -> i2  return
    i2  -> on  charge
    i2  -> off drain
}}
task t {{
    actuator leg
    circuit  fixed
    sample   0.1 ms
    horizon  1 ms
    final    theta 0.1 rad +- 0.01 rad
    final    omega 0 rad/s +- 1 rad/s
    minimize energy
}}
"""

HOLD = "    mode w5 hold    { }"  # line 24 of MODES
MAP_COLUMN = 27  # where the right-hand side of `    mode w5 hold    { u = ...` starts


def swap(base, old, new):
    assert old in base, old
    return base.replace(old, new, 1)


def with_map(rhs: str, target: str = "u") -> str:
    return swap(MODES, HOLD, f"    mode w5 hold    {{ {target} = {rhs} }}")


def test_base_specs_are_valid():
    assert analyse(MODES, "ok.pzs").circuits["rec"].initial == "w2"
    assert [lv.name for lv in analyse(LEVELS, "ok.pzs").circuits["fixed"].levels] == ["off", "on", "i1", "i2"]


# ---- circuit form, nodes, modes --------------------------------------------------------


def test_circuit_mixing_levels_and_modes():
    d = one(swap(MODES, "    initial w2", "    level off 0 V\n    initial w2"))
    assert where(d) == ("E-circuit-form", 19, 5) and d.text == "node"
    assert d.message == "circuit 'rec' mixes levels and modes"
    assert d.expected == ("either `level`/edge lines (fixed levels, thesis Case 1) or "
                          "`node`/`mode` lines (circuit state, Case 2)")
    assert d.help == "split it into two circuits"


def test_unknown_node_in_a_mode():
    d = one(swap(MODES, HOLD, "    mode w5 hold    { uu = 0 V }"))
    assert where(d) == ("E-unknown-name", 24, 23) and d.text == "uu"
    assert d.expected == "one of: u, us" and d.help == "did you mean 'u'?"


def test_node_set_twice_in_a_mode():
    d = one(swap(MODES, HOLD, "    mode w5 hold    { u = 0 V, u = supply }"))
    assert where(d) == ("E-duplicate", 24, 32) and d.text == "u"
    assert d.message == "mode 'w5' sets node 'u' twice"
    assert d.expected == "each node at most once per mode" and d.help == ""


def test_node_set_by_an_assignment_and_an_exchange():
    d = one(swap(MODES, HOLD, "    mode w5 hold    { u = 0 V; exchange u us }"))
    assert where(d) == ("E-duplicate", 24, 41) and d.text == "u"


NON_AFFINE = [
    # rhs, message, expected, help
    ("u * us", "a product of two voltages is not affine", "number * voltage",
     "mode maps are linear in the node voltages (thesis eqs 3.16-3.17)"),
    ("2", "a mode assignment must give a voltage, this is a plain number",
     "a voltage: a node, `supply`, or a number with a unit such as `0 V`", "give constants a unit (`2 V`) or multiply by a voltage (`mu * us`)"),
    ("u + 1", "adds a plain number to a voltage", "terms of the same kind",
     "give constants a unit, e.g. `0.7 V`"),
    ("u ^ 2", "a power of a voltage is not affine", "an affine expression",
     "mode maps are linear in the node voltages (thesis eqs 3.16-3.17)"),
    ("u / us", "division by a voltage is not affine", "voltage / number", ""),
    ("suply", "unknown name 'suply' in a mode map", "one of: u, us, supply, diode, mu",
     "did you mean 'supply'?"),
    ("3 ms", "'ms' is not a voltage unit", "a voltage unit such as V or mV", ""),
    ("u / 0", "division by zero", "a nonzero divisor", ""),
]


@pytest.mark.parametrize("rhs,message,expected,help", NON_AFFINE, ids=[r[0] for r in NON_AFFINE])
def test_mode_map_errors(rhs, message, expected, help):
    d = one(with_map(rhs))
    assert where(d) == ("E-mode-map", 24, MAP_COLUMN)
    assert (d.message, d.expected, d.help) == (message, expected, help)


@pytest.mark.parametrize("rhs", [r[0] for r in NON_AFFINE])
def test_mode_map_errors_name_the_offending_text(rhs):
    d = one(with_map(rhs))
    assert d.text == rhs


def test_affine_map_with_mu_is_accepted():
    spec = analyse(with_map("(1 - mu)/2 * u + (1 + mu)/2 * us - 500 mV"), "ok.pzs")
    assert [m.name for m in spec.circuits["rec"].modes] == ["w1", "w2", "w3", "w5"]


def test_divisor_that_vanishes_only_at_the_placeholder_mu_is_accepted():
    analyse(with_map("u / (mu - 0.5)"), "ok.pzs")


def test_plain_number_mu_help_does_not_show_the_placeholder():
    d = one(with_map("mu"))
    assert where(d) == ("E-mode-map", 24, MAP_COLUMN) and "0.5" not in d.help


def test_exchange_of_a_node_with_itself():
    found = diags(swap(MODES, "exchange u us", "exchange u u"))
    assert [where(d) for d in found] == [("E-self-edge", 23, 23), ("E-duplicate", 23, 34)]
    assert found[0].text == "exchange u u" and found[0].expected == "`exchange u us`"
    assert found[0].message == "an exchange needs two different nodes" and found[0].help == ""


NO_LOOP = swap(MODES, "    inductance 200 nH\n    resistance 2 Ohm\n", "")  # lines shift by -2


def test_exchange_without_an_inductance():
    d = one(NO_LOOP)
    assert where(d) == ("E-missing-field", 21, 23) and d.text == "exchange u us"
    assert d.message == "an exchange needs the recovery loop"
    assert d.expected == "an `inductance` (and `resistance`) line in the circuit" and d.help == ""


def test_mu_without_an_inductance():
    src = swap(swap(NO_LOOP, "    mode w3 recover { exchange u us }\n", ""), HOLD,
               "    mode w5 hold    { u = mu * u }")
    d = one(src)
    assert where(d) == ("E-mode-map", 21, MAP_COLUMN)
    assert d.message == "'mu' needs the recovery loop"
    assert d.expected == "an `inductance` (and `resistance`) in the circuit" and d.help == ""


def test_charge_mode_without_supply():
    d = one(swap(MODES, "{ u = supply, us = 0 V }", "{ u = 20 V, us = 0 V }"))
    assert where(d) == ("E-mode-kind", 21, 5) and d.text == "mode w1 charge  { u = 20 V, us = 0 V }"
    assert d.message == "charge mode 'w1' connects no node to the supply"
    assert d.expected == "an assignment `NODE = supply`"
    assert d.help == "or give the mode another kind (recover, hold, drain)"


def test_unknown_mode_kind():
    d = one(swap(MODES, HOLD, "    mode w5 hodl    { }"))
    assert where(d) == ("E-unknown-name", 24, 13) and d.text == "hodl"
    assert d.expected == "one of: charge, recover, hold, drain" and d.help == "did you mean 'hold'?"


def test_next_names_an_unknown_mode():
    d = one(swap(MODES, "    initial w2", "    next w1 -> w3, w33\n    initial w2"))
    assert where(d) == ("E-unknown-name", 25, 20) and d.text == "w33"
    assert d.expected == "one of: w1, w2, w3, w5" and d.help == "did you mean 'w3'?"


def test_unknown_initial_mode():
    d = one(swap(MODES, "    initial w2", "    initial w9"))
    assert where(d) == ("E-unknown-name", 25, 13) and d.text == "w9"
    assert d.message == "unknown mode 'w9'" and d.expected == "one of: w1, w2, w3, w5" and d.help == ""


# ---- Case 1: computed levels and edges ---------------------------------------------------


def test_level_after_transfer_from_unknown_level():
    d = one(swap(LEVELS, "after transfer from on", "after transfer from nosuch"))
    assert where(d) == ("E-unknown-name", 15, 35) and d.text == "nosuch"
    assert d.message == "unknown level 'nosuch'" and d.expected == "a level declared above" and d.help == ""


def test_level_after_return_with_an_empty_storage():
    d = one(swap(LEVELS, "after return from i1", "after return from on"))
    assert where(d) == ("E-level", 16, 33) and d.text == "on"
    assert d.message == "'on' leaves nothing in the storage to return"
    assert d.expected == "a level reached by a transfer (`level X after transfer from ...`)"
    assert d.help == "the storage holds charge only after a transfer (thesis Fig 3.3)"


@pytest.mark.parametrize("removed,missing,first_line", [
    ("    storage    1 nF\n    inductance 1 mH\n", "inductance or storage", 13),
    ("    inductance 1 mH\n", "inductance", 14),
    ("    storage    1 nF\n", "storage", 14),
])
def test_computed_levels_without_the_loop(removed, missing, first_line):
    found = diags(swap(LEVELS, removed, ""))
    assert [where(d) for d in found] == [("E-missing-field", first_line, 5),
                                         ("E-missing-field", first_line + 1, 5)]
    d = found[0]
    assert d.text == "level i1  after transfer from on"
    assert d.message == f"level 'i1' is computed from the recovery loop, but circuit 'fixed' has no {missing}"
    assert d.expected == "`storage`, `inductance` (and `resistance`) lines"
    assert d.help == "add e.g. `storage 1 nF` and `inductance 1 mH`, or give the level in volts"


def test_unknown_edge_kind():
    d = one(swap(LEVELS, "i2  -> off drain", "i2  -> off drian"))
    assert where(d) == ("E-unknown-name", 23, 16) and d.text == "drian"
    assert d.expected == "one of: charge, drain, transfer, return" and d.help == "did you mean 'drain'?"


# ---- objectives and energy convention ----------------------------------------------------


def test_maximize_final_on_a_level_circuit():
    d = one(swap(LEVELS, "    minimize energy", "    maximize final us"))
    assert where(d) == ("E-circuit-form", 32, 5) and d.text == "maximize final us"
    assert d.message == "`maximize final` needs a circuit with nodes"
    assert d.expected == "`minimize energy` or `minimize switches` for a circuit with fixed levels"
    assert d.help == "declare the circuit with `node` and `mode` lines (thesis Case 2)"


def test_maximize_final_unknown_node():
    d = one(swap(MODES, "    minimize energy", "    maximize final nosuch"))
    assert where(d) == ("E-unknown-name", 34, 20) and d.text == "nosuch"
    assert d.message == "unknown node 'nosuch'" and d.expected == "one of: u, us" and d.help == ""


def test_maximize_final_misspelled_node_suggests():
    d = one(swap(MODES, "    minimize energy", "    maximize final uss"))
    assert where(d) == ("E-unknown-name", 34, 20) and d.help == "did you mean 'us'?"


def test_minimize_and_maximize_together():
    d = one(swap(MODES, "    minimize energy", "    minimize energy\n    maximize final us"))
    assert where(d) == ("E-duplicate", 35, 5) and d.text == "maximize"
    assert d.expected == "one objective" and d.help == "remove one of the two"


def test_unknown_energy_convention():
    d = one(swap(MODES, "    minimize energy", "    minimize energy\n    energy quadratik"))
    assert where(d) == ("E-unknown-name", 35, 12) and d.text == "quadratik"
    assert d.expected == ("drawn (C·Vs·Δu, what a constant-voltage supply delivers) or "
                          "quadratic (C·Δ(u²), thesis eq 3.12)")
    assert d.help == "did you mean 'quadratic'?"


# ---- actuators on circuit nodes (section 3.3.6) ------------------------------------------


def with_actuators(lines: str, base: str = MODES) -> str:
    return swap(base, "    actuator leg\n", lines)


def test_actuator_attached_twice():
    d = one(with_actuators("    actuator leg\n    actuator leg at us\n"))
    assert where(d) == ("E-duplicate", 29, 5) and d.text == "actuator leg at us"
    assert d.message == "actuator 'leg' is attached twice"
    assert d.expected == "each actuator block once"
    assert d.help == "declare a second actuator block for the second actuator"


def test_actuator_at_unknown_node():
    d = one(with_actuators("    actuator leg at nosuch\n"))
    assert where(d) == ("E-unknown-name", 28, 21) and d.text == "nosuch"
    assert d.expected == "one of: u, us" and d.help == ""


def test_two_actuators_on_a_level_circuit():
    base = LEVELS.replace("circuit fixed", "actuator leg2 {\n" + LEG + "}\ncircuit fixed", 1)
    d = one(with_actuators("    actuator leg\n    actuator leg2\n", base))
    assert where(d) == ("E-circuit-form", 34, 5) and d.text == "actuator leg2"
    assert d.message == "circuit 'fixed' has fixed levels: it drives one actuator"
    assert d.expected == "one `actuator NAME` line"
    assert d.help == "attach several actuators to a circuit with nodes (`node u`, `node us`)"


def test_actuator_at_a_node_of_a_level_circuit():
    d = one(with_actuators("    actuator leg at u\n", LEVELS))
    assert where(d) == ("E-circuit-form", 26, 5) and d.text == "actuator leg at u"


def test_two_actuators_on_one_node():
    d = one(with_actuators("    actuator leg\n    actuator leg2 at u\n"))
    assert where(d) == ("E-duplicate", 29, 5) and d.text == "actuator leg2 at u"
    assert d.message == "node 'u' already drives actuator 'leg'"
    assert d.expected == "one actuator per node" and d.help == ""


def test_second_actuator_without_at():
    d = one(with_actuators("    actuator leg\n    actuator leg2\n"))
    assert where(d) == ("E-missing-field", 29, 5) and d.text == "actuator leg2"
    assert d.message == "actuator 'leg2' is not attached to a node"
    assert d.expected == "`actuator leg2 at NODE`" and d.help == "nodes of the circuit: u, us"


def test_qualified_final_of_an_actuator_not_in_the_task():
    d = one(swap(MODES, "    minimize energy", "    final    leg2 theta 0 rad +- 1 rad\n    minimize energy"))
    assert where(d) == ("E-unknown-name", 34, 14) and d.text == "leg2"
    assert d.message == "'leg2' is not an actuator of this task"
    assert d.expected == "one of: leg" and d.help == "did you mean 'leg'?"


def test_start_on_a_circuit_node_sets_c0():
    spec = analyse(swap(MODES, "    minimize energy", "    start us 5 V\n    minimize energy"), "ok.pzs")
    task = spec.tasks["t"]
    assert [(s.signal, s.value, s.owner) for s in task.start] == [("us", 5.0, "circuit")]
    mt = mode_task(spec, task)
    assert mt.c0.tolist() == [0.0, 5.0] and mt.loads[0].x0.tolist() == [0.0, 0.0]
    # a node and an actuator state on one line, the node in mV
    spec = analyse(swap(MODES, "    minimize energy",
                        "    start theta 0.01 rad, u 500 mV\n    minimize energy"), "ok.pzs")
    mt = mode_task(spec, spec.tasks["t"])
    assert mt.c0.tolist() == [0.5, 0.0] and mt.loads[0].x0[0] == pytest.approx(0.01)


def test_start_on_a_circuit_node_in_a_wrong_unit():
    d = one(swap(MODES, "    minimize energy", "    start us 5 rad\n    minimize energy"))
    assert where(d) == ("E-dimension", 34, 16) and d.text == "rad" and d.expected == "a quantity in V"


# ---- errors only the task's actuators decide: still the semantic stage (`pzc check`) -----


def test_node_capacitance_conflicting_with_its_actuator():
    d = one(swap(MODES, "    node u\n", "    node u 2 nF\n"))
    assert where(d) == ("E-node-capacitance", 19, 5) and d.span.file == "bad.pzs"
    assert d.message == "node 'u' is declared with 2e-09 F but actuator 'leg' on it has 1e-09 F"


def test_node_without_capacitance_and_no_actuator():
    d = one(swap(MODES, "node us 1 nF", "node us"))
    assert where(d) == ("E-node-capacitance", 20, 5)
    assert d.message == ("node 'us' has no capacitance: give it one (`node us 1 nF`) or attach "
                         "an actuator with a capacitance")


def test_overdamped_loop_is_a_positioned_error():
    d = one(swap(MODES, "resistance 2 Ohm", "resistance 100 Ohm"))
    assert where(d) == ("E-overdamped", 18, 5)  # the resistance that damps the loop
    assert d.message == ("R = 100 Ohm is too large for L = 2e-07 H and Ceq = 5e-10 F: the loop is "
                         "not underdamped (needs R < 40 Ohm)")
    assert d.expected.endswith("of nodes 'u' and 'us'")


def test_overdamped_exchange_is_reported_at_the_exchange():
    """A third node with a larger capacitance: the loop u-us rings, the exchange u-ub does not."""
    src = swap(swap(MODES, "    node us 1 nF\n", "    node us 1 nF\n    node ub 1 uF\n"),
               "mode w5 hold    { }", "mode w5 hold    { exchange u ub }")
    d = one(src.replace("resistance 2 Ohm", "resistance 30 Ohm"))
    assert where(d) == ("E-overdamped", 25, 23) and d.text == "exchange u ub"
    assert "of nodes 'u' and 'ub'" in d.expected


def test_minimize_error_on_a_mode_circuit_is_a_semantic_error():
    d = one(swap(MODES, "minimize energy", "minimize error"))
    assert where(d) == ("E-circuit-form", 34, 5)
    assert "`minimize error` is not supported on circuit 'rec'" in d.message


PER_TASK_ERRORS = {
    "capacitance conflict": swap(MODES, "    node u\n", "    node u 2 nF\n"),
    "no capacitance": swap(MODES, "node us 1 nF", "node us"),
    "overdamped": swap(MODES, "resistance 2 Ohm", "resistance 100 Ohm"),
}


@pytest.mark.parametrize("name", list(PER_TASK_ERRORS))
def test_per_task_errors_have_text_and_expected(name):
    d = one(PER_TASK_ERRORS[name])
    assert d.text and d.expected


OVERDAMPED_LEVELS = swap(LEVELS, "resistance 354.3 Ohm", "resistance 5 kOhm")


def test_overdamped_level_circuit_is_a_semantic_error_at_the_resistance():
    d = one(OVERDAMPED_LEVELS)  # found by `pzc check`, not only by compile
    assert where(d) == ("E-overdamped", 12, 5) and d.span.end_column == len("    resistance 5 kOhm") + 1
    assert "5000 Ohm is too large" in d.message and "not underdamped" in d.message
    assert "R² < 4L/Ceq" in d.expected


def test_computed_level_cycle_is_reported_at_the_level_lines():
    d = one(swap(LEVELS, "after transfer from on", "after transfer from i2"))
    assert where(d) == ("E-level-cycle", 15, 5)
    assert d.message == "computed levels refer to each other in a cycle: i1, i2"
    assert "line 16: `level i2  after return from i1`" in d.help


def test_computed_level_without_actuator_capacitance_is_an_error_not_a_crash():
    d = one(LEVELS.replace("    capacitance 1 nF\n", "", 1).replace("minimize energy", "minimize switches"))
    assert where(d) == ("E-missing-field", 14, 5)  # line 15 less the capacitance line
    assert "needs the capacitance of actuator" in d.message


# ---- the command line -------------------------------------------------------------------


@pytest.mark.parametrize("source,position,caret", [
    (swap(MODES, HOLD, "    mode w5 hold    { uu = 0 V }"), "24:23", "^^"),
    (with_map("u * us"), "24:27", "^^^^^^"),
    (swap(LEVELS, "after return from i1", "after return from on"), "16:33", "^^"),
    (with_actuators("    actuator leg\n    actuator leg2\n"), "29:5", "^" * len("actuator leg2")),
], ids=["unknown-node", "non-affine", "empty-storage", "no-at"])
def test_check_cli_exit_2_with_caret(tmp_path, capsys, source, position, caret):
    bad = tmp_path / "bad.pzs"
    bad.write_text(source)
    assert main(["check", str(bad)]) == 2
    captured = capsys.readouterr()
    err = captured.err
    assert f"{bad}:{position}:" in err and "Traceback" not in err and captured.out == ""
    line = int(position.split(":")[0])
    column = int(position.split(":")[1])
    assert f"{line} | {source.splitlines()[line - 1]}" in err
    assert f"| {' ' * (column - 1)}{caret}\n" in err + "\n"


@pytest.mark.parametrize("command", ["check", "compile"])
def test_cli_per_task_error_exit_2(tmp_path, command):
    bad = tmp_path / "bad.pzs"
    bad.write_text(swap(MODES, "node us 1 nF", "node us"))
    code, out, err = run_cli(command, bad)
    assert code == 2 and "Traceback" not in err and out == ""
    assert f"{bad}:20:5: error[E-node-capacitance]: node 'us' has no capacitance" in err
    assert "20 |     node us" in err


# ---- random affine maps -----------------------------------------------------------------

NODES = ("u", "us")
VALUE_SPEC = swap(MODES, HOLD, "    mode w5 hold    { u = RHS }")
MU = RecoveryLoop(200e-9, 2.0, 1e-9, 1e-9).mu  # the loop between u (leg, 1 nF) and us


def _leaves():
    return st.one_of(
        st.sampled_from(NODES + ("supply", "mu")).map(lambda n: ("name", n)),
        st.sampled_from(["0", "0.5", "1", "2", "3.5"]).map(lambda t: ("num", t)),
        st.tuples(st.sampled_from(["0", "1", "2.5", "20"]), st.sampled_from(["V", "mV", "kV"]))
        .map(lambda p: ("volts", p)))


def _extend(children):
    return st.one_of(
        st.tuples(st.sampled_from("+-*/"), children, children).map(lambda t: ("bin", t)),
        children.map(lambda c: ("neg", c)))


EXPRS = st.recursive(_leaves(), _extend, max_leaves=6)


def render(e) -> str:
    kind, v = e
    if kind == "name" or kind == "num":
        return v
    if kind == "volts":
        return f"{v[0]} {v[1]}"
    if kind == "neg":
        return f"(-{render(v)})"
    op, a, b = v
    return f"({render(a)} {op} {render(b)})"


SCALE = {"V": 1.0, "mV": 1e-3, "kV": 1e3}


def direct(e, c: np.ndarray):
    """(value, is_voltage, affine) evaluated with numpy floats at node values c."""
    kind, v = e
    if kind == "name":
        if v in NODES:
            return np.float64(c[NODES.index(v)]), True, True
        return (np.float64(20.0), True, True) if v == "supply" else (np.float64(MU), False, True)
    if kind == "num":
        return np.float64(float(v)), False, True
    if kind == "volts":
        return np.float64(float(v[0]) * SCALE[v[1]]), True, True
    if kind == "neg":
        x, volt, ok = direct(v, c)
        return -x, volt, ok
    op, a, b = v
    (x, vx, okx), (y, vy, oky) = direct(a, c), direct(b, c)
    ok = okx and oky
    with np.errstate(all="ignore"):
        if op in "+-":
            return (x + y if op == "+" else x - y), vx or vy, ok and vx == vy
        if op == "*":
            return x * y, vx or vy, ok and not (vx and vy)
        return x / y, vx, ok and not vy and y != 0.0


def mu_in_divisor(e, below=False) -> bool:
    kind, v = e
    if kind == "name":
        return below and v == "mu"
    if kind in ("num", "volts"):
        return False
    if kind == "neg":
        return mu_in_divisor(v, below)
    op, a, b = v
    return mu_in_divisor(a, below) or mu_in_divisor(b, below or op == "/")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(expr=EXPRS, points=st.lists(st.tuples(st.floats(-25, 25), st.floats(-25, 25)), min_size=3, max_size=3))
def test_random_affine_maps_match_numpy_or_raise_positioned(expr, points):
    rhs = render(expr)
    source = VALUE_SPEC.replace("RHS", rhs)
    pts = [np.array(p) for p in points]
    evals = [direct(expr, p) for p in pts]
    affine = all(ok for _, _, ok in evals) and evals[0][1]  # affine, and a voltage
    try:
        spec = analyse(source, "rand.pzs")
        mt = mode_task(spec, spec.tasks["t"])
    except PzcError as err:
        d = err.diagnostics[0]
        if expr == ("name", "supply"):  # `u = supply` connects u to the supply: a charge mode
            assert (d.code, d.span.line) == ("E-mode-kind", 24) and "declared 'hold'" in d.message
            return
        assert d.code == "E-mode-map" and d.span.line == 24 and d.span.column >= MAP_COLUMN, rhs
        assert d.span.file == "rand.pzs" and d.message
        assert not affine or mu_in_divisor(expr), f"an affine voltage map was refused: {rhs}: {d.message}"
        return
    assert affine, f"not affine or not a voltage, but accepted: {rhs}"
    w5 = mt.modes[mt.mode_index("w5")]
    for p, (value, _, _) in zip(pts, evals):
        got = w5.A @ p + w5.b
        assert got[1] == p[1]  # us holds
        assert got[0] == pytest.approx(float(value), rel=1e-9, abs=1e-9 * (1 + np.abs(p).sum())), rhs


def test_a_mode_connecting_the_supply_must_be_a_charge_mode():
    """Only charge modes count as chargings and are drawn red: a mislabelled one would
    slip past `limit charges`."""
    d = one(swap(MODES, HOLD, "    mode w5 hold    { u = supply }"))
    assert where(d) == ("E-mode-kind", 24, 13)
    assert d.message == "mode 'w5' connects node 'u' to the supply but is declared 'hold'"
    assert d.text == "hold" and d.expected == "kind `charge` for a mode that draws on the supply"


def test_pzc_graph_reports_per_task_errors_without_a_traceback(tmp_path, capsys):
    bad = tmp_path / "over.pzs"
    bad.write_text(MODES.replace("resistance 2 Ohm", "resistance 50 Ohm"), encoding="utf-8")
    assert main(["graph", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:18:5: error[E-overdamped]" in err and "not underdamped" in err
    assert "Traceback" not in err


def test_a_level_without_unit_blames_the_missing_unit_not_an_edge():
    """`level i1 9.6` reads the next `level` as its unit and `i2` as an edge source; the
    message must name the missing unit at the keyword, as for other fields."""
    src = swap(LEVELS, "    level on  20 V\n", "    level on  20\n")
    with pytest.raises(PzcError) as info:
        analyse(src, "bad.pzs")
    d = info.value.diagnostics[0]
    assert (d.code, d.span.line, d.span.column, d.text) == ("E-syntax", 15, 5, "level")
    assert d.message == "a unit is missing before 'level'"
