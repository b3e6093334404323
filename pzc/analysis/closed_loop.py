"""`pzc simulate`'s decisions: which compiled tasks the receding-horizon loop takes, the
disturbance from the spec and the command line, and the loop for the task's kind
(pzc.analysis.receding, one loop for both circuit kinds; docs/receding.md)."""
from __future__ import annotations

from typing import Optional

from pzc.analysis import receding as rh
from pzc.analysis.receding import report as rr
from pzc.codes import Code
from pzc.diagnostics import Diagnostic, PzcError, UsageError
from pzc.solvers.choose import AUTO
from pzc.task.from_levels import is_level_task


def simulate_from_file(path, task: Optional[str] = None, offset: Optional[str] = None,
                       noise: Optional[str] = None, seed: Optional[int] = None, backend: str = AUTO):
    """`pzc simulate`: the spec file's task in the closed loop and the open loop against
    the :func:`disturbance`; a nominal task without a solution is
    :class:`~pzc.diagnostics.Unanswered` (exit 1: nothing to compare)."""
    import pzc.pipeline as api
    from pzc.diagnostics import Unanswered

    compiled = api.build(api.load(path), task)
    dist = disturbance(compiled, offset, noise, seed, backend)
    try:
        return run(compiled, dist, backend)
    except rh.RecedingInfeasible as exc:
        raise Unanswered(f"task '{compiled.task.name}': {exc}; nothing to compare "
                         "(`pzc compile` diagnoses the nominal task)") from None


def disturbance(compiled, offset: Optional[str], noise: Optional[str], seed: Optional[int],
                backend: str) -> rh.Disturbance:
    """The plant's disturbance: the task's ``disturbance`` lines, each overridden by its
    flag (``offset``, ``noise`` as written on the command line). Refuses what the loop
    cannot take; a PzcError carries the flags' texts as sources for its positions."""
    try:
        return _disturbance(compiled, offset, noise, seed, backend)
    except PzcError as exc:
        exc.sources.update(rr.argument_sources(offset, noise))
        raise


def _disturbance(compiled, offset, noise, seed, backend) -> rh.Disturbance:
    task = compiled.task
    spec_dist = task.disturbance  # the spec's values; flags override them
    if task.objective.kind == "error":
        raise PzcError(Diagnostic(
            Code.UNSUPPORTED, "`pzc simulate` re-solves the task's final boxes with a linear "
            "objective at every step (by shifting the rows of one compiled MILP); it does not "
            "take `minimize error`", task.spans.get("objective", task.span),
            expected="a task with `minimize energy` or `minimize switches` and final boxes",
            help="give every final line a tolerance and minimise energy for the closed loop"))
    if spec_dist.input_noise and noise is None:
        raise PzcError(Diagnostic(
            Code.UNSUPPORTED, "`pzc simulate` applies process noise per state signal; the task's "
            "`disturbance noise input` (noise through the input, thesis eq 4.1) is for sensor "
            "scheduling", spec_dist.span, expected="`disturbance noise SIGNAL STD, ...` or --noise",
            help="give the noise per signal with --noise, e.g. --noise 0.001rad,0.1rad/s"))
    offset_V = rr.parse_offset(offset) if offset is not None else spec_dist.offset
    if not is_level_task(compiled.switched) and backend != AUTO:
        raise UsageError("on a circuit with modes (Case 2) the re-solves use the exact "
                         "mode DP; --backend does not apply")
    plant, std = _plant(compiled), None
    if noise is not None:
        std = rr.parse_noise(noise, plant.signal_names, plant.signal_units)
    elif spec_dist.noise:
        named = {sv.signal: sv.value for sv in spec_dist.noise}
        std = tuple(named.get(name, 0.0) for name in plant.signal_names)
    if std is not None:
        try:
            std = rr.noise_on_state(std, plant.S)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    return rh.Disturbance(offset_V, std, seed if seed is not None else spec_dist.seed)


def _plant(compiled):
    """What the disturbance arguments refer to: the plant, or for a circuit with modes
    the actuators' mechanics (signal names, units, S)."""
    if not is_level_task(compiled.switched):
        from pzc.analysis.receding import mechanics

        return mechanics(compiled.switched)
    return compiled.switched.actuators[0].plant


def run(compiled, dist: rh.Disturbance, backend: str):
    """Open loop vs closed loop for the task's kind; raises rh.RecedingInfeasible when
    the nominal task has no solution."""
    from pzc.util.progress import activity

    # circuits with modes re-solve by the exact DP whatever --backend says (checked above);
    # "auto" is the loop's own choice by capability (rh.step_solver with no back end)
    chosen = None if backend == AUTO or not is_level_task(compiled.switched) else backend
    with activity(f"receding horizon {compiled.switched.name}") as say:
        return rh.run_receding(compiled, dist, chosen, on_step=lambda k, n: say(f"step {k}/{n}"))
