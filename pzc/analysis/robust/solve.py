"""The integer half of Fig 2.8: one sequence for the nominal and the worst-case systems.

Eq 2.14 asks the final boxes of every system found so far of one input sequence. On
either kind of circuit the systems become extra loads of the switched task on the
uncertain actuator's node, with ``scenario`` set (:class:`pzc.task.switched.Load`):
the one lowering chain (its final-box pass adds their rows) and the exact DP treat them
like any other actuator. The nominal task is compiled
once; each round only rebuilds the IR from the already discretised task (no parsing,
no semantic checks).
"""
from __future__ import annotations

import time
from dataclasses import replace
from typing import Optional

import numpy as np

from pzc.analysis.choose import ir_exact_backends, robust_backend
from pzc.solvers.choose import AUTO
from pzc.analysis.robust.loop import ToleranceBracket, replace_tolerances
from pzc.analysis.robust.family import Family
from pzc.solvers import SolveOptions
from pzc.semantic import model
from pzc.lower import LoweringOptions
from pzc.task.switched import SwitchedTask
from pzc.diagnostics import Diagnostic, PzcError
from pzc.ir import Status
from pzc.codes import Code

#: largest tolerance scale the infeasibility diagnosis tries
MAX_SCALE = 64.0
#: the bisection stops once the bracket (lo, hi] has hi / lo at most this (0.5 %)
BRACKET_RATIO = 1.005
#: branch-and-bound nodes each feasibility solve of the diagnosis may use (HiGHS's
#: ``mip_max_nodes``, the osqp branch and bound's node limit). This is the budget that
#: decides the bracket, the same on any machine: an infeasibility proof of the
#: examples' near-threshold problems takes about 11,500 nodes
DIAGNOSIS_NODES = 20_000
#: wall-clock safety net for each feasibility solve (seconds; the user's --time-limit
#: when smaller). It is not meant to decide anything: a solve it stops is reported in
#: the bracket's ``cut_short``
DIAGNOSIS_SAFETY_S = 300.0


def takes_scenario_rows(backend: str, task: model.Task) -> bool:
    """Does ``backend`` answer with the worst-case systems' final boxes? A back end that
    translates the IR and proves its answers sees them as rows; on ``minimize error`` so
    does one that declares "exact-quadratic" (osqp's branch and bound over the IR, while
    on a linear objective it is the penalty heuristic on the nominal task alone)."""
    from pzc.solvers import names_with

    return backend in ir_exact_backends() or (
        task.objective.kind == "error" and backend in names_with("exact-quadratic"))


class ScenarioSolver:
    def __init__(self, spec: model.Spec, task: model.Task, family: Family, backend: str,
                 solve_options: Optional[SolveOptions], lowering: LoweringOptions):
        import pzc.pipeline as api

        self.chosen_by = ""
        if backend == AUTO:
            backend, self.chosen_by = robust_backend(task)
        if not takes_scenario_rows(backend, task):
            raise PzcError(Diagnostic(
                Code.UNSUPPORTED, f"robust design needs an exact MILP back end; '{backend}' cannot take "
                "the extra final boxes of the worst-case systems", task.robust.span if task.robust else task.span,
                expected="--backend " + " | ".join(ir_exact_backends()) + " (or osqp for `minimize error`)"))
        self.spec, self.task, self.family, self.backend = spec, task, family, backend
        self.options = solve_options or SolveOptions()
        self.settings = task.robust or model.Robust()
        self.nominal = api.build(spec, task.name, lowering)
        self.lowering = self.nominal.options
        self.last_compiled = self.nominal
        self.last_infeasible = None  # (Compiled, Solution) of the last infeasible round
        if len(self.nominal.switched.actuators) != len(family.loads):
            raise PzcError(Diagnostic(Code.UNSUPPORTED, "robust design needs each actuator on one node only",
                                      task.span, expected="one `actuator NAME at NODE` line per actuator"))

    # -- one integer problem ------------------------------------------------------------
    def solve(self, systems: list):
        """(Solution, sequence, inputs per load), or None when infeasible."""
        verdict, found = self.attempt(systems, 1.0, self.options)
        if verdict is None:
            sol = found
            raise PzcError(Diagnostic(Code.SOLVER, f"robust round: {self.backend} returned "
                                      f"{sol.status.value} ({sol.message})", self.task.span,
                                      help=("give the solver more time with --time-limit"
                                            if sol.status is Status.TIME_LIMIT else "")))
        return found if verdict else None

    def attempt(self, systems: list, scale: float, options: SolveOptions):
        """(True, (Solution, sequence, inputs)) | (False, None) when infeasible |
        (None, Solution) when the solver stopped without an answer (time limit)."""
        import pzc.pipeline as api

        compiled = self.compiled_for(systems, scale)
        sol, seq = api.solve(compiled, self.backend, options)
        if self.chosen_by:
            sol.info.update(backend=self.backend, chosen_by=self.chosen_by)
        if sol.status == Status.INFEASIBLE:
            if scale == 1.0:
                self.last_infeasible = (compiled, sol)
            return False, None
        if seq is None or not sol.status.has_solution:
            return None, sol
        if scale == 1.0:
            self.last_compiled = compiled
        return True, (sol, np.asarray(seq), self.inputs(seq))

    def compiled_for(self, systems: list, scale: float):
        """The nominal Compiled with the systems' final boxes added (tolerances × scale):
        one load per worst-case system and uncertain actuator, ``scenario`` set."""
        from pzc.pipeline import Compiled, lower_task

        task = self.robust_task(systems, scale)
        t0 = time.perf_counter()
        lowered, note = lower_task(task, self.lowering)
        return Compiled(self.spec, self.task, task, lowered, self.lowering,
                        time.perf_counter() - t0, note)

    def robust_task(self, systems: list, scale: float) -> SwitchedTask:
        """The nominal switched task plus a load per worst-case system on each uncertain
        actuator's node (eq 2.14), every tolerance multiplied by ``scale``."""
        nominal = self.nominal.switched
        loads = list(nominal.loads)
        uncertain = {p.actuator for p in self.family.box.params}
        for j, theta in enumerate(systems):
            for load, (plant, x0) in zip(nominal.actuators, self.family.plants(theta)):
                if load.name in uncertain:  # a certain actuator's copy would repeat its rows
                    label = f"w{j + 1}"
                    loads.append(replace(load, name=f"{load.name}#{label}", plant=plant, x0=x0,
                                         scenario=label))
        loads = [replace(ld, final=replace_tolerances(ld.final, scale)) for ld in loads]
        return replace(nominal, loads=tuple(loads))

    def inputs(self, seq) -> list[np.ndarray]:
        """The volts each actuator sees per step under the sequence."""
        task = self.nominal.switched
        c = task.run(np.asarray(seq, int))
        return [c[:, load.node] for load in task.actuators]

    # -- the diagnosis ------------------------------------------------------------------
    def least_tolerance_scale(self, systems: list) -> ToleranceBracket:
        """The least common factor on every tolerance for which some sequence keeps all
        ``systems`` (and the nominal) in the boxes lies in (infeasible_at, feasible_at].

        Bisection on feasibility problems (each stops at its first feasible sequence)
        until the bracket is BRACKET_RATIO wide. What decides the bracket is
        deterministic: the verdicts, and the node budget DIAGNOSIS_NODES of each solve;
        a solve that ends without a verdict (node budget, or the wall-clock safety net)
        ends the search with the bracket found so far, and ``cut_short`` says why.
        Only ``infeasible_at`` is a bound for the whole box (more systems can only need
        more); ``feasible_at`` holds for the systems found."""
        options = self._diagnosis_options()
        lo, hi, solves = 1.0, 2.0, 0
        while True:  # doubling until some sequence fits
            verdict, why = self._feasible(systems, hi, options)
            solves += 1
            if verdict is None:
                return self._bracket(lo, None, solves, options, why)
            if verdict:
                break
            lo, hi = hi, hi * 2
            if hi > MAX_SCALE:
                return self._bracket(lo, None, solves, options, f"the largest scale tried, {MAX_SCALE:g}")
        while hi / lo > BRACKET_RATIO:
            mid = float(np.sqrt(lo * hi))
            verdict, why = self._feasible(systems, mid, options)
            solves += 1
            if verdict is None:
                return self._bracket(lo, hi, solves, options, why)
            lo, hi = (lo, mid) if verdict else (mid, hi)
        return self._bracket(lo, hi, solves, options)

    @staticmethod
    def _bracket(lo, hi, solves, options: SolveOptions, cut_short: str = "") -> ToleranceBracket:
        return ToleranceBracket(lo, hi, solves, DIAGNOSIS_NODES, options.time_limit, cut_short)

    def _diagnosis_options(self) -> SolveOptions:
        """Feasibility solves: first feasible sequence, DIAGNOSIS_NODES nodes, no
        certificate, the wall clock only as a safety net."""
        limit = DIAGNOSIS_SAFETY_S
        if self.options.time_limit is not None:
            limit = min(self.options.time_limit, limit)
        budget = (("mip_max_nodes", DIAGNOSIS_NODES), ("mip_max_improving_sols", 1))
        return replace(self.options, certify=False, time_limit=limit, node_limit=DIAGNOSIS_NODES,
                       highs_options=tuple(self.options.highs_options) + budget)

    def _feasible(self, systems: list, scale: float, options: SolveOptions) -> tuple[Optional[bool], str]:
        """(verdict, why the solve gave none): True/False, or None with the reason."""
        t0 = time.perf_counter()
        verdict, found = self.attempt(systems, scale, options)
        if verdict is not None:
            return verdict, ""
        message = (found.message or found.status.value) if found is not None else "no answer"
        if "time" in message.lower() or time.perf_counter() - t0 >= options.time_limit:
            return None, (f"the wall-clock safety net ({options.time_limit:g} s per solve) at scale "
                          f"{scale:.4g}; a faster machine or a larger --time-limit may narrow it")
        return None, f"the node budget ({DIAGNOSIS_NODES} per solve) at scale {scale:.4g}: {message}"
