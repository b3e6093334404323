"""Source text -> :class:`pzc.grammar.ast.Spec`.

The grammar lives in ``pzs.lark`` beside this module (grammar as data); an LALR parser
with propagated positions produces a lark tree that :class:`ToAst` turns into frozen
dataclasses carrying Spans. Lark's errors never reach the user: they are translated
by :mod:`pzc.grammar.syntax_errors` into ``E-syntax`` diagnostics.
"""
from __future__ import annotations

from dataclasses import replace
from functools import lru_cache
from pathlib import Path

from lark import Lark, Token, Transformer, Tree, v_args
from lark.exceptions import LarkError, UnexpectedInput, VisitError

from pzc.diagnostics import Diagnostic, PzcError, Span, span_text
from pzc.grammar import ast
from pzc.grammar.syntax_errors import translate
from pzc.codes import Code

GRAMMAR_PATH = Path(__file__).with_name("pzs.lark")
MAX_DEPTH = 100  # nesting levels of the parse tree: every later stage may recurse this deep
MAX_UNIT_POWER = 12  # |exponent| of a unit factor, e.g. s^-2


@lru_cache(maxsize=1)
def _lark() -> Lark:
    return Lark(
        GRAMMAR_PATH.read_text(encoding="utf-8"),
        parser="lalr",
        propagate_positions=True,
        maybe_placeholders=False,
        cache=True,  # LALR tables cached in the temp dir: first parse ~10x faster
    )


def parse(source: str, file: str = "<input>") -> ast.Spec:
    """Parse ``.pzs`` text; raise :class:`PzcError` (code ``E-syntax``) on bad syntax."""
    try:
        tree = _lark().parse(source)
    except UnexpectedInput as err:
        raise PzcError(translate(err, source, file)) from None
    except LarkError as err:  # pragma: no cover - defensive: never a lark traceback
        raise PzcError(Diagnostic(Code.SYNTAX, f"cannot parse: {err}", Span(file, 1, 1, 1, 2))) from None
    _check_depth(tree, source, file)
    try:
        blocks = ToAst(file).transform(tree)
    except VisitError as err:
        if isinstance(err.orig_exc, PzcError):
            raise err.orig_exc from None
        raise
    return ast.Spec(tuple(blocks), file)


def _check_depth(tree: Tree, source: str, file: str) -> None:
    """Refuse a tree nested deeper than MAX_DEPTH (e.g. ``((((s))))`` or ``s+s+...+s``
    thousands of times) before the recursive stages see it; walked without recursion."""
    stack = [(tree, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_DEPTH:
            meta = node.meta
            span = Span(file, meta.line, meta.column, meta.line, meta.column + 1)
            raise PzcError(Diagnostic(
                Code.LIMIT, f"this expression is nested more than {MAX_DEPTH} levels deep",
                span, text=span_text(source, span) or "(",
                expected=f"at most {MAX_DEPTH} nested operations, parentheses or brackets",
                help="write the polynomial in expanded form, or split the sum"))
        stack.extend((child, depth + 1) for child in node.children if isinstance(child, Tree))


def _tok_span(file: str, tok: Token) -> Span:
    return Span(file, tok.line, tok.column, tok.end_line, tok.end_column)


def _number(text: str, negative: bool = False) -> float:
    value = float(text)
    return -value if negative else value


@v_args(meta=True)
class ToAst(Transformer):
    """lark tree -> AST; every node gets the Span of the text it was built from."""

    def __init__(self, file: str):
        super().__init__()
        self.file = file

    def _span(self, meta) -> Span:
        return Span(self.file, meta.line, meta.column, meta.end_line, meta.end_column)

    def _name(self, tok: Token) -> ast.Name:
        return ast.Name(str(tok), _tok_span(self.file, tok))

    # ---- file and blocks ---------------------------------------------------------
    def start(self, meta, children):
        return list(children)

    def _block(self, kind, meta, children):
        name, *fields = children
        return ast.Block(kind, self._name(name), tuple(fields), self._span(meta))

    def actuator(self, meta, children):
        return self._block("actuator", meta, children)

    def circuit(self, meta, children):
        return self._block("circuit", meta, children)

    def power_block(self, meta, children):
        return self._block("power", meta, children)

    def gait_block(self, meta, children):
        return self._block("gait", meta, children)

    def move_field(self, meta, children):
        return self._field(meta, "move", tuple(self._name(t) for t in children))

    def task(self, meta, children):
        return self._block("task", meta, children)

    # ---- fields --------------------------------------------------------------------
    def _field(self, meta, key: str, value, key_span: Span | None = None) -> ast.Field:
        span = self._span(meta)
        if key_span is None:
            key_span = Span(self.file, span.line, span.column, span.line, span.column + len(key))
        return ast.Field(key, value, span, key_span)

    def _keyword(self, meta, children):
        return children[0]

    act_key = circ_key = horizon_key = matrix_key = ref_key = count_key = power_key = group_key = \
        gait_ref_key = gait_key = _keyword

    def window_field(self, meta, children):
        whole, first = self._span(meta), children[0].lo.span
        span = Span(self.file, first.line, first.column, whole.end_line, whole.end_column)
        return self._field(meta, "window", replace(children[0], span=span))

    def group_field(self, meta, children):
        key, *pairs = children
        return self._field(meta, str(key), ast.GroupDecl(tuple(pairs), self._span(meta)),
                           _tok_span(self.file, key))

    def pair(self, meta, children):
        name, value = children
        return ast.Pair(self._name(name), value, self._span(meta))

    def converter_field(self, meta, children):
        tok = children[0]
        return self._field(meta, "converter", ast.Number(_number(tok), str(tok), _tok_span(self.file, tok)))

    def qty_field(self, meta, children):
        key, quantity = children
        return self._field(meta, str(key), quantity, _tok_span(self.file, key))

    def _range(self, meta, key, rng: ast.ParamRange) -> ast.Field:
        whole = self._span(meta)
        first = (rng.nominal or rng.lo).span  # the range's text, after the keyword
        span = Span(self.file, first.line, first.column, whole.end_line, whole.end_column)
        return self._field(meta, str(key), replace(rng, span=span), _tok_span(self.file, key))

    def percent_range(self, meta, children):
        key, nominal, tok = children
        pct = ast.Number(_number(tok), str(tok), _tok_span(self.file, tok))
        return self._range(meta, key, ast.ParamRange(nominal=nominal, percent=pct))

    def spread_range(self, meta, children):
        key, nominal, spread = children
        return self._range(meta, key, ast.ParamRange(nominal=nominal, spread=spread))

    def interval_range(self, meta, children):
        key, bounds = children
        return self._range(meta, key, bounds)

    def nominal_interval_range(self, meta, children):
        key, nominal, bounds = children
        return self._range(meta, key, replace(bounds, nominal=nominal))

    def bounds(self, meta, children):
        lo, hi = children
        return ast.ParamRange(lo=lo, hi=hi)

    def shared_bounds(self, meta, children, negative=False):
        tok, hi = children
        span = self._span(meta)
        span = Span(self.file, span.line, span.column, tok.end_line, tok.end_column)
        text = ("-" if negative else "") + str(tok)
        lo = ast.Quantity(ast.Number(_number(tok, negative), text, span), hi.unit, span)
        return ast.ParamRange(lo=lo, hi=hi, shared_unit=True)

    def neg_shared_bounds(self, meta, children):
        return self.shared_bounds(meta, children, negative=True)

    def matrix_field(self, meta, children):
        key, array = children
        return self._field(meta, str(key), array, _tok_span(self.file, key))

    def ref_field(self, meta, children):
        key, name = children
        return self._field(meta, str(key), self._name(name), _tok_span(self.file, key))

    def sample_field(self, meta, children):
        return self._field(meta, "sample", children[0])

    def transfer_field(self, meta, children):
        return self._field(meta, "transfer", children[0])

    def output_field(self, meta, children):
        return self._field(meta, "output", children[0])

    def states_field(self, meta, children):
        return self._field(meta, "states", tuple(children))

    def state_decl(self, meta, children):
        name, unit = children
        return ast.StateDecl(self._name(name), unit, self._span(meta))

    def level_field(self, meta, children):
        name, quantity = children
        return self._field(meta, "level", ast.LevelDecl(self._name(name), quantity, self._span(meta)))

    def computed_level(self, meta, children):
        name, action, source = (self._name(t) for t in children)
        decl = ast.ComputedLevel(name, action, source, self._span(meta))
        return self._field(meta, "level", decl)

    def node_field(self, meta, children):
        cap = children[1] if len(children) > 1 else None
        return self._field(meta, "node", ast.NodeDecl(self._name(children[0]), cap, self._span(meta)))

    def mode_field(self, meta, children):
        name, kind, *stmts = children
        decl = ast.ModeDecl(self._name(name), self._name(kind),
                            tuple(s for s in stmts if s is not None), self._span(meta))
        return self._field(meta, "mode", decl)

    def assign(self, meta, children):
        return ast.Assign(self._name(children[0]), children[1], self._span(meta))

    def exchange(self, meta, children):
        a, b = (self._name(t) for t in children)
        return ast.Exchange(a, b, self._span(meta))

    def next_field(self, meta, children):
        src, *targets = (self._name(t) for t in children)
        return self._field(meta, "next", ast.NextDecl(src, tuple(targets), self._span(meta)))

    def actuator_field(self, meta, children):
        name = self._name(children[0])
        node = self._name(children[1]) if len(children) > 1 else None
        ref = ast.ActuatorRef(name, node, self._span(meta))
        return self._field(meta, "actuator", ref)

    def qualified_start(self, meta, children):
        owner, name, quantity, *spread = children
        return ast.StartItem(self._name(name), quantity, self._span(meta), self._name(owner),
                             spread[0] if spread else None)

    def qualified_final(self, meta, children):
        owner, name, target, tol = children
        decl = ast.FinalDecl(self._name(name), target, tol, self._span(meta), self._name(owner))
        return self._field(meta, "final", decl)

    def final_target(self, meta, children):
        name, target = children
        return self._field(meta, "final", ast.FinalDecl(self._name(name), target, None, self._span(meta)))

    def qualified_final_target(self, meta, children):
        owner, name, target = children
        decl = ast.FinalDecl(self._name(name), target, None, self._span(meta), self._name(owner))
        return self._field(meta, "final", decl)

    @staticmethod
    def _weight(value):
        """A bare number is a dimensionless weight (a Quantity with no unit factors)."""
        return value if isinstance(value, ast.Quantity) else ast.Quantity(value, ast.Unit(()), value.span)

    def weight_field(self, meta, children):
        name, value = children
        decl = ast.WeightDecl(self._name(name), self._weight(value), self._span(meta))
        return self._field(meta, "weight", decl)

    def qualified_weight(self, meta, children):
        owner, name, value = children
        decl = ast.WeightDecl(self._name(name), self._weight(value), self._span(meta), self._name(owner))
        return self._field(meta, "weight", decl)

    def robust_field(self, meta, children):
        return self._field(meta, "robust", ast.RobustDecl(tuple(children), self._span(meta)))

    def setting(self, meta, children):
        name, value = children
        return ast.Setting(self._name(name), value, self._span(meta))

    def minimize_final(self, meta, children):
        return self._field(meta, "minimize", ast.FinalObjective(self._name(children[0]), self._span(meta)))

    def maximize_field(self, meta, children):
        return self._field(meta, "maximize", ast.FinalObjective(self._name(children[0]), self._span(meta)))

    def _disturbance(self, meta, what, value):
        return self._field(meta, "disturbance", ast.DisturbanceDecl(what, value, self._span(meta)))

    def disturbance_offset(self, meta, children):
        return self._disturbance(meta, "offset", children[0])

    def disturbance_noise(self, meta, children):
        return self._disturbance(meta, "noise", tuple(children))

    def disturbance_seed(self, meta, children):
        return self._disturbance(meta, "seed", children[0])

    def energy_field(self, meta, children):
        return self._field(meta, "energy", self._name(children[0]))

    def edge_field(self, meta, children):
        src, dst, kind = (self._name(t) for t in children)
        edge = ast.EdgeDecl(src, dst, kind, self._span(meta))
        return self._field(meta, "edge", edge, src.span)

    def initial_field(self, meta, children):
        return self._field(meta, "initial", self._name(children[0]))

    def steps_field(self, meta, children):
        return self._field(meta, "steps", children[0])

    def start_field(self, meta, children):
        return self._field(meta, "start", tuple(children))

    def start_item(self, meta, children):
        name, quantity, *spread = children
        return ast.StartItem(self._name(name), quantity, self._span(meta),
                             spread=spread[0] if spread else None)

    def family_field(self, meta, children):
        items = tuple(c for c in children if isinstance(c, ast.FamilyItem))
        margins = tuple(m for c in children if isinstance(c, tuple) for m in c)
        return self._field(meta, "family", ast.FamilyDecl(items, self._span(meta), margins))

    def family_margin(self, meta, children):
        return tuple(children)

    def margin_item(self, meta, children):
        name, quantity = children
        return ast.MarginItem(self._name(name), quantity, self._span(meta))

    def qualified_margin_item(self, meta, children):
        owner, name, quantity = children
        return ast.MarginItem(self._name(name), quantity, self._span(meta), self._name(owner))

    def _bounds_span(self, bounds: ast.ParamRange) -> ast.ParamRange:
        lo, hi = bounds.lo.span, bounds.hi.span
        return replace(bounds, span=Span(self.file, lo.line, lo.column, hi.end_line, hi.end_column))

    def family_item(self, meta, children):
        name, bounds = children
        return ast.FamilyItem(self._name(name), self._bounds_span(bounds), self._span(meta))

    def qualified_family_item(self, meta, children):
        owner, name, bounds = children
        return ast.FamilyItem(self._name(name), self._bounds_span(bounds), self._span(meta),
                              self._name(owner))

    def sensor_field(self, meta, children):
        name, noise = children
        return self._field(meta, "sensor", ast.SensorDecl(self._name(name), noise, self._span(meta)))

    def qualified_sensor(self, meta, children):
        owner, name, noise = children
        decl = ast.SensorDecl(self._name(name), noise, self._span(meta), self._name(owner))
        return self._field(meta, "sensor", decl)

    def count_field(self, meta, children):
        key, count = children
        return self._field(meta, str(key), count, _tok_span(self.file, key))

    def delay_field(self, meta, children):
        return self._field(meta, "delay", children[0])

    def final_field(self, meta, children):
        name, target, tol = children
        decl = ast.FinalDecl(self._name(name), target, tol, self._span(meta))
        return self._field(meta, "final", decl)

    def minimize_field(self, meta, children):
        return self._field(meta, "minimize", self._name(children[0]))

    def limit_field(self, meta, children):
        what, count = children
        decl = ast.LimitDecl(self._name(what), count, self._span(meta))
        return self._field(meta, "limit", decl)

    # ---- values ---------------------------------------------------------------------
    def number(self, meta, children):
        tok = children[0]
        return ast.Number(_number(tok), str(tok), self._span(meta))

    def neg_number(self, meta, children):
        tok = children[0]
        return ast.Number(_number(tok, True), "-" + str(tok), self._span(meta))

    def _quantity(self, meta, tok, unit, negative):
        start = self._span(meta)
        text = ("-" if negative else "") + str(tok)
        num_span = Span(self.file, start.line, start.column, tok.end_line, tok.end_column)
        number = ast.Number(_number(tok, negative), text, num_span)
        return ast.Quantity(number, unit, start)

    def quantity(self, meta, children):
        return self._quantity(meta, children[0], children[1], False)

    def neg_quantity(self, meta, children):
        return self._quantity(meta, children[0], children[1], True)

    def unit(self, meta, children):
        return ast.Unit(tuple(children), self._span(meta))

    def unit_mul(self, meta, children):
        return children[0]

    def unit_div(self, meta, children):
        f = children[0]
        return ast.UnitFactor(f.name, -f.power, f.span)

    def unit_factor(self, meta, children):
        power = children[1].value if len(children) > 1 else 1
        if not abs(power) <= MAX_UNIT_POWER:  # also NaN and inf (1e309)
            span = children[1].span
            raise PzcError(Diagnostic(Code.UNIT, f"unit exponent {children[1].text} is out of range", span,
                                      text=children[1].text, expected=f"an exponent between "
                                      f"-{MAX_UNIT_POWER} and {MAX_UNIT_POWER}, e.g. s^-2"))
        if power == int(power):
            power = int(power)
        return ast.UnitFactor(str(children[0]), power, self._span(meta))

    def array(self, meta, children):
        return ast.Array(tuple(children), self._span(meta))

    # ---- transfer expressions -----------------------------------------------------------
    def num(self, meta, children):
        tok = children[0]
        return ast.Num(float(tok), str(tok), self._span(meta))

    def volts(self, meta, children):
        tok, unit = children
        return ast.Volts(ast.Num(float(tok), str(tok)), str(unit), self._span(meta))

    def var(self, meta, children):
        return ast.Var(str(children[0]), self._span(meta))

    def _binop(op):  # noqa: N805 - a small factory evaluated in the class body
        def build(self, meta, children):
            return ast.BinOp(op, children[0], children[1], self._span(meta))
        return build

    add, sub, mul, div = _binop("+"), _binop("-"), _binop("*"), _binop("/")

    def neg(self, meta, children):
        return ast.Neg(children[0], self._span(meta))

    def pow(self, meta, children):
        return ast.Pow(children[0], children[1], self._span(meta))
