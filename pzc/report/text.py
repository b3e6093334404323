"""A Result as readable text: status, sequence, energy, final states against their boxes,
who proved what and why a task is infeasible."""
from __future__ import annotations

import numpy as np

from pzc.report.result import Result
from pzc.util.engineering import format_si, si_prefix

CONVENTION_TEXT = {"drawn": "drawn from the supply, C·Vs·Δu",
                   "quadratic": "thesis eq 3.12, C·Δ(u²)"}


#: units written with "u" for micro in specs (``um``, ``uJ``) and shown with µ in figures
_MICRO_UNITS = ("m", "s", "J", "W", "V", "A", "F", "C", "N", "rad", "Ah", "Nm", "N·m")


def display_unit(unit: str) -> str:
    """A unit as a figure shows it: the ASCII micro prefix "u" written as µ (``um/s`` ->
    ``µm/s``); other units unchanged."""
    return "/".join("\u00b5" + part[1:] if part.startswith("u") and part[1:] in _MICRO_UNITS else part
                    for part in unit.split("/"))


def si_axis(values, unit: str) -> tuple[float, str]:
    """(scale, "nJ"): the prefix of the largest finite magnitude among ``values``, for
    an axis drawn as ``values / scale`` and labelled in the prefixed unit (with µ)."""
    finite = np.abs(np.asarray(values, dtype=float))
    finite = finite[np.isfinite(finite)]
    scale, prefix = si_prefix(float(finite.max()) if finite.size else 0.0)
    return scale, prefix + unit


def warning_lines(warnings, steps: str = "step") -> list[str]:
    """One report line per structured warning (pzc.solvers.quiet): ``warning (source):
    message``, with ``at STEPS(s) 3, 4`` where it names the steps of the solves that raised it."""
    def where(w) -> str:
        return f" at {steps}(s) {', '.join(map(str, w['steps']))}" if w.get("steps") else ""
    return [f"  warning ({w['source']}){where(w)}: {w['message']}" for w in warnings]


def render_text(result: Result) -> str:
    """A readable report: status, sequence, energy, final states against their boxes."""
    lines = [f"task {result.task}: {result.status}  (backend {result.backend}, "
             f"solver {result.solver})"]
    if result.message:
        lines.append(f"  {result.message}")
    if result.solver_info.get("chosen_by"):  # --backend auto: what ran and why
        lines.append(f"  back end chosen by {result.solver_info['chosen_by']}")
    if result.sequence:
        lines.append(f"  sequence ({result.steps} steps of {format_si(result.sample_s, 's')}): "
                     + " ".join(result.sequence))
        lines.append(f"  input V: " + " ".join(f"{v:.6g}" for v in result.input_V))
        for i, node in enumerate(result.circuit_nodes[1:], start=1):
            lines.append(f"  {node} V: " + " ".join(f"{row[i]:.6g}" for row in result.circuit_V))
        lines.append(f"  energy {format_si(result.energy_J, 'J')} ({CONVENTION_TEXT[result.energy_convention]}), "
                     f"{result.charges} charging(s) from the supply, {result.switches} switch(es)")
        if result.objective_unit == "switches":
            lines.append(f"  objective: {result.objective:g} switches")
        elif result.objective_unit == "V":
            lines.append(f"  objective: {result.objective_name} = {result.objective:.6g} V")
        elif result.error_terms and result.objective is not None:
            lines.append(f"  objective: {result.objective_name} = {result.objective:.6g} "
                         "(sum of w·(final - target)², SI, independent simulation)")
        for key, label in (("average_power_W", "average power"), ("next_step_power_W",
                           "power of the next steps (storage reused, thesis 3.3.4)")):
            if key in result.metrics:
                lines.append(f"  {label}: {format_si(result.metrics[key], 'W')}")
        for name, unit in zip(result.signal_names, result.signal_units):
            term = result.error_terms.get(name)
            if term is not None and not term["box"]:
                lines.append(f"  final {name} = {result.final[name]:.6g} {unit}  target "
                             f"{term['target']:.6g}, weight {term['weight']:.4g}, term {term['term']:.4g}")
            if name in result.targets:
                lo, hi = result.targets[name]
                val = result.final[name]
                mark = "ok" if result.final_inside.get(name) else "OUTSIDE"
                extra = f", target {term['target']:.6g}, term {term['term']:.4g}" if term else ""
                lines.append(f"  final {name} = {val:.6g} {unit}  in [{lo:.6g}, {hi:.6g}]  {mark}{extra}")
        lines.append(f"  checked: {'yes' if result.checked else 'NO'} ({result.check_method})")
    info = result.solver_info
    if "gap" in info and info.get("reference"):
        lines.append(f"  {info.get('method', result.solver)} heuristic: {100 * info['gap']:.3g} % above the "
                     f"optimum ({info['reference']})")
    elif info.get("reference"):
        why = "exact reference solve off" if info["reference"] == "off" else info["reference"]
        lines.append(f"  {info.get('method', result.solver)} heuristic: optimality gap not computed ({why})")
    if result.bounds and result.bounds.get("nodes"):
        lines.append(bounds_line(result))
    if result.certificate and result.certificate.get("proved_by"):
        what = "infeasibility" if result.status == "infeasible" else "optimality"
        lines.append(f"  {what} proved by: {result.certificate['proved_by']}")
    if result.diagnosis:
        lines.append(render_diagnosis(result.diagnosis))
    lines += warning_lines(result.warnings)
    t = result.timings
    lines.append(f"  time: parse {t.get('parse_s', 0):.3f} s, compile {t.get('compile_s', 0):.3f} s,"
                 f" solve {t.get('solve_s', 0):.3f} s"
                 + (f" (+ exact reference {t['reference_s']:.3f} s)" if "reference_s" in t else ""))
    return "\n".join(lines)


def bounds_line(result: Result) -> str:
    """Which M and m the products used (eq 3.19): derived boxes, or the naive range."""
    products = result.formulation.get("products", "")
    nodes = result.bounds["nodes"]
    derived = "; ".join(f"{n} in [{b['widest'][0]:.4g}, {b['widest'][1]:.4g}] V"
                        for n, b in nodes.items())
    naive = "; ".join(f"{n} in [{b['naive'][0]:.4g}, {b['naive'][1]:.4g}] V" for n, b in nodes.items())
    if products == "naive":
        return f"  big-M bounds (eq 3.19, products naive: M = Vmax, m = Vmin): {naive}"
    return (f"  big-M bounds (eq 3.19, products {products}, from the mode graph and horizon): "
            f"{derived} (naive: {naive})")


def render_diagnosis(diag: dict) -> str:
    lines = ["  why: " + diag.get("summary", "")]
    for row in diag.get("signals", []):
        lines.append(f"    {row['signal']}: asked [{row['lo']:.6g}, {row['hi']:.6g}] {row['unit']}, "
                     f"reachable [{row['reach_min']:.6g}, {row['reach_max']:.6g}] {row['unit']}")
    if diag.get("smallest_tolerance"):
        tol = ", ".join(f"{k} +- {v:.4g}" for k, v in diag["smallest_tolerance"].items())
        lines.append(f"    smallest tolerances feasible at this horizon "
                     f"(all scaled together by {diag['tolerance_factor']:.4g}x): {tol}")
    shortest = diag.get("shortest_horizon") or {}
    if shortest and shortest.get("steps") is None:
        lines.append(f"    shortest feasible horizon: not found ({shortest.get('note', '')})")
    for h in diag.get("help", []):
        lines.append(f"  help: {h}")
    return "\n".join(lines)
