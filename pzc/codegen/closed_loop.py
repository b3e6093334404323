"""The compiled law in the loop (`pzc simulate SPEC --law DIR`, docs/onboard.md): the
receding-horizon closed loop of docs/receding.md (pzc.analysis.receding) with the C law
of DIR, built for the host and loaded with ctypes, making every decision, under the same
disturbance as the Python exact loop, and where the two differ.

The law is one more step solver of :func:`pzc.analysis.receding.run_receding`: at step
k it reads the state the loop measures, the actuators' plant states x(k) followed by the
circuit's node voltages c(k-1) (the order of ``pzc_state_names``; on a level circuit the
node is the previous level's voltage) and, under `limit charges K`, the closings still
allowed (K minus those of the steps applied) and on a circuit with modes whether the
previous step was in a charge mode (pzc.codegen.charges), and returns the action and the
planned remainder.
At every step the exact re-solver of the Python loop is asked the same question from the
same state (for a q15 law the int16 state it reads, decoded), so a disagreement is seen where it happens, not only through the diverging
trajectories that follow it. A disagreement is an *exact tie* when the law's remainder is
legal, meets every final box from the measured state and costs the same as the exact
optimum (relative 1e-9, the rule of pzc.analysis.receding.resolve_dp for keeping a plan);
the report names every tie, and any other disagreement is a failure of the law.

The law is exact over its tube (certificate.json ``tube``: per step, boxes of the free
final response z = S A^(N-k) x after a level, :mod:`pzc.codegen.law`; a law without one,
Case 2, over its family box ``box`` at every step); a step whose state lies outside it
is named with the line that leaves the nearest box, and a disagreement there is reported
as such, not as a failure of the law. When the law has no
feasible sequence (PZC_NO_FEASIBLE) the loop applies the fallback plan the law writes
(docs/onboard.md; the previous plan when a law writes none) and counts the step as a
fallback; where the Python loop falls back
too (its minimum final error) the two may choose otherwise, which the report says rather
than counts as a disagreement.

:func:`simulate` is `pzc simulate` with or without ``--law``: it lives here, above both
loops (pzc.analysis.closed_loop and this one), so the command makes one call.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import numpy as np

from pzc.analysis.receding import RecedingInfeasible, RecedingResult, run_receding, step_solver
from pzc.analysis.receding.resolve_dp import retarget
from pzc.diagnostics import UsageError
from pzc.solvers.exact import final_tolerance
from pzc.task.switched import SwitchedTask

PZC_NO_FEASIBLE = -1
TIE_REL = 1e-9  # as pzc.analysis.receding.resolve_dp keeps a plan


def law_state_names(task: SwitchedTask) -> tuple[str, ...]:
    """The names the law's state vector must have for this task (pzc.codegen.family):
    ``actuator.signal`` per plant state, then ``circuit.node``, then the charge limit's
    entries (pzc.codegen.charges)."""
    from pzc.codegen.charges import state_names

    plant = tuple(f"{ld.name}.{s}" for ld in task.actuators for s in ld.plant.signal_names)
    return plant + tuple(f"{task.circuit}.{n}" for n in task.node_names) + state_names(task)


def check_limit_fits(task: SwitchedTask, box: Optional[dict]) -> None:
    """A usage error when the task's charge limit is outside the charges.left values the
    law serves (certificate.json ``box``; a limit above the most closings the horizon can
    make counts as that most): the law was generated for another limit."""
    from pzc.codegen.charges import LEFT, most_closings

    if not box or LEFT not in box or task.charge_limit is None:
        return
    lo, hi = box[LEFT]
    served = min(task.charge_limit, most_closings(task))  # a larger limit decides as this
    if not lo <= served <= hi:
        raise UsageError(f"the law serves {LEFT} {lo:g} .. {hi:g}, task '{task.name}' starts with "
                         f"`limit charges {task.charge_limit}`; generate the law for this task with "
                         f"`pzc codegen SPEC --task {task.name} --out DIR`")


def charge_entries(task: SwitchedTask, past: Sequence[int]) -> np.ndarray:
    """The charge limit's entries of x at step len(past): the closings still allowed
    and, on a circuit with modes, 1 if the previous step was in a charge mode."""
    from pzc.codegen.charges import CLOSED, state_names

    names = state_names(task)
    if not names:
        return np.zeros(0)
    left = task.charge_limit - (task.sequence_cost(past)["charges"] if len(past) else 0)
    prev = int(past[-1]) if len(past) else task.mode_index(task.initial_mode)
    return np.array([left, float(task.is_charge(prev))][:len(names)] if CLOSED in names else [left], float)


def check_law_fits(task: SwitchedTask, law) -> None:
    """A usage error when the law was generated for another task (state or horizon)."""
    want = law_state_names(task)
    if tuple(law.state_names) != want or law.steps != task.steps:
        raise UsageError(f"the law reads the state ({', '.join(law.state_names)}) over "
                         f"{law.steps} steps, task '{task.name}' has ({', '.join(want)}) over "
                         f"{task.steps} steps; generate the law for this task with "
                         f"`pzc codegen SPEC --task {task.name} --out DIR`")


@dataclass(frozen=True)
class StepComparison:
    """What the law and the exact re-solver decide at one step of the law's loop."""

    step: int
    law_action: int  # PZC_NO_FEASIBLE when the law has no feasible sequence
    exact_action: int
    exact_status: str
    tie: bool  # a disagreement where the law's remainder is as good (module docstring)
    outside: str = ""  # why the state is outside the law's family box ("" inside)

    @property
    def agrees(self) -> bool:
        return self.law_action == self.exact_action


def outside_box(names: Sequence[str], box: Optional[dict], x: np.ndarray) -> str:
    """The first entry of x outside the family box, as text ("" inside, or no box)."""
    if not box:
        return ""
    for name, v in zip(names, x):
        lo, hi = box.get(name, (-np.inf, np.inf))
        slack = 1e-9 * max(abs(lo), abs(hi), 1e-300)
        if not lo - slack <= v <= hi + slack:
            return f"{name} = {v:.6g} outside [{lo:.6g}, {hi:.6g}]"
    return ""


def outside_tube(task: SwitchedTask, tube: Optional[list], k: int, x: np.ndarray) -> str:
    """Why the state x of step k is outside every box of the law's tube at k
    (certificate.json ``tube``: per box the level before and the range of each final
    line's free response z = S A^(N-k) x, eq 2.7), "" inside one (or without a tube). The
    text names the line of the nearest box (after the same level) that z misses."""
    if not tube or k >= len(tube):
        return ""
    ld = task.actuators[0]
    n = ld.plant.order
    names = [f"{ld.name}.{s}" for s in ld.plant.signal_names]
    z = ld.plant.S @ np.linalg.matrix_power(ld.plant.A, task.steps - k) @ np.asarray(x[:n], float)
    level = task.mode_names[int(np.argmin([abs(float(m.b[0]) - x[n]) for m in task.modes]))]
    worst = []
    for b in tube[k]:
        if b["after"] != level:
            continue
        misses = []
        for name, (lo, hi) in b["free_final"].items():
            v = float(z[names.index(name)])
            slack = 1e-9 * max(abs(lo), abs(hi), 1e-300)
            if not lo - slack <= v <= hi + slack:
                misses.append((max(lo - v, v - hi) / max(hi - lo, 1e-300), name, v, lo, hi))
        if not misses:
            return ""
        worst.append(max(misses))
    if not worst:
        return f"no box of step {k} after level {level}"
    _, name, v, lo, hi = min(worst)
    return f"free final {name} = {v:.6g} outside [{lo:.6g}, {hi:.6g}] (the nearest box of step {k})"


def is_exact_tie(sub: SwitchedTask, tail: Sequence[int], exact_tail: Sequence[int]) -> bool:
    """Is ``tail`` as good a remainder of ``sub`` as the exact ``exact_tail``: legal,
    within the charge limit, inside every final box (the exact solvers' acceptance,
    pzc.solvers.exact.final_tolerance) and of the same objective (relative TIE_REL)?"""
    tail = np.asarray(tail, int)
    if len(tail) != sub.steps or not sub.legal(tail):
        return False
    if sub.charge_limit is not None and sub.sequence_cost(tail)["charges"] > sub.charge_limit:
        return False
    rows = [row for ld in sub.loads for row in ld.final]
    lo, hi = np.array([r.lo for r in rows]), np.array([r.hi for r in rows])
    s, tol = sub.final_signals(tail), final_tolerance(lo, hi, np.ones_like(lo))
    if np.any((s < lo - tol) | (s > hi + tol)):
        return False
    v, best = sub.objective_value(tail), sub.objective_value(exact_tail)
    return abs(v - best) <= TIE_REL * max(abs(best), abs(v)) + 1e-15


class LawStepSolver:
    """A step solver of run_receding that asks the compiled law (``law.decide(k, x)``
    -> (action, plan)) and, at the same state, the exact re-solver ``exact``."""

    backend = "C law (host build)"
    resolved_on = "the compiled C law (host gcc, ctypes)"
    resolver = "compiled C law"

    def __init__(self, compiled, law, exact, box: Optional[dict] = None, tube: Optional[list] = None):
        self.task, self.law, self.exact, self.box, self.tube = compiled.switched, law, exact, box, tube
        check_law_fits(self.task, law)
        check_limit_fits(self.task, box)
        self.comparisons: list[StepComparison] = []

    def solve(self, past: Sequence[int], c_prev: np.ndarray, x_meas: np.ndarray,
              plan: Optional[np.ndarray]):
        """(modes, status, fallback, objective, reason, solve_s) at step k = len(past)."""
        k, prefix = len(past), np.asarray(past, int)
        x = np.concatenate([np.asarray(x_meas, float), np.asarray(c_prev, float), charge_entries(self.task, past)])
        x_meas, x = self._as_given(x_meas, x)
        t0 = time.perf_counter()
        action, law_plan = self.law.decide(k, x)
        dt = time.perf_counter() - t0
        exact_modes, exact_status = self._exact(past, c_prev, x_meas, plan)
        outside = (outside_tube(self.task, self.tube, k, x) if self.tube
                   else outside_box(self.law.state_names, self.box, x))
        full = np.concatenate([prefix, np.asarray(law_plan, int)])
        if action == PZC_NO_FEASIBLE:
            if plan is None:
                raise RecedingInfeasible("the law has no feasible sequence from the initial state"
                                         + (f" ({outside})" if outside else ""))
            self.comparisons.append(StepComparison(k, action, int(exact_modes[k]), exact_status,
                                                   False, outside))
            why = "PZC_NO_FEASIBLE" + (f": {outside}" if outside else "")
            if len(law_plan) != self.task.steps - k:  # no fallback plan given: keep the last one
                return plan, "no feasible sequence (law): previous plan kept", True, None, why, dt
            return full, "no feasible sequence (law): its fallback plan", True, None, why, dt
        tie = action != int(exact_modes[k]) and is_exact_tie(
            retarget(self.task, past, c_prev, x_meas), law_plan, exact_modes[k:])
        self.comparisons.append(StepComparison(k, action, int(exact_modes[k]), exact_status, tie,
                                               outside))
        return full, "law", False, self.task.objective_value(full), "", dt

    def _as_given(self, x_meas, x):
        """(plant states, state) as the law reads them: a q15 law is exact at its int16
        state (pzc.codegen.q15), so the exact re-solver and the tube are asked there; the
        node voltages (the previous level) stay as measured."""
        given = getattr(self.law, "given_state", None)
        if given is None:
            return x_meas, x
        n = len(x_meas)
        plant = np.asarray(given(x), float)[:n]
        return plant, np.concatenate([plant, x[n:]])

    def _exact(self, past, c_prev, x_meas, plan) -> tuple[np.ndarray, str]:
        modes, status, *_ = self.exact.solve(past, c_prev, x_meas, plan)
        return np.asarray(modes, int), status


@dataclass(frozen=True)
class LawLoop:
    """The law's closed loop, the Python exact loop under the same disturbance, and the
    comparison at every step of the law's loop."""

    law: RecedingResult
    exact: RecedingResult
    steps: tuple[StepComparison, ...]
    law_dir: str = ""

    @property
    def ties(self) -> list[int]:
        return [s.step for s in self.steps if not s.agrees and s.tie]

    @property
    def disagreements(self) -> list[int]:
        """Steps inside the family box where the law decided otherwise than the exact
        re-solver, not a tie (no feasible sequence counts where the exact solver had one)."""
        return [s.step for s in self.steps if not s.agrees and not s.tie and not s.outside
                and not (s.law_action == PZC_NO_FEASIBLE and s.exact_status == "fallback")]

    @property
    def outside_box(self) -> list[int]:
        return [s.step for s in self.steps if s.outside]

    @property
    def no_feasible(self) -> list[int]:
        return [s.step for s in self.steps if s.law_action == PZC_NO_FEASIBLE]

    @property
    def same_sequence(self) -> bool:
        return bool(np.array_equal(self.law.closed.levels, self.exact.closed.levels))

    @property
    def ok(self) -> bool:
        """The law's loop ends inside every box and never disagrees beyond a tie."""
        return self.law.closed.ok and not self.disagreements

    def to_dict(self) -> dict:
        names = self.law.levels

        def action(a: int) -> Optional[str]:
            return None if a == PZC_NO_FEASIBLE else names[a]

        return {"law_dir": self.law_dir, "law_loop": self.law.to_dict(),
                "exact_closed": {"sequence": [names[int(m)] for m in self.exact.closed.levels],
                                 "final": self.exact.closed.final, "ok": self.exact.closed.ok,
                                 "energy_J": self.exact.closed.energy_J,
                                 "warnings": [dict(w) for w in self.exact.warnings]},
                "same_sequence": self.same_sequence, "ties": self.ties,
                "disagreements": self.disagreements, "no_feasible": self.no_feasible,
                "outside_box": self.outside_box,
                "steps": [{"step": s.step, "law": action(s.law_action),
                           "exact": names[s.exact_action], "exact_status": s.exact_status,
                           "tie": s.tie, "outside_box": s.outside or None} for s in self.steps],
                "ok": self.ok}


def run_with_law(compiled, disturbance, law, backend: Optional[str] = None,
                 law_dir: str = "", box: Optional[dict] = None, tube: Optional[list] = None) -> LawLoop:
    """The law's closed loop and the Python exact loop (``backend`` as `pzc simulate`)
    under ``disturbance``; ``law`` is a :class:`pzc.codegen.toolchain.HostLaw` or any
    object with ``state_names``, ``steps`` and ``decide(k, x) -> (action, plan)``;
    ``box`` the law's family box (state name -> (lo, hi)) and ``tube`` its boxes per
    step (certificate.json ``tube``), if known: a state outside the tube (or, without one,
    the box) is named."""
    exact = run_receding(compiled, disturbance, backend)
    solver = LawStepSolver(compiled, law, step_solver(compiled, backend), box, tube)
    law_run = run_receding(compiled, disturbance, solver=solver)
    return LawLoop(law_run, exact, tuple(solver.comparisons), law_dir)


def render_text(loop: LawLoop) -> str:
    """The law loop's report (as `pzc simulate`) and its comparison with the exact loop,
    the exact loop's solver warnings under its line (as `pzc simulate` prints them)."""
    from pzc.analysis.receding import report as rr
    from pzc.report import warning_lines

    names = loop.law.levels
    text = rr.render_text(loop.law).replace("(backend C law (host build))",
                                            f"(the C law of {loop.law_dir or 'DIR'})")
    # a fallback step of this loop is the law's no-feasible answer, not the Python fallback
    out = [text.replace("  fallback (minimum final error) at step(s)",
                        "  the law's fallback plan (no feasible sequence) at step(s)")]
    exact_seq = " ".join(names[int(m)] for m in loop.exact.closed.levels)
    out.append(f"  Python exact closed loop: {exact_seq}"
               + ("  (the same sequence)" if loop.same_sequence else ""))
    out += ["  " + line for line in warning_lines(loop.exact.warnings)]
    n = len(loop.steps)
    agree = sum(s.agrees for s in loop.steps)
    out.append(f"  the law decided as the exact re-solver at {agree} of {n} steps of its loop")
    if loop.outside_box:
        out.append(f"  the state left the law's tube (its box of the step) at step(s) "
                   f"{', '.join(map(str, loop.outside_box))} (the law is exact inside it)")
    for s in loop.steps:
        if s.agrees:
            continue
        law = ("no feasible sequence, its fallback " + names[applied_at(loop, s)]
               if s.law_action == PZC_NO_FEASIBLE else names[s.law_action])
        kind = ("an exact tie (same objective, boxes met)" if s.tie
                else f"the state is outside the law's box of the step ({s.outside})" if s.outside
                else "the exact loop fell back too" if s.exact_status == "fallback"
                else "NOT a tie: the law is not exact here")
        out.append(f"    step {s.step}: law {law}, exact {names[s.exact_action]} ({s.exact_status}): {kind}")
    return "\n".join(out)


def applied_at(loop: LawLoop, s: StepComparison) -> int:
    """The action the law's loop applied at the step of ``s``."""
    return int(loop.law.closed.levels[s.step])


def read_certificate(law_dir) -> dict:
    """The law's certificate.json as a dict ({} when absent or unreadable)."""
    import json
    from pathlib import Path

    path = Path(law_dir) / "certificate.json"
    try:
        cert = json.loads(path.read_text()) if path.is_file() else {}
    except ValueError:
        return {}
    return cert if isinstance(cert, dict) else {}


def read_box(cert: dict) -> Optional[dict]:
    """The family box of a certificate (state name -> (lo, hi)), if it has one."""
    box = cert.get("box")
    return {name: (float(lo), float(hi)) for name, (lo, hi) in box.items()} if box else None


def q15_scale(law_dir, cert: dict) -> Optional[list]:
    """The scales a q15 law's state is encoded with: certificate.json ``state_scale``
    (pzc_state_scale is int16 there and cannot hold an SI scale); a usage error when a
    q15 law's directory does not say them."""
    from pzc.codegen.toolchain import read_header

    if read_header(law_dir).fmt != "q15":
        return None
    scale = cert.get("state_scale")
    if not scale:
        raise UsageError(f"--law {str(law_dir)!r}: a q15 law reads x * 32768 / scale, and its "
                         "certificate.json gives no state_scale to encode the measured state "
                         "with; use a double or float32 law in the loop")
    return [float(v) for v in scale]


def simulate_from_file(path, task: Optional[str], offset: Optional[str], noise: Optional[str],
                       seed: Optional[int], backend: str, law_dir: str) -> "LawLoop":
    """`pzc simulate ... --law DIR`: the spec file's task in the receding loop with the C law
    of ``law_dir`` deciding, beside the exact re-solver asked the same question from the
    same state. A nominal task (or law) without a feasible sequence from the initial
    state is :class:`~pzc.diagnostics.Unanswered` (exit 1: nothing to compare)."""
    import pzc.pipeline as api
    from pzc.analysis.closed_loop import disturbance
    from pzc.codegen.toolchain import HostLaw
    from pzc.diagnostics import Unanswered
    from pzc.solvers.choose import AUTO
    from pzc.task.from_levels import is_level_task

    compiled = api.build(api.load(path), task)
    dist = disturbance(compiled, offset, noise, seed, backend)
    # circuits with modes re-solve by the exact DP whatever --backend says (as pzc simulate);
    # "auto" is the loop's own choice by capability
    chosen = None if backend == AUTO or not is_level_task(compiled.switched) else backend
    cert = read_certificate(law_dir)
    law = HostLaw(law_dir, q15_scale(law_dir, cert))
    try:
        return run_with_law(compiled, dist, law, chosen, str(law_dir), read_box(cert), cert.get("tube"))
    except RecedingInfeasible as exc:
        raise Unanswered(f"task '{compiled.task.name}': {exc}; nothing to compare") from None
    finally:
        law.close()


@dataclass(frozen=True)
class Simulation:
    """`pzc simulate`'s answer, with or without ``--law``: the loop ``--plot`` draws (the
    law's with ``--law``), whether it passed, and the report as JSON and as text."""

    loop: RecedingResult
    ok: bool
    document: Callable[[], dict]
    text: Callable[[], str]

    def plot(self, path: str) -> None:
        from pzc.analysis.receding import report

        report.plot(self.loop, path)


def simulate(path, task: Optional[str], offset: Optional[str], noise: Optional[str],
             seed: Optional[int], backend: str, law_dir: Optional[str] = None) -> Simulation:
    """`pzc simulate`: the closed loop against the open loop (pzc.analysis.closed_loop), or
    with ``law_dir`` the C law of that directory deciding beside the exact loop
    (:func:`simulate_from_file`, docs/onboard.md)."""
    from pzc.analysis.closed_loop import simulate_from_file as exact_loop
    from pzc.analysis.receding import report

    if law_dir:
        law = simulate_from_file(path, task, offset, noise, seed, backend, law_dir)
        return Simulation(law.law, law.ok, law.to_dict, lambda: render_text(law))
    result = exact_loop(path, task, offset, noise, seed, backend)
    return Simulation(result, result.closed.ok, result.to_dict, lambda: report.render_text(result))
