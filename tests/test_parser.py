"""Parser: the BRIEF example, spans, the printer round trip, robustness to mutations."""
import string

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pzc.semantic.analyser import analyse
from pzc.diagnostics import PzcError
from pzc.grammar import ast
from pzc.grammar.parser import parse
from pzc.grammar.printer import _float, to_text
from pzc.grammar.syntax_errors import BLOCK_KEYWORDS

BRIEF = """\
# Thesis Table 2.1, simulation system
actuator leg {
    inertia     1.4e-12 kg*m^2
    damping     3.4e-11 N*m*s/rad
    stiffness   3.2e-6 N*m/rad
    gain        8e-8 N*m/V
    capacitance 1 nF
    leakage     3 GOhm
}

# Thesis eq 2.15: identified transfer function, output in strain-gauge volts
actuator bimorph {
    transfer    64151 / (s^2 + 14*s + 40350)
    output      V
    capacitance 1 nF
}

# Thesis section 4.4: already discrete
actuator joint {
    A      [[0.984, 9.795e-5], [-270.343, 0.955]]
    B      [1.273e-4, 2.527]
    sample 0.1 ms
    states theta rad, omega rad/s
}

circuit onoff {
    supply 20 V
    level off 0 V
    level on  20 V
    off -> on   charge          # a 'charge' edge draws energy from the supply
    on  -> off  drain
}

task step {
    actuator leg
    circuit  onoff
    sample   0.1 ms
    horizon  2 ms               # or: steps 20
    start    theta 0 rad, omega 0 rad/s
    final    theta 0.3 rad +- 0.03 rad
    final    omega 0 rad/s +- 50 rad/s
    minimize energy             # capacitive switching + resistive holding energy
}
"""


def test_brief_blocks_and_fields():
    spec = parse(BRIEF, "brief.pzs")
    assert [(b.kind, b.name.text) for b in spec.blocks] == [
        ("actuator", "leg"), ("actuator", "bimorph"), ("actuator", "joint"),
        ("circuit", "onoff"), ("task", "step")]
    task = spec.blocks[-1]
    assert [f.key for f in task.fields] == [
        "actuator", "circuit", "sample", "horizon", "start", "final", "final", "minimize"]


def test_spans_point_at_the_text():
    spec = parse(BRIEF, "brief.pzs")
    leg = spec.blocks[0]
    assert (leg.span.line, leg.span.column, leg.span.end_line) == (2, 1, 9)
    stiff = leg.get("stiffness")
    assert (stiff.span.line, stiff.span.column) == (5, 5)
    assert (stiff.value.value.span.column, stiff.value.unit.span.column) == (17, 24)
    edge = spec.blocks[3].all("edge")[0]
    assert (edge.span.line, edge.value.kind.span.column) == (30, 17)


def test_semicolons_and_one_line_blocks():
    text = "circuit c { supply 5 V; level a 0 V; level b 5 V; a -> b charge; b -> a drain }"
    block = parse(text).blocks[0]
    assert [f.key for f in block.fields] == ["supply", "level", "level", "edge", "edge"]


@pytest.mark.parametrize("text,value", [("1e-12", 1e-12), ("3.4e-11", 3.4e-11), ("64151", 64151.0),
                                        (".5", 0.5), ("-270.343", -270.343)])
def test_number_forms(text, value):
    spec = parse(f"actuator a {{ A [[{text}]] }}")
    assert spec.blocks[0].get("A").value.items[0].items[0].value == value


def test_expression_precedence():
    spec = parse("actuator a { transfer 1.9656e4 / (s^2 + 2*0.0547*1766.4*s + 1766.4^2) output V }")
    expr = spec.blocks[0].get("transfer").value
    assert isinstance(expr, ast.BinOp) and expr.op == "/"
    assert isinstance(expr.right, ast.BinOp) and expr.right.op == "+"


def test_round_trip_brief():
    tree = parse(BRIEF)
    assert parse(to_text(tree)) == tree


# ---- hypothesis: random valid trees round-trip through the printer -----------------

KEYWORDS = ({k for ks in BLOCK_KEYWORDS.values() for k in ks} | {"actuator", "circuit", "task", "power", "gait"}
            | {"after", "from", "at", "exchange", "offset", "noise", "seed", "in"})
UNITS = ["V", "mV", "s", "ms", "us", "nF", "F", "Ohm", "GOhm", "kOhm", "rad", "kg", "m", "N", "uJ"]

names = st.text(string.ascii_letters + "_", min_size=1, max_size=6).filter(
    lambda s: s not in KEYWORDS).map(ast.Name)
floats = st.floats(min_value=0, max_value=1e6, allow_nan=False, allow_infinity=False)
numbers = st.builds(lambda x, neg: ast.Number(-x if neg else x, ("-" if neg else "") + _float(x)),
                    floats, st.booleans())
factors = st.builds(ast.UnitFactor, st.sampled_from(UNITS), st.sampled_from([1, 2, 3, -1, -2]))
unit_s = st.lists(factors, min_size=1, max_size=3).map(lambda fs: ast.Unit(tuple(fs)))
quantities = st.builds(ast.Quantity, numbers, unit_s)
exprs = st.recursive(
    st.one_of(floats.map(lambda x: ast.Num(x, _float(x))), st.just(ast.Var("s")),
              st.builds(lambda x, u: ast.Volts(ast.Num(x, _float(x)), u), floats, st.sampled_from(UNITS)),
              names.map(lambda n: ast.Var(n.text))),
    lambda sub: st.one_of(
        st.builds(ast.BinOp, st.sampled_from("+-*/"), sub, sub),
        st.builds(ast.Neg, sub),
        st.builds(ast.Pow, sub, st.integers(0, 4).map(lambda k: ast.Num(k, str(k))))),
    max_leaves=8)
arrays = st.recursive(st.lists(numbers, max_size=3).map(lambda xs: ast.Array(tuple(xs))),
                      lambda sub: st.lists(sub, min_size=1, max_size=3).map(lambda xs: ast.Array(tuple(xs))),
                      max_leaves=6)


def fld(key, value):
    return st.builds(ast.Field, st.just(key), value)


positive = st.floats(min_value=0, max_value=1e6, allow_nan=False, allow_infinity=False).map(
    lambda x: ast.Number(x, _float(x)))
ranges = st.one_of(
    st.builds(lambda q, p: ast.ParamRange(nominal=q, percent=p), quantities, positive),
    st.builds(lambda q, d: ast.ParamRange(nominal=q, spread=d), quantities, quantities),
    st.builds(lambda lo, hi, q: ast.ParamRange(nominal=q, lo=lo, hi=hi), quantities, quantities,
              st.none() | quantities),
    st.builds(lambda lo, hi, q: ast.ParamRange(nominal=q, lo=ast.Quantity(lo, hi.unit), hi=hi,
                                               shared_unit=True),
              positive, quantities, st.none() | quantities))


ACT = st.one_of(
    *[fld(k, quantities) for k in ("inertia", "damping", "stiffness", "gain", "capacitance",
                                   "leakage", "sample")],
    *[fld(k, ranges) for k in ("inertia", "damping", "stiffness", "gain", "capacitance")],
    fld("transfer", exprs), fld("output", unit_s), fld("A", arrays), fld("B", arrays),
    fld("states", st.lists(st.builds(ast.StateDecl, names, unit_s), min_size=1, max_size=3).map(tuple)))
CIRC = st.one_of(
    fld("supply", quantities), fld("level", st.builds(ast.LevelDecl, names, quantities)),
    fld("edge", st.builds(ast.EdgeDecl, names, names, names)), fld("initial", names),
    *[fld(k, quantities) for k in ("storage", "inductance", "resistance", "diode")],
    fld("level", st.builds(ast.ComputedLevel, names, names, names)),
    fld("node", st.builds(ast.NodeDecl, names, st.none() | quantities)),
    fld("mode", st.builds(ast.ModeDecl, names, names, st.lists(st.one_of(
        st.builds(ast.Assign, names, exprs), st.builds(ast.Exchange, names, names)),
        max_size=3).map(tuple))),
    fld("next", st.builds(ast.NextDecl, names, st.lists(names, min_size=1, max_size=3).map(tuple))))
TASK = st.one_of(
    fld("actuator", st.builds(ast.ActuatorRef, names, st.none() | names)),
    fld("circuit", names), fld("sample", quantities),
    fld("horizon", quantities), fld("steps", numbers), fld("minimize", names),
    fld("minimize", st.builds(ast.FinalObjective, names)),
    fld("maximize", st.builds(ast.FinalObjective, names)), fld("energy", names),
    fld("disturbance", st.one_of(
        st.builds(ast.DisturbanceDecl, st.just("offset"), quantities),
        st.builds(ast.DisturbanceDecl, st.just("seed"), numbers),
        st.builds(ast.DisturbanceDecl, st.just("noise"), st.lists(
            st.builds(ast.StartItem, names, quantities), min_size=1, max_size=3).map(tuple)))),
    fld("start", st.lists(st.builds(ast.StartItem, names, quantities, owner=st.none() | names,
                                    spread=st.none() | quantities),
                          min_size=1, max_size=3).map(tuple)),
    fld("sensor", st.builds(ast.SensorDecl, names, quantities, owner=st.none() | names)),
    *[fld(k, numbers) for k in ("measurements", "updates", "montecarlo")],
    fld("delay", quantities | numbers),
    fld("final", st.builds(ast.FinalDecl, names, quantities, st.none() | quantities,
                           owner=st.none() | names)),
    fld("weight", st.builds(ast.WeightDecl, names,
                            quantities | st.builds(ast.Quantity, numbers, st.just(ast.Unit(()))),
                            owner=st.none() | names)),
    fld("robust", st.builds(ast.RobustDecl, st.lists(st.builds(ast.Setting, names, numbers),
                                                     max_size=3).map(tuple))),
    fld("limit", st.builds(ast.LimitDecl, names, numbers)))


POWER = st.one_of(
    *[fld(k, quantities) for k in ("storage", "loss", "load", "light")],
    fld("window", st.builds(lambda lo, hi: ast.ParamRange(lo=lo, hi=hi), quantities, quantities)),
    *[fld(k, st.builds(ast.GroupDecl, st.lists(st.builds(ast.Pair, names, quantities | numbers),
                                               min_size=1, max_size=3).map(tuple)))
      for k in ("solar", "battery", "gait")],
    fld("converter", positive))


def blocks(kind, field_strategy):
    return st.builds(lambda n, fs: ast.Block(kind, n, tuple(fs)), names,
                     st.lists(field_strategy, max_size=8))


GAIT = st.one_of(fld("power", names), *[fld(k, quantities) for k in ("rate", "length")],
                 fld("move", st.lists(names, min_size=1, max_size=3).map(tuple)))
specs = st.lists(st.one_of(blocks("actuator", ACT), blocks("circuit", CIRC), blocks("task", TASK),
                           blocks("power", POWER), blocks("gait", GAIT)),
                 max_size=4).map(lambda bs: ast.Spec(tuple(bs)))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(specs)
def test_printer_round_trip(tree):
    text = to_text(tree)
    assert parse(text) == tree, text


# ---- hypothesis: mutations never give anything but a PzcError -----------------------

CHARS = "{}[]()#,;^*/+-.0123456789 \n\teEsAVxyz>±µ$"


@settings(max_examples=400, deadline=None)
@given(st.integers(0, len(BRIEF) - 1), st.sampled_from(["delete", "insert"]), st.sampled_from(CHARS))
def test_mutations_only_raise_pzc_error(pos, op, char):
    text = BRIEF[:pos] + BRIEF[pos + 1:] if op == "delete" else BRIEF[:pos] + char + BRIEF[pos:]
    try:
        analyse(text, "m.pzs")
    except PzcError as err:
        assert err.diagnostics and all(d.span.line >= 1 for d in err.diagnostics)


UNITS_WIDE = UNITS + ["degC", "deg", "Hz", "rad", "bogus", "A"]
SIGNALS = st.sampled_from(["theta", "omega", "y", "ydot", "x", "thetta"])


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(specs)
def test_analyse_of_any_printed_tree_only_raises_pzc_error(tree):
    try:
        analyse(to_text(tree), "r.pzs")
    except PzcError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(UNITS_WIDE), st.sampled_from(UNITS_WIDE), SIGNALS, floats, floats,
       st.sampled_from(["horizon 2 ms", "horizon 0.35 ms", "steps 3", "steps 0", "horizon -1 s"]),
       exprs)
def test_analyse_of_plausible_specs_only_raises_pzc_error(u1, u2, sig, a, b, horizon, expr):
    from pzc.grammar.printer import expr_text
    text = f"""actuator p {{ transfer {expr_text(expr)} output {u1} capacitance {a} {u2} }}
    circuit c {{ supply {b} {u1} level lo 0 V level hi {a} V lo -> hi charge }}
    task t {{ actuator p circuit c sample 0.1 {u2} {horizon} start {sig} {a} {u1}
             final {sig} {b} {u1} +- {a} {u2} minimize energy }}"""
    try:
        analyse(text, "p.pzs")
    except PzcError:
        pass
