"""The path for tasks with a ``robust`` line (thesis 2.5.1, Fig 2.8), on top of the pipeline.

``pzc.compile`` dispatches here (was pzc/api_robust.py). The Result is the usual checked
report of the robust sequence on the nominal system, with a ``robust`` section: the
rounds of the algorithm, the worst-case systems and the Monte-Carlo check over the
parameter box.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

from pzc.analysis.robust import RobustOutcome, run_robust
from pzc.analysis.robust.report import robust_summary
from pzc.solvers import SolveOptions
from pzc.semantic import model
from pzc.lower import LoweringOptions
from pzc.report import Result


def compile_robust(spec: model.Spec, task: Optional[str] = None, backend: str = "auto",
                   solve_options: SolveOptions = SolveOptions(),
                   lowering: LoweringOptions = LoweringOptions()) -> tuple[Result, RobustOutcome]:
    """Run the robust design and report its sequence (checked on the nominal system)."""
    import pzc.pipeline as api

    t = api.pick_task(spec, task)
    outcome = run_robust(spec, t, backend, solve_options, lowering)
    sequence = None if outcome.status == "infeasible" else outcome.sequence
    result = api.finish(outcome.compiled, backend, outcome.solution, sequence, diagnose=False)
    result.robust = robust_summary(outcome)
    if outcome.note:
        result.notes.append(outcome.note)
    return result, outcome


def compile_task(spec, task=None, backend="auto", solve_options=None, lowering=None,
                 diagnose=True):
    """Any task to its Result: :func:`pzc.pipeline.compile`, or for a task with a
    ``robust`` line the robust design of thesis Fig 2.8 (:func:`compile_robust`). This is
    ``pzc.compile``; the studies that solve whatever task a spec holds (sweeps, gaits)
    call it here."""
    from pzc import pipeline
    from pzc.lower import LoweringOptions
    from pzc.solvers import SolveOptions

    solve_options = solve_options if solve_options is not None else SolveOptions()
    lowering = lowering if lowering is not None else LoweringOptions()
    if isinstance(spec, str) or hasattr(spec, "__fspath__"):
        spec = pipeline.load(spec)
    if pipeline.pick_task(spec, task).robust is not None:
        return compile_robust(spec, task, backend, solve_options, lowering)[0]
    return pipeline.compile(spec, task, backend, solve_options, lowering, diagnose)


@dataclass
class Compilation:
    """What `pzc compile` reports: the Result, and for a robust task the design loop's
    outcome (its rounds and Fig 2.9)."""

    result: Result
    robust: Optional[RobustOutcome] = None

    def text(self) -> str:
        from pzc.analysis.robust.report import robust_text
        from pzc.report import render_text

        return render_text(self.result) + ("\n" + robust_text(self.robust) if self.robust is not None else "")

    def plot(self, path: str) -> None:
        """The signals and input (Fig 2.9 for a robust task), when there is a sequence."""
        from pzc.analysis.robust.report import plot_robust
        from pzc.report import plot

        if self.robust is not None and self.robust.inputs is not None:
            plot_robust(self.robust, path)
        elif self.robust is None and self.result.sequence:
            plot(self.result, path)


def compile_spec(path, task: Optional[str] = None, backend: str = "highs",
                 solve_options: SolveOptions = SolveOptions(),
                 lowering: LoweringOptions = LoweringOptions(), emit: Optional[str] = None,
                 emit_unscaled: Optional[str] = None) -> Compilation:
    """`pzc compile`: the spec file's task solved, checked and reported; ``emit`` also
    writes the compiled model (``emit_unscaled``: before the scaling pass) (of the nominal task: a robust task is then solved as its
    nominal task, whose model that is). Under `pzc -v` / ``--solver-log`` / ``--verbose``
    (:mod:`pzc.solvers.quiet`) the back ends also print their own logs."""
    import pzc.pipeline as api
    from pzc.solvers.quiet import solver_output_shown

    solve_options = replace(solve_options, verbose=solve_options.verbose or solver_output_shown())
    spec = api.load(path)
    if api.pick_task(spec, task).robust is not None and not (emit or emit_unscaled):
        return Compilation(*compile_robust(spec, task, backend, solve_options, lowering))
    compiled = api.build(spec, task, lowering)
    for path, unscaled in ((emit, False), (emit_unscaled, True)):
        if path:
            api.write_model(compiled, path, unscaled)
    return Compilation(api.finish(compiled, backend, *api.solve(compiled, backend, solve_options)))
