"""The pipeline: spec -> SwitchedTask -> IR -> solve -> invert -> certify -> check -> Result.

    import pzc
    spec = pzc.load("examples/table21.pzs")
    result = pzc.compile(spec, task="loose")  # backend "auto": chosen from the task
    print(result.energy_J, result.sequence)
    print(result.to_json())

One path for every circuit (thesis Cases 1 and 2): :func:`build` turns the task into a
:class:`~pzc.task.switched.SwitchedTask` and lowers it, :func:`solve` runs one back end
(chosen by what it declares, ``pzc.solvers.base.CAPABILITIES``, never by its name) and
maps its answer back to a mode sequence in physical units, :mod:`pzc.certify` adds the
exact DP's certificate where its policy asks for one, and :func:`finish` hands the
independent check and the diagnosis to the report as data. Robust tasks run the design
loop of thesis Fig 2.8 on top of this module (``pzc.compile`` routes them).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Optional

import numpy as np

from pzc import certify
from pzc.codes import Code
from pzc.diagnostics import Diagnostic, PzcError, Span, expect_type, span_text, suggest
from pzc.ir import Solution, Status
from pzc.lower import LoweringOptions, NotLinearisable, lower
from pzc.lower.chain import Lowered
from pzc.report import Checked, Lowering, Result, build_result
from pzc.semantic import model
from pzc.semantic.load import load, loads  # noqa: F401 - the pipeline's first stage (re-exported)
from pzc.solvers import BackendRefused, SolveOptions, get_backend
from pzc.solvers.choose import AUTO
from pzc.task.from_levels import is_level_task, level_task
from pzc.task.switched import SwitchedTask
from pzc.util.blas import one_blas_thread


# ------------------------------------------------------------------------- input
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


def expect_task_name(task, what: str) -> None:
    """A task argument is a task's name or None (the first task)."""
    expect_type(task, (str, type(None)), what, "a task name (str) or None for the file's first task")


def expect_spec(spec, what: str) -> None:
    """What pzc.compile takes as its spec: a checked Spec or the path of a .pzs file."""
    import os

    expect_type(spec, (model.Spec, str, os.PathLike), what,
                "a checked Spec (pzc.load / pzc.loads) or the path of a .pzs file",
                "write the actuator, circuit and task in .pzs (docs/language.md) and pass its path "
                "or pzc.loads(text)")


def expect_compiled(compiled, what: str) -> None:
    """A compiled task: a :class:`Compiled`, or anything holding its ``switched`` task
    and ``lowered`` model (what solve and finish read)."""
    if not (hasattr(compiled, "switched") and hasattr(compiled, "lowered")):
        expect_type(compiled, Compiled, what, "the Compiled of pzc.build(spec, task)")


def _whole_file(spec: model.Spec) -> Span:
    """The spec's file without a position (rendered as the file name alone)."""
    return Span(spec.file, 0, 0, 0, 0)


# ------------------------------------------------------------------------- build
@dataclass(frozen=True)
class Compiled:
    """A task built as a SwitchedTask and lowered to the IR, ready for any back end;
    reusable across solves. ``lowered`` is None when no MILP can express the objective
    (eq 3.12 on a dynamic circuit: ``lowering_note`` says why; the exact DP still can)."""

    spec: model.Spec
    task: model.Task
    switched: SwitchedTask
    lowered: Optional[Lowered]
    options: LoweringOptions
    compile_s: float
    lowering_note: str = ""

    def to_pyomo(self):
        """The task's model as a Pyomo ``ConcreteModel`` in physical units: one indexed
        ``Var`` per IR block (``z[k, l]`` levels per step, ``c[k, i]`` node voltages, the
        auxiliary variables named after the pass that made them, see each one's ``doc``),
        one ``Constraint`` per row block, ``objective`` unscaled (J for energy). Add
        constraints, solve it with any Pyomo solver and read it back with
        :meth:`finish_from` (docs/api.md, "The raw models")."""
        from pzc.solvers.raw_models import to_pyomo

        return to_pyomo(self._milp("to_pyomo"))

    def to_cvxpy(self):
        """The task's model as a cvxpy ``Problem`` in physical units, one named
        ``Variable`` per IR block (``problem.var_dict["z"]``); see :meth:`to_pyomo`."""
        from pzc.solvers.raw_models import to_cvxpy

        return to_cvxpy(self._milp("to_cvxpy"))

    def finish_from(self, model, results=None, diagnose: bool = False) -> Result:
        """The Result of a raw model (:meth:`to_pyomo`, :meth:`to_cvxpy`) a user solved,
        also after adding constraints: its values decoded by the lowering's inverse into
        a sequence, which the independent check verifies on the task as for any back end.
        ``results``: what a Pyomo solver returned (a Pyomo model does not hold its
        status; without them the values are a candidate, ``feasible`` once verified)."""
        from pzc.solvers.raw_models import is_pyomo, solution_of

        lowered = self._milp("finish_from")
        backend = "pyomo (raw model)" if is_pyomo(model) else "cvxpy (raw model)"
        sol = lowered.invert(solution_of(lowered, model, results, backend))
        sequence = sol.levels if sol.status.has_solution else None
        return finish(self, backend, sol, sequence, diagnose)

    def _milp(self, what: str) -> Lowered:
        if self.lowered is None:
            raise PzcError(Diagnostic(Code.EMIT, f"task '{self.task.name}' has no MILP model for "
                                      f"{what}: {self.lowering_note}", self.task.span,
                                      expected="a task with `energy drawn`, a final-node or a "
                                      "switches objective"))
        return self.lowered


def build(spec: model.Spec, task: Optional[str] = None,
          options: LoweringOptions = LoweringOptions()) -> Compiled:
    """Discretise, build the switched task and lower it to the (scaled) IR."""
    expect_type(spec, model.Spec, "pzc.build(spec)", "a checked Spec (from pzc.load or pzc.loads)")
    expect_task_name(task, "pzc.build(task=...)")
    expect_type(options, LoweringOptions, "pzc.build(options)", "a pzc.lower.LoweringOptions")
    t = pick_task(spec, task)
    t0 = time.perf_counter()
    with one_blas_thread(with_scipy=True):  # small dense work: pzc/util/blas.py
        switched = switched_task(spec, t)
        options = options.resolved()
        lowered, note = lower_task(switched, options)
        _check_numbers(spec, t, lowered)
    return Compiled(spec, t, switched, lowered, options, time.perf_counter() - t0, note)


def switched_task(spec: model.Spec, t: model.Task) -> SwitchedTask:
    """The task as a SwitchedTask: a level circuit's levels become constant modes
    (pzc.task.from_levels), a mode circuit's modes keep their maps (pzc.task.from_circuit)."""
    if isinstance(spec.circuits[t.circuit], model.ModeCircuit):
        from pzc.task.from_circuit import mode_task

        # the semantic stage has refused what the mode maps cannot express (a node without
        # capacitance, an overdamped loop, a leaky hold without a source): Semantic.models_fit
        return mode_task(spec, t)
    # the semantic stage has refused what the automaton and the plant cannot express
    # (computed-level cycles, an overdamped loop, a start a transfer function cannot
    # take, a resampling without a real equivalent): Semantic.models_fit
    with np.errstate(all="ignore"):  # overflow shows as inf/NaN, refused by _check_numbers
        return level_task(spec, t)


def lower_task(task: SwitchedTask, options: LoweringOptions) -> tuple[Optional[Lowered], str]:
    """(Lowered, "") by the one chain (:func:`pzc.lower.lower`), or (None, why the MILP
    back ends cannot take the task)."""
    try:
        with np.errstate(all="ignore"):  # overflow shows as inf/NaN, refused by _check_numbers
            return lower(task, options), ""
    except NotLinearisable as exc:
        return None, str(exc)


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


# ------------------------------------------------------------------------- solve
def solve(compiled: Compiled, backend: str = AUTO,
          options: SolveOptions = SolveOptions()) -> tuple[Solution, Optional[np.ndarray]]:
    """Run one back end; returns its Solution (objective and bound in physical units) and
    the decoded mode sequence (level indices on a level circuit).

    Where :func:`pzc.certify.wanted` asks for it, the Solution's ``info["certificate"]``
    says which solver proved optimality (see :mod:`pzc.certify`). ``backend`` "auto"
    (the default) lets :mod:`pzc.solvers.choose` pick one from the task: what ran and
    why are ``info["backend"]`` and ``info["chosen_by"]``. The solver libraries'
    banners, logs and warnings stay off the terminal (``pzc.solvers.quiet``); their
    warnings about this answer are in ``info["warnings"]``."""
    from pzc.solvers.quiet import solver_output_captured
    from pzc.util.progress import activity

    expect_compiled(compiled, "pzc.solve(compiled)")
    expect_type(backend, str, "pzc.solve(backend)", 'a back end name, e.g. "auto" or "highs"')
    expect_type(options, SolveOptions, "pzc.solve(options)", "a pzc.solvers.SolveOptions")
    with activity(f"solving {compiled.switched.name} ({backend})"), solver_output_captured() as warned:
        if backend == AUTO:
            sol, sequence = _solve_auto(compiled, options)
        else:
            sol, sequence = _solve_routed(compiled, get_backend(backend), backend, options)
    if warned:
        sol.info["warnings"] = sol.info.get("warnings", []) + warned
    return sol, sequence


def _solve_routed(compiled: Compiled, be, backend: str, options: SolveOptions):
    if not certify.wanted(compiled.switched):
        return _solve_alone(compiled, be, options)
    sol, sequence, cert = _solve_certified(compiled, be, backend, options)
    sol.info["certificate"] = cert
    return sol, sequence


def _solve_alone(compiled: Compiled, be, options: SolveOptions) -> tuple[Solution, Optional[np.ndarray]]:
    """The chosen back end answers alone (a level task): its solution inverted by the
    chain (physical units, the decoded sequence), plus a heuristic's reference gap."""
    lowered, relowered = _lowered_for(compiled, be)
    options, start = with_start(compiled.switched, lowered, be, options)
    sol = report_start(lowered.invert(be.solve(lowered.ir, compiled.switched, options)), start)
    if relowered:
        sol.info["relaxation"] = relowered
    if certify.wants_reference(be):  # a heuristic's optimality gap, computed above the back ends
        sol.info.update(certify.reference_gap(compiled.switched, compiled.lowered, sol, options))
    return sol, sol.levels


def _lowered_for(compiled: Compiled, be) -> tuple[Lowered, str]:
    """(lowering, "" or what was lowered again): the compiled lowering, or the task lowered
    again with the transitions a back end's relaxation asks for (``relaxation_transitions``:
    the osqp branch and bound wants edge flow on several levels with a charge limit); back
    ends never lower."""
    wanted = getattr(be, "relaxation_transitions", lambda task: None)(compiled.switched)
    if wanted is None or wanted == compiled.options.transitions:
        return compiled.lowered, ""
    lowered = lower(compiled.switched, replace(compiled.options, transitions=wanted))
    return lowered, {"edgeflow": "edge flow"}.get(wanted, wanted) + " (re-lowered)"


def _solve_auto(compiled: Compiled, options: SolveOptions) -> tuple[Solution, Optional[np.ndarray]]:
    """``--backend auto``: the back end :func:`pzc.solvers.choose.choose` picks; when the
    exact search refuses or stops at its budget, the MILP answers and the reason says so.
    The circuit DP runs within the certificate's budget, and a stop there is the MILP's
    certificate outcome (the same search is not run twice)."""
    from pzc.solvers.choose import choose

    task = compiled.switched
    choice = choose(task, compiled.lowered is not None, certify.CERTIFICATE_MAX_EXPANDED,
                    options.solver, options.certify)
    if choice.backend is None:
        raise BackendRefused("auto: no exact back end is installed (install highspy)")
    if compiled.lowered is None and certify.wanted(task):  # eq 3.12 on a dynamic circuit
        sol, sequence, info = _only_exact(compiled, "a MILP", options)
        sol.info["certificate"] = info
    elif choice.exact_first:
        sol, sequence = _circuit_dp_first(compiled, choice, options)
    else:
        try:
            sol, sequence = solve(compiled, choice.backend, options)
        except BackendRefused as exc:
            if choice.fallback is None:  # no MILP can express the task
                raise
            sol, sequence = solve(compiled, choice.fallback, options)
            sol.info.update(backend=choice.fallback, chosen_by=(
                f"{choice.reason}; {choice.backend} refused ({exc}), so {choice.fallback} answered"))
    sol.info.setdefault("backend", choice.backend)
    sol.info.setdefault("chosen_by", choice.reason)
    return sol, sequence


def _circuit_dp_first(compiled: Compiled, choice, options: SolveOptions):
    """The circuit DP within the certificate's budget; its answer alone when it decides
    the task, else the MILP with the DP's stop as its certificate outcome."""
    cert, why_not = certify.before_milp(compiled.switched, options)
    if cert is not None and cert.status in (Status.OPTIMAL, Status.INFEASIBLE):
        info = {"proved_by": certify.proved_by(cert), "milp": certify.not_used(choice.reason),
                "exact": certify.exact_info(cert)}
        cert.info.update(certificate=info, backend=choice.backend, chosen_by=choice.reason)
        return cert, cert.levels
    be = get_backend(choice.fallback)
    sol, sequence, info = _milp_certified(compiled, be, options, cert, why_not)
    stopped = why_not.split("; the MILP")[0] if cert is None else f"the DP returned {cert.status.value}"
    sol.info.update(certificate=info, backend=choice.fallback,
                    chosen_by=f"{choice.reason}; {stopped}, so {choice.fallback} answered")
    return sol, sequence


def _solve_certified(compiled: Compiled, be, backend: str, options: SolveOptions):
    """(Solution, sequence, certificate dict) on a task the certificate policy covers. A
    heuristic answers for itself, an exact structured back end alone; an IR back end is
    certified by the exact DP first (pzc.certify), or replaced by it when no MILP can
    express the task."""
    if "heuristic" in be.capabilities:
        return _heuristic(compiled, be, backend, options)
    if "task" in be.capabilities:
        return _exact_alone(compiled, be, backend, options)
    if compiled.lowered is None:  # eq 3.12 on a dynamic circuit: only the exact DP applies
        return _only_exact(compiled, backend, options)
    cert, why_not = certify.before_milp(compiled.switched, options)
    return _milp_certified(compiled, be, options, cert, why_not)


def _milp_certified(compiled: Compiled, be, options: SolveOptions, cert: Optional[Solution],
                    why_not: str):
    """The MILP on the lowered task, combined with the exact DP's outcome (``cert``, or
    None and why)."""
    task = compiled.switched
    milp_options, milp_limit = certify.milp_limits(options, cert)
    milp_options, start = with_start(task, compiled.lowered, be, milp_options, _certified_start(cert))
    sol = report_start(compiled.lowered.invert(be.solve(compiled.lowered.ir, task, milp_options)),
                        start)
    sequence = sol.levels if sol.x is not None and sol.status.has_solution else None
    answer, sequence, info = certify.combine(task, sol, sequence, cert, why_not, milp_limit)
    if start is not None:  # the MILP's start, also when the DP's sequence is the answer
        answer.info["warm_start"] = sol.info["warm_start"]
    return answer, sequence, info


def _certified_start(cert: Optional[Solution]):
    """The exact DP's optimum as the MILP's start, when the certificate found one."""
    if cert is None or cert.status != Status.OPTIMAL or cert.levels is None:
        return None
    from pzc.solvers.start import Found

    return Found(np.asarray(cert.levels, dtype=int), "exact DP", cert.objective)


def with_start(task: SwitchedTask, lowered: Optional[Lowered], be, options: SolveOptions,
                found=None) -> tuple[SolveOptions, Optional[dict]]:
    """(options, the start's report) for a back end that takes a starting solution: a
    cheap sequence (``found``, else :func:`pzc.solvers.start.find_start`) encoded in the
    IR's columns and checked against every row (:func:`pzc.lower.encode.encode_start`);
    a sequence that fails the check is dropped and the report says why. Unchanged
    options and no report when the back end takes no start or ``options.warm_start``
    is off."""
    if not takes_start(be, options) or options.start is not None or lowered is None:
        return options, None
    from pzc.lower.encode import encode_start
    from pzc.solvers.start import find_start

    found = found if found is not None else find_start(task, options)
    report = {"source": found.source, "objective": found.objective, "search_s": found.search_s}
    if found.modes is None:
        return options, dict(report, accepted=False, reason=found.why)
    start, why = encode_start(lowered, found.modes, found.source, found.objective)
    if start is None:
        return options, dict(report, accepted=False, reason=why)
    return replace(options, start=start), report


def takes_start(be, options: SolveOptions) -> bool:
    """Is a start looked for: the back end declares "start", its solver takes one (its
    ``takes_start``, when it has one) and ``options.warm_start`` is on?"""
    return ("start" in be.capabilities and options.warm_start
            and getattr(be, "takes_start", lambda o: True)(options))


def report_start(sol: Solution, report: Optional[dict]) -> Solution:
    """``sol.info["warm_start"]``: what the start was and whether the solver took it."""
    if report is None:
        return sol
    loaded = sol.info.pop("warm_start", None)
    if "accepted" not in report:
        report["accepted"] = bool(loaded and loaded["loaded"])
        if loaded and loaded.get("note"):
            report["reason"] = loaded["note"]
        elif loaded is None:
            report["reason"] = "the solver took no start on this route"
    sol.info["warm_start"] = report
    return sol


def _exact_alone(compiled: Compiled, be, backend: str, options: SolveOptions):
    """An exact structured back end (``--backend enumerate``) answers alone; its refusal
    says what else could."""
    try:
        sol = be.solve(None, compiled.switched, options)
    except BackendRefused as exc:
        raise BackendRefused(f"{certify.why_stopped(exc, options)}. {_advice(compiled, exc)}") from None
    info = {"proved_by": certify.proved_by(sol), "milp": certify.not_used(f"--backend {backend}"),
            "exact": certify.exact_info(sol)}
    return sol, sol.levels, info


def _advice(compiled: Compiled, exc: BackendRefused) -> str:
    """What to do when the DP stopped, for what actually ran and what can run."""
    ways = ["give it more time with --time-limit"] if getattr(exc, "by_clock", False) else []
    ways.append("shorten the horizon")
    if compiled.lowered is not None:
        ways.insert(0, "use a MILP back end (`--backend highs`)")
        text = _either(ways)
        return text[0].upper() + text[1:]
    ways.append("use `energy drawn` for a MILP")
    return f"No MILP can express this task: {_either(ways)}"


def _either(ways: list) -> str:
    return ways[0] if len(ways) == 1 else ", ".join(ways[:-1]) + " or " + ways[-1]


def _only_exact(compiled: Compiled, backend: str, options: SolveOptions):
    """No MILP can express the task (eq 3.12 on a dynamic circuit): the exact DP alone,
    with its full deterministic budget."""
    from pzc.solvers.dp_circuit import DEFAULT_MAX_EXPANDED

    cert, stop = certify.exact(compiled.switched, options, DEFAULT_MAX_EXPANDED)
    if cert is None:
        raise BackendRefused(f"{compiled.lowering_note} The exact DP could not decide it either: "
                             f"{certify.why_stopped(stop, options)}. {_advice(compiled, stop)}")
    info = {"milp": {"status": "not applicable", "reason": compiled.lowering_note},
            "exact": certify.exact_info(cert), "proved_by": certify.proved_by(cert),
            "answer_from": cert.solver}
    note = (f"{backend} cannot express this objective (eq 3.12 on a dynamic circuit is not "
            f"linear); the exact DP solved it")
    return replace(cert, message=note), cert.levels, info


def _heuristic(compiled: Compiled, be, backend: str, options: SolveOptions):
    """A heuristic back end (osqp's penalty method): no certificate replaces its answer;
    the exact DP only gives its gap (``info["gap"]``, :func:`pzc.certify.reference_gap`).
    It refuses itself when there is no IR (eq 3.12 on a dynamic circuit)."""
    ir = compiled.lowered.ir if compiled.lowered is not None else None
    sol = be.solve(ir, compiled.switched, options)
    sol.info.update(certify.reference_gap(compiled.switched, compiled.lowered, sol, options))
    sequence = sol.levels if sol.status.has_solution else None
    return sol, sequence, {"proved_by": None,
                           "milp": certify.not_used(f"--backend {backend} (a heuristic answers for itself)"),
                           "exact": certify.not_used("a heuristic's answer; its gap to the exact DP is in solver_info")}


# ------------------------------------------------------------------------- finish
def compile(spec: model.Spec | str | Path, task: Optional[str] = None, backend: str = AUTO,
            solve_options: SolveOptions = SolveOptions(),
            lowering: LoweringOptions = LoweringOptions(), diagnose: bool = True) -> Result:
    """Compile, solve, re-verify by independent simulation and return the Result.

    A task with a ``robust`` line needs the design loop of thesis Fig 2.8, which runs on
    top of this module: ``pzc.compile`` routes it there, this function refuses it."""
    if not isinstance(spec, model.Spec):
        spec = load(spec)
    t = pick_task(spec, task)
    if t.robust is not None:
        raise ValueError(f"task '{t.name}' has a robust line: use pzc.compile, which runs the "
                         "robust design (pzc.analysis.robust_compile.compile_robust)")
    compiled = build(spec, t.name, lowering)
    sol, sequence = solve(compiled, backend, solve_options)
    return finish(compiled, backend, sol, sequence, diagnose)


def finish(compiled: Compiled, backend: str, sol: Solution, sequence: Optional[np.ndarray],
           diagnose: bool = True) -> Result:
    """Check the sequence independently and assemble the Result (and a diagnosis). After
    ``backend`` "auto" the Result names the back end that ran (``sol.info["backend"]``)."""
    expect_compiled(compiled, "pzc.finish(compiled)")
    expect_type(backend, str, "pzc.finish(backend)", "the back end name given to pzc.solve")
    expect_type(sol, Solution, "pzc.finish(solution)", "the Solution of pzc.solve (its first value)")
    task = compiled.switched
    backend = sol.info.get("backend", backend) if backend == AUTO else backend
    checked = None if sequence is None else check(task, sequence, sol.state)
    diagnosis = None
    if diagnose and sol.status == Status.INFEASIBLE:  # the diagnosis runs solvers too (quiet, as solve)
        from pzc.solvers.quiet import solver_output_captured

        with solver_output_captured() as warned:
            diagnosis = diagnose_infeasible(task)
        sol.info["warnings"] = sol.info.get("warnings", []) + warned
    return build_result(task, backend, sol, sequence, checked, lowering_summary(compiled), diagnosis,
                        solve_timings(compiled, sol))


def check(task: SwitchedTask, sequence, solver_state: Optional[np.ndarray] = None) -> Checked:
    """The independent check of a sequence (:func:`pzc.check.check`: costs recounted on
    the mode graph, the circuit re-run from the mode maps, every load integrated in
    physical units), as the report's data."""
    from pzc.check import check as independent_check
    from pzc.check import next_step_power

    c = independent_check(task, sequence, solver_state)
    cost = c.cost
    # thesis 3.3.4's "remaining steps" power is a charge-recovery figure: level circuits have none
    power = None if is_level_task(task) else next_step_power(task, c.circuit[-1])
    return Checked(cost.energy_J, cost.charges, cost.switches, c.legal, cost.illegal_step, c.circuit,
                   c.signals, c.final, c.inside, c.ok, c.method, error=c.error,
                   state_deviation=c.state_deviation, next_step_power_W=power)


def diagnose_infeasible(task: SwitchedTask) -> dict:
    """Why an infeasible task is infeasible (reachable ranges, least tolerance factor,
    shortest horizon): :func:`pzc.diagnose.diagnose`."""
    from pzc.diagnose import diagnose

    return diagnose(task)


def lowering_summary(compiled: Compiled) -> Lowering:
    """How the task was compiled, as the Result reports it: the formulation (the level
    chain's dynamics, or the circuit chain's products), the IR's coefficient range, the
    discretisation notes and, on a mode circuit, its nodes, leakage and big-M bounds."""
    task, o, lowered = compiled.switched, compiled.options, compiled.lowered
    passes = list(lowered.passes) if lowered is not None else []
    coefficients = lowered.ir.coefficient_range() if lowered is not None else {}
    notes = tuple(ld.plant.note for ld in task.actuators)
    if is_level_task(task):
        formulation = {"transitions": o.transitions, "dynamics": o.dynamics, "scaled": o.scale,
                       "passes": passes}
        return Lowering(formulation, coefficients, notes)
    formulation = {"transitions": o.transitions, "products": o.products, "scaled": o.scale,
                   "passes": passes}
    if lowered is None:
        formulation["milp"] = compiled.lowering_note
    bounds = (lowered.layout.bounds.summary()
              if lowered is not None and lowered.layout.bounds is not None else None)
    return Lowering(formulation, coefficients, notes + tuple(task.leakage_notes()),
                    tuple(task.node_names), bounds)


def solve_timings(compiled: Compiled, sol: Solution) -> dict:
    """The Result's ``timings``: the stages, plus ``reference_s`` when a heuristic back end
    (osqp) also solved the task exactly for its optimality gap (outside ``solve_s``)."""
    timings = {"parse_s": compiled.spec.parse_s,
               "compile_s": compiled.compile_s, "build_s": sol.build_s, "solve_s": sol.solve_s}
    if "reference_s" in sol.info:
        timings["reference_s"] = float(sol.info["reference_s"])
    if "warm_start" in sol.info:  # the search for a starting solution, before the solve
        timings["start_s"] = float(sol.info["warm_start"]["search_s"])
    return timings


def write_model(compiled, path: str, unscaled: bool = False) -> None:
    """`pzc compile --emit`: the compiled IR as text (.ir) or as an LP / MPS file, headed by
    comments naming the variable blocks and the objective's scaling
    (:func:`pzc.solvers.raw_models.model_header`); ``unscaled`` (``--emit-unscaled``)
    writes the model before the scaling pass, its objective in physical units."""
    from pzc.solvers.raw_models import model_header, physical_ir

    if compiled.lowered is None:
        raise PzcError(Diagnostic(Code.EMIT, f"task '{compiled.task.name}' has no MILP model to "
                                  f"write: {compiled.lowering_note}", text=path,
                                  expected="a task with `energy drawn`, a final-node or a "
                                  "switches objective"))
    ir = physical_ir(compiled.lowered) if unscaled else compiled.lowered.ir
    if path.endswith(".ir"):
        from pzc.outputs import write_text

        header = "".join(f"# {line}".rstrip() + "\n" for line in model_header(compiled.lowered, unscaled))
        write_text(path, header + ir.dump() + "\n")
        return
    from pzc.solvers.emit import UnknownModelFormat, emit_model

    try:
        emit_model(ir, path, tuple(model_header(compiled.lowered, unscaled)))
    except UnknownModelFormat as exc:  # the writer names the extensions it takes
        raise PzcError(Diagnostic(Code.EMIT, str(exc), text=path,
                                  expected="a file name ending in .lp, .mps or .ir")) from None
