"""Why is a switched task infeasible? Reachable ranges, the smallest feasible tolerance and
the shortest feasible horizon, for both kinds of circuit.

* Reachable range of each boxed final signal of each load, over all legal mode
  sequences (charge limit ignored). A final signal is linear in the node voltages the
  load sees (eq 2.7). When every mode map is constant (a level circuit, thesis Case 1)
  the voltage of a step is fixed by its mode, so a backward dynamic program over the
  mode graph gives the extremes exactly (:func:`final_range`). A circuit with a state
  (Case 2) pushes its derived per-step node intervals (:mod:`pzc.task.bounds`) through
  the same map: an outer bound, so a box outside it is certainly unreachable.
* Smallest tolerance (level tasks): the least factor t such that widening every
  tolerance to t·tolerance makes the task feasible, by a small MILP (min t s.t.
  |s_i(N) - target_i| <= t·tol_i over the same mode graph and charge limit).
* Shortest horizon (thesis 3.3.6: "certain goals which were obtainable ... may not be
  feasible when two actuators are combined"): the fewest steps at the same sample time
  at which the boxes can be met, every shorter horizon proved infeasible by an exact
  oracle (the meet-in-the-middle search for level tasks, the circuit DP otherwise).
  Feasibility is not monotone in N in general (a lightly damped actuator can pass
  through its box and leave it), which is why every N is tried rather than bisected.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Callable, Optional

import numpy as np

from pzc.check import signal_label
from pzc.lower.chain import Chain, Lowered, Reduction, has_values
from pzc.task.bounds import mode_bounds
from pzc.task.from_levels import is_level_task
from pzc.task.switched import Load, Objective, SwitchedTask

#: how far beyond the asked horizon the diagnosis's shortest-horizon search looks
HORIZON_SEARCH_FACTOR = 2
HORIZON_SEARCH_BUDGET_S = 20.0
#: the level search's deterministic work budget: legal paths in one half of the
#: meet-in-the-middle split per horizon tried (the compile's own limit is 2**22; a
#: diagnosis tries up to 2N horizons, so it takes a smaller share; fuzzing found a task
#: whose search ran 49 s at the full limit). A horizon beyond it ends the search with
#: "enumeration too large" in the note, never a guess.
DIAGNOSIS_MAX_HALF_PATHS = 2**16


# ------------------------------------------------------------ reachable ranges
def final_range(task: SwitchedTask, load: Load, signal: int) -> tuple[float, float]:
    """Exact min and max of one final signal of ``load`` over all legal mode sequences of
    a finite-state task (every A_m = 0; charge limit ignored).

    With constant maps the node voltage at step k is b_m of the step's mode, and a guard
    of mode b reads the state its predecessor a left (b_a, or c0 at step 0), so the
    signal S x(N) = free + sum_k Phi[k] b_m(k) (eq 2.7) is optimised by a backward DP
    over the mode graph."""
    assert task.is_finite_state, "final_range needs A_m = 0 for every mode"
    phi = task.input_map(load)[signal]
    left = task.mode_values()
    volts = left[:, load.node]
    succ = task.successors()
    M = len(task.modes)
    allowed = [[b for b in succ[a] if task.modes[b].allows(left[a])] for a in range(M)]
    lo_next, hi_next = np.zeros(M), np.zeros(M)  # value-to-go after the last step
    for k in range(task.steps - 1, 0, -1):
        lo_in, hi_in = phi[k] * volts + lo_next, phi[k] * volts + hi_next  # entering b at k
        lo_next = np.array([min((lo_in[b] for b in allowed[a]), default=np.inf) for a in range(M)])
        hi_next = np.array([max((hi_in[b] for b in allowed[a]), default=-np.inf) for a in range(M)])
    free = task.free_response(load)[signal]
    if task.steps == 0:
        return float(free + 0.0), float(free + 0.0)
    init = task.mode_index(task.initial_mode)
    first = [b for b in succ[init] if task.modes[b].allows(task.c0)]
    lo = min((phi[0] * volts[b] + lo_next[b] for b in first), default=np.inf)
    hi = max((phi[0] * volts[b] + hi_next[b] for b in first), default=-np.inf)
    return float(free + lo), float(free + hi)


def _bounded_range(phi: np.ndarray, free: float, lo_u: np.ndarray, hi_u: np.ndarray) -> tuple[float, float]:
    """Outer bounds of free + phi @ u over the box lo_u <= u <= hi_u."""
    lo = free + np.sum(np.where(phi > 0, phi * lo_u, phi * hi_u))
    hi = free + np.sum(np.where(phi > 0, phi * hi_u, phi * lo_u))
    return float(lo), float(hi)


def reachable_ranges(task: SwitchedTask) -> list[dict]:
    """One row per boxed final line of every load: the box asked and the range reachable
    (exact for finite-state tasks, outer bounds from the node intervals otherwise)."""
    bounds = None if task.is_finite_state else mode_bounds(task)
    rows = []
    for j, load in enumerate(task.loads):
        phi, free = task.input_map(load), task.free_response(load)
        for r in (r for r in load.final if r.is_box):
            if bounds is None:
                lo, hi = final_range(task, load, r.signal)
            else:
                lo, hi = _bounded_range(phi[r.signal], free[r.signal],
                                        bounds.lo[:, load.node], bounds.hi[:, load.node])
            rows.append({"signal": signal_label(task, j, load.plant.signal_names[r.signal]),
                         "unit": load.plant.signal_units[r.signal], "lo": r.lo, "hi": r.hi,
                         "reach_min": lo, "reach_max": hi, "line": r.span.line})
    return rows


# ---------------------------------------------------------- smallest tolerance
class ToleranceFactor(Reduction):
    """Pass ``tolerance-factor``: the factor by which the final boxes must widen.

    Accepts: Layout.final_map (F, f0), no objective yet.
    Produces: t >= 0 with |F_i x + f0_i - target_i| <= t·tol_i for every final line i,
              and the objective min t.
    Inverse: t (unscaled) as ``solution.info["tolerance_factor"]``.
    """

    name = "tolerance-factor"
    requires = ("final_map",)

    def apply(self, lowered: Lowered):
        import scipy.sparse as sp

        from pzc.ir import VarKind
        from pzc.lower.rows import pad_columns

        rows = lowered.task.actuators[0].final  # final_map is the actuator's (a level task's one load)
        ir, t = lowered.ir.add_vars("t", 1, VarKind.CONTINUOUS, 0.0, np.inf, self.name)
        F, f0 = lowered.layout.final_map
        F = pad_columns(F, ir.n_vars)
        for row in rows:
            tol_col = sp.csr_matrix(([-row.tolerance], ([0], [t.start])), shape=(1, ir.n_vars))
            f = sp.csr_matrix(F[row.signal])
            ir, _ = ir.add_rows("upper", f + tol_col, -np.inf, row.target - f0[row.signal], "diagnose")
            ir, _ = ir.add_rows("lower", f - tol_col, row.target - f0[row.signal], np.inf, "diagnose")
        c = np.zeros(ir.n_vars)
        c[t.start] = 1.0
        return lowered.with_(ir.add_objective(c)), t

    def invert(self, solution, t):
        if not has_values(solution):
            return solution
        return replace(solution, info={**solution.info,
                                       "tolerance_factor": float(solution.x[t.start])})


def smallest_tolerance_factor(task: SwitchedTask, time_limit: float = 20.0) -> float | None:
    """min t with every |s_i(N) - target_i| <= t·tol_i of a level task (None if the MILP
    gives up): the default chain up to the plant, then :class:`ToleranceFactor` instead
    of the final boxes and the objective."""
    from pzc.ir import IRModel
    from pzc.lower import LoweringOptions, default_chain
    from pzc.lower.passes.final_box import FinalBox
    from pzc.lower.passes.objective_energy import EnergyObjective
    from pzc.lower.passes.objective_error import ErrorObjective
    from pzc.lower.passes.objective_switches import SwitchesObjective
    from pzc.lower.passes.scaling import ScaleModel
    from pzc.solvers import SolveOptions, get_backend

    replaced = (FinalBox, EnergyObjective, SwitchesObjective, ErrorObjective)
    passes = [p for p in default_chain(task, LoweringOptions(scale=False)) if not isinstance(p, replaced)]
    chain = Chain(passes + [ToleranceFactor(), ScaleModel()])
    lowered = chain.lower(Lowered(task, IRModel(name=f"{task.name}-tolerance")))
    sol = get_backend("highs").solve(lowered.ir, lowered.task,
                                     SolveOptions(time_limit=time_limit, mip_rel_gap=1e-6))
    return lowered.invert(sol).info.get("tolerance_factor")


# ------------------------------------------------------------ shortest horizon
def is_feasible(task: SwitchedTask, options=None, solver: Optional[Callable] = None) -> bool:
    """Can the final boxes of ``task`` be met at its own horizon (exactly decided)?"""
    from pzc.solvers.base import SolveOptions

    options = SolveOptions() if options is None else options
    if solver is not None:
        return bool(solver(task, options))
    if is_level_task(task):
        from pzc.solvers.enumerate import EnumerateBackend

        # the back end first tests the exact reachable range of every final signal and
        # only then enumerates, here within the diagnosis's own size limit
        sol = EnumerateBackend(max_half_paths=DIAGNOSIS_MAX_HALF_PATHS).solve(None, task, options)
    else:
        from pzc.solvers.dp_circuit import solve_circuit

        sol = solve_circuit(task, options, feasible_only=True)
    return sol.status.has_solution


def shortest_feasible_steps(task: SwitchedTask, max_steps: int, solver: Optional[Callable] = None,
                            min_steps: int = 1, options=None) -> Optional[int]:
    """Smallest N in ``min_steps..max_steps`` (same sample time) at which the task's final
    boxes can be met, or None when none can. ``solver(task, options) -> bool`` replaces
    the default exact feasibility oracle (it must be exact for the answer to be the
    shortest). Refusals of the oracle (state budget, time limit) propagate as
    :class:`~pzc.solvers.base.BackendRefused`: an undecided horizon is never skipped."""
    for N in range(int(min_steps), int(max_steps) + 1):
        if is_feasible(replace(task, steps=N), options, solver):
            return N
    return None


def shortest_horizon(task: SwitchedTask) -> dict:
    """The diagnosis's search for the shortest feasible horizon:
    ``{"steps": N or None, "horizon_s": ..., "searched_to": N_max, "note": ...}``.
    Looks up to ``max(HORIZON_SEARCH_FACTOR * steps, steps + 5)`` steps; a refusal of the
    exact oracle (too large, or its safety-net time limit) ends the search with
    ``steps`` None and the refusal in ``note``, never with a guessed horizon."""
    from pzc.solvers.base import BackendRefused, SolveOptions

    limit = max(task.steps * HORIZON_SEARCH_FACTOR, task.steps + 5)
    try:
        n = shortest_feasible_steps(task, limit, options=SolveOptions(time_limit=HORIZON_SEARCH_BUDGET_S))
    except BackendRefused as exc:  # undecided: say which limit stopped the search
        cut = (f"search cut short by its {HORIZON_SEARCH_BUDGET_S:g} s safety time limit: "
               if getattr(exc, "by_clock", False) else "")
        reason = str(exc).split(";")[0]  # the refusal's advice is for a compile, not for this search
        return {"steps": None, "horizon_s": None, "searched_to": limit,
                "note": cut + f"the exact search for a feasible horizon stopped: {reason}"}
    return {"steps": n, "horizon_s": None if n is None else n * task.Ts, "searched_to": limit,
            "note": "" if n is not None else f"no horizon up to {limit} steps meets the boxes"}


def shortest_horizon_help(shortest: dict, steps: int) -> list[str]:
    """The ``help:`` lines the diagnosis derives from :func:`shortest_horizon`."""
    n = shortest["steps"]
    if n is not None and n > steps:
        ms = f"{shortest['horizon_s'] * 1e3:.6g} ms"
        return [f"the shortest feasible horizon is {n} steps ({ms}); use `horizon {ms}`"]
    if n is not None and n < steps:
        return [f"{n} steps are feasible but {steps} are not: "
                "the motion passes through the box; try a shorter horizon"]
    return []


# ------------------------------------------------------------------ diagnosis
def boxes_only(task: SwitchedTask) -> SwitchedTask:
    """The task whose infeasibility is diagnosed: only boxes can be missed, so target-only
    lines (``minimize error``) go, and with them the error objective."""
    if task.objective != Objective.ERROR:
        return task
    loads = tuple(replace(ld, final=tuple(r for r in ld.final if r.is_box)) for ld in task.loads)
    return replace(task, loads=loads, objective=Objective.SWITCHES)


def _summary(task: SwitchedTask, outside: list, exact: bool) -> str:
    if outside and exact:
        return (f"no input sequence of {task.steps} steps brings {', '.join(outside)} into "
                f"its box: the box lies outside the reachable range")
    if outside:
        return ("no sequence can reach " + ", ".join(outside)
                + " (outside the range reachable at this horizon)")
    if exact:
        return ("each final box is reachable on its own, but no single sequence meets all of "
                "them at once" + (" within the charge limit" if task.charge_limit is not None else ""))
    # outer bounds: inside them does not prove a box reachable on its own
    return ("each final box is within the reachable range on its own, but no single "
            "mode sequence meets them all together")


def diagnose(task: SwitchedTask) -> dict:
    """A JSON-ready explanation of why no legal sequence meets the final boxes:
    ``summary``, ``signals`` (reachable ranges), ``tolerance_factor`` and
    ``smallest_tolerance`` (level tasks; None and {} otherwise), ``shortest_horizon``
    and ``help``."""
    task = boxes_only(task)
    rows = reachable_ranges(task)
    outside = [r["signal"] for r in rows if r["reach_max"] < r["lo"] or r["reach_min"] > r["hi"]]
    factor = smallest_tolerance_factor(task) if is_level_task(task) else None
    smallest = {}
    if factor is not None:
        actuator = task.actuators[0]
        names = actuator.plant.signal_names
        smallest = {names[r.signal]: r.tolerance * factor for r in actuator.final}
    shortest = shortest_horizon(task)
    helps = shortest_horizon_help(shortest, task.steps)
    if factor is not None:
        helps.append(("or " if helps else "") + f"widen the tolerances by {factor:.3g}x"
                     + (", or lengthen the horizon" if shortest["steps"] is None else ""))
    if task.charge_limit is not None:
        helps.append(f"or allow more than {task.charge_limit} charging(s) (`limit charges`)")
    return {"summary": _summary(task, outside, task.is_finite_state), "signals": rows,
            "tolerance_factor": factor, "smallest_tolerance": smallest,
            "shortest_horizon": shortest, "help": helps}
