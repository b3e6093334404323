"""Why a mode-circuit task is infeasible, and the shortest horizon at which it is not.

Reachable range of every final signal over all legal mode sequences (interval bounds
of the circuit state pushed through each actuator's linear dynamics, eq 2.7: a
necessary condition, so a box outside the range is certainly unreachable), plus the
smallest number of steps at the same sample time for which the exact mode DP finds a
sequence (thesis 3.3.6: two coordinated actuators need a longer horizon).
"""
from __future__ import annotations

import numpy as np

from pzc.analysis.mode_check import signal_label
from pzc.analysis.horizon import shortest_horizon, shortest_horizon_help
from pzc.task.bounds import mode_bounds
from pzc.task.switched import ModeTask


def reachable_ranges(task: ModeTask) -> list[dict]:
    """Outer bounds of each boxed final signal from the per-step node intervals."""
    b = mode_bounds(task)
    rows = []
    for j, (load, phi, free) in enumerate(zip(task.loads, task.input_maps(), task.free_responses())):
        lo_u, hi_u = b.lo[:, load.node], b.hi[:, load.node]
        for r in load.final:
            p = phi[r.signal]
            lo = free[r.signal] + np.sum(np.where(p > 0, p * lo_u, p * hi_u))
            hi = free[r.signal] + np.sum(np.where(p > 0, p * hi_u, p * lo_u))
            name = load.plant.signal_names[r.signal]
            rows.append({"signal": signal_label(task, j, name), "unit": load.plant.signal_units[r.signal],
                         "lo": r.lo, "hi": r.hi, "reach_min": float(lo), "reach_max": float(hi)})
    return rows


def diagnose_modes(task: ModeTask) -> dict:
    rows = reachable_ranges(task)
    outside = [r for r in rows if r["reach_max"] < r["lo"] or r["reach_min"] > r["hi"]]
    shortest = shortest_horizon(task)
    helps = shortest_horizon_help(shortest, task.steps)
    if outside:
        summary = ("no sequence can reach " + ", ".join(r["signal"] for r in outside)
                   + " (outside the range reachable at this horizon)")
    else:
        summary = ("each final box is within the reachable range on its own, but no single "
                   "mode sequence meets them all together")
    return {"summary": summary, "signals": rows, "shortest_horizon": shortest, "help": helps}
