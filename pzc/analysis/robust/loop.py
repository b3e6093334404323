"""Robust switching sequences: the algorithm of thesis Fig 2.8 (eqs 2.13-2.14).

The min-max problem (eq 2.13) over binary inputs is solved by alternating two
optimisations, as the thesis does:

1. the integer problem with the final boxes of the nominal system *and* of every
   worst-case system found so far (eq 2.14; each one extra loads of the switched task,
   with ``scenario`` set, on either kind of circuit);
2. for its sequence, worst-case systems: continuous maximisation of each final
   signal's signed miss over the parameter box (L-BFGS-B from several random starts,
   plus the box's corners as starts — the maximisation is not convex);

then a sampled check: random systems inside the box. The loop stops when neither the
maximisation nor the samples find a system outside the boxes (robust), when the
integer problem becomes infeasible (then the smallest tolerance scale that the systems
found so far allow is reported), or after ``iterations`` rounds. The answer is
re-checked by a Monte-Carlo run over ``samples`` random systems (Fig 2.9).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from pzc.analysis.robust.family import VIOLATION_TOL, Family, family_for
from pzc.semantic import model
from pzc.lower import LoweringOptions
from pzc.ir import Status
from pzc.util.progress import activity


@dataclass(frozen=True)
class Round:
    """One pass of Fig 2.8: the sequence found and the systems that break it."""

    systems: int  # worst-case systems in the integer problem of this round
    status: str
    objective: Optional[float]  # the task's objective (J for energy), physical units
    worst_violation: float  # max |miss| / tolerance over the maximisation and the samples
    added: tuple[dict, ...]  # the worst-case systems added after this round (describe())
    solve_s: float


@dataclass(frozen=True)
class MonteCarlo:
    """The final sequence on random systems of the box (Fig 2.9a)."""

    samples: int
    seed: int
    inside: int  # systems whose final signals all lie in their boxes
    worst_violation: float
    worst_system: dict
    thetas: np.ndarray = field(repr=False)  # (samples, p)
    violations: np.ndarray = field(repr=False)  # (samples,)

    @property
    def fraction_inside(self) -> float:
        return self.inside / self.samples if self.samples else 1.0


@dataclass(frozen=True)
class RobustOutcome:
    status: str  # "robust" | "infeasible" | "not robust"
    rounds: tuple[Round, ...]
    worst_systems: tuple[np.ndarray, ...]  # θ of every system in the final integer problem
    monte_carlo: Optional[MonteCarlo]
    sequence: Optional[np.ndarray]  # levels or modes of the last feasible round
    inputs: Optional[list]  # applied volts per load under ``sequence``
    solution: object  # pzc.ir.Solution the Result reports (the infeasible one when infeasible)
    compiled: object  # the pzc.pipeline.Compiled the Result is built on
    family: Family
    tolerance_scale: Optional[float] = None  # when infeasible: a common tolerance scale that suffices for the systems found (None: not found)
    note: str = ""
    bracket: Optional[ToleranceBracket] = None  # when infeasible: the diagnosis

    def to_pandas(self):
        """The rounds of Fig 2.8 as a DataFrame (one row per round: worst-case systems in
        the problem, status, objective, worst miss / tolerance, systems added). Needs pandas."""
        from pzc.util.views import pandas

        return pandas().DataFrame(
            [{"round": i, "systems": r.systems, "status": r.status, "objective": r.objective,
              "worst_violation": r.worst_violation, "added": len(r.added), "solve_s": r.solve_s}
             for i, r in enumerate(self.rounds, 1)]).set_index("round")

    def plot(self, ax=None, *, path: Optional[str] = None):
        """Fig 2.9 (random, worst-case and nominal responses of every boxed signal; the
        sequence) as a matplotlib Figure (``ax``: the caller's Axes, one per boxed signal,
        then the input; ``path``: also saved)."""
        from pzc.analysis.robust.report import plot_robust

        return plot_robust(self, path, ax=ax)

    def __repr__(self) -> str:
        mc = self.monte_carlo
        inside = "" if mc is None else f", Monte Carlo {mc.inside}/{mc.samples} inside"
        return (f"<pzc RobustOutcome: {self.status} after {len(self.rounds)} round(s), "
                f"{len(self.worst_systems)} worst-case system(s){inside}>")

    def _repr_html_(self) -> str:
        from pzc.util.views import html_table

        def objective(r: Round) -> str:
            if r.objective is None:
                return "-"
            if self.compiled.task.objective.kind == "energy":
                from pzc.report import format_si

                return format_si(r.objective, "J", "\u00b5")
            return f"{r.objective:.6g}"

        rows = [[i, r.systems, r.status, objective(r),
                 "-" if np.isnan(r.worst_violation) else f"{r.worst_violation:.4f}", len(r.added)]
                for i, r in enumerate(self.rounds, 1)]
        mc = self.monte_carlo
        caption = f"robust design (thesis Fig 2.8): {self.status} after {len(self.rounds)} round(s)"
        if mc is not None:
            caption += (f"; Monte Carlo {mc.inside}/{mc.samples} inside ({mc.fraction_inside * 100:.1f} %, "
                        f"seed {mc.seed}), worst miss {mc.worst_violation:.4f} x tolerance")
        return html_table(caption, rows, ["round", "systems", "status", "objective",
                                          "worst miss / tolerance", "added"])


@dataclass(frozen=True)
class ToleranceBracket:
    """Where the least common tolerance scale of an infeasible robust task lies.

    ``infeasible_at`` is proved: no sequence keeps the nominal and the worst cases found
    inside the boxes at that scale, so it is a lower bound for the whole parameter box.
    ``feasible_at`` (None: no sequence found) suffices for the systems found only — more
    systems of the box may need more. ``cut_short`` is empty when the bisection reached
    its width, otherwise what stopped it (a node budget, the wall-clock safety net)."""

    infeasible_at: float
    feasible_at: Optional[float]
    solves: int  # feasibility solves of the bisection
    node_budget: int  # branch-and-bound nodes each solve could use (the deciding budget)
    safety_net_s: float  # wall-clock limit of each solve (a safety net only)
    cut_short: str = ""


def run_robust(spec: model.Spec, task: model.Task, backend: str = "auto",
               solve_options=None, lowering: LoweringOptions = LoweringOptions()) -> RobustOutcome:
    """The loop of Fig 2.8 for a task with a ``robust`` line."""
    from pzc.analysis.robust.solve import ScenarioSolver

    settings = task.robust or model.Robust()
    family = family_for(spec, task)
    solver = ScenarioSolver(spec, task, family, backend, solve_options, lowering)
    with activity("robust design") as say:  # on a terminal only
        return _rounds(solver, family, settings, say)


def _rounds(solver, family: Family, settings: model.Robust, say) -> RobustOutcome:
    """The rounds of :func:`run_robust`: solve against the systems found, look for
    violating ones, add them; Monte Carlo on the sequence that no system violates."""
    rng = np.random.default_rng(settings.seed)
    systems: list[np.ndarray] = []
    rounds, last = [], None
    for k in range(settings.iterations):
        say(f"round {k + 1}/{settings.iterations}, {len(systems)} worst case(s)")
        t0 = time.perf_counter()
        found = solver.solve(systems)
        if found is None:
            rounds.append(Round(len(systems), "infeasible", None, float("nan"), (), time.perf_counter() - t0))
            say(f"round {k + 1} infeasible: bracketing the tolerance")
            return _infeasible(solver, family, systems, rounds, last)
        sol, seq, inputs = found
        last = (sol, seq, inputs)
        say(f"round {k + 1}: searching for violating systems")
        worst = worst_cases(family, inputs, settings.starts, rng)
        sampled = family.box.sample(rng, settings.samples)
        viol = family.violations(sampled, inputs)
        violating = [t for t, v in worst if v > 1 + VIOLATION_TOL]
        if viol.size and viol.max() > 1 + VIOLATION_TOL:
            violating.append(sampled[int(np.argmax(viol))])
        # near-copies of a system already in the problem add little; but a violating
        # system is never dropped altogether (the worst one stays)
        new = _distinct(violating, systems, family) or violating[:1]
        top = max([v for _, v in worst] + [float(viol.max()) if viol.size else 0.0])
        rounds.append(Round(len(systems), sol.status.value, sol.objective, top,
                            tuple(family.box.describe(t) for t in new), time.perf_counter() - t0))
        if not new:
            mc = monte_carlo(family, inputs, settings.samples, settings.seed + 1)
            return RobustOutcome("robust", tuple(rounds), tuple(systems), mc, seq, inputs, sol,
                                 _reported(solver), family)
        systems += new
    sol, seq, inputs = last
    mc = monte_carlo(family, inputs, settings.samples, settings.seed + 1)
    return RobustOutcome("not robust", tuple(rounds), tuple(systems), mc, seq, inputs, sol,
                         _reported(solver), family,
                         note=f"systems outside the boxes remain after {settings.iterations} rounds; "
                         "raise `robust iterations` or widen the tolerances")


def _infeasible(solver, family, systems, rounds, last) -> RobustOutcome:
    compiled, sol = solver.last_infeasible
    bracket = solver.least_tolerance_scale(systems)
    _, seq, inputs = last if last else (None, None, None)
    mc = None
    if inputs is not None:
        mc = monte_carlo(family, inputs, solver.settings.samples, solver.settings.seed + 1)
    who = (f"the nominal system and the {len(systems)} worst-case systems found" if systems
           else "even the nominal system")
    return RobustOutcome("infeasible", tuple(rounds), tuple(systems), mc, seq, inputs, sol,
                         compiled, family, bracket.feasible_at,
                         note=f"no sequence keeps every system inside the boxes: {who} need "
                         + _bracket_words(bracket), bracket=bracket)


def _bracket_words(bracket: ToleranceBracket) -> str:
    lo, hi = bracket.infeasible_at, bracket.feasible_at
    if hi is None:
        need = f"more than {lo:.4g}x the tolerances"
    else:
        need = f"the tolerances scaled by {hi:.4g} (infeasible at {lo:.4g})"
    if bracket.cut_short:
        need += f"; the search was cut short by {bracket.cut_short}"
    return need


def _reported(solver):
    """The Compiled the Result is built on: with the scenario rows on fixed levels (its
    model size is the robust one; the check uses the nominal plant), the nominal task on
    a circuit with modes (whose check would otherwise list every worst case as a load)."""
    finite = solver.nominal.switched.is_finite_state
    return solver.last_compiled if finite else solver.nominal


def worst_cases(family: Family, inputs, starts: int, rng: np.random.Generator) -> list:
    """[(θ, violation)] from maximising each final signal's signed miss.

    Works in box coordinates z ∈ [0, 1]^p; starts are the nominal point, the corner with
    the largest violation and ``starts`` random points. Every (row, sign) pair gets
    its own smooth objective, so L-BFGS-B sees no kinks of the max.
    """
    box = family.box
    span = np.where(box.hi > box.lo, box.hi - box.lo, 1.0)
    to_theta = lambda z: box.lo + np.clip(z, 0, 1) * (box.hi - box.lo)  # noqa: E731
    corners = box.corners()
    corner = corners[int(np.argmax(family.violations(corners, inputs)))]
    z_starts = [(box.nominal - box.lo) / span, (corner - box.lo) / span]
    z_starts += list(rng.random((starts, len(box.params))))
    n_rows = family.errors(box.nominal, inputs).size
    found = [(corner, family.violation(corner, inputs))]
    import scipy.optimize

    for row in range(n_rows):
        for sign in (1.0, -1.0):
            errs = family.errors_batch(np.array([to_theta(z) for z in z_starts]), inputs)[:, row]
            best = z_starts[int(np.argmax(sign * errs))]
            res = scipy.optimize.minimize(lambda z: -sign * family.errors(to_theta(z), inputs)[row],
                                          best, method="L-BFGS-B", bounds=[(0, 1)] * len(box.params),
                                          options={"maxiter": 60})
            theta = to_theta(res.x)
            found.append((theta, family.violation(theta, inputs)))
    return sorted(found, key=lambda tv: -tv[1])


def _distinct(candidates, known, family) -> list:
    """Drop systems within 1 % of the box width (in every parameter) of one already kept."""
    box = family.box
    width = np.where(box.hi > box.lo, box.hi - box.lo, 1.0)
    kept: list[np.ndarray] = []
    for t in candidates:
        if all(np.max(np.abs((t - k) / width)) > 1e-2 for k in list(known) + kept):
            kept.append(np.asarray(t, float))
    return kept


def monte_carlo(family: Family, inputs, samples: int, seed: int) -> MonteCarlo:
    """The sequence on ``samples`` uniformly random systems of the box."""
    rng = np.random.default_rng(seed)
    thetas = family.box.sample(rng, samples)
    viol = family.violations(thetas, inputs)
    inside = int(np.sum(viol <= 1 + VIOLATION_TOL))
    i = int(np.argmax(viol)) if samples else 0
    worst = family.box.describe(thetas[i]) if samples else {}
    return MonteCarlo(samples, seed, inside, float(viol.max()) if samples else 0.0, worst, thetas, viol)


def replace_tolerances(final: tuple, scale: float) -> tuple:
    """FinalRow/FinalBox lines with every finite tolerance multiplied by ``scale``."""
    return tuple(replace(r, tolerance=r.tolerance * scale) if np.isfinite(r.tolerance) else r
                 for r in final)
