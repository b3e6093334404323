"""A small accumulator of sparse rows, so passes can state their rows one at a time
(the mode automaton is small: N·M·n products) and add them to the IR in one call."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp


class RowBuilder:
    def __init__(self) -> None:
        self.r: list[int] = []
        self.c: list[int] = []
        self.v: list[float] = []
        self.lo: list[float] = []
        self.hi: list[float] = []

    @property
    def n(self) -> int:
        return len(self.lo)

    def row(self, terms, lo: float, hi: float) -> None:
        """Append lo <= sum(v * x[col] for col, v in terms) <= hi (zero terms dropped)."""
        i = len(self.lo)
        for col, val in terms:
            if val != 0.0:
                self.r.append(i)
                self.c.append(int(col))
                self.v.append(float(val))
        self.lo.append(float(lo))
        self.hi.append(float(hi))

    def add_to(self, ir, name: str, origin: str, note: str = ""):
        A = sp.csr_matrix((np.array(self.v, float), (np.array(self.r, np.int64),
                                                      np.array(self.c, np.int64))),
                          shape=(self.n, ir.n_vars))
        return ir.add_rows(name, A, np.array(self.lo), np.array(self.hi), origin, (self.n,), note)
