"""C text of an :class:`~pzc.codegen.law_error.ErrorLaw` (``minimize error``).

The same files, header and plan tables as :mod:`pzc.codegen.emit_c` (C99, no malloc, no
recursion, no libm, ``const`` tables). Per candidate the table holds d = c - target (one
real per final line; error sum_r w_r (z_r + d_r)^2) and, for the lines with a box, its
window on z. Per table (k, p) a grid over its z-box (:class:`~pzc.codegen.law_error.Buckets`):
the decision forms z = M_k x, computes z's grid cell (a multiply and a clamp per row)
and scans that cell's list for the least error among the candidates meeting the final
box, ties to the first (the lists ascend in the table's order, as
:meth:`ErrorLaw.decide`). No recursion, no stack beyond a few scalars. Without a
candidate meeting the final box the function returns PZC_NO_FEASIBLE and the fallback
plan is the candidate of the table of least error ignoring the box (the minimum final
error, a scan of the whole table on that path only), or holding the previous level when
the table is empty.
"""
from __future__ import annotations

import math

import numpy as np

from pzc.codegen.emit_c import (C_TYPE, PLAN_DECODE, CFiles, _array, _header, _real, decide_function,
                                example_main, pack_plans)

HUGE = 1e30


def emit_error(law, fmt: str, spec_name: str) -> CFiles:
    """The three files of the least-error law in ``double`` or ``float32``."""
    assert fmt in ("double", "float32"), fmt
    P = law.box.plant
    R, M = len(law.rows), len(law.actions)
    ks = sorted({k for k, _ in law.tables})
    real = C_TYPE[fmt]
    isz = 4 if fmt == "float32" else 8
    bits = max(1, math.ceil(math.log2(max(M, 2))))
    boxed = np.flatnonzero(law.boxed)
    keys = [(k, p) for k in ks for p in range(M)]
    slot, tabs, grids = {}, [], []  # tables alike (same candidates and grid) are stored once
    table_of = []
    for key in keys:
        t, g = law.tables.get(key), law.buckets.get(key)
        if t is None or not len(t):
            t, g = None, None
        grid = None if g is None else (g.lo.tobytes(), g.hi.tobytes(), g.n, g.members.tobytes(), g.start.tobytes())
        content = None if t is None else (t.d.tobytes(), t.lower.tobytes(), t.upper.tobytes(), t.plans.tobytes(), grid)
        if content not in slot:
            slot[content] = len(tabs)
            tabs.append(t)
            grids.append(g)
        table_of.append(slot[content])
    start = np.concatenate([[0], np.cumsum([0 if t is None else len(t) for t in tabs])]).astype(int).tolist()
    sizes, parts = {}, []

    def add(ctype, name, values, item, size):
        parts.append(_array(ctype, name, values, item))
        sizes[name] = max(len(values), 1) * size

    r = (lambda v: _real(float(np.clip(v, -HUGE, HUGE)), fmt))
    add(real, "pzc_map", [v for k in ks for v in law.M[k][:, :P].ravel()], r, isz)
    add(real, "pzc_weight", list(law.weights), r, isz)
    full = [t for t in tabs if t is not None]
    add(real, "pzc_d", [v for t in full for v in t.d.ravel()], r, isz)
    if boxed.size:
        add(real, "pzc_lower", [v for t in full for v in t.lower[:, boxed].ravel()], r, isz)
        add(real, "pzc_upper", [v for t in full for v in t.upper[:, boxed].ravel()], r, isz)
        add("uint8_t", "pzc_boxed_row", [int(b) for b in boxed], str, 1)
    add(real, "pzc_level", list(law.voltages), r, isz)
    add("uint16_t", "pzc_start", start, str, 2)
    grid_lo, grid_inv, grid_n, grid_at, cells, members = [], [], [], [], [0], []
    for base, t, g in zip(start, tabs, grids):  # every stored table's grid, members as global numbers
        if g is None:  # one cell: the whole table (none for an empty one)
            size = 0 if t is None else len(t)
            grid_lo += [0.0] * R
            grid_inv += [0.0] * R
            grid_n.append(1)
            grid_at.append(len(cells) - 1)
            cells.append(len(members) + size)
            members += list(range(base, base + size))
            continue
        grid_lo += list(g.lo)
        grid_inv += list(g.n / np.maximum(g.hi - g.lo, 1e-300))
        grid_n.append(g.n)
        grid_at.append(len(cells) - 1)
        cells += [len(members) + int(v) for v in g.start[1:]]
        members += [base + int(m) for m in g.members]
    add("uint16_t", "pzc_table", table_of, str, 2)
    add(real, "pzc_grid_lo", grid_lo, r, isz)
    add(real, "pzc_grid_inv", grid_inv, r, isz)
    add("uint8_t", "pzc_grid_n", grid_n, str, 1)
    add("uint16_t", "pzc_grid_at", grid_at, str, 2)
    add("uint16_t", "pzc_cell", cells, str, 2)
    add("uint16_t", "pzc_member", members, str, 2)
    plans, words = pack_plans([p for t in full for p in t.plans], law.steps, bits)
    add("uint32_t", "pzc_plan", plans, lambda v: f"0x{v:08x}u", 4)
    header = _header(law, fmt, real, R, P, M, bits, words, len(ks), spec_name).replace(
        f"#define PZC_TABLE_STEPS {len(ks)}",
        f"#define PZC_TABLE_STEPS {len(ks)}\n"
        f"#define PZC_BOXED     {boxed.size}  /* final lines with a box (the others are targets only) */")
    return CFiles(header, _source(law, fmt, parts, boxed.size), _main(law, fmt), int(sum(sizes.values())))


def _source(law, fmt: str, parts, nboxed: int) -> str:
    names = ", ".join(f'"{n}"' for n in law.box.names)
    ones = ", ".join("1" for _ in law.box.names)
    box_test = """
static int pzc_in_box(int c, const pzc_real z[PZC_ROWS])
{
    int b;
    for (b = 0; b < PZC_BOXED; ++b) {
        pzc_real v = z[pzc_boxed_row[b]];
        if (v < pzc_lower[c * PZC_BOXED + b] || v > pzc_upper[c * PZC_BOXED + b]) return 0;
    }
    return 1;
}
""" if nboxed else """
static int pzc_in_box(int c, const pzc_real z[PZC_ROWS])
{
    (void)c;
    (void)z;
    return 1;
}
"""
    body = f"""/* pzc_law.c: generated by pzc codegen; tables are const, no malloc, no recursion. */
#include "pzc_law.h"

const char *const pzc_state_names[PZC_NX] = {{{names}}};
const pzc_real pzc_state_scale[PZC_NX] = {{{ones}}};

{''.join(parts)}
static int pzc_prev_level(const pzc_real x[PZC_NX])
{{
    int p = 0, m;
    pzc_real best = 0;
    for (m = 0; m < PZC_ACTIONS; ++m) {{
        pzc_real d = x[PZC_NX - 1] - pzc_level[m];
        if (d < 0) d = -d;
        if (m == 0 || d < best) {{ best = d; p = m; }}
    }}
    return p;
}}

{PLAN_DECODE}{box_test}
static pzc_real pzc_error(int c, const pzc_real z[PZC_ROWS])
{{
    pzc_real e = 0;
    int r;
    for (r = 0; r < PZC_ROWS; ++r) {{
        pzc_real v = z[r] + pzc_d[c * PZC_ROWS + r];
        e += pzc_weight[r] * v * v;
    }}
    return e;
}}

/* the candidate of least error in the grid cell of z among those meeting the final box,
   ties to the first; -1 for none (then no candidate of the table meets it) */
static int pzc_nearest(int t, const pzc_real z[PZC_ROWS])
{{
    pzc_real best = 0;
    int r, e, cell = 0, n = pzc_grid_n[t], found = -1;
    for (r = 0; r < PZC_ROWS; ++r) {{
        pzc_real u = (z[r] - pzc_grid_lo[t * PZC_ROWS + r]) * pzc_grid_inv[t * PZC_ROWS + r];
        int i = 0;
        if (u >= (pzc_real)n) i = n - 1;
        else if (u > 0) i = (int)u;
        cell = cell * n + i;
    }}
    cell += pzc_grid_at[t];
    for (e = pzc_cell[cell]; e < pzc_cell[cell + 1]; ++e) {{
        int c = pzc_member[e];
        pzc_real err;
        if (!pzc_in_box(c, z)) continue;
        err = pzc_error(c, z);
        if (found < 0 || err < best) {{ best = err; found = c; }}
    }}
    return found;
}}

/* the candidate of least error among [lo, hi), the final box ignored (the fallback) */
static int pzc_least_error(int lo, int hi, const pzc_real z[PZC_ROWS])
{{
    pzc_real best = 0;
    int c, found = -1;
    for (c = lo; c < hi; ++c) {{
        pzc_real err = pzc_error(c, z);
        if (found < 0 || err < best) {{ best = err; found = c; }}
    }}
    return found;
}}

static int pzc_decide_table(int s, int p, const pzc_real x[PZC_NX], int *fallback)
{{
    pzc_real z[PZC_ROWS];
    int r, i, t = pzc_table[s * PZC_ACTIONS + p], c;
    for (r = 0; r < PZC_ROWS; ++r) {{
        pzc_real acc = 0;
        for (i = 0; i < PZC_PLANT; ++i) acc += pzc_map[(s * PZC_ROWS + r) * PZC_PLANT + i] * x[i];
        z[r] = acc;
    }}
    c = pzc_nearest(t, z);
    *fallback = c >= 0 ? -1 : pzc_least_error(pzc_start[t], pzc_start[t + 1], z);
    return c;
}}
"""
    body += decide_function(law.kind == "open-loop", "pzc_decide_table")
    return body


def _main(law, fmt: str) -> str:
    mid = (law.box.lo + law.box.hi) / 2
    mid[law.box.plant] = law.voltages[0] if len(law.voltages) else 0.0
    items = ", ".join(_real(v, fmt) for v in mid)
    return example_main(items, f"from the middle of the family box, level '{law.actions[0]}'\n   applied before,")
