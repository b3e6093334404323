"""The backend-independent mixed-integer model.

    minimise / maximise   c0 + c·x + ½ xᵀQx
    subject to            row_lo <= A x <= row_hi
                          lb <= x <= ub,  x_j integral where kind_j is BINARY/INTEGER

Variables and rows come in named blocks that record which pass created them
(their *origin*), so dumps are stable and every row can be traced to its pass.
An :class:`IRModel` is immutable in spirit: :meth:`IRModel.extend` returns a new
model, it never changes the one it is called on. This package imports nothing else
from pzc.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import IntEnum
from typing import TYPE_CHECKING, Optional

import numpy as np

if TYPE_CHECKING:  # imported where used: the CLI's parser asks the registry without it
    import scipy.sparse as sp

INF = np.inf


class VarKind(IntEnum):
    CONTINUOUS = 0
    BINARY = 1
    INTEGER = 2


MAX_COEFFICIENT = 1e15  # HiGHS large_matrix_value: larger entries make it reject the model
MAX_BOUND = 1e20  # HiGHS infinite_bound: finite bounds beyond it read as infinite


@dataclass(frozen=True)
class Block:
    """A contiguous range of variables or rows, with the pass that created it."""

    name: str
    start: int
    size: int
    origin: str
    shape: tuple[int, ...] = ()
    note: str = ""

    @property
    def slice(self) -> slice:
        return slice(self.start, self.start + self.size)

    def index(self, *idx: int) -> int:
        """Flat index of an element of a block laid out in C order over ``shape``."""
        shape = self.shape or (self.size,)
        if len(idx) != len(shape) or any(not 0 <= i < n for i, n in zip(idx, shape)):
            raise IndexError(f"index {idx} outside block {self.name}{list(shape)}")
        flat = 0
        for i, n in zip(idx, shape):
            flat = flat * n + int(i)
        return self.start + flat

    def grid(self) -> np.ndarray:
        """Flat indices of all elements, shaped like the block (for vectorised rows)."""
        return self.start + np.arange(self.size).reshape(self.shape or (self.size,))


@dataclass(frozen=True)
class Scaling:
    """x_physical = col_scale * x_scaled; row i of the scaled model = row i / row_scale[i];
    objective_physical = obj_scale * objective_scaled."""

    col_scale: np.ndarray
    row_scale: np.ndarray
    obj_scale: float = 1.0


@dataclass(frozen=True)
class Structure:
    """What the lowering knows about the model's shape, stated for any solver.

    Solvers that exploit structure read it here, not from pass or block names. It is
    declared on the IR rather than passed by the caller because the IR is a solver's
    whole input: every caller of ``Backend.solve(ir, ...)`` (the API, the receding
    horizon, the diagnosis, the sensing re-solves, the conformance suite) then hands it
    over without knowing which solver needs what, like ``scaling``; and it survives
    what callers do to the IR with ``dataclasses.replace`` (receding-horizon row shifts,
    fixed bounds, extra columns appended after the existing ones). It is not part of the
    text form (pzc.ir.text), which pins rows and columns. A caller that replaces the
    objective must reset ``sum_of_squares``.
    """

    one_hot: Optional[Block] = None
    """Columns that, shaped as ``one_hot.shape`` = (steps, choices), hold exactly one 1
    per step: the decision sequence is ``argmax(x[one_hot].reshape(shape), axis=1)``
    (on the unscaled values ``x * scaling.col_scale``)."""
    sum_of_squares: bool = False
    """The objective c0 + c·x + ½xᵀQx is a weighted sum of squared affine functions of x
    with nonnegative weights: convex and >= 0 by construction (``minimize error``)."""


def _empty_csr(n_cols: int) -> sp.csr_matrix:
    import scipy.sparse as sp

    return sp.csr_matrix((0, n_cols))


@dataclass(frozen=True)
class IRModel:
    name: str = "pzc"
    lb: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ub: np.ndarray = field(default_factory=lambda: np.zeros(0))
    kinds: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int8))
    var_blocks: tuple[Block, ...] = ()
    A: sp.csr_matrix = field(default_factory=lambda: _empty_csr(0))
    row_lo: np.ndarray = field(default_factory=lambda: np.zeros(0))
    row_hi: np.ndarray = field(default_factory=lambda: np.zeros(0))
    row_blocks: tuple[Block, ...] = ()
    c: np.ndarray = field(default_factory=lambda: np.zeros(0))
    c0: float = 0.0
    Q: Optional[sp.csr_matrix] = None
    sense: str = "min"
    scaling: Optional[Scaling] = None
    passes: tuple[str, ...] = ()
    structure: Structure = Structure()

    # ----------------------------------------------------------------- queries
    @property
    def n_vars(self) -> int:
        return int(self.lb.size)

    @property
    def n_rows(self) -> int:
        return int(self.row_lo.size)

    @property
    def is_mip(self) -> bool:
        return bool(np.any(self.kinds != VarKind.CONTINUOUS))

    @property
    def is_quadratic(self) -> bool:
        return self.Q is not None and self.Q.nnz > 0

    def var_block(self, name: str) -> Block:
        for b in self.var_blocks:
            if b.name == name:
                return b
        raise KeyError(f"no variable block {name!r}; have {[b.name for b in self.var_blocks]}")

    def row_block(self, name: str) -> Block:
        for b in self.row_blocks:
            if b.name == name:
                return b
        raise KeyError(f"no row block {name!r}; have {[b.name for b in self.row_blocks]}")

    def numeric_problem(self) -> str:
        """Why a solver could not take these numbers ('' when it can): a NaN, a coefficient
        beyond MAX_COEFFICIENT or a finite bound beyond MAX_BOUND, which solvers read as
        infinite (HiGHS: large_matrix_value 1e15, infinite_bound 1e20), named by its block."""
        n = self.n_rows
        one_sided = np.concatenate([self.row_lo == -np.inf, self.row_hi == np.inf])
        checks = [("coefficient", self.A.data, MAX_COEFFICIENT, None, ()),
                  ("objective coefficient", self.c, MAX_BOUND, None, self.var_blocks),
                  ("row bound", np.concatenate([self.row_lo, self.row_hi]), MAX_BOUND, one_sided,
                   self.row_blocks)]
        if self.is_quadratic:
            checks.append(("quadratic coefficient", self.Q.data, MAX_COEFFICIENT, None, ()))
        for what, values, limit, allowed, blocks in checks:
            values = np.asarray(values, dtype=float)
            bad = ~(np.abs(values) <= limit)  # NaN and inf too
            if allowed is not None:
                bad &= ~allowed
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                at = i % n if what == "row bound" else i
                owner = next((b.name for b in blocks if b.start <= at < b.start + b.size), "")
                return (f"a {what} of {values[i]:.3g}" + (f" in {owner!r}" if owner else "")
                        + f" (solvers take magnitudes up to {limit:.0e})")
        return ""

    def has_var_block(self, name: str) -> bool:
        return any(b.name == name for b in self.var_blocks)

    def objective_value(self, x: np.ndarray) -> float:
        val = self.c0 + float(self.c @ x)
        if self.is_quadratic:
            val += 0.5 * float(x @ (self.Q @ x))
        return val

    def max_violation(self, x: np.ndarray) -> float:
        """Largest violation of a row or variable bound by x (0 when feasible)."""
        ax = self.A @ x if self.n_rows else np.zeros(0)
        parts = [
            np.maximum(self.row_lo - ax, 0.0),
            np.maximum(ax - self.row_hi, 0.0),
            np.maximum(self.lb - x, 0.0),
            np.maximum(x - self.ub, 0.0),
        ]
        return float(max((p.max() if p.size else 0.0) for p in parts))

    # ------------------------------------------------------------ construction
    def add_vars(
        self,
        name: str,
        shape: tuple[int, ...] | int,
        kind: VarKind,
        lb: float | np.ndarray,
        ub: float | np.ndarray,
        origin: str,
        note: str = "",
    ) -> tuple["IRModel", Block]:
        """Return a new model with a block of variables appended, and that block."""
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        size = int(np.prod(shape)) if shape else 1
        block = Block(name, self.n_vars, size, origin, shape, note)
        lb_arr = np.broadcast_to(np.asarray(lb, dtype=float), (size,)).ravel()
        ub_arr = np.broadcast_to(np.asarray(ub, dtype=float), (size,)).ravel()
        import scipy.sparse as sp

        A = self.A
        A = sp.csr_matrix((A.data, A.indices, A.indptr), shape=(A.shape[0], A.shape[1] + size))
        new = replace(
            self,
            lb=np.concatenate([self.lb, lb_arr]),
            ub=np.concatenate([self.ub, ub_arr]),
            kinds=np.concatenate([self.kinds, np.full(size, int(kind), dtype=np.int8)]),
            var_blocks=self.var_blocks + (block,),
            A=A,
            c=np.concatenate([self.c, np.zeros(size)]),
            Q=None if self.Q is None else sp.csr_matrix(  # new rows of Q are empty
                (self.Q.data, self.Q.indices,
                 np.concatenate([self.Q.indptr, np.full(size, self.Q.indptr[-1])])),
                shape=(self.n_vars + size,) * 2,
            ),
        )
        return new, block

    def add_rows(
        self,
        name: str,
        rows: sp.spmatrix,
        lo: float | np.ndarray,
        hi: float | np.ndarray,
        origin: str,
        shape: tuple[int, ...] = (),
        note: str = "",
    ) -> tuple["IRModel", Block]:
        """Return a new model with the rows ``lo <= rows @ x <= hi`` appended."""
        import scipy.sparse as sp

        rows = sp.csr_matrix(rows)
        if rows.shape[1] != self.n_vars:
            raise ValueError(f"rows have {rows.shape[1]} columns, model has {self.n_vars} variables")
        m = rows.shape[0]
        block = Block(name, self.n_rows, m, origin, shape or (m,), note)
        lo_arr = np.broadcast_to(np.asarray(lo, dtype=float), (m,)).ravel()
        hi_arr = np.broadcast_to(np.asarray(hi, dtype=float), (m,)).ravel()
        new = replace(
            self,
            A=sp.vstack([self.A, rows], format="csr"),
            row_lo=np.concatenate([self.row_lo, lo_arr]),
            row_hi=np.concatenate([self.row_hi, hi_arr]),
            row_blocks=self.row_blocks + (block,),
        )
        return new, block

    def add_objective(self, coeffs: np.ndarray, constant: float = 0.0) -> "IRModel":
        """Return a new model whose linear objective has ``coeffs`` added."""
        coeffs = np.asarray(coeffs, dtype=float)
        return replace(self, c=self.c + coeffs, c0=self.c0 + constant)

    def add_quadratic(self, Q: sp.spmatrix) -> "IRModel":
        import scipy.sparse as sp

        Q = sp.csr_matrix(Q)
        return replace(self, Q=Q if self.Q is None else (self.Q + Q).tocsr())

    def with_bounds(self, lb: np.ndarray, ub: np.ndarray) -> "IRModel":
        return replace(self, lb=np.asarray(lb, float), ub=np.asarray(ub, float))

    def with_structure(self, **facts) -> "IRModel":
        """A copy whose :class:`Structure` has ``facts`` set."""
        return replace(self, structure=replace(self.structure, **facts))

    def mark_pass(self, name: str) -> "IRModel":
        return replace(self, passes=self.passes + (name,))

    # ------------------------------------------------------------------ output
    def coefficient_range(self) -> dict:
        """Smallest and largest absolute matrix, objective and bound entries."""

        def rng(a: np.ndarray) -> tuple[float, float]:
            a = np.abs(a[np.isfinite(a)])
            a = a[a > 0]
            return (float(a.min()), float(a.max())) if a.size else (0.0, 0.0)

        return {
            "matrix": rng(self.A.data),
            "objective": rng(self.c),
            "bounds": rng(np.concatenate([self.lb, self.ub])),
            "rhs": rng(np.concatenate([self.row_lo, self.row_hi])),
        }

    def dump(self) -> str:
        """The stable text form with every coefficient (golden tests, `pzc compile --emit
        x.ir`); the layout is documented in :mod:`pzc.ir.text`."""
        from pzc.ir.text import to_text

        return to_text(self)
