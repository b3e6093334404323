"""Units: one pint registry for the domain, conversion of written quantities to SI.

Every quantity in a .pzs file carries a unit; the semantic stage turns it into an SI
float after checking its dimension against what the field needs. pint treats ``rad``
as dimensionless, so ``rad`` and a plain number agree, but ``rad`` and ``rad/s`` still
differ (1/time). Problems are raised as :class:`PzcError` at the offending unit factor.
"""
from __future__ import annotations

import math
import sys
from functools import lru_cache
from typing import Optional

from pzc.diagnostics import Diagnostic, PzcError, suggest
from pzc.grammar import ast
from pzc.codes import Code


def _import_pint():
    """pint without Dask. pint imports ``dask.base`` at import time whenever Dask is
    installed (``pint.compat``: ``HAS_DASK = find_spec("dask") is not None``), for
    quantities of Dask arrays, which pzc never makes; that import is a large share of a
    ``pzc check`` (docs/performance.md). While pint loads, ``sys.modules["dask"]`` is
    None, so ``find_spec`` answers "not installed"; pint then keeps its Dask methods
    (``Quantity.compute``) unset in this process. A process that has already imported
    Dask loads pint as it is."""
    if "pint" in sys.modules or "dask" in sys.modules:
        import pint

        return pint
    sys.modules["dask"] = None
    try:
        import pint
    finally:
        if sys.modules.get("dask", 0) is None:
            del sys.modules["dask"]
    return pint


def _registry():
    """pint's registry from its definitions cache (pint's own ``cache_folder=":auto:"``,
    the user cache folder ``platformdirs`` names, e.g. ~/.cache/pint, keyed by a hash of
    the definitions): the definitions are parsed once per machine and pint version,
    ~0.24 s CPU a process otherwise (docs/performance.md). When the cache cannot be used
    (a cache folder that cannot be made or written, a read-only home, a cache file
    another process is still writing) the definitions are parsed as without it."""
    try:
        return pint.UnitRegistry(cache_folder=":auto:")
    except Exception:  # the cache is only a speed-up: any failure of it means parsing
        return pint.UnitRegistry()


pint = _import_pint()
ureg = _registry()
# The capitalised spelling engineers write (pint only knows 'ohm'); prefixes apply:
# kOhm, MOhm, GOhm.
ureg.define("Ohm = ohm")

#: Units offered as "did you mean" candidates for an unknown unit.
COMMON_UNITS = (
    "V", "mV", "kV", "uV", "s", "ms", "us", "ns", "min", "Hz", "kHz",
    "F", "mF", "uF", "nF", "pF", "Ohm", "ohm", "kOhm", "MOhm", "GOhm",
    "rad", "mrad", "deg", "kg", "g", "mg", "ug", "m", "mm", "um", "nm",
    "N", "mN", "uN", "J", "mJ", "uJ", "nJ", "W", "mW", "uW", "nW",
    "A", "mA", "uA", "H", "mH", "uH", "C", "nC",
)

#: SI names used when formatting a unit back as text, by dimensionality.
_NAMED = ("V", "F", "ohm", "J", "W", "N", "H", "A", "C", "s", "m", "kg")
_BASE_TEXT = {"kilogram": "kg", "meter": "m", "second": "s", "ampere": "A",
              "kelvin": "K", "mole": "mol", "candela": "cd", "radian": "rad"}


def _unit_error(factor: ast.UnitFactor) -> Diagnostic:
    return Diagnostic(
        Code.UNIT, f"unknown unit '{factor.name}'", factor.span, text=factor.name,
        expected="a unit such as V, ms, nF, GOhm, rad, N*m/rad",
        help=suggest(factor.name, COMMON_UNITS + tuple(_case_matches(factor.name))),
    )


def _case_matches(name: str) -> list[str]:
    """Units spelled like ``name`` but with different case (e.g. 'mv' -> 'mV')."""
    return [u for u in COMMON_UNITS if u.lower() == name.lower()]


def _lookup(name: str):
    """The pint unit for one name, or None when pint does not know it."""
    try:
        if not ureg.parse_unit_name(name):
            return None
        return ureg.Unit(name)
    except Exception:  # pint raises several types for odd names; all mean "unknown"
        return None


def resolve(unit: ast.Unit) -> pint.Unit:
    """A written unit as a pint unit; raises E-unit at every unknown factor."""
    problems, result = [], ureg.dimensionless
    for factor in unit.factors:
        found = _lookup(factor.name)
        if found is None:
            problems.append(_unit_error(factor))
            continue
        try:
            result = result * found ** factor.power
        except Exception:  # offset units (degC) cannot be multiplied
            problems.append(Diagnostic(
                Code.UNIT, f"unit '{factor.name}' cannot be used in a product", factor.span,
                text=factor.name, expected="a multiplicative unit such as K, V, s"))
    if problems:
        raise PzcError(problems)
    return result


def unit_text(unit: ast.Unit) -> str:
    """The unit as written (normalised spacing), e.g. 'N*m/rad'."""
    out = []
    for i, f in enumerate(unit.factors):
        power = abs(f.power) if i else f.power
        op = "" if i == 0 else ("/" if f.power < 0 else "*")
        out.append(op + f.name + ("" if power == 1 else f"^{_fmt_power(power)}"))
    return "".join(out)


def _fmt_power(p) -> str:
    return str(int(p)) if float(p).is_integer() else repr(float(p))


def to_si(quantity: ast.Quantity, expected: str, what: str = "this value") -> float:
    """The quantity in the SI unit ``expected`` (e.g. "N*m/rad"), dimension-checked.

    Raises E-unit for an unknown unit, E-dimension for a wrong dimension.
    """
    key = tuple((f.name, f.power) for f in quantity.unit.factors)
    factor = _conversion(key, expected)
    if factor is not None:
        return float(quantity.value.value * factor)
    have = resolve(quantity.unit)  # raises E-unit with positions for unknown factors
    want = ureg.parse_units(expected)
    if have.dimensionality != want.dimensionality:
        text = unit_text(quantity.unit)
        raise PzcError(Diagnostic(
            Code.DIMENSION, f"wrong unit for {what}: '{text}' cannot be converted to {expected}",
            quantity.unit.span, text=text, expected=f"a quantity in {expected}",
            help=f"write the value in {expected} or a unit convertible to it"))
    value = (quantity.value.value * have).to(want).magnitude
    return float(value)


@lru_cache(maxsize=1024)
def _conversion(factors: tuple, expected: str) -> Optional[float]:
    """Factor from a written unit (name, power pairs) to ``expected``, or None when a
    factor is unknown, not multiplicative, or of another dimension. Cached: pint's
    conversion is ~0.5 ms, and specs repeat the same few units."""
    have = ureg.dimensionless
    for name, power in factors:
        found = _lookup(name)
        if found is None:
            return None
        try:
            have = have * found ** power
        except Exception:  # offset units; resolve() reports them with a position
            return None
    want = ureg.parse_units(expected)
    if have.dimensionality != want.dimensionality:
        return None
    return float((1.0 * have).to(want).magnitude)


def si_factor(unit: pint.Unit) -> float:
    """How many SI units one of ``unit`` is (1e-3 for mV)."""
    return float((1 * unit).to_base_units().magnitude)


def si_text(unit: pint.Unit) -> str:
    """SI text for a unit's dimension: 'V' for mV, 'rad' for deg, 'V/s' for V/ms."""
    dim = unit.dimensionality
    if dim == ureg.dimensionless.dimensionality:
        base = str((1 * unit).to_base_units().units)
        return "rad" if "radian" in base else "1"
    for name in _NAMED:
        if ureg.Unit(name).dimensionality == dim:
            return "Ohm" if name == "ohm" else name
    for name in ("V", "m", "rad", "N", "A"):
        for p in (1, 2, 3):
            if (ureg.Unit(name) / ureg.second ** p).dimensionality == dim:
                return with_time_power(name, p)
    return _base_text(unit)


def with_time_power(text: str, p: int) -> str:
    """'V' -> 'V/s' (p=1), 'V/s^2' (p=2); used for derivatives of a signal."""
    if p == 0:
        return text
    suffix = "/s" if p == 1 else f"/s^{p}"
    return ("1" if text == "1" else text) + suffix


def _base_text(unit: pint.Unit) -> str:
    base = (1 * unit).to_base_units().units
    num, den = [], []
    for name, power in base._units.items():
        short = _BASE_TEXT.get(name, name)
        term = short if abs(power) == 1 else f"{short}^{_fmt_power(abs(power))}"
        (num if power > 0 else den).append(term)
    text = "*".join(num) or "1"
    return text + "".join("/" + d for d in den)


def parse_unit_text(text: str) -> pint.Unit:
    """A unit from SI text as produced here (e.g. 'V/s^2')."""
    return ureg.parse_units(text.replace("Ohm", "ohm"))


def is_finite(x: float) -> bool:
    return math.isfinite(x)


def quantity_factor(unit_name: str, expected: str) -> float:
    """Factor from a single written unit name (``mV``) to ``expected``; raises PzcError
    (without a position: the caller has one) when it is unknown or of another dimension."""
    factor = _conversion(((unit_name, 1),), expected)
    if factor is None:
        raise PzcError(Diagnostic(Code.DIMENSION, f"'{unit_name}' cannot be converted to {expected}"))
    return factor
