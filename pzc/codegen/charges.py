"""The charge limit of an on-board law (`limit charges K`, thesis eq 3.21), for both law kinds.

`limit charges K` bounds the closings of the supply switch over the horizon (a step in
a charge mode after a step that was not, :meth:`SwitchedTask.closes_supply`). A
receding law decides at every step from what is left, so the closings still allowed
are a state of its decision, as the plant state and the node voltages are: the same
plant state may call for a dearer sequence with fewer closings when fewer are left. The
law reads them as entries appended to its state x (after the plant states and node
voltages, ``pzc_state_names``):

- ``charges.left``: the closings still allowed, K minus those of the steps already
  applied (an integer held in pzc_real);
- ``charges.closed`` (circuits with a continuous state only): 1 when the previous step
  was in a charge mode, else 0. Whether the first step of a sequence closes the switch
  depends on the mode before it (staying in a charge mode is no new closing); a level
  law reads the previous level from the actuator voltage, the Case-2 law reads nothing
  else that says it.

Each stored candidate carries its closings (given the previous mode), and the law skips
a candidate that needs more than are left. Pruning stays exact because a candidate
may only be dropped for one that needs at most as many closings (:meth:`ChargeCount.level_of`):
wherever the dropped one is allowed, the one that replaces it is allowed too. A
receding law serves charges.left in 0 .. K at every step; an open-loop law plans once,
at the start of the horizon, with the full limit K (its tables are exact there).
Without a limit nothing here changes a law: every count is 0 and x has no such entry.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from pzc.task.switched import SwitchedTask

LEFT = "charges.left"
CLOSED = "charges.closed"


def most_closings(task: SwitchedTask, CH: Optional[np.ndarray] = None) -> int:
    """The most closings any sequence of the task's horizon can make (every step over the
    dearest edge): a limit at or above it never binds, so the law serves charges.left
    0 .. min(limit, this) and decides for any larger value as for this one."""
    if CH is None:
        CH = np.array([[int(d["charges"]) for _, _, d in task.edges()]] or [[0]])
    return int(task.steps * max(int(np.max(CH)), 1))


@dataclass(frozen=True)
class ChargeCount:
    """How a law counts closings: ``CH[a, b]`` the closings of the edge a -> b (all 0
    without a limit), the ``limit`` K, the charges-left values the law serves
    (``budgets``) and whether x carries ``charges.closed`` (a Case-2 law)."""

    CH: np.ndarray
    limit: Optional[int]
    budgets: tuple[int, ...]
    closed_entry: bool = False
    #: Case 2: a mode the law takes for "the previous step was not / was in a charge mode"
    prev_open: int = 0
    prev_closed: int = 0

    @staticmethod
    def of(task: SwitchedTask, kind: str, closed_entry: bool = False) -> "ChargeCount":
        M = len(task.modes)
        limit = task.charge_limit
        CH = np.zeros((M, M), np.int64)
        if limit is not None:
            for a, b, d in task.edges():
                CH[a, b] = int(d["charges"])
        served = None if limit is None else min(limit, most_closings(task, CH))  # more never binds
        budgets = (0,) if limit is None else (served,) if kind == "open-loop" else tuple(range(served + 1))
        charge = [m for m in range(M) if task.is_charge(m)]
        others = [m for m in range(M) if not task.is_charge(m)]
        initial = task.mode_index(task.initial_mode)
        prev_open = initial if not task.is_charge(initial) or not others else others[0]
        prev_closed = charge[0] if charge else prev_open
        return ChargeCount(CH, limit, budgets, closed_entry and limit is not None, prev_open, prev_closed)

    @staticmethod
    def none() -> "ChargeCount":
        """The count of a task without a limit (nothing counted, nothing appended)."""
        return ChargeCount(np.zeros((1, 1), np.int64), None, (0,))

    @property
    def names(self) -> tuple[str, ...]:
        """The entries of x after the physical state."""
        if self.limit is None:
            return ()
        return (LEFT, CLOSED) if self.closed_entry else (LEFT,)

    def box_json(self) -> dict:
        """The entries' ranges (certificate.json ``box``)."""
        out = {LEFT: [float(self.budgets[0]), float(self.budgets[-1])]} if self.names else {}
        if self.closed_entry:
            out[CLOSED] = [0.0, 1.0]
        return out

    def level_of(self, charges: np.ndarray) -> np.ndarray:
        """The least charges-left value the law serves at which a candidate needing
        ``charges`` closings is allowed (beyond the largest: the largest + 1, never).
        Candidate j may replace candidate i in a pruning only when level_of(j) <=
        level_of(i): then j is allowed wherever i is."""
        b = np.asarray(self.budgets)
        idx = np.searchsorted(b, np.asarray(charges), side="left")
        return np.where(idx < b.size, b[np.minimum(idx, b.size - 1)], b[-1] + 1)

    def subsets(self, charges: np.ndarray) -> list[np.ndarray]:
        """The distinct sets of candidates the law can scan (those allowed at each
        charges-left value it serves), as index arrays; nested, the largest last."""
        out, sizes = [], set()
        for b in self.budgets:
            idx = np.flatnonzero(np.asarray(charges) <= b)
            if idx.size and idx.size not in sizes:
                sizes.add(idx.size)
                out.append(idx)
        return out

    def first_step(self, closed: bool) -> np.ndarray:
        """(M,) Case 2: the closings of a first step in each mode after a step that was
        (``closed``) or was not in a charge mode."""
        return self.CH[self.prev_closed if closed else self.prev_open]

    def extend(self, points: np.ndarray, corners: int, rng) -> tuple[np.ndarray, int]:
        """``points`` (P, n) with the entries appended: each of the first ``corners`` rows
        (box corners) once per corner of the entries' range (charges.left at its least
        and largest value served, charges.closed 0 and 1), the others with entries drawn
        uniformly; (new points, how many are corners now, first)."""
        points = np.asarray(points, float)
        if not self.names:
            return points, corners
        ends = sorted({self.budgets[0], self.budgets[-1]})
        combos = [(l, c) for l in ends for c in ((0, 1) if self.closed_entry else (0,))]
        head = np.vstack([self._with(points[:corners], l, c) for l, c in combos]) if corners else \
            np.zeros((0, points.shape[1] + len(self.names)))
        rest = points[corners:]
        left = rng.choice(np.asarray(self.budgets), rest.shape[0])
        closed = rng.integers(0, 2, rest.shape[0]) if self.closed_entry else np.zeros(rest.shape[0])
        tail = self._with(rest, left, closed)
        return np.vstack([head, tail]), head.shape[0]

    def _with(self, points: np.ndarray, left, closed) -> np.ndarray:
        cols = [np.broadcast_to(np.asarray(left, float), (points.shape[0],))[:, None]]
        if self.closed_entry:
            cols.append(np.broadcast_to(np.asarray(closed, float), (points.shape[0],))[:, None])
        return np.hstack([points] + cols)

    def read(self, x: np.ndarray, size: int) -> tuple[float, int]:
        """(charges left, closed) from a state x whose physical part has ``size`` entries
        (inf, 0 without a limit)."""
        x = np.asarray(x, float)
        if not self.names or x.shape[-1] <= size:
            return np.inf, 0
        return float(x[size]), int(round(x[size + 1])) if self.closed_entry else 0

    def allowed(self, charges: np.ndarray, x: np.ndarray, size: int) -> np.ndarray:
        """(P, C) which candidates the charges left of x (nx,) or (P, nx) allow;
        ``charges`` (C,) or, on a Case-2 law, (C, 2): the count after a previous step
        out of / in a charge mode (charges.closed 0 / 1)."""
        charges = np.asarray(charges)
        x = np.atleast_2d(np.asarray(x, float))
        if not self.names or x.shape[1] <= size:
            return np.ones((x.shape[0], charges.shape[0]), bool)
        if charges.ndim == 2:
            closed = x[:, [size + 1]] > 0.5 if self.closed_entry else np.zeros((x.shape[0], 1), bool)
            need = np.where(closed, charges[None, :, 1], charges[None, :, 0])
        else:
            need = charges[None, :]
        return need <= x[:, [size]] + 1e-9


def state_names(task: SwitchedTask, kind: str = "receding") -> tuple[str, ...]:
    """The entries a law of ``task`` appends to its state x (none without a limit)."""
    from pzc.task.from_levels import is_level_task

    return ChargeCount.of(task, kind, closed_entry=not is_level_task(task)).names


def pareto(new_group: np.ndarray, charges: np.ndarray) -> np.ndarray:
    """Mask over elements sorted by group (``new_group`` marks each group's first), then
    by preference: keep an element when no earlier element of its group needs at most
    as many closings (the earlier one is preferred and allowed wherever it is). Without
    a limit (all counts 0) that keeps the first of each group."""
    n = charges.size
    if not n:
        return np.zeros(0, bool)
    g = np.cumsum(new_group) - 1
    big = float(charges.max()) + 1.0
    v = charges.astype(float) - g * big
    before = np.concatenate([[np.inf], np.minimum.accumulate(v)[:-1]])
    return v < before
