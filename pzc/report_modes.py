"""Result assembly for mode circuits (thesis Case 2): the same :class:`Result` as for
fixed levels, plus the circuit's node voltages, who proved optimality, the interval
bounds behind the big-M rows and the power figures of section 3.3.4."""
from __future__ import annotations

import numpy as np

from pzc.check import next_step_power, signal_label
from pzc.ir import Solution
from pzc.report import Result, _status, check_failure_message, plain_info

_UNITS = {"energy": "J", "switches": "switches", "final": "V"}


def _objective(task, cost, check) -> float:
    if task.objective == "final":
        return float(check.circuit[-1, task.objective_node])
    return float(cost["switches"] if task.objective == "switches" else cost["energy_J"])


def _message(sol: Solution, check) -> str:
    if check is not None and not check.legal:
        return "the back end returned a sequence the mode graph or a guard forbids"
    if check is not None and not check.ok:
        return check_failure_message(sol, [s for s, ok in check.inside.items() if not ok])
    return sol.message


def _formulation(compiled) -> dict:
    o = compiled.options
    out = {"transitions": o.transitions, "products": o.products, "scaled": o.scale,
           "passes": list(compiled.lowered.passes) if compiled.lowered is not None else []}
    if compiled.lowered is None:
        out["milp"] = compiled.lowering_note
    return out


def build_mode_result(compiled, backend: str, sol: Solution, modes, cost, check, diagnosis,
                      timings) -> Result:
    task = compiled.discrete
    has = modes is not None and check is not None
    names, units, targets = [], [], {}
    for j, load in enumerate(task.loads):
        names += [signal_label(task, j, n) for n in load.plant.signal_names]
        units += list(load.plant.signal_units)
        for r in load.final:
            targets[signal_label(task, j, load.plant.signal_names[r.signal])] = [r.lo, r.hi]
    states = check.signals.tolist() if has else []
    node0 = task.loads[0].node
    metrics = {}
    if has:
        metrics["average_power_W"] = float(cost["energy_J"]) / task.horizon
        nxt = next_step_power(task, check.circuit[-1])
        if nxt is not None:
            metrics["next_step_power_W"] = nxt
        if check.state_deviation is not None:
            metrics["solver_state_deviation_V"] = check.state_deviation
    bounds = None
    if compiled.lowered is not None and compiled.lowered.layout.bounds is not None:
        bounds = compiled.lowered.layout.bounds.summary()
    notes = [load.plant.note for load in task.loads] + task.leakage_notes()
    return Result(
        task=task.name, backend=backend, solver=sol.solver, status=_status(sol, check),
        objective=_objective(task, cost, check) if has else None,
        objective_unit=_UNITS[task.objective],
        energy_J=float(cost["energy_J"]) if has else None,
        charges=int(cost["charges"]) if has else None,
        switches=int(cost["switches"]) if has else None,
        sequence=[task.modes[int(m)].name for m in modes] if has else [],
        input_V=[float(v) for v in check.circuit[:, node0]] if has else [],
        signal_names=names, signal_units=units, states=states,
        final=check.final if has else {}, targets=targets,
        final_inside=dict(check.inside) if has else {},
        checked=bool(has and check.ok), check_method=check.method if has else "",
        sample_s=task.Ts, steps=task.steps, formulation=_formulation(compiled),
        coefficient_range=compiled.lowered.ir.coefficient_range() if compiled.lowered is not None else {},
        timings=timings, solver_objective=sol.objective, bound=sol.bound, nodes=sol.nodes,
        message=_message(sol, check), diagnosis=diagnosis, notes=notes,
        energy_convention=task.energy_convention, circuit_nodes=list(task.node_names),
        circuit_V=check.circuit.tolist() if has else [], metrics=metrics,
        certificate=_jsonable_certificate(sol.info.get("certificate")), bounds=bounds,
        solver_info=plain_info({k: v for k, v in sol.info.items() if k != "certificate"}),
        objective_name=(f"{task.sense} final {task.node_names[task.objective_node]}"
                        if task.objective == "final" else f"{task.sense} {task.objective}"),
    )


def _jsonable_certificate(cert):
    if cert is None:
        return None
    return {k: v for k, v in cert.items() if k != "state"}
