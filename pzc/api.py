"""The Python API: load a spec, compile a task, solve it, check it, get a Result.

    import pzc
    spec = pzc.load("examples/table21_loose.pzs")
    result = pzc.compile(spec, task="loose", backend="highs")
    print(result.energy_J, result.sequence)
    print(result.to_json())
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Optional, Union

import numpy as np

from pzc.analysis.simulate import check_sequence, sequence_cost
from pzc.certify import reference_gap, wants_reference
from pzc.solvers import SolveOptions, get_backend
from pzc.semantic import model
from pzc.lower.chain import Lowered
from pzc.lower import LoweringOptions
from pzc.lower.levels import lower  # bridge: goes with DiscreteTask
from pzc.task.from_levels import level_discrete_task
from pzc.task.switched import ModeTask
from pzc.task.plant import DiscreteTask
from pzc.semantic.analyser import analyse
from pzc.diagnostics import Diagnostic, PzcError, Span, span_text, suggest
from pzc.ir import Solution, Status
from pzc.report import Result, build_result
from pzc.codes import Code


def load(path: str | Path) -> model.Spec:
    """Read and check a .pzs file; raises PzcError with positioned diagnostics."""
    from pzc.grammar.source import read

    path = Path(path)
    try:
        source = read(path)
    except OSError as exc:
        raise PzcError(Diagnostic(Code.IO, f"cannot read {path}: {exc.strerror}",
                                  help="check the file name")) from None
    return loads(source, str(path))


def loads(source: str, file: str = "<string>") -> model.Spec:
    """Check .pzs text given as a string."""
    t0 = time.perf_counter()
    spec = analyse(source, file)
    return replace(spec, parse_s=time.perf_counter() - t0)


def pick_task(spec: model.Spec, name: Optional[str]) -> model.Task:
    """The task called ``name`` (or the first one); unknown names raise with suggestions."""
    if not spec.tasks:
        raise PzcError(Diagnostic(Code.MISSING_FIELD, "the file declares no task", _whole_file(spec),
                                  expected="a `task NAME { ... }` block"))
    if name is None:
        return next(iter(spec.tasks.values()))
    if name not in spec.tasks:
        hint = suggest(name, spec.tasks) or "tasks in this file: " + ", ".join(spec.tasks)
        raise PzcError(Diagnostic(Code.UNKNOWN_NAME, f"no task named '{name}'", _whole_file(spec),
                                  text=name, expected="one of: " + ", ".join(spec.tasks),
                                  help=hint))
    return spec.tasks[name]


def _whole_file(spec: model.Spec) -> Span:
    """The spec's file without a position (rendered as the file name alone)."""
    return Span(spec.file, 0, 0, 0, 0)


@dataclass(frozen=True)
class Compiled:
    """A task lowered to the IR, ready for any back end; reusable across solves.

    For a circuit with nodes and modes (thesis Case 2) ``discrete`` is a ModeTask and
    ``lowered`` is None when no MILP can express the objective (``lowering_note`` says
    why; the exact ``enumerate`` back end still can)."""

    spec: model.Spec
    task: model.Task
    discrete: Union[DiscreteTask, ModeTask]
    lowered: Optional[Lowered]
    options: LoweringOptions
    compile_s: float
    lowering_note: str = ""

    @property
    def is_modes(self) -> bool:
        return isinstance(self.discrete, ModeTask)


def build(spec: model.Spec, task: Optional[str] = None,
          options: LoweringOptions = LoweringOptions()) -> Compiled:
    """Discretise, build the automaton and lower to the (scaled) IR."""
    t = pick_task(spec, task)
    t0 = time.perf_counter()
    if isinstance(spec.circuits[t.circuit], model.ModeCircuit):
        return _build_modes(spec, t, options, t0)
    # the semantic stage has refused what the automaton and the plant cannot express
    # (computed-level cycles, an overdamped loop, a start a transfer function cannot
    # take, a resampling without a real equivalent): Semantic.models_fit
    with np.errstate(all="ignore"):  # overflow shows as inf/NaN, refused by _check_numbers
        discrete = level_discrete_task(spec, t)
    options = options.resolved(modes=False)
    with np.errstate(all="ignore"):
        lowered = lower(discrete, options)
    _check_numbers(spec, t, lowered)
    return Compiled(spec, t, discrete, lowered, options, time.perf_counter() - t0)


def _check_numbers(spec: model.Spec, t: model.Task, lowered: Optional[Lowered]) -> None:
    """Refuse a model whose numbers no solver takes (e.g. an inertia of 1e19 kg*m^2 makes
    final-box rows of 1e31 after scaling) instead of handing it to one."""
    problem = lowered.ir.numeric_problem() if lowered is not None else ""
    if problem:
        span = t.span
        raise PzcError(Diagnostic(
            Code.RANGE, f"task '{t.name}' gives a model with {problem}", span,
            text=span_text(spec.source, span), expected="physical values whose model solvers can represent",
            help="check the magnitudes and units of the actuator and circuit values this task uses"))


def _build_modes(spec, t, options, t0) -> Compiled:
    from pzc import api_modes
    from pzc.task.from_modes import mode_task

    # the semantic stage has refused what the mode maps cannot express (a node without
    # capacitance, an overdamped loop, a leaky hold without a source): Semantic.models_fit
    discrete = mode_task(spec, t)
    options = options.resolved(modes=True)
    lowered, note = api_modes.lower_or_reason(discrete, options)
    _check_numbers(spec, t, lowered)
    return Compiled(spec, t, discrete, lowered, options, time.perf_counter() - t0, note or "")


def solve(compiled: Compiled, backend: str = "highs",
          options: SolveOptions = SolveOptions()) -> tuple[Solution, Optional[np.ndarray]]:
    """Run one back end; returns its Solution and the decoded level (or mode) sequence.

    For mode circuits the Solution's ``info["certificate"]`` says which solver proved
    optimality (see :mod:`pzc.api_modes`)."""
    if compiled.is_modes:
        from pzc import api_modes

        sol, modes, cert = api_modes.solve(compiled, backend, options)
        sol.info["certificate"] = cert
        return sol, modes
    be = get_backend(backend)
    lowered, relowered = _lowered_for(compiled, be)
    sol = lowered.invert(be.solve(lowered.ir, compiled.discrete, options))
    if relowered:
        sol.info["relaxation"] = relowered
    if wants_reference(be):  # a heuristic's optimality gap, computed above the back ends
        sol.info.update(reference_gap(compiled.discrete, compiled.lowered, sol, options))
    return sol, sol.levels


def _lowered_for(compiled: Compiled, be) -> tuple[Lowered, str]:
    """(lowering, "" or what was lowered again): the compiled lowering, or the task lowered
    again with the transitions a back end's relaxation asks for (``relaxation_transitions``:
    the osqp branch and bound wants edge flow on several levels with a charge limit); back
    ends never lower."""
    wanted = getattr(be, "relaxation_transitions", lambda task: None)(compiled.discrete)
    if wanted is None or wanted == compiled.options.transitions:
        return compiled.lowered, ""
    lowered = lower(compiled.discrete, replace(compiled.options, transitions=wanted))
    return lowered, {"edgeflow": "edge flow"}.get(wanted, wanted) + " (re-lowered)"


def compile(spec: model.Spec | str | Path, task: Optional[str] = None, backend: str = "highs",
            solve_options: SolveOptions = SolveOptions(),
            lowering: LoweringOptions = LoweringOptions(), diagnose: bool = True) -> Result:
    """Compile, solve, re-verify by independent simulation and return the Result."""
    if not isinstance(spec, model.Spec):
        spec = load(spec)
    if pick_task(spec, task).robust is not None:  # thesis Fig 2.8: pzc.api_robust
        from pzc.api_robust import compile_robust

        return compile_robust(spec, task, backend, solve_options, lowering)[0]
    compiled = build(spec, task, lowering)
    sol, levels = solve(compiled, backend, solve_options)
    return finish(compiled, backend, sol, levels, diagnose)


def finish(compiled: Compiled, backend: str, sol: Solution, levels: Optional[np.ndarray],
           diagnose: bool = True) -> Result:
    """Check the sequence independently and assemble the Result (and a diagnosis)."""
    if compiled.is_modes:
        return _finish_modes(compiled, backend, sol, levels, diagnose)
    check = cost = None
    if levels is not None:
        cost = sequence_cost(compiled.discrete, levels)
        check = check_sequence(compiled.discrete, levels)
    diagnosis = None
    if diagnose and sol.status == Status.INFEASIBLE:
        from pzc.diagnose import diagnose as diagnose_infeasible

        diagnosis = diagnose_infeasible(compiled.discrete)
    timings = solve_timings(compiled, sol)
    return build_result(compiled, backend, sol, levels, cost, check, diagnosis, timings)


def solve_timings(compiled: Compiled, sol: Solution) -> dict:
    """The Result's ``timings``: the stages, plus ``reference_s`` when a heuristic back end
    (osqp) also solved the task exactly for its optimality gap (outside ``solve_s``)."""
    timings = {"parse_s": compiled.spec.parse_s,
               "compile_s": compiled.compile_s, "build_s": sol.build_s, "solve_s": sol.solve_s}
    if "reference_s" in sol.info:
        timings["reference_s"] = float(sol.info["reference_s"])
    return timings


def _finish_modes(compiled: Compiled, backend: str, sol: Solution, modes, diagnose: bool) -> Result:
    from pzc.analysis.mode_check import check_modes
    from pzc.report_modes import build_mode_result

    task = compiled.discrete
    check = cost = None
    if modes is not None:
        cost = task.sequence_cost(modes)
        check = check_modes(task, modes, sol.state)
    diagnosis = None
    if diagnose and sol.status == Status.INFEASIBLE:
        from pzc.diagnose import diagnose as diagnose_modes

        diagnosis = diagnose_modes(task)
    timings = solve_timings(compiled, sol)
    return build_mode_result(compiled, backend, sol, modes, cost, check, diagnosis, timings)
