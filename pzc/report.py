"""Solution -> checked Result -> text, JSON and plots.

Every number in a Result is computed from the solution and the independent check;
``objective`` is what the solver optimised, recomputed in physical units from the
sequence (``energy_J`` and ``charges`` always come from the recount on the automaton).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Optional

import numpy as np

from pzc.analysis.simulate import objective_value
from pzc.ir import Solution, Status
from pzc.outputs import save_figure

if TYPE_CHECKING:
    from pzc.api import Compiled


@dataclass
class Result:
    task: str
    backend: str
    solver: str
    status: str
    objective: Optional[float]
    objective_unit: str
    energy_J: Optional[float]
    charges: Optional[int]
    switches: Optional[int]
    sequence: list
    input_V: list
    signal_names: list
    signal_units: list
    states: list  # N+1 rows of the named signals
    final: dict
    targets: dict  # signal -> [lo, hi]
    final_inside: dict  # signal -> bool, from the independent check
    checked: bool
    check_method: str
    sample_s: float
    steps: int
    formulation: dict
    coefficient_range: dict
    timings: dict
    solver_objective: Optional[float] = None
    bound: Optional[float] = None
    nodes: Optional[int] = None
    message: str = ""
    diagnosis: Optional[dict] = None
    notes: list = field(default_factory=list)
    energy_convention: str = "drawn"  # "drawn" C·Vs·Δu | "quadratic" C·Δ(u²), eq 3.12
    circuit_nodes: list = field(default_factory=list)  # mode circuits: node names
    circuit_V: list = field(default_factory=list)  # mode circuits: N rows of node voltages
    metrics: dict = field(default_factory=dict)  # e.g. average_power_W, next_step_power_W
    certificate: Optional[dict] = None  # mode circuits: who proved optimality
    bounds: Optional[dict] = None  # mode circuits: interval bounds behind big-M
    objective_name: str = ""  # e.g. "minimize energy", "maximize final us"
    solver_info: dict = field(default_factory=dict)  # what the back end reports (osqp: method, weights, iterations, gap)
    # ``minimize error``: signal -> {target, weight, value, term} from the independent check
    error_terms: dict = field(default_factory=dict)
    # robust tasks (thesis Fig 2.8): rounds, worst-case systems, Monte Carlo (pzc.analysis.robust.report)
    robust: Optional[dict] = None

    def to_dict(self) -> dict:
        return asdict(self)

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent, default=_jsonable)

    @property
    def ok(self) -> bool:
        robust_ok = self.robust is None or self.robust["status"] == "robust"
        return self.status in (Status.OPTIMAL.value, Status.FEASIBLE.value) and self.checked and robust_ok


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(f"not JSON serialisable: {type(v)}")


def _status(sol: Solution, check) -> str:
    """The Result's status. A back end's FEASIBLE is a candidate: ``feasible`` only when
    the independent simulation verified it, else ``time-limit`` / ``unknown`` (what was
    found is still reported). A proved optimum that fails the check is an ``error``."""
    verified = check is not None and check.ok
    if sol.status == Status.FEASIBLE and not verified:
        return unverified_status(sol).value
    if sol.status == Status.OPTIMAL and check is not None and not check.ok:
        return Status.ERROR.value  # the solver's proof and the independent check disagree
    return sol.status.value


def unverified_status(sol: Solution) -> Status:
    """A solution the independent simulation did not verify, found before a limit
    stopped the solver (``info["limit"]``, set by every back end) or otherwise."""
    return Status.TIME_LIMIT if sol.info.get("limit") == "time" else Status.UNKNOWN


def check_failure_message(sol: Solution, bad: list) -> str:
    """Why the independent check rejects a solver's sequence, worded by what the solver
    claimed: a proved optimum that disagrees, or a candidate found before a limit."""
    where = f"the independent simulation puts {', '.join(bad)} outside the final box"
    if sol.status == Status.OPTIMAL:
        return where
    stopped = f"{sol.solver}: {sol.message}" if sol.message else f"{sol.solver} stopped"
    return f"{stopped}; the sequence it had is not verified ({where})"


def build_result(compiled: "Compiled", backend: str, sol: Solution, levels, cost, check,
                 diagnosis, timings) -> Result:
    d = compiled.discrete
    names = list(d.plant.signal_names)
    has = levels is not None and check is not None
    objective = objective_value(d, cost, check) if has else None
    notes = [d.plant.note]
    message = sol.message
    if has and not cost.legal:
        message = f"the back end returned an illegal transition at step {cost.illegal_step}"
    elif has and not check.ok:
        message = check_failure_message(sol, [s for s, ok in check.inside.items() if not ok])
    return Result(
        task=d.name, backend=backend, solver=sol.solver, status=_status(sol, check),
        objective=objective, objective_unit=OBJECTIVE_UNITS[d.objective],
        energy_J=float(cost.energy_J) if has else None,
        charges=int(cost.charges) if has else None,
        switches=int(cost.switches) if has else None,
        sequence=[d.levels[int(l)] for l in levels] if has else [],
        input_V=[float(v) for v in d.voltages[np.asarray(levels, int)]] if has else [],
        signal_names=names, signal_units=list(d.plant.signal_units),
        states=check.signals.tolist() if has else [],
        final=check.final if has else {},
        targets={names[r.signal]: [r.lo, r.hi] for r in d.final if r.is_box},
        final_inside=dict(check.inside) if has else {},
        checked=bool(has and check.ok and cost.legal),
        check_method=check.method if has else "",
        sample_s=d.plant.Ts, steps=d.steps,
        formulation={"transitions": compiled.options.transitions,
                     "dynamics": compiled.options.dynamics,
                     "scaled": compiled.options.scale,
                     "passes": list(compiled.lowered.passes)},
        coefficient_range=compiled.lowered.ir.coefficient_range(),
        timings=timings, solver_objective=sol.objective, bound=sol.bound, nodes=sol.nodes,
        message=message, diagnosis=diagnosis, notes=notes,
        energy_convention=d.energy_convention, objective_name=f"minimize {d.objective}",
        solver_info=plain_info(sol.info),
        metrics=_metrics(cost.energy_J if has else None, d.horizon),
        error_terms=error_terms(d, check.final if has else None),
    )


# the unit of a weighted error is the SI unit of w·s² (the semantic stage checks that all
# terms share it); the report names it by what it is
OBJECTIVE_UNITS = {"energy": "J", "switches": "switches", "error": "SI (sum w·(s - target)²)"}


def error_terms(task, final: Optional[dict]) -> dict:
    """Per weighted final line: target, weight, reached value and its term w (s - t)²
    (values from the independent simulation); {} unless the objective is the error."""
    if task.objective != "error":
        return {}
    names, out = task.plant.signal_names, {}
    for r in task.error_rows:
        name = names[r.signal]
        value = None if not final else float(final[name])
        term = None if value is None else float(r.weight * (value - r.target) ** 2)
        out[name] = {"target": r.target, "weight": r.weight, "box": r.is_box,
                     "value": value, "term": term}
    return out


def plain_info(info: dict) -> dict:
    """The JSON-friendly part of a Solution's info: numbers, strings, flags and nested
    lists/dicts of them (arrays and objects are left out)."""
    def keep(v):
        if isinstance(v, (bool, int, float, str)) or v is None:
            return True, v
        if isinstance(v, np.generic):
            return True, v.item()
        if isinstance(v, (list, tuple)):
            items = [keep(x) for x in v]
            return all(ok for ok, _ in items), [x for _, x in items]
        if isinstance(v, dict):
            return True, plain_info(v)
        return False, None
    out = {}
    for k, v in (info or {}).items():
        ok, val = keep(v)
        if ok:
            out[str(k)] = val
    return out


def _metrics(energy_J, horizon_s) -> dict:
    if energy_J is None:
        return {}
    return {"average_power_W": float(energy_J) / horizon_s}


# ------------------------------------------------------------------------- text
CONVENTION_TEXT = {"drawn": "drawn from the supply, C·Vs·Δu",
                   "quadratic": "thesis eq 3.12, C·Δ(u²)"}


def format_si(value: float, unit: str) -> str:
    """Engineering notation: 4e-07 J -> '400 nJ'."""
    if value == 0 or not np.isfinite(value):
        return f"{value:g} {unit}"
    prefixes = [(1e-15, "f"), (1e-12, "p"), (1e-9, "n"), (1e-6, "u"), (1e-3, "m"), (1.0, "")]
    scale, prefix = 1.0, ""
    for s, p in prefixes:
        if abs(value) >= s:
            scale, prefix = s, p
    return f"{value / scale:.4g} {prefix}{unit}"


def render_text(result: Result) -> str:
    """A readable report: status, sequence, energy, final states against their boxes."""
    lines = [f"task {result.task}: {result.status}  (backend {result.backend}, "
             f"solver {result.solver})"]
    if result.message:
        lines.append(f"  {result.message}")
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


# ------------------------------------------------------------------------- plot
def plot(result: Result, path: str) -> None:
    """Signals and input against time, like thesis Figs 2.4/2.5."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    states = np.array(result.states)
    n = states.shape[1] if states.size else 0
    t = np.arange(result.steps + 1) * result.sample_s * 1e3
    fig, axes = plt.subplots(n + 1, 1, figsize=(7, 2.2 * (n + 1)), sharex=True)
    axes = np.atleast_1d(axes)
    for i in range(n):
        ax = axes[i]
        name, unit = result.signal_names[i], result.signal_units[i]
        ax.plot(t, states[:, i], "b.-")
        if name in result.targets:
            lo, hi = result.targets[name]
            ax.axhspan(lo, hi, xmin=0.95, color="green", alpha=0.3, label="final box")
            ax.legend(loc="best", fontsize=8)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, alpha=0.3)
    u = list(result.input_V) + ([result.input_V[-1]] if result.input_V else [])
    axes[-1].step(t[: len(u)], u, where="post", color="r", label="actuator")
    for i, node in enumerate(result.circuit_nodes[1:], start=1):  # storage etc. (Fig 3.11)
        v = [row[i] for row in result.circuit_V]
        axes[-1].step(t[: len(v) + 1], v + v[-1:], where="post", label=node)
    if len(result.circuit_nodes) > 1:
        axes[-1].legend(loc="best", fontsize=8)
    axes[-1].set_ylabel("voltage [V]")
    axes[-1].set_xlabel("time [ms]")
    axes[-1].grid(True, alpha=0.3)
    fig.suptitle(f"{result.task}: {result.status}, energy "
                 f"{format_si(result.energy_J or 0.0, 'J')}, {result.charges} charging(s)")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
