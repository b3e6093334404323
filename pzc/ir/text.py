"""The IR as text: a summary of its blocks, then every variable, row and objective term.

``to_text(ir)`` pins a reformulation, not only its shape, so a golden file of it catches
any change to a coefficient, bound, kind, row order or scale factor. The layout:

    model NAME: N vars, M rows, sense min|max       (the block summary, ``summary(ir)``)
    passes: p1, p2, ...
    var BLOCK[shape] KIND [ORIGIN]                   one line per variable block
    rows BLOCK[shape] [ORIGIN] NOTE                  one line per row block
    nnz K; objective nnz L

    variables                                        one line per variable, in column order
      z[0,1] binary [0, 1] scale 0.5                 (``scale``: col_scale, scaled models only)
    rows                                             one line per row, in row order
      final[1]: -2 <= +0.25 z[0,1] -1 x[3] <= 2 scale 4
    objective min
      constant C                                     c0
      linear                                         c_j, one line per nonzero, column order
        +1 z[0,1]
      quadratic (1/2 x'Qx)                           every stored nonzero Q_ij, (i, j) order
        +2 x[3]*x[3]
    scaling obj_scale S                              or ``scaling none``

A variable or row is named by its block and its index within the block's shape (C order);
one outside every block is ``x#j`` / ``row#i``. Rows print as ``= v`` (lo == hi),
``<= hi`` (lo = -inf), ``>= lo`` (hi = +inf), ``lo <= ... <= hi`` otherwise (``free``
when both are infinite). Numbers are ``%.12g`` with -0 printed as 0, terms sorted by
column, zero entries skipped; the text depends on nothing but the model's arrays.
This module imports nothing else from pzc but the IR.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from pzc.ir.model import Block, IRModel, VarKind


def num(value: float) -> str:
    """A fixed, platform-independent float format (12 significant digits, no -0)."""
    return "%.12g" % (float(value) + 0.0)


def summary(ir: IRModel) -> str:
    """One line per block: the shape of the model without its numbers."""
    out = [f"model {ir.name}: {ir.n_vars} vars, {ir.n_rows} rows, sense {ir.sense}"]
    out.append("passes: " + ", ".join(ir.passes))
    for b in ir.var_blocks:
        kinds = VarKind(int(ir.kinds[b.start])).name.lower() if b.size else "-"
        out.append(f"var {b.name}{list(b.shape)} {kinds} [{b.origin}]")
    for b in ir.row_blocks:
        out.append(f"rows {b.name}{list(b.shape)} [{b.origin}] {b.note}".rstrip())
    out.append(f"nnz {ir.A.tocoo().nnz}; objective nnz {int(np.count_nonzero(ir.c))}")
    return "\n".join(out)


def element_names(blocks: tuple[Block, ...], n: int, fallback: str) -> list[str]:
    """``block[i,j]`` for every index covered by a block, ``fallback#k`` elsewhere."""
    names = [f"{fallback}#{k}" for k in range(n)]
    for b in blocks:
        shape = b.shape if b.shape and int(np.prod(b.shape)) == b.size else (b.size,)
        for flat, idx in enumerate(np.ndindex(*shape)):
            names[b.start + flat] = f"{b.name}[{','.join(map(str, idx))}]"
    return names


def _terms(cols: list[int], vals: list[float], names: list[str]) -> str:
    """``+a name -b name ...`` for the nonzero entries, columns ascending."""
    return " ".join(f"{'+' if v >= 0 else ''}{num(v)} {names[j]}"
                    for j, v in sorted(zip(cols, vals)) if v != 0)


def _row_text(lo: float, body: str, hi: float) -> str:
    body = body or "0"
    if lo == hi:
        return f"{body} = {num(hi)}"
    if lo == -math.inf and hi == math.inf:
        return f"{body} free"
    if lo == -math.inf:
        return f"{body} <= {num(hi)}"
    if hi == math.inf:
        return f"{body} >= {num(lo)}"
    return f"{num(lo)} <= {body} <= {num(hi)}"


def _variable_lines(ir: IRModel, names: list[str]) -> list[str]:
    col_scale = None if ir.scaling is None else ir.scaling.col_scale
    out = ["variables"]
    kinds = [VarKind(k).name.lower() for k in ir.kinds.tolist()]
    for j, (lb, ub) in enumerate(zip(ir.lb.tolist(), ir.ub.tolist())):
        line = f"  {names[j]} {kinds[j]} [{num(lb)}, {num(ub)}]"
        if col_scale is not None:
            line += f" scale {num(col_scale[j])}"
        out.append(line)
    return out


def _row_lines(ir: IRModel, names: list[str]) -> list[str]:
    A = sp.csr_matrix(ir.A)
    A.sum_duplicates()
    row_names = element_names(ir.row_blocks, ir.n_rows, "row")
    row_scale = None if ir.scaling is None else ir.scaling.row_scale
    indptr, cols, vals = A.indptr.tolist(), A.indices.tolist(), A.data.tolist()
    row_lo, row_hi = ir.row_lo.tolist(), ir.row_hi.tolist()
    out = ["rows"]
    for i in range(ir.n_rows):
        lo, hi = indptr[i], indptr[i + 1]
        body = _terms(cols[lo:hi], vals[lo:hi], names)
        line = f"  {row_names[i]}: {_row_text(row_lo[i], body, row_hi[i])}"
        if row_scale is not None:
            line += f" scale {num(row_scale[i])}"
        out.append(line)
    return out


def _objective_lines(ir: IRModel, names: list[str]) -> list[str]:
    out = [f"objective {ir.sense}", f"  constant {num(ir.c0)}", "  linear"]
    nz = np.flatnonzero(ir.c)
    out += [f"    {_terms([j], [ir.c[j]], names)}" for j in nz.tolist()]
    if ir.Q is not None and ir.Q.nnz:
        Q = sp.csr_matrix(ir.Q)
        Q.sum_duplicates()
        Q = Q.tocoo()
        order = np.lexsort((Q.col, Q.row))
        out.append("  quadratic (1/2 x'Qx)")
        out += [f"    {'+' if v >= 0 else ''}{num(v)} {names[i]}*{names[j]}"
                for i, j, v in zip(Q.row[order], Q.col[order], Q.data[order]) if v != 0]
    return out


def to_text(ir: IRModel) -> str:
    """The complete text form (golden tests, ``pzc compile --emit model.ir``)."""
    names = element_names(ir.var_blocks, ir.n_vars, "x")
    scaling = "scaling none" if ir.scaling is None else f"scaling obj_scale {num(ir.scaling.obj_scale)}"
    parts = [summary(ir), "", *_variable_lines(ir, names), *_row_lines(ir, names),
             *_objective_lines(ir, names), scaling]
    return "\n".join(parts)
