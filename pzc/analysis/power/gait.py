"""Gait requirements against the power system (thesis 5.2, 5.3 and Fig 5.8).

A ``gait`` block names the tasks one step performs (in a tripod gait three legs move
per step, the other three stand), the step rate and length, and a ``power`` block.
Each task is compiled and verified as usual; its chargings and energy add up to the
step's. The required switching frequency is chargings per step × steps per second
(thesis 5.1: "gait performance ... can be converted to a required switching
frequency"); the source decision of 5.3 compares it with what the solar array alone
and the battery path give (:mod:`pzc.analysis.power.from_spec`).
"""
from __future__ import annotations

from typing import Optional

from pzc.semantic import model

from .from_spec import named_block, report


def gait_from_file(path, name: Optional[str] = None, backend: str = "auto") -> dict:
    """`pzc gait`: :func:`gait_report` of the spec file's gait called ``name`` (the first
    when None); an unknown back end is a usage error before any task is solved."""
    import pzc.pipeline as api
    from pzc.diagnostics import UsageError
    from pzc.solvers import UnknownBackend, get_backend

    try:  # before any task is solved ("auto" chooses per task)
        if backend != "auto":
            get_backend(backend)
    except UnknownBackend as exc:
        raise UsageError(f"--backend: unknown back end {exc.name!r}; {exc.help}") from None
    spec = api.load(path)
    gait = named_block(spec.gaits, name, "gait", spec.file,
                       "a `gait NAME { power P rate R move TASK, ... }` block", "examples/tripod.pzs")
    return gait_report(spec, gait, backend)


def gait_ok(rep: dict) -> bool:
    """Every task solved and a source (solar or battery) keeps up (`pzc gait` exits 1 otherwise)."""
    return rep["source"] != "neither" and not rep["failed"]


def gait_report(spec: model.Spec, gait: model.Gait, backend: str = "auto") -> dict:
    from pzc.analysis.robust_compile import compile_task

    solved = {name: compile_task(spec, name, backend) for name in dict.fromkeys(gait.moves)}
    failed = [n for n, r in solved.items() if not r.ok]
    tasks = [{"task": n, "status": solved[n].status, "chargings": solved[n].charges,
              "energy_J": solved[n].energy_J} for n in gait.moves]
    chargings = sum(t["chargings"] or 0 for t in tasks)
    energy = sum(t["energy_J"] or 0.0 for t in tasks)
    power = report(spec.powers[gait.power])
    required = chargings * gait.rate
    per_charging = power["storage"]["used_per_charging_J"]
    out = {"gait": gait.name, "power": gait.power, "rate_per_s": gait.rate, "length_m": gait.length,
           "tasks": tasks, "failed": failed, "chargings_per_step": chargings,
           "actuator_energy_per_step_J": energy, "actuator_power_W": energy * gait.rate,
           "storage_energy_per_step_J": chargings * per_charging,
           "required_chargings_per_s": required, "speed_m_per_s": gait.rate * gait.length}
    out.update(_source(power, required))
    out.update(_range(spec.powers[gait.power], power, chargings, gait.length))
    return out


def _source(power: dict, required: float) -> dict:
    """Thesis 5.3: the solar array when it can, else the battery through the converter.
    A window the array cannot reach gives solar 0/s, and its note is kept."""
    solar = power.get("solar", {}).get("frequency_per_s")
    battery = power.get("battery", {}).get("frequency_per_s")
    if solar is not None and solar >= required:
        source = "solar"
    elif battery is not None and battery >= required:
        source = "battery"
    else:
        source = "neither"
    out = {"solar_chargings_per_s": solar, "battery_chargings_per_s": battery, "source": source}
    if "note" in power.get("solar", {}):
        out["solar_note"] = power["solar"]["note"]
    return out


def _range(p: model.PowerSystem, power: dict, chargings_per_step: float, length: float) -> dict:
    """Steps and distance on the battery (section 5.4), when it has a mass and a density."""
    b = p.battery or {}
    if not ("mass" in b and "density" in b) or chargings_per_step == 0:
        return {}
    usable = b["mass"] * b["density"] * p.converter
    steps = usable / (chargings_per_step * power["storage"]["used_per_charging_J"])
    return {"battery_steps": steps, "battery_range_m": steps * length}


def text(rep: dict) -> str:
    lines = [f"gait {rep['gait']}: {rep['rate_per_s']:g} steps/s of {rep['length_m'] * 1e3:g} mm "
             f"({rep['speed_m_per_s'] * 1e3:g} mm/s), power {rep['power']}"]
    for t in rep["tasks"]:
        e = "" if t["energy_J"] is None else f", {t['energy_J'] * 1e9:.1f} nJ"
        lines.append(f"  {t['task']}: {t['status']}, {t['chargings']} charging(s){e}")
    lines.append(f"  per step: {rep['chargings_per_step']} chargings, actuator energy "
                 f"{rep['actuator_energy_per_step_J'] * 1e9:.1f} nJ ({rep['actuator_power_W'] * 1e6:.4g} uW "
                 f"at this rate), {rep['storage_energy_per_step_J'] * 1e6:.4g} uJ from the storage")
    solar, battery = rep["solar_chargings_per_s"], rep["battery_chargings_per_s"]
    unreachable = " (cannot recharge the storage window)" if "solar_note" in rep else ""
    avail = ", ".join(f"{k} {v:.4g}/s{note}" for k, v, note in (("solar", solar, unreachable),
                                                               ("battery", battery, ""))
                      if v is not None)
    lines.append(f"  required {rep['required_chargings_per_s']:.4g} chargings/s; available: {avail or 'none'}"
                 f" -> source: {rep['source']}")
    if "battery_range_m" in rep:
        lines.append(f"  on the battery: {rep['battery_steps']:.4g} steps, {rep['battery_range_m']:.4g} m")
    if "solar_note" in rep:
        lines.append(f"  {rep['solar_note']}")
    if rep["failed"]:
        lines.append("  tasks that did not solve: " + ", ".join(rep["failed"]))
    return "\n".join(lines)
