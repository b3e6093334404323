"""A checked ``power`` block -> the chapter V computations, each with its assumptions.

Unnamed solar settings come from the fit to the thesis's two quoted maximum power
points (``solar.fit_to_mpps``: 32 cells, 298.15 K, photocurrent proportional to light);
unnamed battery settings from the Cymbet CBC050 of section 5.4 (50 uAh, 3.8 V, 1 kOhm
assumed). The report says which values were taken from where.
"""
from __future__ import annotations

from dataclasses import replace
from functools import lru_cache
from typing import Optional

from pzc.semantic import model

from . import battery as bat
from . import frequency, life, solar, storage

SOLAR_NAMES = {"cells": "cells", "ideality": "n", "saturation": "i0", "photocurrent": "k_lux",
               "shunt": "rsh", "series": "rs", "temperature": "temperature", "exponent": "lux_exponent"}


def named_block(blocks: dict, name: Optional[str], kind: str, file: str, shape: str, example: str):
    """The block called ``name`` (the first when None) of a file's power or gait blocks
    (`pzc power --name`, `pzc gait --name`)."""
    from pzc.codes import Code
    from pzc.diagnostics import Diagnostic, PzcError, suggest

    if not blocks:
        raise PzcError(Diagnostic(Code.MISSING_FIELD, f"{file} declares no {kind} block",
                                  expected=shape, help=f"see {example}"))
    if name is not None and name not in blocks:
        hint = suggest(name, blocks) or f"{kind} blocks: " + ", ".join(blocks)
        raise PzcError(Diagnostic(Code.UNKNOWN_NAME, f"no {kind} block named '{name}'", text=name,
                                  expected="one of: " + ", ".join(blocks), help=hint))
    return blocks[name or next(iter(blocks))]


def power_from_file(path, name: Optional[str] = None, plot_dir=None) -> dict:
    """`pzc power`: :func:`report` of the spec file's power block called ``name`` (the
    first when None), with the paths of its Figs 5.3, 5.6 and 5.7 when ``plot_dir`` is given."""
    import pzc.pipeline as api

    spec = api.load(path)
    chosen = named_block(spec.powers, name, "power", spec.file,
                         "a `power NAME { storage ... window ... }` block", "examples/power.pzs")
    rep = report(chosen)
    if plot_dir:
        rep["plots"] = [str(p) for p in write_plots(chosen, plot_dir)]
    return rep


def power_ok(rep: dict) -> bool:
    """No plausibility warning on the battery path (`pzc power` exits 1 otherwise)."""
    return not rep.get("battery", {}).get("warnings")


@lru_cache(maxsize=1)
def fitted_array() -> solar.SolarArray:
    """The default array: fitted to 18.88 V / 0.804 uA (200 lux) and 19.64 V / 1.75 uA (400 lux)."""
    return solar.fit_to_mpps().array


#: the area of the thesis's array (5.3: 17 mm x 17 mm), to which the default fit refers
THESIS_AREA = 17e-3 * 17e-3


def solar_array(p: model.PowerSystem) -> solar.SolarArray:
    """The fitted array with the given settings; ``area`` scales the currents (photo and
    saturation current with the area, the shunt resistance against it) from 17 x 17 mm²."""
    settings = dict(p.solar or {})
    base = fitted_array()
    if "area" in settings:
        k = settings.pop("area") / THESIS_AREA
        base = replace(base, k_lux=base.k_lux * k, i0=base.i0 * k, rsh=base.rsh / k)
    given = {SOLAR_NAMES[k]: (int(v) if k == "cells" else v) for k, v in settings.items()}
    return replace(base, **given)


def micro_battery(p: model.PowerSystem) -> bat.MicroBattery:
    b = dict(p.battery or {})
    voltage = b.get("voltage", bat.CBC050.voltage)
    r = b.get("resistance", bat.CBC050.r_internal)
    notes = [f"{k} from the CBC050 defaults" for k in ("voltage", "resistance") if k not in b]
    if "capacity" in b:
        capacity = b["capacity"]
    elif "mass" in b and "density" in b:
        capacity = b["density"] * b["mass"] / voltage
    else:
        capacity = bat.CBC050.capacity_c
        notes.append("capacity from the CBC050 defaults (50 uAh)")
    return bat.MicroBattery(voltage, capacity, r, name="battery", assumptions=tuple(notes))


class PowerReport(dict):
    """:func:`report`'s document (a dict: the JSON of `pzc power`) with the notebook
    views: a short ``repr``, ``_repr_html_`` (the storage, solar and battery numbers),
    ``to_pandas()`` (one row per quantity) and ``plot()`` (Fig 5.3 at the block's light
    and twice it). ``system`` is the checked power block it was computed from."""

    def __init__(self, document: dict, system: model.PowerSystem):
        super().__init__(document)
        self.system = system

    def quantities(self) -> list:
        """(section, quantity, value) of every number and flag of the report."""
        return [(section, key, value) for section, part in self.items() if isinstance(part, dict)
                for key, value in part.items()
                if isinstance(value, (int, float, bool)) or value is None]

    def to_pandas(self):
        """The report's numbers as a DataFrame: columns section, quantity, value. Needs pandas."""
        from pzc.util.views import pandas

        return pandas().DataFrame(self.quantities(), columns=["section", "quantity", "value"])

    def plot(self, ax=None, *, path=None):
        """Fig 5.3 (the array's I-V and P-V at the block's light and twice it, MPP
        marked) as a matplotlib Figure; ``ax``: the caller's two Axes; ``path``: also saved."""
        from . import plots

        array, light = solar_array(self.system), self.system.light or 200.0
        return plots.plot_iv_pv([solar.curves(array, light), solar.curves(array, 2 * light)], path, ax=ax)

    def __repr__(self) -> str:
        s = self["storage"]
        solar_part = self.get("solar")
        rate = "" if solar_part is None else f", solar {solar_part['frequency_per_s']:.4g} chargings/s"
        return (f"<pzc PowerReport {self['power']!r}: {s['chargings']} chargings per window "
                f"{s['window_V'][0]:g}..{s['window_V'][1]:g} V{rate}>")

    def _repr_html_(self) -> str:
        from pzc.util.views import html_table

        rows = [[section, key, f"{value:.6g}" if isinstance(value, float) else value]
                for section, key, value in self.quantities()]
        return html_table(f"power {self['power']}", rows, ["section", "quantity", "value"])


def report(p: model.PowerSystem) -> PowerReport:
    """Every computation the block allows, with its inputs and assumptions."""
    v_min, v_max = p.window
    budget = storage.count_chargings(p.storage, p.load, v_max, v_min, p.loss)
    ideal = storage.count_chargings(p.storage, p.load, v_max, v_min, 0.0)
    out = {"power": p.name, "storage": {
        "capacitance_F": p.storage, "window_V": [v_min, v_max], "load_F": p.load, "loss_J": p.loss,
        "chargings": budget.chargings, "chargings_continuous": budget.chargings_continuous,
        "ideal_chargings": ideal.chargings, "used_per_charging_J": budget.used_per_charging}}
    if p.light is not None:
        out["solar"] = _solar(p, v_min, v_max)
    if p.battery is not None:
        out["battery"] = _battery(p, budget.chargings_continuous)
    return PowerReport(out, p)


def _solar(p: model.PowerSystem, v_min: float, v_max: float) -> dict:
    """The solar-only rate of the window. A window the array cannot reach (its top at or
    above the open-circuit voltage) has no recharge time (None) and 0 chargings/s, with a
    note; the "fixed" reading (the loss is a charging's whole cost) needs a loss > 0."""
    array = solar_array(p)
    point = solar.mpp(array, p.light)
    voc = array.open_circuit_voltage(p.light)
    win = frequency.solar_window(array, p.light, v_min, v_max, p.storage, p.load, p.loss)
    inside = v_min <= point.voltage <= v_max
    by_light = [solar.mpp(array, lux) for lux in (100.0, 200.0, 400.0, 800.0)]
    out = {"light_lux": p.light, "mpp_V": point.voltage, "mpp_A": point.current, "open_circuit_V": voc,
           "mpp_vs_light": [{"lux": m.lux, "V": m.voltage, "A": m.current, "W": m.voltage * m.current}
                            for m in by_light],
           "mpp_W": point.voltage * point.current, "window_contains_mpp": inside,
           "recharges_window": win.reachable,
           "recharge_s": win.recharge_time if win.reachable else None, "chargings": win.chargings,
           "frequency_per_s": win.frequency,
           "frequency_if_loss_is_the_whole_cost_per_s": _fixed_draw_frequency(p, array, v_min, v_max),
           "settings_given": sorted(p.solar or {}),
           "assumption": "settings not given are the fit to the thesis's two MPPs (docs/power.md)"}
    if not win.reachable:
        out["note"] = (f"solar cannot recharge this window: the array's open-circuit voltage at "
                       f"{p.light:g} lux is {voc:.4g} V, not above the window's top {v_max:g} V")
    return out


def _fixed_draw_frequency(p: model.PowerSystem, array: solar.SolarArray, v_min: float,
                          v_max: float) -> Optional[float]:
    """Chargings per second if the switching loss were a charging's whole cost; None
    without a switching loss (a charging would then cost nothing in that reading)."""
    if not p.loss > 0:
        return None
    return frequency.solar_window(array, p.light, v_min, v_max, p.storage, p.load, p.loss,
                                  draw="fixed").frequency


def _battery(p: model.PowerSystem, chargings: float) -> dict:
    b = micro_battery(p)
    v_min, v_max = p.window
    stated = (p.battery or {}).get("power")
    rec = bat.boost_recharge(b, chargings, p.storage, v_min, v_max, p.converter, stated)
    out = {"voltage_V": b.voltage, "capacity_C": b.capacity_c, "internal_resistance_Ohm": b.r_internal,
           "max_power_W": b.max_power, "power_W": rec.battery_power, "converter_efficiency": p.converter,
           "recharge_s": rec.recharge_time, "frequency_per_s": chargings / rec.recharge_time,
           "windows_per_battery": rec.recharges_per_battery,
           "warnings": list(rec.warnings), "assumptions": list(b.assumptions)}
    b_given = p.battery or {}
    if "mass" in b_given and "density" in b_given:
        est = life.life_estimate(b_given["mass"], b_given["density"] / life.WH,
                                 storage.count_chargings(p.storage, p.load, v_max, v_min, p.loss).used_per_charging,
                                 p.converter, p.gait.get("chargings", 3.0), p.gait.get("step", 1e-3))
        out["life"] = {"battery_energy_J": est.battery_energy, "chargings": est.chargings,
                       "steps": est.steps, "distance_m": est.distance,
                       "chargings_per_step": est.chargings_per_step, "step_m": est.step_length}
    return out


def text(rep: dict) -> str:
    s = rep["storage"]
    lines = [f"power {rep['power']}: storage {s['capacitance_F'] * 1e6:.3g} uF, window "
             f"{s['window_V'][0]:g}..{s['window_V'][1]:g} V, load {s['load_F'] * 1e9:.3g} nF, "
             f"switching loss {s['loss_J'] * 1e9:.3g} nJ",
             f"  storage -> actuator charge sharing: {s['chargings']} chargings per window "
             f"({s['ideal_chargings']} without the switching loss); {s['used_per_charging_J'] * 1e6:.3g} uJ "
             "of storage energy per charging"]
    if "solar" in rep:
        p = rep["solar"]
        lines.append(f"  solar at {p['light_lux']:g} lux: MPP {p['mpp_V']:.4g} V, {p['mpp_A'] * 1e6:.4g} uA "
                     f"({p['mpp_W'] * 1e6:.4g} uW){'' if p['window_contains_mpp'] else ' - outside the window'}")
        lines.append("  MPP vs light: " + ", ".join(f"{m['lux']:g} lux {m['V']:.4g} V {m['W'] * 1e6:.3g} uW"
                                                 for m in p["mpp_vs_light"]))
        lines.append(_solar_rate_line(p))
    if "battery" in rep:
        b = rep["battery"]
        lines.append(f"  battery + boost ({b['converter_efficiency'] * 100:.3g} %): {b['power_W'] * 1e3:.4g} mW, "
                     f"recharge {b['recharge_s'] * 1e3:.4g} ms: {b['frequency_per_s']:.4g} chargings/s")
        lines += [f"  warning: {w}" for w in b["warnings"]]
        lines += [f"  assumed: {a}" for a in b["assumptions"]]
        if "life" in b:
            L = b["life"]
            lines.append(f"  battery life: {L['chargings']:.4g} chargings, {L['steps']:.4g} steps "
                         f"({L['chargings_per_step']:g} chargings per step), {L['distance_m']:.4g} m")
    return "\n".join(lines)


def _solar_rate_line(p: dict) -> str:
    if not p["recharges_window"]:
        return f"  solar alone: 0 chargings/s - {p['note']}"
    fixed = p["frequency_if_loss_is_the_whole_cost_per_s"]
    reading = ("no switching loss: the charge sharing is a charging's whole cost" if fixed is None
               else f"{fixed:.4g}/s if the loss is the whole cost of a charging")
    return (f"  solar alone: recharge {p['recharge_s']:.4g} s, {p['chargings']} chargings: "
            f"{p['frequency_per_s']:.4g} chargings/s ({reading})")


def pick(spec: model.Spec, name: Optional[str]) -> model.PowerSystem:
    if name is None:
        return next(iter(spec.powers.values()))
    return spec.powers[name]


def write_plots(p: model.PowerSystem, directory) -> list:
    """Figs 5.3 (I-V and P-V at the light level and twice it), 5.6 (frequency against the
    window half-width about the MPP) and 5.7 (its maximum against light) for the block's
    solar array, storage, load and loss."""
    import numpy as np
    from pathlib import Path

    from . import plots

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    array, light = solar_array(p), p.light or 200.0
    kw = dict(cs=p.storage, ca=p.load, switching_loss=p.loss)
    widths = np.linspace(0.05, 2.0, 40)
    paths = [out / "fig5_3.png", out / "fig5_6.png", out / "fig5_7.png"]
    plots.plot_iv_pv([solar.curves(array, light), solar.curves(array, 2 * light)], paths[0])
    plots.plot_frequency_vs_half_width(
        [frequency.frequency_vs_half_width(array, x, widths, **kw) for x in (light, 2 * light)], paths[1])
    plots.plot_max_frequency_vs_lux(
        frequency.max_frequency_vs_lux(array, np.linspace(100, 800, 8), widths, **kw), paths[2])
    return paths
