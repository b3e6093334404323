"""Semantic checks of uncertainty and of the error objective.

* parameter ranges on the fields that shape the dynamics (thesis 2.5.1: inertia,
  damping, stiffness, gain), written ``NOMINAL +- 10 %``, ``NOMINAL +- AMOUNT``,
  ``LO .. HI`` or ``NOMINAL in LO .. HI``;
* ``robust`` task lines (the algorithm of thesis Fig 2.8 runs on them);
* ``minimize error`` with ``weight`` lines: Σ w_i (s_i(N) - target_i)² over the final
  lines (eq 2.9 with weights; eq 4.17 uses the same form).

A mixin of :class:`pzc.semantic.analyser.Analyser`; it reports into ``self.sink``.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Optional

from pzc.semantic import model, units
from pzc.diagnostics import PzcError, suggest
from pzc.grammar import ast
from pzc.codes import Code

UNCERTAIN_FIELDS = ("inertia", "damping", "stiffness", "gain")
RANGE_EXAMPLE = "e.g. `stiffness 3.2e-6 N*m/rad +- 10 %` or `stiffness 127.9 .. 190.5 N*m/rad`"


class UncertainChecks:
    """Methods used by Analyser.physical / electrical / task."""

    # -- actuator fields ----------------------------------------------------------------
    def field_value(self, f: ast.Field, unit: str) -> tuple[Optional[float], Optional[model.ParameterRange]]:
        """(nominal SI value, its range or None) of an actuator field."""
        if not isinstance(f.value, ast.ParamRange):
            return self.si(f.value, unit, f.key), None
        if f.key not in UNCERTAIN_FIELDS:
            self.error(Code.PARAM_RANGE, f"'{f.key}' cannot be given as a range", f.value.span,
                       expected=f"a single value in {unit}",
                       help="ranges describe uncertain dynamics: inertia, damping, stiffness or gain")
            return None, None
        return self.param_range(f, unit)

    def param_range(self, f: ast.Field, unit: str):
        r: ast.ParamRange = f.value
        what = f"the {f.key} range"
        if r.percent is not None or r.spread is not None:
            nominal = self.si(r.nominal, unit, f.key)
            half = self.range_half_width(r, nominal, unit, what)
            if nominal is None or half is None:
                return None, None
            lo, hi = nominal - half, nominal + half
        else:
            lo, hi = self.si(r.lo, unit, what), self.si(r.hi, unit, what)
            nominal = self.si(r.nominal, unit, f.key) if r.nominal is not None else None
            if lo is None or hi is None or (r.nominal is not None and nominal is None):
                return None, None
            if lo > hi:
                self.error(Code.PARAM_RANGE, f"{what} runs backwards: {r.lo.value.text} is above "
                           f"{r.hi.value.text}", r.span, expected="LO .. HI with LO <= HI",
                           help="swap the two ends")
                return None, None
            nominal = 0.5 * (lo + hi) if nominal is None else nominal
            if not lo <= nominal <= hi:
                self.error(Code.PARAM_RANGE, f"the nominal {f.key} lies outside its range", r.nominal.span,
                           expected=f"a nominal value between {r.lo.value.text} and {r.hi.value.text}")
                return None, None
        if not self.range_allowed(f, lo, hi, unit):
            return None, None
        return nominal, model.ParameterRange(f.key, nominal, lo, hi, f.span)

    def range_half_width(self, r: ast.ParamRange, nominal, unit, what) -> Optional[float]:
        if r.percent is not None:
            p = r.percent.value
            if not 0 <= p < 100:
                self.error(Code.PERCENT, f"{what} of {r.percent.text} % is not between 0 and 100",
                           r.percent.span, expected="a percentage 0 <= p < 100")
                return None
            return None if nominal is None else abs(nominal) * p / 100.0
        half = self.si(r.spread, unit, what)
        if half is not None and half < 0:
            self.error(Code.SIGN, f"{what} is negative", r.spread.span,
                       expected=f"a spread >= 0 in {unit}")
            return None
        return half

    def range_allowed(self, f: ast.Field, lo: float, hi: float, unit: str) -> bool:
        """Inertia must stay positive and the gain must not cross zero over the range."""
        if f.key == "inertia" and lo <= 0:
            self.error(Code.SIGN, "the inertia range reaches zero or below", f.value.span,
                       expected=f"a range of positive values in {unit}")
            return False
        if f.key == "gain" and lo <= 0 <= hi:
            self.error(Code.ZERO_GAIN, "the gain range contains zero: the input could not move the "
                       "actuator", f.value.span, expected=f"a range of one sign in {unit}")
            return False
        return True

    # -- tasks ----------------------------------------------------------------------------
    def robust(self, field: Optional[ast.Field], act, spans) -> Optional[model.Robust] | bool:
        """``robust`` -> Robust settings; None when absent, False after an error."""
        if field is None:
            return None
        spans["robust"] = field.span
        decl: ast.RobustDecl = field.value
        values, ok = {}, True
        for s in decl.settings:
            ok = self.robust_setting(s, values) and ok
        if act is not None and not getattr(act, "ranges", ()):
            self.error(Code.PARAM_RANGE, f"task is robust but actuator '{act.name}' has no parameter ranges",
                       field.span, expected="an actuator with at least one uncertain field",
                       help=RANGE_EXAMPLE)
            return False
        return model.Robust(span=field.span, **values) if ok else False

    def robust_setting(self, s: ast.Setting, values: dict) -> bool:
        name = s.name.text
        if name not in model.ROBUST_SETTINGS:
            self.error(Code.UNKNOWN_NAME, f"unknown robust setting '{name}'", s.name.span,
                       expected="one of: " + ", ".join(model.ROBUST_SETTINGS),
                       help=suggest(name, model.ROBUST_SETTINGS))
            return False
        v = s.value.value
        least = 0 if name == "seed" else 1
        if not float(v).is_integer() or v < least:
            self.error(Code.WHOLE, f"robust {name} {s.value.text} is not a whole number >= {least}",
                       s.value.span, expected=f"a whole number >= {least}")
            return False
        if name in values:
            self.error(Code.DUPLICATE, f"robust {name} is given twice", s.span, expected="each setting once")
            return False
        values[name] = int(v)
        return True

    def targets_and_weights(self, block: ast.Block, final: Optional[tuple], objective, signals,
                            sensing: bool = False):
        """Final lines with weights for ``minimize error`` (and for the error of a sensing
        task, thesis 4.5, whatever its objective); checks that a target without a
        tolerance is only used with that objective and a ``weight`` line only with one of
        the two."""
        if final is None or objective is None:
            return final
        weights = block.all("weight")
        if objective.kind != "error" and sensing:
            for f in block.all("final"):
                if f.value.tolerance is None:
                    self.error(Code.MISSING_FIELD, f"final {f.value.signal.text} has a target but no "
                               "tolerance", f.span, expected="`+- TOLERANCE` after the target",
                               help=f"`minimize {objective.kind}` needs final boxes; the sensing "
                               "error is measured from their targets")
            return self.weighted(final, weights, signals)
        if objective.kind != "error":
            for f in block.all("final"):
                if f.value.tolerance is None:
                    self.error(Code.MISSING_FIELD, f"final {f.value.signal.text} has a target but no "
                               "tolerance", f.span, expected="`+- TOLERANCE` after the target",
                               help="a final line without a tolerance is a target for "
                               "`minimize error`; give it a box, e.g. `+- 0.01 rad`")
            for w in weights:
                self.error(Code.UNUSED_FIELD, "'weight' is only used by `minimize error` and sensor "
                           "scheduling", w.key_span,
                           expected=f"`minimize error` or a `sensor` line, or no weight lines for "
                           f"{objective.kind}",
                           help="remove the weight line, or minimise the final error")
            return final
        return self.weighted(final, weights, signals)

    def weighted(self, final: tuple, weights, signals) -> Optional[tuple]:
        """FinalBox per line with its SI weight (1 unless a ``weight`` line gives one)."""
        by_label = {(b.owner, b.signal): b for b in final}
        given, dims = {}, {}
        for w in weights:
            found = self.weight_line(w, signals, by_label)
            if found is None:
                return None
            key, value, dim, span = found
            if key in given:
                self.error(Code.DUPLICATE, f"'weight {key[1]}' is given twice", span,
                           expected="one weight per final signal")
                return None
            given[key], dims[key] = value, (dim, span)
        if dims and not self.terms_share_a_unit(final, dims, signals):
            return None
        return tuple(replace(b, weight=given.get((b.owner, b.signal), 1.0)) for b in final)

    def terms_share_a_unit(self, final: tuple, weighted: dict, signals) -> bool:
        """Every term w·(s - target)² of the error has one unit, unweighted ones (w = 1,
        the signal's unit squared) included. An unweighted term sets the unit when there
        is one (a weight can be rescaled, a signal's unit cannot); a mismatch is reported
        at the term's weight line, or at its final line when it has none. Checked once a
        weight is given: without any, every term is taken in SI numbers with weight 1."""
        terms = []
        for b in final:
            if (b.owner, b.signal) in weighted:
                dim, span = weighted[(b.owner, b.signal)]
                terms.append((dim, span, True, b))
            elif b.signal in signals.get(b.owner, {}):
                unit = units.parse_unit_text(signals[b.owner][b.signal].unit)
                terms.append(((unit ** 2).dimensionality, b.span, False, b))
        if not terms:
            return True
        terms.sort(key=lambda t: (t[2], t[1].line))  # unweighted first, then in line order
        ref_dim, ref_span, ref_weighted, ref = terms[0]
        for dim, span, is_weighted, box in terms[1:]:
            if dim == ref_dim:
                continue
            of_ref = f"line {ref_span.line}" + ("" if ref_weighted else f" (`final {ref.signal}`, weight 1)")
            self.error(Code.DIMENSION, "the weighted error terms have different units", span,
                       expected=f"weight × signal² in the unit of {of_ref}",
                       help="scale each weight so that every term has the same unit, e.g. "
                       "`weight theta 5.3e4 s^-2` next to an unweighted omega in rad/s"
                       + ("" if is_weighted else f"; add a `weight {box.signal} ...` line"))
            return False
        return True

    def weight_line(self, w: ast.Field, signals, by_label):
        decl: ast.WeightDecl = w.value
        found = self.signal(decl.signal, signals, decl.owner)
        if found is None:
            return None
        owner, info = found
        if (owner, info.name) not in by_label:
            self.error(Code.MISSING_FIELD, f"weight {info.name} has no final line", w.span,
                       expected=f"a `final {info.name} TARGET` line for the target",
                       help="the error is measured from the final line's target")
            return None
        try:
            unit = units.resolve(decl.value.unit)
        except PzcError as err:
            self.sink.items.extend(err.diagnostics)
            return None
        value = decl.value.value.value * units.si_factor(unit)
        if not math.isfinite(value) or value < 0:
            self.error(Code.SIGN, "a weight must be zero or positive", decl.value.span,
                       expected="a finite weight >= 0")
            return None
        dim = (unit * units.parse_unit_text(info.unit) ** 2).dimensionality
        return (owner, info.name), value, dim, w.span
