"""The path for sensor-scheduling tasks (thesis chapter IV, ``pzc schedule``), on top of
the pipeline (was pzc/api_sensing.py).

Step 1 runs through the normal pipeline (compile, solve, independent check); steps 2
and 3 run on the StochasticPlant the task describes (``pzc.analysis.sensing``).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from pzc.analysis.sensing.from_spec import NotSchedulable, stochastic_plant
from pzc.analysis.sensing.schedule import NoRoomForMeasurements, Schedule, plan, resolver_factory
from pzc.analysis.sensing.step_one import AUTO, StepOneFailed, solve_step_one, step_one_backends
from pzc.analysis.sensing_solve import HorizonTooLong, TableTooLarge
from pzc.semantic import model
from pzc.diagnostics import Diagnostic, PzcError
from pzc.report import Result, warning_lines
from pzc.codes import Code


@dataclass
class ScheduleReport:
    """What `pzc schedule` reports: the schedule, step 1's Result, and what the flags
    asked for (:func:`pzc.analysis.sensing.extras.schedule_extras`)."""

    found: Schedule
    result: Result
    extras: dict = field(default_factory=dict)
    lines: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """The schedule's assumption (eq 4.12) holds (`pzc schedule` exits 1 otherwise)."""
        return self.found.assumption_holds

    def document(self) -> dict:
        return {**summary(self.found, self.result), **self.extras}

    def text(self) -> str:
        return "\n".join([text(self.found, self.result)] + ["  " + line for line in self.lines])

    def __repr__(self) -> str:
        return f"<pzc ScheduleReport task {self.result.task!r}: {self.found!r}>"

    def _repr_html_(self) -> str:
        return self.found._repr_html_() + "\n" + self.result._repr_html_()


def schedule_from_file(path, task: Optional[str] = None, backend: str = AUTO, asked=None) -> ScheduleReport:
    """`pzc schedule`: :func:`schedule` of the spec file's task, then what ``asked``
    (a :class:`~pzc.analysis.sensing.extras.Requests`) names. An unknown back end is a
    usage error before the file is read; a failed solve or a size a solver refuses is
    :class:`~pzc.diagnostics.Unanswered` (exit 1)."""
    import pzc.pipeline as api
    from pzc.analysis.sensing.extras import Requests, schedule_extras
    from pzc.analysis.sensing.milp_resolve import ResolveFailed
    from pzc.diagnostics import Unanswered, UsageError, suggest

    if backend not in step_one_backends():
        raise UsageError(f"unknown back end {backend!r} for --backend: "
                         + (suggest(backend, step_one_backends())
                            or f"expected one of {', '.join(step_one_backends())}"))
    spec = api.load(path)
    asked = asked or Requests()
    try:
        found, result = schedule(spec, task, backend=backend, workers=asked.workers,
                                 scheduler=asked.scheduler)
        extras = schedule_extras(found, api.pick_task(spec, task), asked)
    except (StepOneFailed, ResolveFailed, HorizonTooLong, TableTooLarge) as exc:
        raise Unanswered(f"schedule: {exc}") from None  # a refusal or a failed solve
    return ScheduleReport(found, result, extras, extras.pop("lines"))


def schedule(spec: model.Spec, task: Optional[str] = None, backend: Optional[str] = None,
             workers: int = 1, scheduler: Optional[str] = None) -> tuple[Schedule, Result]:
    """(the three-step schedule, step 1's checked Result). ``backend``: step 1's route,
    one of :func:`step_one_backends` (None: ``auto``, the fastest exact one, see
    :mod:`pzc.analysis.sensing.step_one`); its ``solver_info["route"]`` says which ran
    and why. Raises StepOneFailed when a chosen route cannot take the task."""
    import pzc.pipeline as api

    backend = backend or AUTO
    t = api.pick_task(spec, task)
    if backend not in step_one_backends():
        from pzc.diagnostics import suggest

        raise PzcError(Diagnostic(Code.UNKNOWN_NAME, f"unknown step-1 back end {backend!r}", t.span,
                                  expected=", ".join(step_one_backends()),
                                  help=suggest(backend, step_one_backends())))
    compiled = api.build(spec, t.name)
    try:
        if t.charge_limit is not None:
            raise NotSchedulable("`limit charges` with sensor scheduling is not supported yet: the "
                                 "updates would need the chargings left per sample")
        plant = stochastic_plant(spec, t, compiled.switched)
    except NotSchedulable as exc:
        raise PzcError(Diagnostic(Code.UNSUPPORTED, str(exc), t.spans.get("sensor", t.span),
                                  expected="an on-off task with `sensor` lines")) from None
    step = solve_step_one(compiled, plant, backend)
    result = api.finish(compiled, step.backend, step.solution, step.levels)
    result = replace(result, solver_info={**result.solver_info, "route": step.reason})
    if not result.ok:
        raise StepOneFailed(f"step 1 (the open-loop sequence, {step.backend}) failed: "
                            f"{result.status}" + (f" ({result.message})" if result.message else ""))
    voltages = compiled.switched.run(np.asarray(step.levels, int))[:, compiled.switched.actuators[0].node]
    nominal = (voltages > 0).astype(np.uint8)
    s = t.sensing
    seed = t.disturbance.seed if t.disturbance.seed is not None else 0
    from pzc.util.progress import activity

    try:
        with activity(f"schedule {t.name}: measurement times, Monte Carlo ({s.montecarlo} runs)"):
            found = plan(plant, nominal, s.measurements, s.updates, s.delay, s.montecarlo, seed,
                         resolver_for=resolver_factory(plant, compiled.switched, workers, scheduler))
    except (HorizonTooLong, TableTooLarge):
        raise  # a solver's size limit, not the user's numbers (pzc schedule: exit 1)
    except NoRoomForMeasurements as exc:  # the numbers of the sensor line at s.span
        raise PzcError(Diagnostic(Code.SCHEDULE, str(exc), s.span,
                                  expected="fewer measurements, a shorter delay or more steps")) from None
    return replace(found, level_task=compiled.switched), result


def update_table(found: Schedule):
    """The on-board table of the last update (thesis 4.4.2.4): exact intervals of the
    measurement axis for one scalar measurement and one update, else the distinct
    updates the Monte Carlo used."""
    from pzc.analysis.sensing.tables import interval_table, sampled_table

    if len(found.times) == 1 and len(found.update_times) == 1 and found.plant.p == 1:
        return interval_table(found.plant, found.times[0], found.update_times[0], found.nominal)
    return sampled_table(found.monte_carlo)


def summary(found: Schedule, result: Result) -> dict:
    """The JSON of ``pzc schedule``."""
    mc = found.monte_carlo
    chargings, switches = mc.switching()
    n_times = found.plant.N  # Table 4.1 counts every measurement time, N x S + 1
    return {
        "task": result.task,
        "step1": {"backend": result.backend, "solver": result.solver,
                  "route": result.solver_info.get("route", ""), "status": result.status,
                  "sequence": result.sequence, "objective": result.objective,
                  "energy_J": result.energy_J, "checked": result.checked},
        "step2": {"measurement_times": list(found.times), "expected_error": found.expected,
                  "equation": "reduced objective, thesis eqs 4.14-4.16 / A.4 / B.4"},
        "step3": {"update_times": list(found.update_times), "samples": found.samples,
                  "seed": found.seed, "monte_carlo_error": mc.mean,
                  "standard_error": mc.standard_error, "assumption_term": mc.assumption_mean,
                  "assumption_holds": found.assumption_holds, "method": mc.method,
                  "distinct_updates": int(len(np.unique(mc.updates, axis=0))) if mc.updates.size else 0,
                  "mean_chargings": chargings, "mean_switches": switches},
        "open_loop_error": found.open_loop_error,
        "integer_problems": {"reduced_strategy": found.integer_problems,
                             "brute_force_single_measurement": found.brute_force_problems(n_times)},
        # what the solver libraries warned about step 1 and (with the update times) the re-solves
        "warnings": [dict(w) for w in (*result.warnings, *mc.warnings)],
    }


def text(found: Schedule, result: Result) -> str:
    d = summary(found, result)
    s1, s2, s3 = d["step1"], d["step2"], d["step3"]
    holds = "holds" if s3["assumption_holds"] else "does NOT hold: add an update or measure earlier"
    share = 100 * s3["assumption_term"] / s2["expected_error"] if s2["expected_error"] else 0.0
    ups = ", ".join(map(str, s3["update_times"])) or "none"
    return "\n".join([
        f"task {d['task']}: sensor scheduling (thesis 4.3)",
        f"  step 1: open-loop sequence ({s1['backend']}, solver {s1['solver']}, {s1['status']}): "
        + " ".join(s1["sequence"]) + f"; objective {s1['objective']:.6g}",
        f"    route: {s1['route']}",
        f"  step 2: measurement time(s) {', '.join(map(str, s2['measurement_times']))}: "
        f"expected error {s2['expected_error']:.4g} (reduced objective, eq B.4)",
        f"  step 3: Monte Carlo ({s3['samples']} samples, seed {s3['seed']}) with exact integer "
        f"updates at {ups} ({s3['method']}): error {s3['monte_carlo_error']:.4g} "
        f"± {s3['standard_error']:.2g}; assumption term (eq 4.12) {s3['assumption_term']:.4g} "
        f"= {share:.2f} % of the expected error: {holds}",
        f"  distinct update sequences in the Monte Carlo: {s3['distinct_updates']}; per sample "
        f"{s3['mean_chargings']:.2f} chargings, {s3['mean_switches']:.2f} switches on average",
        f"  open loop on the same samples: {d['open_loop_error']:.4g}",
        f"  integer problems: {d['integer_problems']['reduced_strategy']} (brute force over the "
        f"measurement times: {d['integer_problems']['brute_force_single_measurement']})",
        *warning_lines(d["warnings"], "update step"),
    ])
