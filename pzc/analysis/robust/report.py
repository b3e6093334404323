"""A robust outcome as JSON, as text and as the plot of thesis Fig 2.9."""
from __future__ import annotations

from typing import Optional

import numpy as np

from pzc.analysis.robust.loop import RobustOutcome
from pzc.outputs import finish_figure, panels
from pzc.report.text import display_unit

#: random systems drawn in the plot (the Monte Carlo itself uses all its samples)
PLOT_SYSTEMS = 40


def robust_summary(out: RobustOutcome) -> dict:
    """The JSON ``robust`` section of a Result."""
    box = out.family.box
    mc = out.monte_carlo
    return {
        "status": out.status,
        "note": out.note,
        "parameters": [{"name": p.label, "nominal": p.nominal, "lo": p.lo, "hi": p.hi}
                       for p in box.params],
        "objective": out.compiled.task.objective.kind,
        "settings": _settings(out),
        "rounds": [{"systems": r.systems, "status": r.status, "objective": r.objective,
                    "worst_violation": r.worst_violation, "added": list(r.added),
                    "solve_s": r.solve_s} for r in out.rounds],
        "worst_systems": [box.describe(t) for t in out.worst_systems],
        "tolerance_scale": out.tolerance_scale,
        "tolerance_bracket": None if out.bracket is None else _bracket_summary(out.bracket),
        "monte_carlo": None if mc is None else {
            "samples": mc.samples, "seed": mc.seed, "inside": mc.inside,
            "fraction_inside": mc.fraction_inside, "worst_violation": mc.worst_violation,
            "worst_system": mc.worst_system},
        "violation_unit": "largest |final - target| / tolerance over the final lines (1 = box edge)",
    }


def _settings(out: RobustOutcome) -> dict:
    """The task's `robust` settings that ran (defaults filled in)."""
    from pzc.semantic import model

    r = out.compiled.task.robust or model.Robust()
    return {name: getattr(r, name) for name in model.ROBUST_SETTINGS}


def _bracket_summary(bracket) -> dict:
    """Only ``infeasible_at`` bounds the whole box; ``feasible_at`` (= tolerance_scale)
    holds for the worst cases found."""
    from pzc.analysis.robust.solve import BRACKET_RATIO

    return {"infeasible_at": bracket.infeasible_at, "feasible_at": bracket.feasible_at,
            "lower_bound_for_the_box": bracket.infeasible_at, "solves": bracket.solves,
            "target_ratio": BRACKET_RATIO, "node_budget_per_solve": bracket.node_budget,
            "safety_net_s_per_solve": bracket.safety_net_s,
            "cut_short": bracket.cut_short or None}


def _bracket_line(bracket) -> str:
    b = bracket
    fits = ("no scale tried fits them" if b.feasible_at is None
            else f"{b.feasible_at:.4g} suffices for the systems found")
    return (f"least tolerance scale: infeasible at {b.infeasible_at:.4g} (a lower bound for the "
            f"whole box), {fits}; {b.solves} feasibility solve(s) of at most {b.node_budget} "
            f"nodes" + ("" if not b.cut_short else f"; cut short by {b.cut_short}"))


def robust_text(out: RobustOutcome) -> str:
    box = out.family.box
    lines = [f"robust design (thesis Fig 2.8): {out.status} after {len(out.rounds)} round(s)"]
    ranges = ", ".join(f"{p.label} {p.lo:.6g}..{p.hi:.6g}" for p in box.params)
    lines.append(f"  parameter box: {ranges}")
    energy_objective = out.compiled.task.objective.kind == "energy"
    for i, r in enumerate(out.rounds, 1):
        if r.objective is None:
            energy = ""
        else:
            energy = f", {r.objective * 1e9:.2f} nJ" if energy_objective else f", objective {r.objective:.6g}"
        worst = "" if np.isnan(r.worst_violation) else f", worst miss {r.worst_violation:.4f} x tolerance"
        lines.append(f"  round {i}: {r.systems} worst-case system(s) in the problem, {r.status}"
                     f"{energy}{worst}; {len(r.added)} added")
    if out.worst_systems:
        lines.append("  worst-case systems:")
        for t in out.worst_systems:
            d = box.describe(t)
            lines.append("    " + ", ".join(f"{k} {v['relative'] * 100:+.1f} %" for k, v in d.items()))
    if out.bracket is not None:
        lines.append("  " + _bracket_line(out.bracket))
    mc = out.monte_carlo
    if mc is not None:
        which = "the last sequence found, " if out.status == "infeasible" else ""
        lines.append(f"  Monte Carlo ({which}{mc.samples} random systems, seed {mc.seed}): "
                     f"{mc.inside} inside the boxes ({mc.fraction_inside * 100:.1f} %), "
                     f"worst miss {mc.worst_violation:.4f} x tolerance")
    if out.note:
        lines.append(f"  {out.note}")
    return "\n".join(lines)


def plot_robust(out: RobustOutcome, path: Optional[str] = None, *, ax=None):
    """Fig 2.9: (a) for every signal with a final box, the responses of random systems
    (grey), the worst cases (red) and the nominal system (black) with the box; (b) the
    robust sequence. ``ax``: the caller's Axes, one per boxed signal, then the input
    (:func:`panel_count`). Saved to ``path`` when given; returns the Figure."""
    fam, inputs = out.family, out.inputs
    if inputs is None:
        raise ValueError("no sequence to plot: the robust design found none")
    load = fam.loads[0]
    rows = [r for r in load.rows] or [None]
    t = np.arange(fam.N + 1) * fam.Ts * 1e3
    own = ax is None
    count = len(rows) + 1
    fig, axes = panels(ax, count, (7, 2.6 * len(rows) + 1.8), "plot_robust",
                       gridspec_kw={"height_ratios": [3] * len(rows) + [1]} if own else None)
    rng = np.random.default_rng(out.monte_carlo.seed if out.monte_carlo else 0)
    runs = [("0.75", 0.8, theta) for theta in fam.box.sample(rng, PLOT_SYSTEMS)]
    runs += [("tab:red", 1.2, theta) for theta in out.worst_systems]
    paths = [(colour, lw, fam.trajectories(theta, inputs)[0]) for colour, lw, theta in runs]
    nominal = fam.trajectories(fam.box.nominal, inputs)[0]
    plant = fam.plants(fam.box.nominal)[0][0]
    for panel, row in zip(axes, rows):
        sig = row.signal if row is not None else 0
        for colour, lw, xs in paths:
            panel.plot(t, xs[:, sig], color=colour, lw=lw)
        panel.plot(t, nominal[:, sig], color="k", lw=1.8, label="nominal")
        if row is not None:
            panel.axhspan(row.lo, row.hi, xmin=0.95, color="tab:green", alpha=0.3, label="final box")
        panel.set_ylabel(f"{load.actuator.name}.{plant.signal_names[sig]} [{display_unit(plant.signal_units[sig])}]")
        panel.grid(True, alpha=0.3)
    axes[0].set_title(f"robust sequence: {out.status}; red = worst-case systems")
    axes[0].legend(loc="best")
    bx = axes[-1]
    bx.step(t, np.append(inputs[0], inputs[0][-1]), where="post", color="tab:blue")
    bx.set_ylabel("input [V]")
    bx.set_xlabel("time [ms]")
    return finish_figure(fig, path, own=own, dpi=120)


def panel_count(out: RobustOutcome) -> int:
    """The Axes :func:`plot_robust` draws: one per final box of the actuator, then the input."""
    return max(len(out.family.loads[0].rows), 1) + 1
