"""Why is a task infeasible? Reachable ranges, the smallest feasible tolerance and the
shortest feasible horizon.

* Reachable range: for each constrained final signal separately, the smallest and
  largest value any legal level sequence reaches at step N
  (:meth:`DiscreteTask.signal_range`, exact).
  A box that misses this range can never be met, whatever the other signals do.
* Smallest tolerance: the least factor t such that widening every tolerance to
  t·tolerance makes the task feasible, by a small MILP (min t s.t.
  |s_i(N) - target_i| <= t·tol_i over the same automaton and charge limit).
* Shortest horizon: the fewest steps at the same sample time at which the boxes can be
  met, every shorter horizon proved infeasible (:func:`pzc.analysis.horizon.shortest_horizon`,
  the same search the mode-circuit diagnosis runs).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from pzc.analysis.horizon import shortest_horizon, shortest_horizon_help
from pzc.solvers import SolveOptions, get_backend
from pzc.lower.chain import Chain, Lowered, Reduction, has_values
from pzc.lower import LoweringOptions
from pzc.lower.levels import pass_chain  # bridge: goes with DiscreteTask
from pzc.lower.rows import pad_columns
from pzc.lower.passes.scaling import ScaleModel
from pzc.task.plant import DiscreteTask
from pzc.ir import IRModel, Solution, VarKind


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
        task = lowered.task
        ir, t = lowered.ir.add_vars("t", 1, VarKind.CONTINUOUS, 0.0, np.inf, self.name)
        F, f0 = lowered.layout.final_map
        F = pad_columns(F, ir.n_vars)
        for row in task.final:
            tol_col = sp.csr_matrix(([-row.tolerance], ([0], [t.start])), shape=(1, ir.n_vars))
            f = sp.csr_matrix(F[row.signal])
            ir, _ = ir.add_rows("upper", f + tol_col, -np.inf, row.target - f0[row.signal], "diagnose")
            ir, _ = ir.add_rows("lower", f - tol_col, row.target - f0[row.signal], np.inf, "diagnose")
        c = np.zeros(ir.n_vars)
        c[t.start] = 1.0
        return lowered.with_(ir.add_objective(c)), t

    def invert(self, solution: Solution, t) -> Solution:
        if not has_values(solution):
            return solution
        return replace(solution, info={**solution.info,
                                       "tolerance_factor": float(solution.x[t.start])})


def smallest_tolerance_factor(task: DiscreteTask, time_limit: float = 20.0) -> float | None:
    """min t with every |s_i(N) - target_i| <= t·tol_i (None if the MILP gives up)."""
    passes = [p for p in pass_chain(task, LoweringOptions(scale=False))  # minus box and objective
              if p.name not in ("final-box", "energy-objective", "switches-objective")]
    chain = Chain(passes + [ToleranceFactor(), ScaleModel()])
    lowered = chain.lower(Lowered(task, IRModel(name=f"{task.name}-tolerance")))
    sol = get_backend("highs").solve(lowered.ir, lowered.task,
                                     SolveOptions(time_limit=time_limit, mip_rel_gap=1e-6))
    return lowered.invert(sol).info.get("tolerance_factor")


def diagnose_infeasible(task: DiscreteTask) -> dict:
    """A JSON-ready explanation of why no legal sequence meets the final boxes."""
    if task.objective == "error":  # only boxes can be missed; target-only lines are no rows
        task = replace(task, final=tuple(r for r in task.final if r.is_box), objective="switches")
    names, units = task.plant.signal_names, task.plant.signal_units
    rows, outside = [], []
    for r in task.final:
        lo, hi = task.signal_range(r.signal)
        rows.append({"signal": names[r.signal], "unit": units[r.signal], "lo": r.lo, "hi": r.hi,
                     "reach_min": lo, "reach_max": hi, "line": r.span.line})
        if hi < r.lo or lo > r.hi:
            outside.append(names[r.signal])
    factor = smallest_tolerance_factor(task)
    smallest = {}
    if factor is not None:
        smallest = {names[r.signal]: r.tolerance * factor for r in task.final}
    if outside:
        summary = (f"no input sequence of {task.steps} steps brings {', '.join(outside)} into "
                   f"its box: the box lies outside the reachable range")
    else:
        summary = ("each final box is reachable on its own, but no single sequence meets all of "
                   "them at once" + (" within the charge limit" if task.charge_limit is not None else ""))
    shortest = shortest_horizon(task)
    helps = shortest_horizon_help(shortest, task.steps)
    if factor is not None:
        helps.append(("or " if helps else "") + f"widen the tolerances by {factor:.3g}x"
                     + (", or lengthen the horizon" if shortest["steps"] is None else ""))
    if task.charge_limit is not None:
        helps.append(f"or allow more than {task.charge_limit} charging(s) (`limit charges`)")
    return {"summary": summary, "signals": rows, "tolerance_factor": factor,
            "smallest_tolerance": smallest, "shortest_horizon": shortest, "help": helps}
