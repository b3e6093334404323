"""The integer half of Fig 2.8: one sequence for the nominal and the worst-case systems.

Eq 2.14 asks the final boxes of every system found so far of one input sequence. On a
circuit with fixed levels the systems become :class:`pzc.compiler.problem.Scenario`
entries (the ``scenario-box`` pass adds their rows); on a circuit with modes they
become extra loads on the same node, which the mode passes and the exact DP already
treat like any other actuator. The nominal task is compiled once; each round only
rebuilds the IR from the already discretised task (no parsing, no semantic checks).
"""
from __future__ import annotations

from dataclasses import replace
from typing import Optional

import numpy as np

from pzc.analysis.robust import ROBUST_BACKENDS, replace_tolerances
from pzc.analysis.robust_family import Family
from pzc.backends import SolveOptions
from pzc.compiler import model
from pzc.compiler.lower import LoweringOptions, lower
from pzc.compiler.problem import Scenario
from pzc.diagnostics import Diagnostic, PzcError
from pzc.ir import Status

#: largest tolerance scale the infeasibility diagnosis tries
MAX_SCALE = 64.0


class ScenarioSolver:
    def __init__(self, spec: model.Spec, task: model.Task, family: Family, backend: str,
                 solve_options: Optional[SolveOptions], lowering: LoweringOptions):
        import pzc.api as api

        if backend not in ROBUST_BACKENDS:
            raise PzcError(Diagnostic(
                "E-usage", f"robust design needs an exact MILP back end; '{backend}' cannot take "
                "the extra final boxes of the worst-case systems", task.robust.span if task.robust else task.span,
                expected="--backend " + " | ".join(ROBUST_BACKENDS)))
        self.spec, self.task, self.family, self.backend = spec, task, family, backend
        self.options = solve_options or SolveOptions()
        self.settings = task.robust or model.Robust()
        self.nominal = api.build(spec, task.name, lowering)
        self.lowering = self.nominal.options
        self.last_compiled = self.nominal
        if self.nominal.is_modes and len(self.nominal.discrete.loads) != len(family.loads):
            raise PzcError(Diagnostic("E-usage", "robust design needs each actuator on one node only",
                                      task.span, expected="one `actuator NAME at NODE` line per actuator"))

    # -- one integer problem ------------------------------------------------------------
    def solve(self, systems: list, scale: float = 1.0, options: Optional[SolveOptions] = None):
        """(Solution, sequence, inputs per load) or None when infeasible."""
        import pzc.api as api

        compiled = self.compiled_for(systems, scale)
        sol, seq = api.solve(compiled, self.backend, options or self.options)
        if sol.status == Status.INFEASIBLE or seq is None:
            if sol.status.has_solution or sol.status == Status.INFEASIBLE:
                return None
            raise PzcError(Diagnostic("E-solver", f"robust round: {self.backend} returned "
                                      f"{sol.status.name.lower()}: {sol.message}", self.task.span,
                                      help="give the solver more time with --time-limit"))
        if scale == 1.0:
            self.last_compiled = compiled
        return sol, np.asarray(seq), self.inputs(seq)

    def compiled_for(self, systems: list, scale: float):
        """The nominal Compiled with the systems' final boxes added (tolerances × scale)."""
        from pzc.api import Compiled

        if self.nominal.is_modes:
            return self._modes_compiled(systems, scale)
        d = self.nominal.discrete
        scenarios = tuple(Scenario(plant, x0, f"w{j + 1}")
                          for j, theta in enumerate(systems)
                          for plant, x0 in self.family.plants(theta))
        d = replace(d, scenarios=scenarios, final=replace_tolerances(d.final, scale))
        return Compiled(self.spec, self.task, d, lower(d, self.lowering), self.lowering, 0.0)

    def _modes_compiled(self, systems: list, scale: float):
        from pzc import api_modes
        from pzc.api import Compiled

        mt = self.nominal.discrete
        loads = list(mt.loads)
        for j, theta in enumerate(systems):
            for load, (plant, x0) in zip(mt.loads, self.family.plants(theta)):
                loads.append(replace(load, name=f"{load.name}#w{j + 1}", plant=plant, x0=x0))
        loads = [replace(ld, final=replace_tolerances(ld.final, scale)) for ld in loads]
        mt = replace(mt, loads=tuple(loads))
        lowered, note = api_modes.lower_or_reason(mt, self.lowering)
        return Compiled(self.spec, self.task, mt, lowered, self.lowering, 0.0, note or "")

    def inputs(self, seq) -> list[np.ndarray]:
        """The volts each actuator sees per step under the sequence."""
        d = self.nominal.discrete
        if self.nominal.is_modes:
            c = d.run(seq)
            return [c[:, load.node] for load in d.loads]
        return [d.voltages[np.asarray(seq, int)]]

    # -- the diagnosis ------------------------------------------------------------------
    def least_tolerance_scale(self, systems: list) -> Optional[float]:
        """The least common factor on every tolerance for which some sequence keeps all
        ``systems`` (and the nominal) in the boxes, to 0.1 %; None when even
        MAX_SCALE is not enough. A lower bound for the whole box: more systems can only
        need more."""
        quick = replace(self.options, certify=False)
        feasible = lambda s: self.solve(systems, s, quick) is not None  # noqa: E731
        lo, hi = 1.0, 1.0
        while not feasible(hi):
            lo, hi = hi, hi * 2
            if hi > MAX_SCALE:
                return None
        while hi / lo > 1.005:
            mid = np.sqrt(lo * hi)
            lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
        return float(hi)
