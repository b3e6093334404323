"""What the exact solvers share: the final-box acceptance rule, the final lines as arrays,
the objective's scale, task checks and the refusals.

Both exact searches (:mod:`pzc.solvers.dp_finite`, :mod:`pzc.solvers.dp_circuit`), the
``minimize error`` terms (:mod:`pzc.solvers.final_error`) and the heuristics that compare
against them judge a sequence by the same rule and the same arrays, defined once here.

Acceptance rule: a final value is inside its box ``[lo, hi]`` when it lies within
``REL_TOL * max(|lo|, |hi|)`` of it (the scaled primal feasibility tolerance of a MILP
solver); for a box ``[0, 0]`` the scale is the signal's largest possible magnitude
instead (:func:`final_tolerance`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from pzc.ir import Solution, Status
from pzc.solvers.base import BackendRefused, SolveOptions
from pzc.task.plant import FinalRow
from pzc.task.switched import SwitchedTask

REL_TOL = 1e-9


def final_tolerance(lo: np.ndarray, hi: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """How far outside its final box a value may lie and still be accepted (the module
    docstring's rule, shared by every exact solver): REL_TOL of the box's largest
    magnitude, or of the signal's largest possible magnitude ``scale`` for a box [0, 0],
    or REL_TOL itself when both are zero."""
    tol = REL_TOL * np.maximum(np.abs(lo), np.abs(hi))
    tol = np.where(tol > 0, tol, REL_TOL * np.asarray(scale, dtype=float))
    return np.where(tol > 0, tol, REL_TOL)


@dataclass(frozen=True)
class FinalRows:
    """Every load's final lines as arrays, in load then line order (robust scenario loads
    included: each of them must meet its box too, thesis eq 2.14).

    The final signal of row r is affine in the voltage of the row's circuit node,
    ``s_r(N) = free_r + sum_k Phi[r, k] c_node[r](k)`` (eq 2.7). ``weight`` is the row's
    weight in ``minimize error`` (eq 2.9 with weights, eq 4.17): 0 for rows without one
    and for the rows of scenario loads, which only add boxes."""

    rows: tuple[FinalRow, ...]
    load: np.ndarray  # (R,) index of the row's load in task.loads
    nodes: np.ndarray  # (R,) circuit node feeding the row's load
    Phi: np.ndarray  # (R, N)
    free: np.ndarray  # (R,) S A^N x0
    lo: np.ndarray  # (R,)
    hi: np.ndarray  # (R,)
    target: np.ndarray  # (R,)
    weight: np.ndarray  # (R,)
    labels: tuple[str, ...]  # the row's signal, with its load when the task has several
    units: tuple[str, ...]

    @classmethod
    def of(cls, task: SwitchedTask) -> "FinalRows":
        N = int(task.steps)
        rows, load, nodes, Phi, free, weight, labels, units = [], [], [], [], [], [], [], []
        for j, (ld, phi, fr) in enumerate(zip(task.loads, task.input_maps(), task.free_responses())):
            names, sig_units = ld.plant.signal_names, ld.plant.signal_units
            for row in ld.final:
                rows.append(row)
                load.append(j)
                nodes.append(ld.node)
                Phi.append(phi[row.signal] if N else np.zeros(0))
                free.append(fr[row.signal])
                weight.append(0.0 if row.weight is None or ld.scenario else row.weight)
                name = names[row.signal]
                labels.append(name if len(task.loads) == 1 else f"{name} of {ld.name}")
                units.append(sig_units[row.signal])
        R = len(rows)

        def arr(values):
            return np.array(values, dtype=float).reshape(R)

        return cls(tuple(rows), np.array(load, np.int64), np.array(nodes, np.int64),
                   np.array(Phi, dtype=float).reshape(R, N), arr(free),
                   arr([r.lo for r in rows]), arr([r.hi for r in rows]),
                   arr([r.target for r in rows]), arr(weight), tuple(labels), tuple(units))

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def is_box(self) -> np.ndarray:
        """(R,) bool: a hard constraint (finite tolerance), not a target only."""
        return np.array([r.is_box for r in self.rows], dtype=bool)


def voltage_scale(task: SwitchedTask) -> float:
    """The largest voltage the task speaks of (at least 1 V): the supply or the start."""
    return max(1.0, abs(task.supply), float(np.abs(task.c0).max()) if task.n_nodes else 0.0)


def objective_scale(task: SwitchedTask) -> float:
    """Typical magnitude of the task's objective: C·Vs² (J) for energy, the largest
    voltage (V) for a final node voltage, 1 for switches. Ties and agreement between
    solvers are judged against it, so an optimum of 0 has a meaningful tolerance."""
    if task.objective == "energy":
        scale = float(np.max(task.capacitances)) * task.supply**2 if task.n_nodes else 1.0
    elif task.objective == "final":
        scale = voltage_scale(task)
    else:
        scale = 1.0
    return scale if scale > 0 else 1.0


def sequence_word(task: SwitchedTask) -> str:
    """What the messages call a step's choice: "level" on a level circuit, else "mode"."""
    return "level" if task.modes and all(m.kind == "level" for m in task.modes) else "mode"


def check_initial_mode(task: SwitchedTask) -> None:
    """Refuse a task whose initial mode is not one of its modes."""
    if task.initial_mode not in task.mode_names:
        word = sequence_word(task)
        raise BackendRefused(f"initial {word} {task.initial_mode!r} is not a {word} of the circuit")


def empty_box(task: SwitchedTask, message) -> Optional[Solution]:
    """INFEASIBLE when some final line's box is empty (lo > hi), else None; ``message``
    words it from the offending (load, row) pairs."""
    bad = [(ld, r) for ld in task.loads for r in ld.final if r.lo > r.hi]
    return Solution(Status.INFEASIBLE, message=message(bad)) if bad else None


def check_solver(options: SolveOptions, solver_name: str) -> None:
    """Each exact search is one solver; refuse any other name."""
    if options.solver not in (None, solver_name):
        raise BackendRefused(
            f"the enumerate back end solves this task with {solver_name!r}; "
            f"got {options.solver!r}")


class SearchCutShort(BackendRefused):
    """An exact search stopped before it decided the task. ``by_clock``: the wall-clock
    ``time_limit`` stopped it (load-dependent); otherwise a deterministic state or
    expansion budget. ``expanded``: children generated until then."""

    def __init__(self, message: str, by_clock: bool, expanded: int):
        super().__init__(message)
        self.by_clock, self.expanded = by_clock, expanded
