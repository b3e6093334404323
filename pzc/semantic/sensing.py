"""Semantic checks of sensor-scheduling tasks (thesis chapter IV, eq 4.1).

* ``start SIG VALUE +- SD``: a Gaussian initial state, x(0) ~ N(mean, P0) with P0 the
  diagonal of the squared standard deviations;
* ``disturbance noise input SD``: Gaussian noise on the input in volts, w(k) ~ N(0, SD²)
  entering through the input matrix (Bw = B, the thesis's default);
* ``sensor SIG NOISE``: the measured signals (rows of C) and their noise std (R);
* ``measurements N``, ``updates N`` (<= measurements), ``delay STEPS | TIME``,
  ``montecarlo N``.

A mixin of :class:`pzc.semantic.analyser.Analyser`; it reports into ``self.sink``.
"""
from __future__ import annotations

from typing import Optional

from pzc.semantic import model
from pzc.grammar import ast
from pzc.codes import Code

SENSING_FIELDS = ("measurements", "updates", "delay", "montecarlo")
INPUT = "input"  # the plant input, in a `disturbance noise` line


class SensingChecks:
    """Methods used by Analyser.task / start / disturbance."""

    def start_spread(self, item: ast.StartItem, info, owner) -> Optional[float]:
        """The standard deviation of a ``+- SD`` start (0 without one); None after an error."""
        if item.spread is None:
            return 0.0
        if owner == "circuit":
            self.error(Code.SPREAD, "a circuit node starts at a known voltage", item.spread.span,
                       expected="no `+- SD` on a node's start value",
                       help="the spread describes an uncertain mechanical start (thesis 4.1)")
            return None
        sd = self.si(item.spread, info.unit, f"the spread of start {info.name}")
        if sd is not None and sd < 0:
            self.error(Code.SIGN, "a standard deviation cannot be negative", item.spread.span,
                       expected=f"a quantity >= 0 in {info.unit}")
            return None
        return sd

    def noise_item(self, item: ast.StartItem, signals) -> Optional[model.StartValue]:
        """One item of ``disturbance noise``: a signal's std, or ``input`` in volts."""
        if item.spread is not None:
            self.error(Code.SPREAD, "a noise level has no spread", item.spread.span,
                       expected="`SIGNAL STD` items", help="remove the `+- ...` part")
            return None
        if item.signal.text == INPUT and INPUT not in (signals or {}).get("", {}):
            std = self.si(item.value, "V", "the input noise")
            return None if std is None or not self.non_negative(std, item.value, "V") else \
                model.StartValue(INPUT, std, item.span, INPUT)
        found = self.signal(item.signal, signals) if signals is not None else None
        if found is None:
            return None
        _, info = found
        std = self.si(item.value, info.unit, f"the noise on {info.name}")
        if std is None or not self.non_negative(std, item.value, info.unit):
            return None
        return model.StartValue(info.name, std, item.span)

    def non_negative(self, std: float, quantity: ast.Quantity, unit: str) -> bool:
        if std < 0:
            self.error(Code.SIGN, "a standard deviation cannot be negative", quantity.span,
                       expected=f"a quantity >= 0 in {unit}")
            return False
        return True

    def sensing(self, block: ast.Block, fields, signals, steps, sample, spans):
        """Sensing settings; None for a task without sensors, False after an error."""
        sensors = block.all("sensor")
        extra = [fields[k] for k in SENSING_FIELDS if k in fields]
        if not sensors:
            for f in extra:
                self.error(Code.MISSING_FIELD, f"'{f.key}' needs a `sensor` line", f.key_span,
                           expected="`sensor SIGNAL NOISE`, e.g. `sensor theta 0.01 rad`",
                           help="sensor scheduling (thesis chapter IV) starts from what is measured")
            return False if extra else None
        spans["sensor"] = sensors[0].span
        found = [self.sensor(f, signals) for f in sensors]
        counts = {k: self.count(fields.get(k), least) for k, least in
                  (("measurements", 1), ("updates", 0), ("montecarlo", 1))}
        delay = self.delay(fields.get("delay"), sample)
        if None in found or None in counts.values() or delay is None or signals is None:
            return False
        m = counts["measurements"] if fields.get("measurements") else 1
        u = counts["updates"] if fields.get("updates") else 1
        if u > m:
            self.error(Code.SCHEDULE, f"{u} updates but only {m} measurement(s)", fields["updates"].span,
                       expected="updates <= measurements (thesis 4.2: b <= a)",
                       help="an update without a new measurement learns nothing new")
            return False
        if steps is not None and m > steps:
            self.error(Code.SCHEDULE, f"{m} measurements in {steps} steps", fields["measurements"].span,
                       expected=f"at most one measurement per step ({steps})")
            return False
        mc = counts["montecarlo"] if fields.get("montecarlo") else 1000
        return model.Sensing(tuple(found), m, u, delay, mc, sensors[0].span)

    def sensor(self, f: ast.Field, signals) -> Optional[model.Sensor]:
        decl: ast.SensorDecl = f.value
        if signals is None:
            return None
        found = self.signal(decl.signal, signals, decl.owner)
        if found is None:
            return None
        owner, info = found
        noise = self.si(decl.noise, info.unit, f"the noise of sensor {info.name}")
        if noise is None or not self.non_negative(noise, decl.noise, info.unit):
            return None
        return model.Sensor(info.name, noise, f.span, owner)

    def count(self, field: Optional[ast.Field], least: int) -> Optional[int]:
        if field is None:
            return least
        n = field.value.value
        if not float(n).is_integer() or n < least:
            self.error(Code.WHOLE, f"{field.key} {field.value.text} is not a whole number >= {least}",
                       field.value.span, expected=f"a whole number >= {least}")
            return None
        return int(n)

    def delay(self, field: Optional[ast.Field], sample) -> Optional[int]:
        """The update delay in steps: a number of steps or a time (a multiple of the sample)."""
        if field is None:
            return 0
        v = field.value
        if isinstance(v, ast.Number):
            if not float(v.value).is_integer() or v.value < 0:
                self.error(Code.WHOLE, f"delay {v.text} is not a whole number of steps >= 0", v.span,
                           expected="a whole number of steps, or a time such as 0.3 ms")
                return None
            return int(v.value)
        t = self.si(v, "s", "the delay")
        if t is None or sample is None:
            return None
        steps = t / sample
        if t < 0 or abs(steps - round(steps)) > 1e-9 * max(1.0, abs(steps)):
            self.error(Code.WHOLE, "the delay is not a whole number of samples", v.span,
                       expected=f"a multiple of the sample time ({sample:g} s)")
            return None
        return int(round(steps))
