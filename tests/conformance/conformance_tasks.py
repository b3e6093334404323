"""Seeded random small tasks with their brute-force optima, for every back end.

Three kinds, from the generators of tests/brute.py (fixed levels) and
tests/mode_tasks.py (mode circuits), whose brute forces share no code with the
lowering or any solver:

* ``onoff`` -- the chapter II on-off circuit (energy, switches, charge limits, error);
* ``levels`` -- thesis Case 1: three fixed levels, and the Fig 3.3 recovery levels
  (transfer and return edges);
* ``modes`` -- thesis Case 2: the seven-mode circuit with a continuous state (random
  recovery factor and mode graph).

A :class:`TaskCase` is built, lowered and brute-forced once (cached) and then run on
each back end; :class:`LevelKind` and :class:`ModeKind` say, per task type, how to lower,
re-simulate and price an answer independently (the lowering's ``invert`` decodes it).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Callable, Optional

import numpy as np

import brute
import mode_tasks
from conformance_policy import BOX_SLACK


# ------------------------------------------------------------------ the two task types
class LevelKind:
    """Fixed-level circuits (finite-state SwitchedTask): on-off and Case 1."""

    @staticmethod
    def lower(task):
        from pzc.lower import lower

        return lower(task)

    @staticmethod
    def brute_force(task):
        return brute.brute_force(task)

    @staticmethod
    def check_answer(task, seq) -> None:
        """Legal, within the charge limit, and inside the final box when re-simulated."""
        assert brute.is_legal(task, seq), f"illegal level sequence {list(seq)}"
        _, charges = brute.sequence_cost(task, seq)
        assert task.charge_limit is None or charges <= task.charge_limit
        s = brute.simulate(task, seq)
        for r in brute.final_rows(task):
            slack = BOX_SLACK * r.tolerance
            assert r.lo - slack <= s[r.signal] <= r.hi + slack, (r, s[r.signal])

    @staticmethod
    def value(task, seq) -> float:
        if task.objective == "error":
            return brute.final_error(task, brute.simulate(task, seq))
        return float(brute.sequence_cost(task, seq)[0])

    @staticmethod
    def maximize(task) -> bool:
        return False

    @staticmethod
    def unit(task) -> float:
        """One on-off charging (C·Vs²) for energy, one switch, or the error of the
        targets themselves for ``minimize error``."""
        if task.objective == "energy":
            return float(task.capacitances[0]) * task.supply ** 2
        if task.objective == "error":
            return sum(r.weight * r.target ** 2 for r in brute.final_rows(task) if r.weight is not None)
        return 1.0


class ModeKind:
    """Mode circuits with a continuous circuit state (SwitchedTask): Case 2."""

    @staticmethod
    def lower(task):
        from pzc.lower import lower

        return lower(task)

    @staticmethod
    def brute_force(task):
        return mode_tasks.brute_force(task)

    @staticmethod
    def check_answer(task, seq) -> None:
        assert task.legal(seq), f"illegal mode sequence {list(seq)}"
        if task.charge_limit is not None:
            assert task.sequence_cost(seq)["charges"] <= task.charge_limit
        c = task.run(seq)
        for load, phi, free in zip(task.loads, task.input_maps(), task.free_responses()):
            s = free + phi @ c[:, load.node]
            for r in load.final:
                slack = BOX_SLACK * r.tolerance
                assert r.lo - slack <= s[r.signal] <= r.hi + slack, (r, s[r.signal])

    @staticmethod
    def value(task, seq) -> float:
        if task.objective == "final":
            return float(task.run(seq)[-1, task.objective_node])
        cost = task.sequence_cost(seq)
        return float(cost["switches"] if task.objective == "switches" else cost["energy_J"])

    @staticmethod
    def maximize(task) -> bool:
        return task.sense == "maximize"

    @staticmethod
    def unit(task) -> float:
        """The supply voltage for a final node value, one charging of the first node
        (C·Vs²) for energy, one switch."""
        if task.objective == "final":
            return task.supply
        if task.objective == "energy":
            return float(task.capacitances[0]) * task.supply ** 2
        return 1.0


# ------------------------------------------------------------------ cases
@dataclass(frozen=True)
class TaskCase:
    name: str
    kind: type  # LevelKind or ModeKind
    make: Callable[[], object]
    needs: frozenset = frozenset()  # capabilities a back end needs to be given it


def _box(graph: Callable, steps: tuple[int, int], seed: int, objective: str,
         limit: Optional[int]) -> Callable:
    def make():
        rng = np.random.default_rng(seed)
        return brute.random_box_task(rng, graph(), int(rng.integers(*steps)), objective, limit)
    return make


def _error(seed: int, steps: int, three: bool) -> Callable:
    return lambda: brute.error_task(np.random.default_rng(seed), steps, three)


def _modes(seed: int, steps: int) -> Callable:
    """random_mode_task, with eq 3.12 energy replaced by the linear ``drawn`` convention
    (eq 3.12 is concave in the circuit state: no MILP)."""
    def make():
        task = mode_tasks.random_mode_task(seed, steps=steps)
        return replace(task, energy_convention="drawn") if task.objective == "energy" else task
    return make


def _far(row):
    """A final line moved 100 units away, with a finite tolerance (a ``minimize error``
    target may have none)."""
    tol = row.tolerance if np.isfinite(row.tolerance) else 1e-3
    return replace(row, target=row.target + 100.0, tolerance=tol)


def _unreachable(make: Callable) -> Callable:
    """The task of ``make`` with its first final line moved far out of reach."""
    def moved():
        task = make()
        load = task.loads[0]
        final = (_far(load.final[0]),) + load.final[1:]
        return replace(task, loads=(replace(load, final=final),))
    return moved


# the seeds and settings of CASES in tests/test_crosscheck.py (on-off and three levels)
_CROSSCHECK = [(False, "energy", None), (False, "switches", None), (False, "energy", 1),
               (True, "energy", None), (True, "switches", None), (True, "energy", 1),
               (False, "energy", 2), (True, "switches", 2)]
ONOFF_STEPS, THREE_STEPS, RECOVERY_STEPS = (5, 11), (5, 9), (5, 8)


def level_cases(seeds: range, prefix: str = "") -> list[TaskCase]:
    """Random fixed-level tasks: the cross-check settings by seed, on each graph."""
    out = []
    for seed in seeds:
        three, objective, limit = _CROSSCHECK[seed % len(_CROSSCHECK)]
        label = f"{objective}{'' if limit is None else f'-limit{limit}'}-{seed}"
        if three:
            out.append(TaskCase(f"{prefix}levels3-{label}", LevelKind,
                                _box(brute.three_level_graph, THREE_STEPS, seed, objective, limit)))
            out.append(TaskCase(f"{prefix}recovery-{label}", LevelKind,
                                _box(brute.recovery_graph, RECOVERY_STEPS, seed, objective, limit)))
        else:
            out.append(TaskCase(f"{prefix}onoff-{label}", LevelKind,
                                _box(brute.onoff_graph, ONOFF_STEPS, seed, objective, limit)))
    return out


def error_cases(seeds: range, prefix: str = "") -> list[TaskCase]:
    return [TaskCase(f"{prefix}error-{'levels3' if seed % 3 == 2 else 'onoff'}-{seed}", LevelKind,
                     _error(seed, 6, three=seed % 3 == 2), frozenset({"quadratic"}))
            for seed in seeds]


def mode_cases(seeds, steps: int = 4, prefix: str = "") -> list[TaskCase]:
    return [TaskCase(f"{prefix}modes-{seed}", ModeKind, _modes(seed, steps)) for seed in seeds]


def infeasible_cases() -> list[TaskCase]:
    """Final boxes out of reach (100 rad or 100 V away), and an on-off task that must
    move but may not charge (limit 0)."""
    onoff = _box(brute.onoff_graph, ONOFF_STEPS, 0, "energy", None)

    def no_charge():
        return replace(onoff(), charge_limit=0)

    return [
        TaskCase("infeasible-onoff-far", LevelKind, _unreachable(onoff)),
        TaskCase("infeasible-onoff-no-charge", LevelKind, no_charge),
        TaskCase("infeasible-recovery-far", LevelKind,
                 _unreachable(_box(brute.recovery_graph, RECOVERY_STEPS, 3, "energy", None))),
        TaskCase("infeasible-error-far", LevelKind, _unreachable(_error(0, 6, False)),
                 frozenset({"quadratic"})),
        TaskCase("infeasible-modes-far", ModeKind, _unreachable(_modes(0, 4))),
    ]


#: the CI set: every kind, every objective, charge limits, infeasible tasks
CI_CASES = (level_cases(range(8)) + error_cases(range(3)) + mode_cases([0, 1, 2, 4, 5, 7])
            + infeasible_cases())
#: the slow sweep (pytest -m slow): more seeds, longer mode horizons
SLOW_CASES = (level_cases(range(8, 40), "sweep-") + error_cases(range(3, 15), "sweep-")
              + mode_cases(range(8, 24), 4, "sweep-") + mode_cases(range(3), 5, "sweep5-"))
CASES = {c.name: c for c in CI_CASES + SLOW_CASES}


@dataclass(frozen=True)
class Prepared:
    task: object
    lowered: object  # the default lowering (its IR goes to every back end)
    optimum: Optional[float]  # brute force; None: infeasible
    best: Optional[tuple]  # a brute-force optimal sequence


@lru_cache(maxsize=None)
def prepared(name: str) -> Prepared:
    case = CASES[name]
    task = case.make()
    best, seq = case.kind.brute_force(task)
    return Prepared(task, case.kind.lower(task), best, None if seq is None else tuple(seq))
