"""AST -> .pzs text, so that ``parse(to_text(tree)) == tree`` (spans aside).

Used by the round-trip tests and by tools that write specs (e.g. a resolved or
rewritten spec). Expressions get the parentheses their precedence needs.
"""
from __future__ import annotations

from dataclasses import replace

from pzc.grammar import ast


def to_text(spec: ast.Spec) -> str:
    return "\n".join(block_text(b) for b in spec.blocks)


def block_text(block: ast.Block) -> str:
    body = "".join(f"    {field_text(f)}\n" for f in block.fields)
    return f"{block.kind} {block.name.text} {{\n{body}}}\n"


def number_text(n: ast.Number | ast.Num) -> str:
    return n.text or _float(n.value)


def _float(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else repr(float(x))


def unit_text(unit: ast.Unit) -> str:
    out = []
    for i, f in enumerate(unit.factors):
        power = abs(f.power) if i else f.power
        op = "" if i == 0 else ("/" if f.power < 0 else "*")
        out.append(op + f.name + ("" if power == 1 else "^" + _float(power)))
    return "".join(out)


def quantity_text(q: ast.Quantity) -> str:
    return f"{number_text(q.value)} {unit_text(q.unit)}"


def range_text(r: ast.ParamRange) -> str:
    """The four spellings of a parameter range (see ast.ParamRange)."""
    if r.percent is not None:
        return f"{quantity_text(r.nominal)} +- {number_text(r.percent)} %"
    if r.spread is not None:
        return f"{quantity_text(r.nominal)} +- {quantity_text(r.spread)}"
    lo = number_text(r.lo.value) if r.shared_unit else quantity_text(r.lo)
    bounds = f"{lo} .. {quantity_text(r.hi)}"
    return f"{quantity_text(r.nominal)} in {bounds}" if r.nominal is not None else bounds


def array_text(a: ast.Array) -> str:
    items = (array_text(x) if isinstance(x, ast.Array) else number_text(x) for x in a.items)
    return "[" + ", ".join(items) + "]"


def field_text(f: ast.Field) -> str:
    v = f.value
    if f.key == "edge":
        return f"{v.source.text} -> {v.target.text} {v.kind.text}"
    if f.key == "transfer":
        return "transfer " + expr_text(v)
    if f.key == "output":
        return "output " + unit_text(v)
    if f.key in ("A", "B"):
        return f"{f.key} {array_text(v)}"
    if f.key == "states":
        return "states " + ", ".join(f"{d.name.text} {unit_text(d.unit)}" for d in v)
    if f.key == "start":
        return "start " + ", ".join(
            (f"{i.owner.text} " if i.owner is not None else "") + f"{i.signal.text} {quantity_text(i.value)}"
            + (f" +- {quantity_text(i.spread)}" if i.spread is not None else "")
            for i in v)
    if f.key == "family":
        return "family { " + "; ".join(
            [(f"{i.owner.text} " if i.owner is not None else "") + f"{i.signal.text} {range_text(i.bounds)}"
             for i in v.items]
            + (["margin " + ", ".join((f"{m.owner.text} " if m.owner is not None else "")
                                      + f"{m.signal.text} {quantity_text(m.value)}" for m in v.margins)]
               if v.margins else [])) + " }"
    if f.key == "sensor":
        owner = f"{v.owner.text} " if v.owner is not None else ""
        return f"sensor {owner}{v.signal.text} {quantity_text(v.noise)}"
    if f.key in ("measurements", "updates", "montecarlo"):
        return f"{f.key} {number_text(v)}"
    if f.key == "delay":
        return "delay " + (quantity_text(v) if isinstance(v, ast.Quantity) else number_text(v))
    if f.key == "level" and isinstance(v, ast.ComputedLevel):
        return f"level {v.name.text} after {v.action.text} from {v.source.text}"
    if f.key == "level":
        return f"level {v.name.text} {quantity_text(v.voltage)}"
    if f.key == "final":
        owner = f"{v.owner.text} " if v.owner is not None else ""
        tol = f" +- {quantity_text(v.tolerance)}" if v.tolerance is not None else ""
        return f"final {owner}{v.signal.text} {quantity_text(v.target)}{tol}"
    if f.key == "weight":
        owner = f"{v.owner.text} " if v.owner is not None else ""
        return f"weight {owner}{v.signal.text} {quantity_text(v.value)}".rstrip()
    if f.key == "robust":
        return "robust" + "".join(
            (" " if i == 0 else ", ") + f"{s.name.text} {number_text(s.value)}"
            for i, s in enumerate(v.settings))
    if f.key == "window":
        return f"window {range_text(replace(v, nominal=None))}"
    if isinstance(v, ast.ParamRange):
        return f"{f.key} {range_text(v)}"
    if isinstance(v, ast.GroupDecl):
        return f"{f.key} " + ", ".join(
            f"{p.name.text} " + (quantity_text(p.value) if isinstance(p.value, ast.Quantity)
                                 else number_text(p.value)) for p in v.pairs)
    if f.key == "move":
        return "move " + ", ".join(n.text for n in v)
    if f.key == "converter":
        return f"converter {number_text(v)} %"
    if f.key == "node":
        cap = f" {quantity_text(v.capacitance)}" if v.capacitance is not None else ""
        return f"node {v.name.text}{cap}"
    if f.key == "mode":
        body = ", ".join(map(_stmt_text, v.statements))
        return f"mode {v.name.text} {v.kind.text} {{ {body} }}" if body else f"mode {v.name.text} {v.kind.text} {{ }}"
    if f.key == "next":
        return f"next {v.source.text} -> " + ", ".join(t.text for t in v.targets)
    if f.key == "actuator" and isinstance(v, ast.ActuatorRef):
        return f"actuator {v.name.text}" + (f" at {v.node.text}" if v.node is not None else "")
    if f.key == "disturbance":
        if v.what == "offset":
            return f"disturbance offset {quantity_text(v.value)}"
        if v.what == "seed":
            return f"disturbance seed {number_text(v.value)}"
        return "disturbance noise " + ", ".join(f"{i.signal.text} {quantity_text(i.value)}" for i in v.value)
    if isinstance(v, ast.FinalObjective):
        return f"{f.key} final {v.node.text}"
    if f.key == "limit":
        return f"limit {v.what.text} {number_text(v.count)}"
    if f.key == "steps":
        return f"steps {number_text(v)}"
    if isinstance(v, ast.Name):  # actuator, circuit, initial, minimize
        return f"{f.key} {v.text}"
    return f"{f.key} {quantity_text(v)}"


def _stmt_text(s) -> str:
    if isinstance(s, ast.Exchange):
        return f"exchange {s.source.text} {s.target.text}"
    return f"{s.target.text} = {expr_text(s.expr)}"


# ---- expressions: precedence 1 sum, 2 product, 3 unary, 4 power, 5 atom -----------

_PREC = {"+": 1, "-": 1, "*": 2, "/": 2}


def _prec(e: ast.Expr) -> int:
    if isinstance(e, ast.BinOp):
        return _PREC[e.op]
    if isinstance(e, ast.Neg):
        return 3
    if isinstance(e, ast.Pow):
        return 4
    return 5


def _wrap(e: ast.Expr, minimum: int) -> str:
    text = expr_text(e)
    return f"({text})" if _prec(e) < minimum else text


def expr_text(e: ast.Expr) -> str:
    if isinstance(e, ast.Num):
        return number_text(e)
    if isinstance(e, ast.Var):
        return e.name
    if isinstance(e, ast.Volts):
        return f"{number_text(e.value)} {e.unit}"
    if isinstance(e, ast.Neg):
        return "-" + _wrap(e.operand, 3)
    if isinstance(e, ast.Pow):
        return _wrap(e.base, 5) + "^" + _wrap(e.exponent, 3)
    p = _PREC[e.op]
    # left-associative: the right operand needs a strictly higher precedence
    return f"{_wrap(e.left, p)} {e.op} {_wrap(e.right, p + 1)}"
