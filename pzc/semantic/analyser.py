"""AST -> semantic model: resolve names, check and convert units, check every rule.

All problems of this stage are collected in a :class:`DiagnosticSink` and raised
together as one :class:`PzcError`, so a user fixes a file in one pass. Values in the
resulting :class:`pzc.semantic.model.Spec` are SI floats. The rules are listed in
``docs/language.md``.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from pzc.semantic.circuits import CircuitChecks
from pzc.semantic.power import GaitChecks, PowerChecks
from pzc.semantic.sensing import SensingChecks
from pzc.semantic.uncertain import UncertainChecks
from pzc.semantic import model, units
from pzc.semantic.signals import signal_infos
from pzc.diagnostics import NO_SPAN, DiagnosticSink, PzcError, Span, suggest
from pzc.grammar import ast
from pzc.grammar.parser import parse
from pzc.grammar.source import check_size
from pzc.codes import Code

PHYSICAL = {"inertia": "kg*m^2", "damping": "N*m*s/rad", "stiffness": "N*m/rad", "gain": "N*m/V"}
TRANSFER = ("transfer", "output")
DISCRETE = ("A", "B", "sample", "states")
ELECTRICAL = {"capacitance": "F", "leakage": "Ohm"}
FORMS = {"physical": tuple(PHYSICAL), "transfer": TRANSFER, "discrete": DISCRETE}
FIELD_HINT = {**PHYSICAL, **ELECTRICAL, "sample": "ms", "output": "", "transfer": "",
              "A": "", "B": "", "states": ""}
MAX_POWER = 32  # |exponent| allowed in a transfer expression
# Horizon limit, checked before anything is allocated: 10x the longest example (200 steps),
# above the 1,280-step rows of the formulation benchmarks (benchmarks/onoff_scaling.py
# --steps); build times at the limit are in docs/reliability.md.
MAX_STEPS = 2000
# Magnitudes of quantities in SI units: products of a few such values (energies, powers,
# discretised dynamics) stay far from float overflow (1e308) and underflow (1e-308).
SI_MIN, SI_MAX = 1e-30, 1e30


def in_computed_range(value: float) -> bool:
    """Zero, or a magnitude within SI_MIN..SI_MAX (quantities in SI units and plain numbers)."""
    return value == 0 or SI_MIN <= abs(value) <= SI_MAX


def analyse(source: str, file: str = "<input>") -> model.Spec:
    """Parse and check a .pzs source; raise PzcError with every problem found."""
    check_size(source, file)
    tree = parse(source, file)
    return Analyser(source, file).spec(tree)


# ---- rational expressions in s (thesis eqs 2.15, 2.16) -----------------------------


class _TransferError(Exception):
    def __init__(self, message: str, node, expected: str = "", help: str = ""):
        super().__init__(message)
        self.node, self.expected, self.help = node, expected, help


def reachable_from(start: str, edges) -> set[str]:
    """``start`` and every level a path of ``edges`` (``source -> target``) leads to. A
    plain graph search rather than networkx, whose import would be a third of a ``pzc
    check`` (docs/performance.md)."""
    successors: dict[str, list[str]] = {}
    for e in edges:
        successors.setdefault(e.source, []).append(e.target)
    reach, todo = {start}, [start]
    while todo:
        for target in successors.get(todo.pop(), ()):
            if target not in reach:
                reach.add(target)
                todo.append(target)
    return reach


def _trim(p: np.ndarray) -> np.ndarray:
    nz = np.flatnonzero(p)
    return p[nz[0]:] if nz.size else np.zeros(1)


def _is_zero(p: np.ndarray) -> bool:
    return not np.any(p)


def rational(expr: ast.Expr) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate an expression in s to (num, den) polynomials, highest power first."""
    if isinstance(expr, ast.Num):
        return np.array([expr.value]), np.ones(1)
    if isinstance(expr, ast.Var):
        if expr.name != "s":
            raise _TransferError(f"unknown variable '{expr.name}' in a transfer function",
                                 expr, expected="the Laplace variable s or a number")
        return np.array([1.0, 0.0]), np.ones(1)
    if isinstance(expr, ast.Volts):
        raise _TransferError(f"a quantity ('{expr.value.text} {expr.unit}') in a transfer function",
                             expr, expected="plain numbers and s",
                             help="transfer functions are written without units; "
                             "for `3 s` write `3*s`")
    if isinstance(expr, ast.Neg):
        n, d = rational(expr.operand)
        return -n, d
    if isinstance(expr, ast.Pow):
        return _power(expr)
    return _binop(expr)


def _binop(expr: ast.BinOp):
    (n1, d1), (n2, d2) = rational(expr.left), rational(expr.right)
    if expr.op == "+":
        return np.polyadd(np.polymul(n1, d2), np.polymul(n2, d1)), np.polymul(d1, d2)
    if expr.op == "-":
        return np.polysub(np.polymul(n1, d2), np.polymul(n2, d1)), np.polymul(d1, d2)
    if expr.op == "*":
        return np.polymul(n1, n2), np.polymul(d1, d2)
    if _is_zero(_trim(n2)):
        raise _TransferError("division by zero in the transfer function", expr.right,
                             expected="a nonzero divisor")
    return np.polymul(n1, d2), np.polymul(d1, n2)


def _power(expr: ast.Pow):
    en, ed = (_trim(p) for p in rational(expr.exponent))
    if len(en) > 1 or len(ed) > 1:
        raise _TransferError("s cannot appear in an exponent", expr.exponent,
                             expected="an integer exponent, e.g. s^2")
    value = en[0] / ed[0]
    if not float(value).is_integer() or abs(value) > MAX_POWER:
        raise _TransferError(f"exponent {value:g} is not a small integer", expr.exponent,
                             expected=f"an integer exponent between -{MAX_POWER} and {MAX_POWER}")
    n, d = rational(expr.base)
    k = int(value)
    if k < 0:
        if _is_zero(_trim(n)):
            raise _TransferError("zero raised to a negative power", expr, expected="a nonzero base")
        n, d, k = d, n, -k
    num, den = np.ones(1), np.ones(1)
    for _ in range(k):
        num, den = np.polymul(num, n), np.polymul(den, d)
    return num, den


# ---- the analyser ------------------------------------------------------------------


def _words(items) -> str:
    items = list(items)
    return ", ".join(items[:-1]) + " or " + items[-1] if len(items) > 1 else "".join(items)


class Analyser(CircuitChecks, UncertainChecks, SensingChecks, PowerChecks, GaitChecks):
    """Checks one parsed file; every ``_x`` method reports into ``self.sink``."""

    def __init__(self, source: str, file: str):
        self.source, self.file = source, file
        self.sink = DiagnosticSink()
        self.lines = source.split("\n")  # the parser counts lines by \n only

    # -- helpers ----------------------------------------------------------------------
    def text(self, span: Span) -> str:
        """The source text of a span (first line only), for Diagnostic.text."""
        if not (0 < span.line <= len(self.lines)):
            return ""
        line = self.lines[span.line - 1]
        end = span.end_column - 1 if span.end_line == span.line else len(line)
        return line[span.column - 1:end]

    def error(self, code: Code, message: str, span: Span, **kw) -> None:
        kw.setdefault("text", self.text(span))
        self.sink.error(code, message, span, **kw)

    def si(self, quantity: ast.Quantity, unit: str, what: str = "this value") -> Optional[float]:
        """Quantity -> SI float, or None after reporting a unit problem."""
        try:
            value = units.to_si(quantity, unit, what)
        except PzcError as err:
            self.sink.items.extend(err.diagnostics)
            return None
        if not math.isfinite(value):
            self.error(Code.NUMBER, "the value is not a finite number", quantity.value.span,
                       expected="a finite number")
            return None
        if not in_computed_range(value):
            self.error(Code.NUMBER, f"{what} is {value:.3g} {unit}, outside the range pzc computes with",
                       quantity.span, expected=f"zero or a magnitude between {SI_MIN:g} and {SI_MAX:g} {unit}",
                       help="check the unit prefix and the exponent")
            return None
        return value

    def plain(self, number: ast.Number, what: str) -> Optional[float]:
        """A plain number (a count, a percentage, an exponent) in the same finite range as
        every quantity (SI_MIN..SI_MAX or zero), or None after reporting it."""
        value = float(number.value)
        if not math.isfinite(value) or not in_computed_range(value):
            self.error(Code.NUMBER, f"{what} is {number.text}, outside the range pzc computes with",
                       number.span, expected=f"zero or a magnitude between {SI_MIN:g} and {SI_MAX:g}",
                       help="check the exponent")
            return None
        return value

    def positive(self, quantity: ast.Quantity, unit: str, what: str, strict=True) -> Optional[float]:
        value = self.si(quantity, unit, what)
        if value is not None and (value <= 0 if strict else value < 0):
            word = "positive" if strict else "zero or positive"
            self.error(Code.SIGN, f"{what} must be {word}", quantity.span,
                       expected=f"a {word} quantity in {unit}")
            return None
        return value

    def single_fields(self, block: ast.Block, repeatable=()) -> dict[str, ast.Field]:
        """First field of each key; later duplicates of non-repeatable keys are errors."""
        seen: dict[str, ast.Field] = {}
        for f in block.fields:
            if f.key in seen and f.key not in repeatable:
                self.error(Code.DUPLICATE, f"'{f.key}' is given twice in {block.kind} '{block.name.text}'",
                           f.key_span, expected="each field at most once",
                           help=f"the first '{f.key}' is at line {seen[f.key].span.line}; remove one")
            seen.setdefault(f.key, f)
        return seen

    # -- the file -------------------------------------------------------------------
    def spec(self, tree: ast.Spec) -> model.Spec:
        blocks = {kind: self.unique_blocks(tree, kind) for kind in ast.BLOCK_KINDS}
        self.declared = {kind: tuple(b) for kind, b in blocks.items()}
        actuators = self.build(blocks["actuator"], self.actuator)
        circuits = self.build(blocks["circuit"], self.circuit)
        self.actuators, self.circuits = actuators, circuits
        tasks = self.build(blocks["task"], self.task)
        self.powers = self.build(blocks["power"], self.power)
        self.tasks_declared = blocks["task"]  # a gait may name a task whose own check failed
        gaits = self.build(blocks["gait"], self.gait)
        self.sink.items.sort(key=lambda d: (d.span.line, d.span.column))  # reading order
        self.sink.raise_if_any()
        return model.Spec(self.file, self.source, actuators, circuits, tasks, powers=self.powers,
                          gaits=gaits)

    def unique_blocks(self, tree: ast.Spec, kind: str) -> dict[str, ast.Block]:
        found: dict[str, ast.Block] = {}
        for block in tree.blocks:
            if block.kind != kind:
                continue
            if block.name.text in found:
                first = found[block.name.text]
                self.error(Code.DUPLICATE, f"{kind} '{block.name.text}' is declared twice",
                           block.name.span, expected=f"a unique {kind} name",
                           help=f"the first '{block.name.text}' is at line {first.span.line}; rename one")
                continue
            found[block.name.text] = block
        return found

    def build(self, blocks: dict, check) -> dict:
        """Check each block; keep only those that came through without errors."""
        out = {}
        for name, block in blocks.items():
            before = len(self.sink.items)
            result = check(block)
            if result is not None and len(self.sink.items) == before:
                out[name] = result
        return out

    # -- actuators --------------------------------------------------------------------
    def actuator(self, block: ast.Block) -> Optional[model.Actuator]:
        fields = self.single_fields(block)
        form = self.actuator_form(block)
        if form is None:
            return None
        missing = [k for k in FORMS[form] if k not in fields]
        for key in missing:
            hint = FIELD_HINT.get(key, "")
            self.error(Code.MISSING_FIELD, f"{form} actuator '{block.name.text}' has no '{key}'",
                       block.name.span, expected="the fields " + ", ".join(FORMS[form]),
                       help=f"add a line `{key} <value>{' ' + hint if hint else ''}`")
        if missing:
            return None
        electrical = self.electrical(fields)
        make = {"physical": self.physical, "transfer": self.transfer, "discrete": self.discrete}[form]
        return make(block, fields, electrical)

    def actuator_form(self, block: ast.Block) -> Optional[str]:
        """The form named by the first model field; fields of other forms are errors."""
        form, first = None, None
        for f in block.fields:
            f_form = next((k for k, keys in FORMS.items() if f.key in keys), None)
            if f_form is None:
                continue
            if form is None:
                form, first = f_form, f
            elif f_form != form:
                self.error(Code.ACTUATOR_FORM, f"'{f.key}' belongs to a {f_form} actuator, but "
                           f"'{block.name.text}' is a {form} actuator (it has '{first.key}')",
                           f.key_span, expected=f"fields of a {form} actuator: {_words(FORMS[form])}",
                           help="an actuator is described in one way only; remove one of the two")
        if form is None:
            self.error(Code.MISSING_FIELD, f"actuator '{block.name.text}' has no model",
                       block.name.span,
                       expected="inertia/damping/stiffness/gain, or transfer/output, or A/B/sample/states",
                       help="e.g. `transfer 64151 / (s^2 + 14*s + 40350)` with `output V`")
        return form

    def electrical(self, fields) -> model.Electrical:
        cap = leak = None
        for key in ELECTRICAL:
            if key in fields and isinstance(fields[key].value, ast.ParamRange):
                self.field_value(fields[key], ELECTRICAL[key])  # reports: no ranges here
                return model.Electrical(None, None)
        if "capacitance" in fields:
            cap = self.positive(fields["capacitance"].value, "F", "capacitance")
        if "leakage" in fields:
            leak = self.positive(fields["leakage"].value, "Ohm", "leakage resistance")
        span = fields["capacitance"].span if "capacitance" in fields else Span(self.file, 0, 0, 0, 0)
        return model.Electrical(cap, leak, span)

    def physical(self, block, fields, electrical) -> Optional[model.PhysicalActuator]:
        """J θ'' + b θ' + k θ = G u (thesis eq 2.1)."""
        found = {k: self.field_value(fields[k], unit) for k, unit in PHYSICAL.items()}
        v = {k: nominal for k, (nominal, _) in found.items()}
        ranges = tuple(r for _, r in found.values() if r is not None)
        if v["inertia"] is not None and v["inertia"] <= 0:
            self.error(Code.SIGN, "inertia must be positive", fields["inertia"].value.span,
                       expected="a positive quantity in kg*m^2")
            return None
        if v["gain"] == 0:
            self.error(Code.ZERO_GAIN, "gain is zero: the input cannot move the actuator",
                       fields["gain"].value.span, expected="a nonzero quantity in N*m/V")
            return None
        if any(x is None for x in v.values()):
            return None
        return model.PhysicalActuator(block.name.text, electrical=electrical, span=block.span,
                                      ranges=ranges, **v)

    def transfer(self, block, fields, electrical) -> Optional[model.TransferActuator]:
        """y/u = num/den (thesis eqs 2.15, 2.16), den made monic, output unit in SI."""
        expr = fields["transfer"].value
        try:
            num, den = (_trim(p) for p in rational(expr))
        except _TransferError as err:
            self.error(Code.TRANSFER, str(err), err.node.span, expected=err.expected, help=err.help)
            return None
        if not self.proper(expr, num, den):
            return None
        out_unit = self.unit(fields["output"].value)
        if out_unit is None:
            return None
        num = num / den[0] * units.si_factor(out_unit)
        den = den / den[0]
        if not max(np.max(np.abs(num)), np.max(np.abs(den))) <= SI_MAX:  # e.g. 1e308 or 1e-300*s^2
            self.error(Code.TRANSFER, "the transfer function's coefficients (denominator made monic) "
                       f"exceed {SI_MAX:g}", expr.span, expected=f"coefficients within ±{SI_MAX:g} "
                       "once the leading denominator coefficient is 1", help="check the exponents")
            return None
        return model.TransferActuator(block.name.text, tuple(map(float, num)), tuple(map(float, den)),
                                      units.si_text(out_unit), electrical, block.span)

    def proper(self, expr, num, den) -> bool:
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            self.error(Code.TRANSFER, "the transfer function has non-finite coefficients", expr.span,
                       expected="finite coefficients")
            return False
        if _is_zero(num):
            self.error(Code.TRANSFER, "the numerator is zero: the input does not move the output",
                       expr.span, expected="a nonzero numerator")
            return False
        dn, dd = len(num) - 1, len(den) - 1
        if dn >= dd:
            kind = "biproper" if dn == dd else "not proper"
            self.error(Code.TRANSFER, f"the transfer function is {kind} (numerator degree {dn}, "
                       f"denominator degree {dd})", expr.span,
                       expected="a strictly proper transfer function (numerator degree < denominator degree)",
                       help="the final output would depend on the input after the horizon; "
                       "lower the numerator degree")
            return False
        return True

    def unit(self, unit: ast.Unit):
        try:
            return units.resolve(unit)
        except PzcError as err:
            self.sink.items.extend(err.diagnostics)
            return None

    def discrete(self, block, fields, electrical) -> Optional[model.DiscreteActuator]:
        """x(k+1) = A x(k) + B u(k); states rescaled from their declared units to SI."""
        A = self.matrix(fields["A"].value)
        B = self.column(fields["B"].value, None if A is None else A.shape[0])
        sample = self.positive(fields["sample"].value, "s", "the sample time")
        states = self.states(fields["states"], None if A is None else A.shape[0])
        if A is None or B is None or sample is None or states is None:
            return None
        scale = np.array([f for _, f in states])
        A_si = A * scale[:, None] / scale[None, :]
        infos = tuple(info for info, _ in states)
        return model.DiscreteActuator(block.name.text, tuple(map(tuple, A_si.tolist())),
                                      tuple((B * scale).tolist()), sample, infos, electrical, block.span)

    def numbers(self, array: ast.Array) -> Optional[list[float]]:
        if not all(isinstance(x, ast.Number) for x in array.items):
            return None
        return [x.value for x in array.items]

    def matrix(self, array: ast.Array) -> Optional[np.ndarray]:
        rows = [self.numbers(r) if isinstance(r, ast.Array) else None for r in array.items]
        if not rows or any(r is None for r in rows):
            self.error(Code.MATRIX, "A must be a matrix: a list of rows of numbers", array.span,
                       expected="a square matrix such as [[0.98, 1e-4], [-270, 0.95]]")
            return None
        n = len(rows)
        for row, item in zip(rows, array.items):
            if len(row) != n:
                self.error(Code.MATRIX, f"A has {n} rows, but this row has {len(row)} entries",
                           item.span, expected=f"a square {n}x{n} matrix: {n} entries per row")
                return None
        return np.array(rows, dtype=float)

    def column(self, array: ast.Array, n: Optional[int]) -> Optional[np.ndarray]:
        flat = self.numbers(array)
        if flat is None:
            rows = [self.numbers(r) if isinstance(r, ast.Array) else None for r in array.items]
            if rows and all(r is not None and len(r) == 1 for r in rows):
                flat = [r[0] for r in rows]
        if not flat:
            self.error(Code.MATRIX, "B must be a vector of numbers", array.span,
                       expected="a vector such as [1.27e-4, 2.53] or a column [[1.27e-4], [2.53]]")
            return None
        if n is not None and len(flat) != n:
            self.error(Code.MATRIX, f"B has {len(flat)} entries, but A is {n}x{n}", array.span,
                       expected=f"a vector of {n} entries")
            return None
        return np.array(flat, dtype=float)

    def states(self, field: ast.Field, n: Optional[int]):
        """(SignalInfo, factor to SI) per declared state, or None after an error."""
        out, seen = [], set()
        for decl in field.value:
            if decl.name.text in seen:
                self.error(Code.DUPLICATE, f"state '{decl.name.text}' is declared twice", decl.name.span,
                           expected="distinct state names")
                return None
            seen.add(decl.name.text)
            unit = self.unit(decl.unit)
            if unit is None:
                return None
            out.append((model.SignalInfo(decl.name.text, units.si_text(unit)), units.si_factor(unit)))
        if n is not None and len(out) != n:
            self.error(Code.MATRIX, f"{len(out)} states are declared, but A is {n}x{n}", field.span,
                       expected=f"one state (name and unit) per row of A: {n} states")
            return None
        return out

    # -- circuits -----------------------------------------------------------------------
    def circuit(self, block: ast.Block):
        fields = self.single_fields(block, repeatable=("level", "edge", "node", "mode", "next"))
        supply = None
        if "supply" not in fields:
            self.error(Code.MISSING_FIELD, f"circuit '{block.name.text}' has no 'supply'", block.name.span,
                       expected="a supply voltage", help="add a line `supply 20 V`")
        else:
            supply = self.positive(fields["supply"].value, "V", "the supply voltage")
        form = self.circuit_form(block)
        comps = self.components(fields)
        if form == "modes":
            return self.mode_circuit(block, fields, supply, comps)
        if form is None:
            return None
        levels, levels_ok = self.levels(block, supply, comps)
        if levels is None:
            return None
        edges, names_ok, edges_ok = self.edges(block, levels)
        initial = self.initial(fields.get("initial"), levels)
        if initial is not None and names_ok:
            self.reachable(levels, edges, initial)
        if not (edges_ok and levels_ok) or initial is None or supply is None:
            return None
        return model.Circuit(block.name.text, supply, tuple(levels.values()), tuple(edges),
                             initial, block.span, comps)

    def levels(self, block, supply, comps) -> tuple[Optional[dict[str, model.Level]], bool]:
        """(levels by name or None when too few to go on, no problem at all)."""
        levels: dict[str, model.Level] = {}
        declared = {f.value.name.text: f.value for f in block.all("level")}
        ok = True
        for f in block.all("level"):
            decl = f.value
            if isinstance(decl, ast.ComputedLevel) and decl.name.text not in levels:
                ok &= self.computed_level(block, decl, declared, comps)
                levels[decl.name.text] = model.Level(decl.name.text, None, f.span,
                                                     (decl.action.text, decl.source.text))
                continue
            if decl.name.text in levels:
                self.error(Code.DUPLICATE, f"level '{decl.name.text}' is declared twice", decl.name.span,
                           expected="distinct level names",
                           help=f"the first '{decl.name.text}' is at line {levels[decl.name.text].span.line}")
                ok = False
                continue
            if isinstance(decl, ast.ComputedLevel):
                continue
            volts = self.si(decl.voltage, "V", f"level '{decl.name.text}'")
            if volts is None:  # keep the name so edges to it are not "unknown"
                ok, volts = False, 0.0
            elif supply is not None and volts > supply * (1 + 1e-12):
                self.error(Code.LEVEL, f"level '{decl.name.text}' ({volts:g} V) is above the supply "
                           f"({supply:g} V)", decl.voltage.span,
                           expected=f"a voltage between 0 V and the supply {supply:g} V")
                ok = False
            levels[decl.name.text] = model.Level(decl.name.text, volts, f.span)
        ok &= self.computed_levels_acyclic(levels)
        if len(levels) < 2:
            self.error(Code.LEVEL, f"circuit '{block.name.text}' has {len(levels)} level(s)",
                       block.name.span, expected="at least two levels",
                       help="e.g. `level off 0 V` and `level on 20 V`")
            return None, False
        return levels, ok

    def edges(self, block, levels) -> tuple[list[model.Edge], bool, bool]:
        """(valid edges, all end points known, no problem at all)."""
        edges, seen, ok, names_ok = [], {}, True, True
        for f in block.all("edge"):
            e: ast.EdgeDecl = f.value
            if not self.edge_ok(e, levels):
                ok = False
                names_ok &= e.source.text in levels and e.target.text in levels
                continue
            key = (e.source.text, e.target.text)
            if key in seen:
                self.error(Code.DUPLICATE, f"edge {key[0]} -> {key[1]} is declared twice", f.span,
                           expected="each edge once", help=f"the first is at line {seen[key]}")
                ok = False
                continue
            seen[key] = f.span.line
            edges.append(model.Edge(e.source.text, e.target.text, e.kind.text, f.span))
        return edges, names_ok, ok

    def edge_ok(self, e: ast.EdgeDecl, levels) -> bool:
        ok = True
        for end in (e.source, e.target):
            if end.text not in levels:
                self.error(Code.UNKNOWN_NAME, f"unknown level '{end.text}'", end.span,
                           expected="one of: " + ", ".join(levels), help=suggest(end.text, levels))
                ok = False
        if e.kind.text not in model.EDGE_KINDS:
            self.error(Code.UNKNOWN_NAME, f"unknown edge kind '{e.kind.text}'", e.kind.span,
                       expected="one of: " + ", ".join(model.EDGE_KINDS),
                       help=suggest(e.kind.text, model.EDGE_KINDS))
            ok = False
        if ok and e.source.text == e.target.text:
            self.error(Code.SELF_EDGE, f"edge from '{e.source.text}' to itself", e.span,
                       expected="an edge between two different levels",
                       help="holding a level is always allowed; remove this edge")
            ok = False
        return ok

    def initial(self, field, levels) -> Optional[str]:
        if field is None:
            fixed = [lv for lv in levels.values() if lv.voltage is not None] or list(levels.values())
            return min(fixed, key=lambda lv: lv.voltage or 0.0).name
        name = field.value
        if name.text not in levels:
            self.error(Code.UNKNOWN_NAME, f"unknown level '{name.text}'", name.span,
                       expected="one of: " + ", ".join(levels), help=suggest(name.text, levels))
            return None
        return name.text

    def reachable(self, levels, edges, initial) -> None:
        reach = reachable_from(initial, edges)
        for name, level in levels.items():
            if name not in reach:
                self.error(Code.UNREACHABLE, f"level '{name}' cannot be reached from the initial "
                           f"level '{initial}'", level.span, text=name,
                           expected=f"a path of edges from '{initial}' to '{name}'",
                           help=f"add an edge, e.g. `{initial} -> {name} charge`")

    # -- tasks --------------------------------------------------------------------------
    def task(self, block: ast.Block) -> Optional[model.Task]:
        fields = self.single_fields(block, repeatable=("start", "final", "actuator", "disturbance",
                                                       "weight", "sensor"))
        spans = {"start": block.name.span}
        drives = self.drives(block, spans)
        act = drives[0][0] if drives else None
        circ = self.reference(block, fields, "circuit", self.circuits, spans)
        sample = self.task_sample(block, fields, act, spans)
        steps = self.steps(block, fields, sample, spans)
        signals = self.task_signals(drives, circ)
        start = self.start(block, signals, spans)
        final = self.final(block, signals, spans)
        objective = self.objective(block, fields, act, circ, spans)
        sensing = self.sensing(block, fields, signals, steps, sample, spans)
        final = self.targets_and_weights(block, final, objective, signals,
                                         sensing=sensing not in (None, False))
        limit = self.limit(fields.get("limit"), spans)
        energy = self.energy_convention(fields.get("energy"), spans)
        disturbance = self.disturbance(block, signals)
        robust = self.robust(fields.get("robust"), act, spans)
        family = self.family(fields.get("family"), signals)
        resolved = drives and all(a is not None for a, _ in drives)
        if not resolved or None in (circ, sample, steps, start, final, objective, energy, disturbance) \
                or limit is False or robust is False or sensing is False or family is False \
                or not self.drives_fit(drives, circ) or not self.models_fit(drives, circ, start, sample, spans):
            return None
        drive_models = tuple(model.Drive(a.name, ref.node.text if ref.node else None, ref.span)
                             for a, ref in drives)
        return model.Task(block.name.text, act.name, circ.name, sample, steps, start, final,
                          objective, limit, spans.get("limit", Span(self.file, 0, 0, 0, 0)),
                          block.span, energy, drive_models, disturbance, robust, sensing, spans,
                          family)

    def drives(self, block, spans) -> list:
        """[(actuator model or None, ActuatorRef)] in order; reports unknown names."""
        refs = [f.value for f in block.all("actuator")]
        if not refs:
            self.error(Code.MISSING_FIELD, f"task '{block.name.text}' names no actuator", block.name.span,
                       expected="a line `actuator NAME`", help=self.name_help("actuator", ""))
            return []
        spans["actuator"] = block.all("actuator")[0].span
        out, seen = [], {}
        for ref in refs:
            if ref.name.text in seen:
                self.error(Code.DUPLICATE, f"actuator '{ref.name.text}' is attached twice", ref.span,
                           expected="each actuator block once",
                           help="declare a second actuator block for the second actuator")
                out.append((None, ref))
                continue
            seen[ref.name.text] = ref
            act = self.actuators.get(ref.name.text)
            if act is None and ref.name.text not in self.declared["actuator"]:
                self.error(Code.UNKNOWN_NAME, f"unknown actuator '{ref.name.text}'", ref.name.span,
                           expected="the name of a declared actuator",
                           help=self.name_help("actuator", ref.name.text))
            out.append((act, ref))
        return out

    def drives_fit(self, drives, circ) -> bool:
        """Several actuators or ``at NODE`` need a circuit with nodes; nodes must exist."""
        if not isinstance(circ, model.ModeCircuit):
            extra = [ref for _, ref in drives if ref.node is not None] + [ref for _, ref in drives[1:]]
            if extra:
                self.error(Code.CIRCUIT_FORM, f"circuit '{circ.name}' has fixed levels: it drives one "
                           "actuator", extra[0].span,
                           expected="one `actuator NAME` line",
                           help="attach several actuators to a circuit with nodes (`node u`, `node us`)")
                return False
            return True
        names, used, ok = [n.name for n in circ.nodes], {}, True
        for i, (act, ref) in enumerate(drives):
            node = ref.node.text if ref.node is not None else (names[0] if i == 0 else None)
            if node is None:
                self.error(Code.MISSING_FIELD, f"actuator '{ref.name.text}' is not attached to a node",
                           ref.span, expected=f"`actuator {ref.name.text} at NODE`",
                           help="nodes of the circuit: " + ", ".join(names))
                ok = False
            elif node not in names:
                self.error(Code.UNKNOWN_NAME, f"unknown node '{node}'", ref.node.span,
                           expected="one of: " + ", ".join(names), help=suggest(node, names))
                ok = False
            elif node in used:
                self.error(Code.DUPLICATE, f"node '{node}' already drives actuator '{used[node]}'",
                           ref.span, expected="one actuator per node")
                ok = False
            else:
                used[node] = ref.name.text
        return ok

    def models_fit(self, drives, circ, start, sample, spans) -> bool:
        """What only the task's combination of actuators, circuit and sample decides, checked
        here so that `pzc check` reports it: a start the model can express, a resampling
        that exists, a recovery loop that rings, node capacitances (pzc.task.from_circuit)."""
        ok = True
        for i, (act, _) in enumerate(drives):
            own = ("", act.name) if i == 0 else (act.name,)
            ok &= self.start_expressible(act, [sv for sv in start if sv.owner in own])
            ok &= self.resampling_exists(act, sample, spans.get("sample", act.span))
        if isinstance(circ, model.Circuit):
            ok &= self.recovery_loop_rings(circ, drives[0][0])
        else:
            ok &= self.mode_circuit_fits(drives, circ)
        return ok

    def start_expressible(self, act, start) -> bool:
        """A transfer function with zeros has hidden states its signals do not name
        (pzc.task.from_levels.initial_state), so it can only start at rest."""
        if not isinstance(act, model.TransferActuator) or len(np.trim_zeros(np.asarray(act.num, float), "f")) <= 1:
            return True
        moving = [sv for sv in start if sv.value != 0.0]
        for sv in moving:
            self.error(Code.START, "a transfer function with zeros can only start at rest", sv.span,
                       expected=f"`start {sv.signal} 0 ...` or no start line",
                       help=f"actuator '{act.name}' has a numerator with s: its signals do not "
                       "determine its state; give it as physical parameters or matrices to start elsewhere")
        return not moving

    def resampling_exists(self, act, sample, span) -> bool:
        """A discrete actuator run at another sample time is resampled through its
        continuous equivalent (pzc.task.discretize), which must be real."""
        if not isinstance(act, model.DiscreteActuator) or np.isclose(sample, act.sample, rtol=1e-9, atol=0.0):
            return True
        from pzc.physics.sampling import discrete_to_continuous

        try:
            discrete_to_continuous(np.array(act.A, float), np.array(act.B, float), act.sample)
        except ValueError as exc:
            self.error(Code.RESAMPLING, f"actuator '{act.name}' cannot be run at {sample:g} s: {exc}",
                       span, expected=f"the actuator's sample time {act.sample:g} s, or one its "
                       "matrices can be resampled to", help="remove the task's `sample` line or give "
                       "the matrices at the task's sample time")
            return False
        return True

    def task_signals(self, drives, circ) -> Optional[dict]:
        """{owner: {signal: SignalInfo}}: "" is the first actuator, "circuit" the nodes."""
        if not drives or drives[0][0] is None:
            return None
        out = {"": {s.name: s for s in signal_infos(drives[0][0])}}
        for act, ref in drives:
            if act is not None:
                out[act.name] = {s.name: s for s in signal_infos(act)}
        if isinstance(circ, model.ModeCircuit):
            out["circuit"] = {n.name: model.SignalInfo(n.name, "V") for n in circ.nodes}
        return out

    def disturbance(self, block, signals) -> Optional[model.Disturbance]:
        """``disturbance offset|noise|seed`` lines: each at most once."""
        parts, seen = {}, {}
        for f in block.all("disturbance"):
            d: ast.DisturbanceDecl = f.value
            if d.what in seen:
                self.error(Code.DUPLICATE, f"'disturbance {d.what}' is given twice", f.span,
                           expected=f"one `disturbance {d.what}` line",
                           help=f"the first is at line {seen[d.what]}")
                return None
            seen[d.what] = f.span.line
            value = self.disturbance_part(d, signals)
            if value is None:
                return None
            parts[d.what] = value
        span = block.all("disturbance")[0].span if seen else NO_SPAN
        noise = parts.get("noise", ())
        on_input = sum(sv.value for sv in noise if sv.owner == "input")  # at most one such item
        noise = tuple(sv for sv in noise if sv.owner != "input")
        return model.Disturbance(parts.get("offset", 0.0), noise, parts.get("seed"), span, on_input)

    def disturbance_part(self, d: ast.DisturbanceDecl, signals):
        if d.what == "offset":
            return self.si(d.value, "V", "the input offset")
        if d.what == "seed":
            n = d.value.value
            if not float(n).is_integer() or n < 0:
                self.error(Code.WHOLE, f"seed {d.value.text} is not a whole number >= 0", d.value.span,
                           expected="a whole number, e.g. 3")
                return None
            return int(n)
        out = [self.noise_item(item, signals) for item in d.value]
        return None if None in out else tuple(out)

    def energy_convention(self, field, spans) -> Optional[str]:
        if field is None:
            return "drawn"
        spans["energy"] = field.span
        word = field.value.text
        if word not in model.ENERGY_CONVENTIONS:
            self.error(Code.UNKNOWN_NAME, f"unknown energy convention '{word}'", field.value.span,
                       expected="drawn (C·Vs·Δu, what a constant-voltage supply delivers) or "
                       "quadratic (C·Δ(u²), thesis eq 3.12)",
                       help=suggest(word, model.ENERGY_CONVENTIONS))
            return None
        return word

    def reference(self, block, fields, kind, known: dict, spans):
        field = fields.get(kind)
        if field is None:
            self.error(Code.MISSING_FIELD, f"task '{block.name.text}' names no {kind}", block.name.span,
                       expected=f"a line `{kind} NAME`", help=self.name_help(kind, ""))
            return None
        spans[kind] = field.span
        name = field.value
        if name.text in known:
            return known[name.text]
        if name.text not in self.declared[kind]:
            self.error(Code.UNKNOWN_NAME, f"unknown {kind} '{name.text}'", name.span,
                       expected=f"the name of a declared {kind}", help=self.name_help(kind, name.text))
        return None  # declared but broken: its own errors are already reported

    def name_help(self, kind: str, word: str) -> str:
        names = self.declared[kind]
        if word and suggest(word, names):
            return suggest(word, names)
        return ("declared: " + ", ".join(names)) if names else f"declare a {kind} block first"

    def task_sample(self, block, fields, act, spans) -> Optional[float]:
        if "sample" in fields:
            spans["sample"] = fields["sample"].span
            return self.positive(fields["sample"].value, "s", "the sample time")
        if isinstance(act, model.DiscreteActuator):
            spans["sample"] = spans["sample_default"] = act.span  # from the actuator
            return act.sample
        if act is not None:
            self.error(Code.MISSING_FIELD, f"task '{block.name.text}' has no 'sample'", block.name.span,
                       expected="a sample time", help="add a line such as `sample 0.1 ms`")
        return None

    def steps(self, block, fields, sample, spans) -> Optional[int]:
        has_h, has_s = "horizon" in fields, "steps" in fields
        if has_h and has_s:
            self.error(Code.DUPLICATE, "both 'horizon' and 'steps' are given", fields["steps"].key_span,
                       expected="exactly one of horizon or steps", help="remove one of the two")
            return None
        if not (has_h or has_s):
            self.error(Code.MISSING_FIELD, f"task '{block.name.text}' has no 'horizon' or 'steps'",
                       block.name.span, expected="`horizon <time>` or `steps <count>`",
                       help="add a line such as `horizon 2 ms` or `steps 20`")
            return None
        field = fields["steps" if has_s else "horizon"]
        spans["horizon"] = spans["steps"] = field.span
        return self.step_count(field.value) if has_s else self.horizon(field.value, sample)

    def step_count(self, number: ast.Number) -> Optional[int]:
        if not float(number.value).is_integer():
            self.error(Code.WHOLE, f"steps {number.text} is not a whole number", number.span,
                       expected="a whole number of steps, e.g. 20")
            return None
        if number.value <= 0:
            self.error(Code.HORIZON, "zero horizon" if number.value == 0 else "negative horizon",
                       number.span, expected="at least 1 step")
            return None
        return self.within_limit(number.value, number.span)

    def within_limit(self, steps: float, span: Span, sample: Optional[float] = None) -> Optional[int]:
        """The step count if at most MAX_STEPS (refused before any model is built)."""
        if steps <= MAX_STEPS:
            return int(steps)
        help_ = "shorten the horizon, or sample more slowly"
        if sample is not None:
            help_ += f" (at {sample:g} s per sample, {MAX_STEPS} steps are {MAX_STEPS * sample:g} s)"
        self.error(Code.LIMIT, f"the horizon has {steps:.6g} steps, more than the {MAX_STEPS} pzc "
                   "compiles", span, expected=f"at most {MAX_STEPS} steps", help=help_)
        return None

    def horizon(self, quantity: ast.Quantity, sample) -> Optional[int]:
        value = self.si(quantity, "s", "horizon")
        if value is None:
            return None
        if value <= 0:
            self.error(Code.HORIZON, "zero horizon" if value == 0 else "negative horizon",
                       quantity.span, expected="a positive time, at least one sample")
            return None
        if sample is None:
            return None
        ratio = value / sample
        if ratio > MAX_STEPS + 0.5:  # also inf: 1e308 s at 1e-300 s
            return self.within_limit(ratio, quantity.span, sample)
        k = round(ratio)
        if k >= 1 and abs(ratio - k) <= 1e-9 * max(1.0, ratio):
            return int(k)
        self.error(Code.HORIZON, f"horizon is not a whole number of samples ({ratio:.6g} samples "
                   f"of {sample:g} s)", quantity.span,
                   expected="an integer multiple of the sample time",
                   help=self.horizon_help(quantity, sample, ratio))
        return None

    def horizon_help(self, quantity, sample, ratio) -> str:
        unit = units.unit_text(quantity.unit)
        factor = units.si_factor(units.resolve(quantity.unit))
        choices = sorted({max(1, math.floor(ratio)), max(1, math.ceil(ratio))})
        opts = [f"`horizon {k * sample / factor:.6g} {unit}` ({k} steps)" for k in choices]
        return "use " + " or ".join(opts)

    def signal(self, name: ast.Name, signals, owner: Optional[ast.Name] = None,
               nodes: bool = False) -> Optional[tuple[str, model.SignalInfo]]:
        """(owner key, signal) for a possibly qualified name; reports unknown ones."""
        if owner is not None:
            if owner.text not in signals or owner.text in ("", "circuit"):
                known = [k for k in signals if k not in ("", "circuit")]
                self.error(Code.UNKNOWN_NAME, f"'{owner.text}' is not an actuator of this task", owner.span,
                           expected="one of: " + ", ".join(known), help=suggest(owner.text, known))
                return None
            table = signals[owner.text]
            key = owner.text
        else:
            table, key = signals[""], ""
            if name.text not in table and nodes and name.text in signals.get("circuit", {}):
                return "circuit", signals["circuit"][name.text]
        if name.text in table:
            return key, table[name.text]
        choices = list(table) + (list(signals.get("circuit", {})) if nodes and owner is None else [])
        self.error(Code.UNKNOWN_NAME, f"unknown signal '{name.text}'", name.span,
                   expected="one of: " + ", ".join(choices), help=suggest(name.text, choices))
        return None

    def first_time(self, seen: dict, label: str, span, code: Code, what: str, expected: str) -> bool:
        """True (and ``label`` noted at ``span``'s line) the first time a family item names
        ``label``; a second time is an error naming the first line."""
        if label in seen:
            self.error(code, f"{what} is given twice", span, expected=expected,
                       help=f"the first is at line {seen[label]}")
            return False
        seen[label] = span.line
        return True

    def family(self, field: Optional[ast.Field], signals):
        """The ``family`` box (None without one, False after an error): one SI range per
        actuator state and circuit node, none empty, none missing."""
        if field is None or signals is None:
            return None
        decl: ast.FamilyDecl = field.value
        out, seen, ok = [], {}, True
        for item in decl.items:
            found = self.signal(item.signal, signals, item.owner, nodes=True)
            if found is None:
                ok = False
                continue
            owner, info = found
            owner = owner or next(iter(k for k in signals if k not in ("", "circuit")))
            label = f"{owner}.{info.name}"
            if not self.first_time(seen, label, item.span, Code.DUPLICATE,
                                   f"the family range of '{info.name}'", "each state once"):
                ok = False
                continue
            lo = self.si(item.bounds.lo, info.unit, f"the family range of {info.name}")
            hi = None if lo is None else self.si(item.bounds.hi, info.unit, f"the family range of {info.name}")
            if lo is None or hi is None:
                ok = False
            elif lo > hi:
                self.error(Code.EMPTY_BOX, f"the family range of '{info.name}' is empty: "
                           f"{lo:g} > {hi:g} {info.unit}", item.bounds.span,
                           expected=f"LO .. HI with LO <= HI in {info.unit}", help="swap the two ends")
                ok = False
            else:
                out.append(model.FamilyBound(info.name, lo, hi, item.span, owner))
        missing = [f"{owner}.{name}" if owner != "circuit" else name
                   for owner, table in signals.items() if owner != ""
                   for name in table if f"{owner}.{name}" not in seen]
        if ok and missing:
            self.error(Code.UNBOUNDED_BOX, "the family box leaves " + ", ".join(f"'{m}'" for m in missing)
                       + " without a range", field.key_span,
                       expected="a range `NAME LO .. HI UNIT` for every actuator state and circuit node",
                       help="the on-board law is built for a bounded box of states; add "
                            + "; ".join(f"`{m.split('.')[-1]} LO .. HI`" for m in missing))
            ok = False
        margins = self.family_margins(decl, signals)
        return model.Family(tuple(out), field.span, margins) if ok and margins is not None else False

    def family_margins(self, decl: ast.FamilyDecl, signals) -> Optional[tuple]:
        """The ``margin`` items of a family (None after an error): ``offset V`` bounds an input
        offset, ``SIG QTY`` a per-step move of an actuator state; each once, none negative."""
        out, seen, ok = [], {}, True
        for item in decl.margins:
            if item.signal.text == "offset" and item.owner is None:
                owner, name, unit = "", "offset", "V"
            else:
                found = self.signal(item.signal, signals, item.owner, nodes=True)
                if found is None:
                    ok = False
                    continue
                owner, info = found
                if owner == "circuit":
                    self.error(Code.MARGIN, f"a margin on circuit node '{info.name}'", item.signal.span,
                               expected="a margin on an actuator state or `offset`",
                               help="the node voltages follow the modes exactly; bound the plant's "
                                    "disturbance instead")
                    ok = False
                    continue
                owner = owner or next(iter(k for k in signals if k not in ("", "circuit")))
                name, unit = info.name, info.unit
            label = f"{owner}.{name}"
            if not self.first_time(seen, label, item.span, Code.MARGIN, f"the margin of '{name}'",
                                   "each margin once"):
                ok = False
                continue
            value = self.si(item.value, unit, f"the margin of {name}")
            if value is None:
                ok = False
            elif not value >= 0:
                self.error(Code.MARGIN, f"the margin of '{name}' is negative: {value:g} {unit}",
                           item.value.span, expected=f"a margin >= 0 in {unit}",
                           help="a margin is how far a disturbance may move it in one step")
                ok = False
            else:
                out.append(model.FamilyMargin(name, value, item.span, owner))
        return tuple(out) if ok else None

    def start(self, block, signals, spans) -> Optional[tuple]:
        out, seen = [], {}
        for f in block.all("start"):
            spans.setdefault("start_line", f.span)
            for item in f.value:
                if signals is None:
                    continue
                found = self.signal(item.signal, signals, item.owner, nodes=True)
                if found is None:
                    continue
                owner, info = found
                label = f"{owner}.{info.name}" if owner else info.name
                if label in seen:
                    self.error(Code.DUPLICATE, f"start value of '{label}' is given twice", item.span,
                               expected="each signal once", help=f"the first is at line {seen[label]}")
                    continue
                seen[label] = item.span.line
                value = self.si(item.value, info.unit, f"start {info.name}")
                spread = self.start_spread(item, info, owner)
                if value is not None and spread is not None:
                    out.append(model.StartValue(info.name, value, item.span, owner, spread))
        spans["start"] = spans.pop("start_line", spans["start"])
        return tuple(out) if signals is not None else None

    def final(self, block, signals, spans) -> Optional[tuple]:
        lines = block.all("final")
        if not lines:
            self.error(Code.MISSING_FIELD, f"task '{block.name.text}' has no 'final'", block.name.span,
                       expected="at least one `final SIGNAL value +- tolerance` line",
                       help="e.g. `final theta 0.3 rad +- 0.03 rad`")
            return None
        spans["final"] = lines[0].span
        out, seen = [], {}
        for f in lines:
            box = self.final_box(f, signals, seen)
            if box is not None:
                out.append(box)
        return tuple(out) if signals is not None else None

    def final_box(self, f: ast.Field, signals, seen) -> Optional[model.FinalBox]:
        decl: ast.FinalDecl = f.value
        if signals is None:
            return None
        found = self.signal(decl.signal, signals, decl.owner)
        if found is None:
            return None
        owner, info = found
        label = f"{owner}.{info.name}" if owner else info.name
        if label in seen:
            self.error(Code.DUPLICATE, f"'final {label}' is given twice", f.span,
                       expected="one final box per signal", help=f"the first is at line {seen[label]}")
            return None
        seen[label] = f.span.line
        target = self.si(decl.target, info.unit, f"final {info.name}")
        if decl.tolerance is None:  # a target only; targets_and_weights checks the objective
            return None if target is None else model.FinalBox(info.name, target, math.inf, f.span, owner)
        tol = self.si(decl.tolerance, info.unit, f"the tolerance of {info.name}")
        if tol is not None and tol <= 0:
            self.error(Code.SIGN, "the tolerance must be positive", decl.tolerance.span,
                       expected=f"a positive quantity in {info.unit}",
                       help="a box of zero width is almost never reachable exactly; allow a margin")
            return None
        if target is None or tol is None:
            return None
        return model.FinalBox(info.name, target, tol, f.span, owner)

    def objective(self, block, fields, act, circ, spans) -> Optional[model.Objective]:
        given = [fields[k] for k in ("minimize", "maximize") if k in fields]
        if not given:
            self.error(Code.MISSING_FIELD, f"task '{block.name.text}' has no objective", block.name.span,
                       expected="`minimize energy`, `minimize switches`, `minimize error` or `maximize final NODE`")
            return None
        if len(given) > 1:
            self.error(Code.DUPLICATE, "both 'minimize' and 'maximize' are given", given[1].key_span,
                       expected="one objective", help="remove one of the two")
            return None
        field = given[0]
        spans["objective"] = field.span
        if isinstance(field.value, ast.FinalObjective):
            return self.final_objective(field, circ)
        if field.key == "maximize":  # pragma: no cover - the grammar only allows `maximize final`
            return None
        kind = field.value
        if kind.text not in model.OBJECTIVES:
            self.error(Code.UNKNOWN_NAME, f"unknown objective '{kind.text}'", kind.span,
                       expected="one of: " + ", ".join(model.OBJECTIVES),
                       help=suggest(kind.text, model.OBJECTIVES))
            return None
        if kind.text == "energy" and act is not None and act.electrical.capacitance is None:
            self.error(Code.MISSING_FIELD, f"minimize energy needs the capacitance of actuator '{act.name}'",
                       field.span, expected="an actuator with a capacitance",
                       help="give the actuator a capacitance (e.g. `capacitance 1 nF`) or use "
                       "`minimize switches`")
            return None
        if kind.text == "error" and isinstance(circ, model.ModeCircuit):
            # the mode DP and the mode IR have no quadratic objective (pzc.task.from_circuit)
            self.error(Code.CIRCUIT_FORM, f"`minimize error` is not supported on circuit '{circ.name}' "
                       "with nodes and modes (thesis Case 2) yet", field.span,
                       expected="`minimize energy`, `minimize switches` or `maximize final NODE`, or a "
                       "circuit with fixed levels for `minimize error`")
            return None
        return model.Objective(kind.text, "minimize", field.span)

    def final_objective(self, field, circ) -> Optional[model.Objective]:
        """``maximize final us`` (eq 3.20): a node of a circuit with nodes."""
        node = field.value.node
        if circ is None:
            return None
        if not isinstance(circ, model.ModeCircuit):
            self.error(Code.CIRCUIT_FORM, f"`{field.key} final` needs a circuit with nodes", field.span,
                       expected="`minimize energy` or `minimize switches` for a circuit with fixed levels",
                       help="declare the circuit with `node` and `mode` lines (thesis Case 2)")
            return None
        names = [n.name for n in circ.nodes]
        if node.text not in names:
            self.error(Code.UNKNOWN_NAME, f"unknown node '{node.text}'", node.span,
                       expected="one of: " + ", ".join(names), help=suggest(node.text, names))
            return None
        return model.Objective("final", field.key, field.span, node.text)

    def limit(self, field, spans):
        """``limit charges N`` -> N; None when absent, False after an error."""
        if field is None:
            return None
        spans["limit"] = field.span
        decl: ast.LimitDecl = field.value
        if decl.what.text != "charges":
            self.error(Code.UNKNOWN_NAME, f"unknown limit '{decl.what.text}'", decl.what.span,
                       expected="charges", help=suggest(decl.what.text, ["charges"]))
            return False
        n = decl.count.value
        if not float(n).is_integer() or n < 0:
            self.error(Code.WHOLE, f"limit {decl.count.text} is not a whole number >= 0", decl.count.span,
                       expected="a whole number of charges, e.g. 1")
            return False
        return int(n)
