"""Semantic checks of ``power`` blocks (thesis chapter V, Fig 5.1).

    power pack {
        storage   1 uF                    # each storage capacitor
        window    18.2 V .. 19.6 V        # the storage voltage window Vs_min .. Vs_max
        loss      600 nJ                  # switching loss per actuator charging
        load      1 nF                    # the actuator capacitance a charging fills
        light     200 lux
        solar     cells 32, ideality 1.075, saturation 2e-16 A, photocurrent 5 nA/lux, shunt 118 MOhm
        battery   capacity 50 uA*h, voltage 3.8 V, resistance 1 kOhm, mass 10 mg, density 200 W*h/kg
        converter 20 %
        gait      chargings 3, step 1 mm
    }

A mixin of :class:`pzc.semantic.analyser.Analyser`; it reports into ``self.sink``.
"""
from __future__ import annotations

import math
from typing import Optional

from pzc.semantic import model
from pzc.diagnostics import suggest
from pzc.grammar import ast
from pzc.codes import Code

#: setting name -> SI unit ("" for a plain number) per component
GROUPS = {
    "solar": {"cells": "", "area": "m^2", "ideality": "", "saturation": "A", "photocurrent": "A/lx",
              "shunt": "Ohm", "series": "Ohm", "temperature": "K", "exponent": ""},
    "battery": {"capacity": "C", "voltage": "V", "resistance": "Ohm", "mass": "kg", "density": "J/kg",
                "power": "W"},
    "gait": {"chargings": "", "step": "m"},
}
#: settings that count things: whole numbers only (a series string of 0.5 cells has no
#: diode voltage scale)
WHOLE = {"solar cells"}
SINGLE = {"storage": "F", "loss": "J", "load": "F", "light": "lx"}
# pzc power counts the chargings of a window one by one (storage.count_chargings, thesis
# Fig 5.1); more than this many would take minutes and gigabytes, so they are refused.
MAX_CHARGINGS = 100_000


class PowerChecks:
    def power(self, block: ast.Block) -> Optional[model.PowerSystem]:
        fields = self.single_fields(block)
        values = {k: self.positive(fields[k].value, unit, k, strict=(k != "loss"))
                  for k, unit in SINGLE.items() if k in fields}
        if "storage" not in fields or "window" not in fields:
            missing = "storage" if "storage" not in fields else "window"
            self.error(Code.MISSING_FIELD, f"power '{block.name.text}' has no '{missing}'", block.name.span,
                       expected="`storage CAPACITANCE` and `window VMIN .. VMAX`",
                       help="e.g. `storage 1 uF` and `window 18 V .. 19 V`")
            return None
        window = self.window(fields["window"])
        groups = {k: self.group(fields[k], k) for k in GROUPS if k in fields}
        converter = self.converter(fields.get("converter"))
        if None in values.values() or window is None or None in groups.values() or converter is None:
            return None
        if not self.every_field_used(block, fields, groups):
            return None
        if not self.chargings_countable(fields["storage"], values["storage"], values.get("load", 1e-9), window):
            return None
        if not self.one_charging_fits(fields, values["storage"], values.get("load", 1e-9),
                                      values.get("loss", 600e-9), window):
            return None
        return model.PowerSystem(block.name.text, values["storage"], window,
                                 values.get("loss", 600e-9), values.get("load", 1e-9), values.get("light"),
                                 groups.get("solar"), groups.get("battery"), converter,
                                 groups.get("gait", {}), block.span)

    def every_field_used(self, block: ast.Block, fields: dict, groups: dict) -> bool:
        """Refuse the fields no computation of the block would read (issue 11: never
        ignore a field the user wrote): the solar array without a light level, an area
        together with the array's own currents it would scale, half of the battery's
        mass and density, a gait or a converter without what uses them."""
        name, ok = block.name.text, True
        battery = groups.get("battery") or {}
        life = "mass" in battery and "density" in battery

        def refuse(span, message, expected, help=""):
            nonlocal ok
            self.error(Code.UNUSED_FIELD, message, span, expected=expected, help=help)
            ok = False

        if "solar" in fields and "light" not in fields:
            refuse(fields["solar"].key_span, f"power '{name}' has a solar array but no light level",
                   "a `light LUX` line (the solar computations run at that light)",
                   "e.g. `light 200 lux`, or remove the `solar` line")
        solar = {p.name.text: p for p in fields["solar"].value.pairs} if "solar" in fields else {}
        scaled = [k for k in ("photocurrent", "saturation", "shunt") if k in solar]
        if "area" in solar and scaled:
            refuse(solar["area"].span, f"solar area scales the fitted array's photocurrent, saturation "
                   f"current and shunt, but {', '.join(scaled)} {'is' if len(scaled) == 1 else 'are'} "
                   "given, which would replace what it scales",
                   "either `area` or the array's own photocurrent / saturation / shunt")
        pairs = {p.name.text: p for p in fields["battery"].value.pairs} if "battery" in fields else {}
        for have, need in (("mass", "density"), ("density", "mass")):
            if have in pairs and need not in pairs:
                refuse(pairs[have].span, f"battery {have} without its {need}: the two together give the "
                       "battery's energy (the life estimate) and, without `capacity`, its capacity",
                       f"`{need}` on the same battery line", "e.g. `mass 10 mg, density 200 W*h/kg`")
        if "gait" in fields and not life:
            refuse(fields["gait"].key_span, f"power '{name}' has a gait line but no battery mass and "
                   "density: the gait's chargings and step only enter the battery life estimate",
                   "`battery ... mass M, density D` in the same block",
                   "or give the gait in a `gait` block (`pzc gait`)")
        if "converter" in fields and "battery" not in fields:
            refuse(fields["converter"].key_span, f"power '{name}' has a converter but no battery: the "
                   "converter only boosts the battery", "a `battery ...` line, or no `converter`")
        return ok

    def chargings_countable(self, field: ast.Field, cs: float, ca: float, window) -> bool:
        """At most MAX_CHARGINGS chargings fit in the window: without loss each one leaves
        the storage at cs/(cs+ca) of its voltage (charge sharing), so the count is at most
        ln(Vmax/Vmin) / ln(1 + ca/cs); a switching loss only makes it smaller."""
        lo, hi = window
        bound = math.log(hi / lo) / math.log1p(ca / cs)
        if bound <= MAX_CHARGINGS:
            return True
        self.error(Code.LIMIT, f"the storage gives up to {bound:.3g} chargings of the {ca:g} F load in "
                   f"its window, more than the {MAX_CHARGINGS:,} pzc power counts", field.value.span,
                   expected=f"at most {MAX_CHARGINGS:,} chargings per window",
                   help="check the storage capacitance and its unit prefix")
        return False

    def one_charging_fits(self, fields: dict, cs: float, ca: float, loss: float, window) -> bool:
        """The window gives at least one whole charging (Fig 5.1): from Vmax the storage
        shares its charge with the empty load, v = Vmax·cs/(cs + ca), and pays the
        switching loss out of ½·cs·v²; what is left must keep it at or above Vmin.
        Otherwise every per-charging figure of `pzc power` and `pzc gait` is undefined."""
        lo, hi = window
        shared = hi * cs / (cs + ca)
        left = 0.5 * cs * shared ** 2 - loss
        if left >= 0.5 * cs * lo ** 2:
            return True
        if loss > 0 and 0.5 * cs * shared ** 2 >= 0.5 * cs * lo ** 2:
            field, why = fields.get("loss"), (f"the switching loss {loss:.4g} J leaves less than "
                                              f"the window's {lo:g} V after the first charging")
        else:
            field, why = fields["window"], (f"charge sharing alone takes the storage from {hi:g} V "
                                            f"to {shared:.4g} V, below the window's {lo:g} V")
        field = field or fields["window"]  # the default 600 nJ loss: point at the window
        self.error(Code.POWER_WINDOW, f"the storage window gives no whole charging of the load: {why}",
                   field.value.span, expected="a window, storage and loss that allow at least one charging",
                   help="widen the window, enlarge the storage, or check the loss and its unit prefix")
        return False

    def window(self, f: ast.Field) -> Optional[tuple[float, float]]:
        r: ast.ParamRange = f.value
        lo, hi = self.si(r.lo, "V", "the window's lower end"), self.si(r.hi, "V", "the window's upper end")
        if lo is None or hi is None:
            return None
        if not 0 < lo < hi:
            self.error(Code.POWER_WINDOW, "the storage window must run upwards from a positive voltage", r.span,
                       expected="VMIN .. VMAX with 0 < VMIN < VMAX", help="e.g. `window 18 V .. 19 V`")
            return None
        return lo, hi

    def group(self, f: ast.Field, kind: str) -> Optional[dict]:
        allowed, out = GROUPS[kind], {}
        for pair in f.value.pairs:
            name = pair.name.text
            if name not in allowed:
                self.error(Code.UNKNOWN_NAME, f"unknown {kind} setting '{name}'", pair.name.span,
                           expected="one of: " + ", ".join(allowed), help=suggest(name, allowed))
                return None
            if name in out:
                self.error(Code.DUPLICATE, f"{kind} {name} is given twice", pair.span, expected="each once")
                return None
            value = self.pair_value(pair, allowed[name], f"{kind} {name}")
            if value is None:
                return None
            out[name] = value
        return out

    def pair_value(self, pair: ast.Pair, unit: str, what: str) -> Optional[float]:
        if unit == "":
            if isinstance(pair.value, ast.Quantity):
                self.error(Code.DIMENSION, f"{what} is a plain number", pair.value.span,
                           expected="a number without a unit")
                return None
            value = self.plain(pair.value, what)
        elif isinstance(pair.value, ast.Number):
            self.error(Code.DIMENSION, f"{what} needs a unit", pair.value.span,
                       expected=f"a quantity in {unit}")
            return None
        else:
            value = self.si(pair.value, unit, what)
        if value is not None and value <= 0:
            self.error(Code.SIGN, f"{what} must be positive", pair.value.span, expected="a positive value")
            return None
        if value is not None and what in WHOLE and not float(value).is_integer():
            self.error(Code.WHOLE, f"{what} must be a whole number", pair.value.span,
                       expected="a whole number, e.g. 32", help=f"e.g. `{pair.name.text} {max(1, round(value))}`")
            return None
        return value

    def converter(self, f: Optional[ast.Field]) -> Optional[float]:
        if f is None:
            return 0.20
        p = (self.plain(f.value, "the converter efficiency") if isinstance(f.value, ast.Number)
             else f.value.value)
        if p is None:
            return None
        if not 0 < p <= 100:
            self.error(Code.PERCENT, f"a converter efficiency of {f.value.text} %", f.value.span,
                       expected="0 < efficiency <= 100 %")
            return None
        return p / 100.0


class GaitChecks:
    """``gait NAME { power P  rate 5 Hz  length 1 mm  move t1, t2, t3 }``."""

    def gait(self, block: ast.Block) -> Optional[model.Gait]:
        fields = self.single_fields(block)
        missing = [k for k in ("power", "rate", "move") if k not in fields]
        for key in missing:
            self.error(Code.MISSING_FIELD, f"gait '{block.name.text}' has no '{key}'", block.name.span,
                       expected="`power NAME`, `rate STEPS_PER_SECOND` and `move TASK, ...`",
                       help="e.g. `power thesis`, `rate 5 Hz`, `move swing, swing, swing`")
        if missing:
            return None
        power = fields["power"].value
        ok = self.known(power, getattr(self, "powers", {}), "power block")
        moves = fields["move"].value
        ok = all([self.known(m, self.tasks_declared, "task") for m in moves]) and ok
        rate = self.positive(fields["rate"].value, "Hz", "the step rate")
        length = self.positive(fields["length"].value, "m", "the step length") if "length" in fields else 1e-3
        if not ok or rate is None or length is None:
            return None
        return model.Gait(block.name.text, power.text, rate, length, tuple(m.text for m in moves), block.span)

    def known(self, name: ast.Name, table, what: str) -> bool:
        if name.text in table:
            return True
        self.error(Code.UNKNOWN_NAME, f"no {what} named '{name.text}'", name.span,
                   expected="one of: " + (", ".join(table) or f"(no {what} declared)"),
                   help=suggest(name.text, table))
        return False
