"""One entry point for the exact integer re-solves of the chapter IV Monte Carlo.

:class:`Resolver` is built once per (A, B, u_on, W, m, x_d[, charge limit]) and answers
batches of estimates x̂(T_u); it picks the enumeration table (one KD-tree query per
sample) for m <= 22 and the meet-in-the-middle search above, and says which ran.
:func:`resolve` builds one and answers one batch.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .enumerate_kd import MAX_TABLE_M, ChargeLimitedTable, ErrorTable
from .meet_middle import MeetInTheMiddle

METHODS = ("enumerate-kd", "meet-in-the-middle")


@dataclass(frozen=True)
class Resolution:
    sequences: np.ndarray    # (S, m) uint8: u(T_u .. N-1), 1 = on (u_on volts)
    errors: np.ndarray       # (S,): (x̂_N - x_d)ᵀ W (x̂_N - x_d) of each optimum
    method: str              # "enumerate-kd" or "meet-in-the-middle"
    warnings: tuple = ()     # what a solver library warned about these solves: [{source, message}]


class Resolver:
    """The exact re-solver for one problem, reusable across Monte-Carlo batches.

    `max_rises`: at most that many off -> on edges (external charges) in u(T_u .. N-1),
    the first counted from u(T_u - 1) (`prev` of :meth:`solve`). `method`: "auto"
    (enumeration up to m = 22), or one of METHODS to force it. `right_bits` /
    `samples_hint` set the meet-in-the-middle split (see :class:`MeetInTheMiddle`).
    """

    def __init__(self, A, B, u_on, W, m: int, x_d, *, max_rises: Optional[int] = None,
                 method: str = "auto", right_bits: Optional[int] = None,
                 samples_hint: int = 1000):
        if method == "auto":
            method = METHODS[0] if int(m) <= MAX_TABLE_M else METHODS[1]
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; expected 'auto' or one of {METHODS}")
        self.method = method
        self.max_rises = max_rises
        if method == METHODS[1]:
            self.solver = MeetInTheMiddle(A, B, u_on, W, m, x_d, max_rises, right_bits, samples_hint)
        elif max_rises is None:
            self.solver = ErrorTable(A, B, u_on, W, m, x_d)
        else:
            self.solver = ChargeLimitedTable(A, B, u_on, W, m, x_d, max_rises)
        self.problem = self.solver.problem

    def solve(self, xhat_batch, prev=0, workers: int = 1) -> Resolution:
        if isinstance(self.solver, ErrorTable):
            seqs, errors = self.solver.solve_batch(xhat_batch, workers)
        else:
            seqs, errors = self.solver.solve_batch(xhat_batch, prev, workers)
        return Resolution(seqs, errors, self.method)


def resolve(xhat_batch, A, B, u_on, W, m: int, x_d, *, prev=0, max_rises: Optional[int] = None,
            method: str = "auto", workers: int = 1) -> Resolution:
    """Exact optimal u(T_u .. N-1) for every estimate in `xhat_batch` (S, n) (eq 4.7).

    Builds the solver for this one batch; keep a :class:`Resolver` to reuse it.
    """
    samples = len(np.atleast_2d(xhat_batch))
    return Resolver(A, B, u_on, W, m, x_d, max_rises=max_rises, method=method,
                    samples_hint=samples).solve(xhat_batch, prev, workers)
