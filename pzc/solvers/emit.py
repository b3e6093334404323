"""Write the IR as an .lp or .mps file through HiGHS, with readable names.

Columns are named after their variable block and index (``z_3_1`` is element (3, 1) of
block ``z``), rows after their row block. The file is written next to its destination
and moved into place, so a failed write leaves nothing half-written.
"""
from __future__ import annotations

import os
import re

import numpy as np

from pzc.ir import IRModel
from pzc.outputs import atomic_path

SUPPORTED = (".lp", ".mps")


class UnknownModelFormat(ValueError):
    """The file name's extension is none of SUPPORTED (the message names them)."""
_BAD = re.compile(r"[^A-Za-z0-9_]")


def _names(size: int, blocks, prefix: str) -> list[str]:
    """One unique, LP-safe name per element, from the blocks that cover it."""
    names = [f"{prefix}{i}" for i in range(size)]
    for b in blocks:
        if not b.size:
            continue
        base = _BAD.sub("_", b.name) or prefix
        if base[0].isdigit():
            base = f"{prefix}{base}"
        shape = b.shape or (b.size,)
        idx = np.unravel_index(np.arange(b.size), shape)
        for k, j in enumerate(range(b.start, b.start + b.size)):
            names[j] = base + "".join(f"_{int(a[k])}" for a in idx)
    seen: dict[str, int] = {}
    for i, nm in enumerate(names):
        if nm in seen:
            seen[nm] += 1
            names[i] = f"{nm}__{seen[nm]}"
        else:
            seen[nm] = 0
    return names


def column_names(ir: IRModel) -> list[str]:
    return _names(ir.n_vars, ir.var_blocks, "x")


def row_names(ir: IRModel) -> list[str]:
    return _names(ir.n_rows, ir.row_blocks, "r")


#: the comment mark of each format (CPLEX LP: backslash; MPS: an asterisk in column 1)
COMMENT = {".lp": "\\ ", ".mps": "* "}


def emit_model(ir: IRModel, path: str, header: tuple[str, ...] = ()) -> None:
    """Write ``ir`` to ``path``; the extension (.lp or .mps) picks the format. ``header``
    lines are written first, as comments of that format."""
    ext = os.path.splitext(str(path))[1].lower()
    if ext not in SUPPORTED:
        raise UnknownModelFormat(
            f"cannot write {path!r}: unknown model format {ext or '(no extension)'!r}; "
            f"supported: {', '.join(SUPPORTED)}"
        )
    from pzc.solvers.highs import new_highs, pass_ir

    h = new_highs(verbose=False)
    pass_ir(h, ir)
    for j, nm in enumerate(column_names(ir)):
        h.passColName(j, nm)
    for i, nm in enumerate(row_names(ir)):
        h.passRowName(i, nm)
    import highspy

    with atomic_path(path) as tmp:  # HiGHS picks the format from the (kept) extension
        status = h.writeModel(str(tmp))
        if status == highspy.HighsStatus.kError or not tmp.stat().st_size:
            raise OSError(f"HiGHS could not write the model to {os.fspath(path)!r}")
        if header:
            mark = COMMENT[ext]
            text = "".join(f"{mark}{line}".rstrip() + "\n" for line in header)
            tmp.write_text(text + tmp.read_text(encoding="utf-8"), encoding="utf-8")
