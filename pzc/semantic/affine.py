"""Mode maps: an expression of the node voltages at k-1 -> an affine row (eqs 3.16-3.17).

A right-hand side such as ``(1 - mu)/2 * u + (1 + mu)/2 * us`` or ``supply`` or
``0 V`` must be affine in the node voltages and a voltage. The evaluator tracks, for
every subexpression, whether it is a plain number (``2``, ``mu``) or a voltage (a
node, ``supply``, ``diode``, ``500 mV``), and as a voltage its coefficients on the
nodes and its constant, so a product of two voltages or a sum of a number and a
voltage is reported at its position instead of silently producing a wrong model.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pzc.semantic import units
from pzc.diagnostics import Diagnostic, PzcError, suggest
from pzc.grammar import ast
from pzc.codes import Code

#: names usable in a mode map besides the nodes: voltages and plain numbers
VOLTAGE_CONSTANTS = ("supply", "diode")
NUMBER_CONSTANTS = ("mu",)


@dataclass(frozen=True)
class Linear:
    """coeffs @ c(k-1) + const, in volts."""

    coeffs: np.ndarray
    const: float


class NotAffine(PzcError):
    pass


MAX_MAGNITUDE = 1e30  # as the semantic checks' SI_MAX: float products stay finite


def _fail(message: str, node, expected: str, help: str = "") -> None:
    raise NotAffine(Diagnostic(Code.MODE_MAP, message, node.span, expected=expected, help=help))


def evaluate(expr, nodes: tuple[str, ...], env: dict) -> Linear:
    """The expression as an affine voltage row; ``env`` gives supply, diode and mu."""
    with np.errstate(all="ignore"):
        value = _eval(expr, nodes, env)
    if not isinstance(value, Linear):
        _fail("a mode assignment must give a voltage, this is a plain number", expr,
              expected="a voltage: a node, `supply`, or a number with a unit such as `0 V`",
              help="give constants a unit (`2 V`) or multiply by a voltage (`mu * us`)")
    if not np.all(np.abs(np.append(value.coeffs, value.const)) <= MAX_MAGNITUDE):  # NaN, inf too
        _fail(f"the mode map's coefficients or constant exceed {MAX_MAGNITUDE:g} (V)", expr,
              expected=f"voltages and factors within ±{MAX_MAGNITUDE:g}")
    return value


def _eval(e, nodes, env):
    n = len(nodes)
    if isinstance(e, ast.Num):
        return float(e.value)
    if isinstance(e, ast.Volts):
        try:
            factor = units.quantity_factor(e.unit, "V")
        except PzcError:
            _fail(f"'{e.unit}' is not a voltage unit", e, expected="a voltage unit such as V or mV")
        return Linear(np.zeros(n), float(e.value.value) * factor)
    if isinstance(e, ast.Var):
        return _name(e, nodes, env)
    if isinstance(e, ast.Neg):
        v = _eval(e.operand, nodes, env)
        return -v if isinstance(v, float) else Linear(-v.coeffs, -v.const)
    if isinstance(e, ast.Pow):
        base, exp = _eval(e.base, nodes, env), _eval(e.exponent, nodes, env)
        if isinstance(base, Linear) or isinstance(exp, Linear):
            _fail("a power of a voltage is not affine", e, expected="an affine expression",
                  help="mode maps are linear in the node voltages (thesis eqs 3.16-3.17)")
        try:
            value = float(base) ** float(exp)
        except (OverflowError, ZeroDivisionError):  # 10^400, 0^-1
            _fail("this power is out of range", e, expected="a finite real power")
        if isinstance(value, complex):  # (-8)^0.5
            _fail("this power is not a real number", e, expected="a finite real power")
        return value
    return _binop(e, _eval(e.left, nodes, env), _eval(e.right, nodes, env))


def _name(e: ast.Var, nodes, env):
    if e.name in nodes:
        coeffs = np.zeros(len(nodes))
        coeffs[nodes.index(e.name)] = 1.0
        return Linear(coeffs, 0.0)
    if e.name in VOLTAGE_CONSTANTS:
        return Linear(np.zeros(len(nodes)), float(env[e.name]))
    if e.name in NUMBER_CONSTANTS:
        if env.get(e.name) is None:
            _fail(f"'{e.name}' needs the recovery loop", e,
                  expected="an `inductance` (and `resistance`) in the circuit")
        return float(env[e.name])
    known = list(nodes) + list(VOLTAGE_CONSTANTS) + list(NUMBER_CONSTANTS)
    _fail(f"unknown name '{e.name}' in a mode map", e, expected="one of: " + ", ".join(known),
          help=suggest(e.name, known))


def _binop(e: ast.BinOp, a, b):
    num_a, num_b = isinstance(a, float), isinstance(b, float)
    if e.op in "+-":
        if num_a and num_b:
            return a + b if e.op == "+" else a - b
        if num_a or num_b:
            _fail("adds a plain number to a voltage", e, expected="terms of the same kind",
                  help="give constants a unit, e.g. `0.7 V`")
        sign = 1.0 if e.op == "+" else -1.0
        return Linear(a.coeffs + sign * b.coeffs, a.const + sign * b.const)
    if e.op == "*":
        if num_a and num_b:
            return a * b
        if not (num_a or num_b):
            _fail("a product of two voltages is not affine", e, expected="number * voltage",
                  help="mode maps are linear in the node voltages (thesis eqs 3.16-3.17)")
        k, v = (a, b) if num_a else (b, a)
        return Linear(k * v.coeffs, k * v.const)
    if not num_b:
        _fail("division by a voltage is not affine", e, expected="voltage / number")
    if b == 0.0:
        _fail("division by zero", e, expected="a nonzero divisor")
    return a / b if num_a else Linear(a.coeffs / b, a.const / b)


def is_supply(expr) -> bool:
    """Is this right-hand side exactly ``supply`` (the node is connected to the supply)?"""
    return isinstance(expr, ast.Var) and expr.name == "supply"
