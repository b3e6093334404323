"""C text of a :class:`~pzc.codegen.law.Law`: pzc_law.h, pzc_law.c and an example main.c.

C99, no malloc, no recursion, no libm, every table ``const`` (docs/onboard.md). The
decision at step k reads the previous level from the actuator voltage (the nearest
level), forms z = M_k x over the plant states, and scans the candidates of table (k, p)
in cost order for the first whose window holds z: R multiply-adds per row and at most
2R compares per candidate. Formats: ``double`` and ``float32`` compute in that type;
``q15`` takes x as int16 (x_phys = x * scale / 32768) and computes each row exactly in
integers, in the row's own Q format (int32 coefficients as int16 halves, so every product
is 16 x 16 bits), against int32 windows: :mod:`pzc.codegen.q15` proves the bound.

No feasible sequence: the function returns PZC_NO_FEASIBLE and, if ``plan`` is given,
writes the fallback plan: the candidate of the table with the least largest violation
of a final line in units of its tolerance (the minimum final error in the box's own
norm), or holding the previous level when the step has no candidate at all. It is a
second scan of the table, run only on that path, so the scan for the first feasible
candidate leaves each one at its first failing row.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pzc.codegen.law import Law

FORMATS = ("double", "float32", "q15")
C_TYPE = {"double": "double", "float32": "float", "q15": "int16_t"}


@dataclass(frozen=True)
class CFiles:
    header: str
    source: str
    main: str
    table_bytes: int



#: C of both law kinds: a candidate's stored plan, PZC_PLAN_BITS per action
PLAN_DECODE = """#define PZC_PLAN_PER_WORD (32 / PZC_PLAN_BITS) /* actions per word: none crosses a word */

static int pzc_plan_action(int c, int j)
{
    uint32_t w = pzc_plan[c * PZC_PLAN_WORDS + j / PZC_PLAN_PER_WORD];
    return (int)((w >> ((j % PZC_PLAN_PER_WORD) * PZC_PLAN_BITS)) & ((1u << PZC_PLAN_BITS) - 1u));
}

static void pzc_write_plan(int c, int from, int k, int8_t *plan)
{
    int j;
    for (j = 0; j < PZC_STEPS - k; ++j) plan[j] = (int8_t)pzc_plan_action(c, from + j);
}
"""

def q15_state_scale(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per state: x_phys = x_q15 * scale / 32768, so the box fits int16 (never 0)."""
    s = np.maximum(np.abs(lo), np.abs(hi)) * (32768.0 / 32767.0)
    return np.where(s > 0, s, 1.0)


def _q15_tables(law: Law, ks, keys, scales, P: int, add) -> None:
    """The integer tables of a q15 law (:mod:`pzc.codegen.q15`, which proves them): per
    step and final row its coefficients in the row's own Q format as int16 high and
    uint16 low halves, the windows (L, U) on z_C as int32 (a step of z_C is the same
    share of every row's tolerance, so the fallback needs no weights) and the levels'
    int16 voltages."""
    from pzc.codegen import q15 as fixed

    formats = {k: fixed.step_formats(law.M[k][:, :P], scales[:P], law.tolerance) for k in ks}
    high = [h for k in ks for f in formats[k] for h in f.high]
    low = [v for k in ks for f in formats[k] for v in f.low]
    lo_q, hi_q = [], []
    for key in keys:
        t = law.tables.get(key)
        if t is None:
            continue
        for i in range(len(t)):
            for r, f in enumerate(formats[key[0]]):
                L, U = fixed.window(t.lower[i, r], t.upper[i, r], f, P)
                lo_q.append(L)
                hi_q.append(U)
    add("int16_t", "pzc_map_high", high, str, 2)
    add("uint16_t", "pzc_map_low", low, str, 2)
    add("int32_t", "pzc_lower", lo_q, str, 4)
    add("int32_t", "pzc_upper", hi_q, str, 4)
    add("int32_t", "pzc_level", [int(round(v / scales[P] * 32768)) for v in law.voltages], str, 4)


def with_entry_scales(law, scales: np.ndarray) -> np.ndarray:
    """The scales of every entry of x: the box's, then 32768 for each charge-limit entry
    (an int16 holding the count itself, x_phys = x * 32768 / 32768)."""
    return np.concatenate([scales, np.full(len(law.state_names) - law.box.size, 32768.0)])


def entry_start(law) -> np.ndarray:
    """The charge-limit entries at the start of the horizon (the full limit, the supply
    open): what the example main passes."""
    count = law.charges
    return np.array([count.limit, 0.0][:len(count.names)]) if count and count.names else np.zeros(0)


def charges_doc(law) -> str:
    """The header's sentence on the charge-limit entries (empty without a limit)."""
    if law.state_names == law.box.names:
        return ""
    text = ("\n   charges.left (entry PZC_CHARGES_LEFT) is the closings of the supply switch still allowed\n"
            "   (the limit minus those of the steps applied); a sequence needing more is skipped.")
    if len(law.state_names) > law.box.size + 1:
        text += ("\n   charges.closed is 1 when the previous step was in a charge mode (the switch is closed:\n"
                 "   staying in a charge mode is no new closing), else 0.")
    return text


def charge_skip(law, need: str) -> str:
    """The C line that skips a candidate needing more closings than x says are left."""
    if law.state_names == law.box.names:
        return ""
    return f"\n        if ({need} > x[PZC_CHARGES_LEFT]) continue;  /* more closings than are left */"


def _real(v: float, fmt: str) -> str:
    if fmt == "float32":
        return repr(float(np.float32(v))) + "f"
    return repr(float(v))


def _array(ctype: str, name: str, values, fmt_item) -> str:
    items = ", ".join(fmt_item(v) for v in values)
    return f"static const {ctype} {name}[{max(len(values), 1)}] = {{{items or '0'}}};\n"


def pack_plans(plans, steps: int, bits: int) -> tuple[list[int], int]:
    """Each plan as PZC_PLAN_WORDS 32-bit words, ``bits`` per action and 32 // bits actions
    per word, so that no action crosses a word (PLAN_DECODE reads them so)."""
    per_word = 32 // bits
    words = max(1, math.ceil(steps / per_word))
    out = []
    for plan in plans:
        packed = [0] * words
        for j, m in enumerate(plan):
            packed[j // per_word] |= int(m) << ((j % per_word) * bits)
        out += packed
    return out, words


def _plans(law: Law, bits: int) -> tuple[list[int], int]:
    return pack_plans([p for key in sorted(law.tables) for p in law.tables[key].plans], law.steps, bits)


def emit(law: Law, fmt: str, spec_name: str) -> CFiles:
    """The three files of the law in number format ``fmt``."""
    assert fmt in FORMATS, fmt
    box, N, P = law.box, law.steps, box_plant(law)
    R, M = len(law.rows), len(law.actions)
    ks = sorted({k for k, _ in law.tables})
    q15 = fmt == "q15"
    real = C_TYPE[fmt]
    bits = max(1, math.ceil(math.log2(max(M, 2))))
    scales = q15_state_scale(box.lo, box.hi) if q15 else np.ones(box.size)
    keys = [(k, p) for k in ks for p in range(M)]
    start, lower, upper, n = [], [], [], 0
    for key in keys:
        t = law.tables.get(key)
        start.append(n)
        if t is not None:
            lower.append(t.lower)
            upper.append(t.upper)
            n += len(t)
    start.append(n)
    charges = [int(c) for key in keys if key in law.tables for c in law.tables[key].charges]
    lower = np.vstack(lower) if lower else np.zeros((0, R))
    upper = np.vstack(upper) if upper else np.zeros((0, R))
    tol = _row_tolerances(law)
    sizes = {}
    parts = []

    def add(ctype, name, values, item, size):
        parts.append(_array(ctype, name, values, item))
        sizes[name] = max(len(values), 1) * size

    step_of = {k: i for i, k in enumerate(ks)}
    if q15:
        _q15_tables(law, ks, keys, scales, P, add)
    else:
        maps = [v for k in ks for v in law.M[k][:, :P].ravel()]
        add(real, "pzc_map", maps, lambda v: _real(v, fmt), np.dtype(np.float32 if fmt == "float32" else float).itemsize)
        isz = 4 if fmt == "float32" else 8
        add(real, "pzc_lower", list(lower.ravel()), lambda v: _real(max(v, -1e30), fmt), isz)
        add(real, "pzc_upper", list(upper.ravel()), lambda v: _real(min(v, 1e30), fmt), isz)
        add(real, "pzc_inv_tol", list(1.0 / tol), lambda v: _real(v, fmt), isz)
        add(real, "pzc_level", list(law.voltages), lambda v: _real(v, fmt), isz)
    add("uint16_t", "pzc_start", start, str, 2)
    if law.state_names != law.box.names:  # a charge limit: each candidate's closings
        add("uint8_t", "pzc_charges", charges, str, 1)
    plans, words = _plans(law, bits)
    add("uint32_t", "pzc_plan", plans, lambda v: f"0x{v:08x}u", 4)
    header = _header(law, fmt, real, R, P, M, bits, words, len(ks), spec_name)
    source = _source(law, fmt, real, scales, parts, step_of, ks, q15)
    return CFiles(header, source, _main(law, fmt), int(sum(sizes.values())))


def box_plant(law: Law) -> int:
    return law.box.plant


def _row_tolerances(law: Law) -> np.ndarray:
    """Half the width of each final line's window (its tolerance), from any table."""
    for t in law.tables.values():
        if len(t):
            return np.maximum((t.upper[0] - t.lower[0]) / 2, 1e-300)
    return np.ones(len(law.rows))


def _header(law, fmt, real, R, P, M, bits, words, nsteps, spec_name) -> str:
    return f"""/* pzc_law.h: on-board law of task '{law.task}' ({spec_name}), generated by pzc codegen.
   {law.kind} law, format {fmt}; see docs/onboard.md. */
#ifndef PZC_LAW_H
#define PZC_LAW_H
#include <stdint.h>

#define PZC_NX        {len(law.state_names)}
#define PZC_STEPS     {law.steps}
#define PZC_NO_FEASIBLE (-1)
#define PZC_ROWS      {R}
#define PZC_PLANT     {P}
#define PZC_ACTIONS   {M}
#define PZC_PLAN_BITS {bits}
#define PZC_PLAN_WORDS {words}
#define PZC_TABLE_STEPS {nsteps}
{f"#define PZC_CHARGES_LEFT {law.box.size}" + chr(10) if law.state_names != law.box.names else ""}
typedef {real} pzc_real;

extern const char *const pzc_state_names[PZC_NX];
/* q15 only: x_phys = x * scale / 32768 (1 for double and float32) */
extern const pzc_real pzc_state_scale[PZC_NX];

/* Decide at step k (0 <= k < PZC_STEPS) from the state x (SI units for double and
   float32, in the order of pzc_state_names; the entry after the plant states is the actuator
   voltage, which names the level applied before).{charges_doc(law)} Returns the action to apply now (an index into the
   actions of certificate.json) or PZC_NO_FEASIBLE; if plan is not NULL, writes
   plan[0..PZC_STEPS-k-1] (on PZC_NO_FEASIBLE: the fallback of docs/onboard.md). */
int pzc_law_decide(int k, const pzc_real x[PZC_NX], int8_t *plan);

#endif
"""


def _source(law, fmt, real, scales, parts, step_of, ks, q15) -> str:
    names = ", ".join(f'"{n}"' for n in law.state_names)
    scales = with_entry_scales(law, scales)
    if q15:
        scale_items = ", ".join("1" for _ in scales)  # int16 cannot hold the SI scale
        scale_comment = "/* the SI scales: " + ", ".join(f"{s:.9g}" for s in scales) + " */\n"
    else:
        scale_items = ", ".join("1" for _ in scales)
        scale_comment = ""
    open_loop = law.kind == "open-loop"
    step_index = "0" if open_loop else "k"
    z_t, viol_t = ("int32_t", "uint32_t") if q15 else ("pzc_real", "pzc_real")
    if q15:  # exact integers in the row's Q format (pzc.codegen.q15); a violation is below
        # 2^32 (z_C and the ends within +-2^31): a uint32 difference, in the same share of
        # the tolerance on every row
        from pzc.codegen.q15 import C_ROW as row
        parts = ["#define PZC_LOW_BIAS ((int64_t)PZC_PLANT * 2147483648LL)\n", *parts]
        violation = """            uint32_t v = 0;
            if (z[r] < pzc_lower[c * PZC_ROWS + r]) v = (uint32_t)pzc_lower[c * PZC_ROWS + r] - (uint32_t)z[r];
            else if (z[r] > pzc_upper[c * PZC_ROWS + r]) v = (uint32_t)z[r] - (uint32_t)pzc_upper[c * PZC_ROWS + r];
            if (v > worst) worst = v;"""
    else:
        row = """        pzc_real acc = 0;
        for (i = 0; i < PZC_PLANT; ++i) acc += pzc_map[m + i] * x[i];
        z[r] = acc;"""
        violation = """            pzc_real v = 0;
            if (z[r] < pzc_lower[c * PZC_ROWS + r]) v = (pzc_real)pzc_lower[c * PZC_ROWS + r] - z[r];
            else if (z[r] > pzc_upper[c * PZC_ROWS + r]) v = z[r] - (pzc_real)pzc_upper[c * PZC_ROWS + r];
            v = v * pzc_inv_tol[r];
            if (v > worst) worst = v;"""
    dist_t = "int32_t" if q15 else "pzc_real"
    skip = charge_skip(law, "pzc_charges[c]")
    body = f"""/* pzc_law.c: generated by pzc codegen; tables are const, no malloc, no recursion. */
#include "pzc_law.h"

const char *const pzc_state_names[PZC_NX] = {{{names}}};
{scale_comment}const pzc_real pzc_state_scale[PZC_NX] = {{{scale_items}}};

{''.join(parts)}
static int pzc_prev_level(const pzc_real x[PZC_NX])
{{
    int p = 0, m;
    {dist_t} best = 0;
    for (m = 0; m < PZC_ACTIONS; ++m) {{
        {dist_t} d = ({dist_t})x[PZC_PLANT] - ({dist_t})pzc_level[m];
        if (d < 0) d = -d;
        if (m == 0 || d < best) {{ best = d; p = m; }}
    }}
    return p;
}}

{PLAN_DECODE}
/* the first candidate of table (s, p) whose window holds z = M x; -1 for none, and then
   *fallback is the candidate with the least largest weighted violation (-1: none) */
static int pzc_scan(int s, int p, const pzc_real x[PZC_NX], int *fallback)
{{
    {z_t} z[PZC_ROWS];
    {viol_t} least = 0;
    int r, i, c, t = s * PZC_ACTIONS + p;
    for (r = 0; r < PZC_ROWS; ++r) {{
        int m = (s * PZC_ROWS + r) * PZC_PLANT;
{row}
    }}
    *fallback = -1;
    for (c = pzc_start[t]; c < pzc_start[t + 1]; ++c) {{  /* the first whose window holds z */{skip}
        for (r = 0; r < PZC_ROWS; ++r)
            if (z[r] < pzc_lower[c * PZC_ROWS + r] || z[r] > pzc_upper[c * PZC_ROWS + r]) break;
        if (r == PZC_ROWS) return c;
    }}
    for (c = pzc_start[t]; c < pzc_start[t + 1]; ++c) {{  /* none: the least largest violation */
        {viol_t} worst = 0;{skip}
        for (r = 0; r < PZC_ROWS; ++r) {{
{violation}
        }}
        if (*fallback < 0 || worst < least) {{ least = worst; *fallback = c; }}
    }}
    return -1;
}}
"""
    body += decide_function(open_loop, "pzc_scan")
    return body


def decide_function(open_loop: bool, scan: str) -> str:
    """The C of ``pzc_law_decide`` around a table scan ``scan(k, p, x, &fallback)`` (the
    candidate index, or -1 with the fallback's): the receding law scans step k's table at
    every call; the open-loop law scans step 0's once and follows that plan."""
    text = OPEN_LOOP_DECIDE if open_loop else RECEDING_DECIDE
    return text.replace("pzc_scan(", scan + "(")


OPEN_LOOP_DECIDE = """
static int pzc_chosen = -1;

int pzc_law_decide(int k, const pzc_real x[PZC_NX], int8_t *plan)
{
    int fallback, c;
    if (k < 0 || k >= PZC_STEPS) return PZC_NO_FEASIBLE;
    if (k == 0) {
        int p = pzc_prev_level(x);
        pzc_chosen = pzc_scan(0, p, x, &fallback);
        if (pzc_chosen < 0) {
            if (plan) {
                int j;
                if (fallback >= 0) pzc_write_plan(fallback, 0, 0, plan);
                else for (j = 0; j < PZC_STEPS; ++j) plan[j] = (int8_t)p;
            }
            return PZC_NO_FEASIBLE;
        }
    }
    if (pzc_chosen < 0) return PZC_NO_FEASIBLE;
    c = pzc_chosen;
    if (plan) pzc_write_plan(c, k, k, plan);
    return pzc_plan_action(c, k);
}
"""

RECEDING_DECIDE = """
int pzc_law_decide(int k, const pzc_real x[PZC_NX], int8_t *plan)
{
    int fallback, c, p;
    if (k < 0 || k >= PZC_STEPS) return PZC_NO_FEASIBLE;
    p = pzc_prev_level(x);
    c = pzc_scan(k, p, x, &fallback);
    if (c < 0) {
        if (plan) {
            int j;
            if (fallback >= 0) pzc_write_plan(fallback, 0, k, plan);
            else for (j = 0; j < PZC_STEPS - k; ++j) plan[j] = (int8_t)p;
        }
        return PZC_NO_FEASIBLE;
    }
    if (plan) pzc_write_plan(c, 0, k, plan);
    return pzc_plan_action(c, 0);
}
"""


def example_main(items: str, where: str) -> str:
    """main.c of every law: one decision at the state ``items`` (C initialisers), described
    by ``where``, printing the action and the plan."""
    return f"""/* main.c: calls the law once {where} and prints the action and the plan. */
#include <stdio.h>
#include "pzc_law.h"

int main(void)
{{
    const pzc_real x[PZC_NX] = {{{items}}};
    int8_t plan[PZC_STEPS] = {{0}};
    int j, a = pzc_law_decide(0, x, plan);
    if (a == PZC_NO_FEASIBLE) printf("no feasible sequence; fallback plan:");
    else printf("action %d; plan:", a);
    for (j = 0; j < PZC_STEPS; ++j) printf(" %d", plan[j]);
    printf("\\n");
    return 0;
}}
"""


def _main(law: Law, fmt: str) -> str:
    mid = np.concatenate([(law.box.lo + law.box.hi) / 2, entry_start(law)])
    mid[law.box.plant] = law.voltages[0] if len(law.voltages) else 0.0
    if fmt == "q15":
        scales = with_entry_scales(law, q15_state_scale(law.box.lo, law.box.hi))
        items = ", ".join(str(int(round(v / s * 32767 / 32768 * 32768))) for v, s in zip(mid, scales))
    else:
        items = ", ".join(_real(v, fmt) for v in mid)
    return example_main(items, f"from the middle of the family box, level '{law.actions[0]}'\n   applied before,")


# ----------------------------------------------------------- Case 2 (affine) laws
def emit_affine(law, fmt: str, spec_name: str) -> CFiles:
    """The three files of a :class:`~pzc.codegen.law_affine.AffineLaw` (a circuit with a
    continuous node state, thesis Case 2) in ``double`` or ``float32``. Per candidate of
    step k: its node coefficients G (R x nc), its window and its cost q0 + q·c (+ c'Qc in
    the quadratic convention); per step the KD cells of the law (step 5 of
    :mod:`pzc.codegen.law_affine`): split entries and values, and per leaf its candidates
    with their least cost over the cell. The decision forms z0 = M_k x_p once, finds the
    cell of x, scans the cell's candidates in the order of that bound, keeps the cheapest
    feasible one and stops when the bound reaches it. Without a feasible one the fallback
    plan is the cell's stored one (the level laws' rule, the least largest violation,
    taken at the cell's centre, so that path scans nothing); a step without any
    candidate leaves ``plan`` as it was."""
    assert fmt in ("double", "float32"), fmt
    box, N, P = law.box, law.steps, law.box.plant
    R, M, NC = len(law.rows), len(law.actions), box.size - box.plant
    ks = sorted(law.tables)
    real = C_TYPE[fmt]
    isz = 4 if fmt == "float32" else 8
    bits = max(1, math.ceil(math.log2(max(M, 2))))
    sizes, parts = {}, []

    def add(ctype, name, values, item, size):
        parts.append(_array(ctype, name, values, item))
        sizes[name] = max(len(values), 1) * size

    tabs = [law.tables[k] for k in ks]
    cat = (lambda f: np.concatenate([getattr(t, f).ravel() for t in tabs]) if tabs else np.zeros(0))
    start = np.concatenate([[0], np.cumsum([len(t) for t in tabs])]).astype(int)
    r = (lambda v: _real(v, fmt))
    add(real, "pzc_map", [v for k in ks for v in law.M[k][:, :P].ravel()], r, isz)
    add(real, "pzc_cand", _affine_records(tabs, law.quadratic), r, isz)
    cells = _affine_cells(law, ks, start)
    add("uint16_t", "pzc_cell_root", cells["root"], str, 2)
    add("int8_t", "pzc_cell_dim", cells["dim"], str, 1)
    add(real, "pzc_cell_value", cells["value"], r, isz)
    add("uint16_t", "pzc_cell_child", cells["child"], str, 2)
    add("uint16_t", "pzc_leaf_start", cells["leaf_start"], str, 2)
    add("int16_t", "pzc_leaf_fallback", cells["fallback"], str, 2)
    add("uint16_t", "pzc_member", cells["member"], str, 2)
    add(real, "pzc_member_bound", cells["bound"], r, isz)
    if law.state_names != law.box.names:  # a charge limit: each candidate's closings
        both = np.concatenate([t.charges for t in tabs]) if tabs else np.zeros((0, 2), int)
        add("uint8_t", "pzc_charges_open", [int(v) for v in both[:, 0]], str, 1)
        add("uint8_t", "pzc_charges_closed", [int(v) for v in both[:, 1]], str, 1)
    plans, words = _plans(law, bits)
    add("uint32_t", "pzc_plan", plans, lambda v: f"0x{v:08x}u", 4)
    header = _header(law, fmt, real, R, P, M, bits, words, len(ks), spec_name).replace(
        "the entry after the plant states is the actuator\n   voltage, which names the level applied before",
        "the last entries are the circuit's node voltages,\n   which the candidates' costs and windows depend on").replace(
        f"#define PZC_PLAN_WORDS {words}", f"#define PZC_PLAN_WORDS {words}\n#define PZC_NODES     {NC}\n"
        f"/* a candidate's record in pzc_cand: G (rows x nodes), per row its window's lower and\n"
        f"   upper end, the cost q0, ql (nodes){', Q (nodes x nodes)' if law.quadratic else ''} */\n"
        f"#define PZC_CAND_WINDOW {R * NC}\n#define PZC_CAND_COST {R * NC + 2 * R}\n"
        f"#define PZC_CAND_WORDS {R * NC + 2 * R + 1 + NC + (NC * NC if law.quadratic else 0)}")
    return CFiles(header, _affine_source(law, real, parts), _main_affine(law, fmt), int(sum(sizes.values())))


def _affine_records(tables, quadratic: bool) -> list:
    """Every candidate of ``tables`` as one record (the layout of PZC_CAND_* in the
    header): the law reads a candidate through one pointer."""
    out = []
    for t in tables:
        for i in range(len(t)):
            window = np.column_stack([np.maximum(t.lower[i], -1e30), np.minimum(t.upper[i], 1e30)])
            out += [*t.G[i].ravel(), *window.ravel(), t.q0[i], *t.ql[i]]
            if quadratic:
                out += list(t.Q[i].ravel())
    return out


def _affine_cells(law, ks, start) -> dict:
    """The cells of every step (pzc.codegen.law_affine.Cells) as flat C tables: node,
    leaf and candidate numbers made global over the steps in the order ``ks``."""
    out = {name: [] for name in ("root", "dim", "value", "child", "leaf_start", "fallback", "member", "bound")}
    nodes = leaves = 0
    for s, k in enumerate(ks):
        c, base = law.cells[k], int(start[s])
        out["root"].append(nodes)
        for n in range(c.dim.size):
            leaf = c.dim[n] < 0
            out["dim"].append(int(c.dim[n]))
            out["value"].append(float(c.value[n]))
            out["child"] += ([int(c.child[n, 0]) + leaves, 0] if leaf
                             else [int(c.child[n, 0]) + nodes, int(c.child[n, 1]) + nodes])
        members = len(out["member"])
        out["leaf_start"] += [int(v) + members for v in c.start[:-1]]
        out["fallback"] += [int(f) + base if f >= 0 else -1 for f in c.fallback]
        out["member"] += [int(m) + base for m in c.members]
        out["bound"] += [float(b) for b in c.bound]
        nodes, leaves = nodes + c.dim.size, leaves + c.leaves
    out["leaf_start"].append(len(out["member"]))
    return out


def _affine_source(law, real: str, parts) -> str:
    names = ", ".join(f'"{n}"' for n in law.state_names)
    ones = ", ".join("1" for _ in law.state_names)
    quad = """
        for (n = 0; n < PZC_NODES; ++n)
            for (m = 0; m < PZC_NODES; ++m)
                cost += d[PZC_CAND_COST + 1 + PZC_NODES + n * PZC_NODES + m] * y[PZC_ROWS + n] * y[PZC_ROWS + m];""" \
        if law.quadratic else ""
    step = "0" if law.kind == "open-loop" else "k"
    body = f"""/* pzc_law.c: generated by pzc codegen; tables are const, no malloc, no recursion. */
#include "pzc_law.h"

const char *const pzc_state_names[PZC_NX] = {{{names}}};
const pzc_real pzc_state_scale[PZC_NX] = {{{ones}}};

{''.join(parts)}
{PLAN_DECODE}
/* the cheapest candidate of step table s feasible at x (-1: none; then *fallback is
   the cell's fallback: the candidate with the least largest violation of a final line,
   in units of its tolerance, at the cell's centre). Only the candidates of the cell of
   x can be the optimum there; they are scanned in the order of their least cost over
   the cell. */
static int pzc_scan(int s, const pzc_real x[PZC_NX], int *fallback)
{{
    pzc_real y[PZC_ROWS + PZC_NODES], best_cost = 0;  /* y = (z0 = M x_plant, node voltages) */
    int r, i, n, c, e, leaf, node = pzc_cell_root[s], best = -1;
    for (r = 0; r < PZC_ROWS; ++r) {{
        pzc_real acc = 0;
        for (i = 0; i < PZC_PLANT; ++i) acc += pzc_map[(s * PZC_ROWS + r) * PZC_PLANT + i] * x[i];
        y[r] = acc;
    }}
    for (n = 0; n < PZC_NODES; ++n) y[PZC_ROWS + n] = x[PZC_PLANT + n];
    while (pzc_cell_dim[node] >= 0)  /* the cell of y */
        node = pzc_cell_child[2 * node + (y[pzc_cell_dim[node]] > pzc_cell_value[node])];
    leaf = pzc_cell_child[2 * node];
    for (e = pzc_leaf_start[leaf]; e < pzc_leaf_start[leaf + 1]; ++e) {{
        const pzc_real *d;
        pzc_real cost;
        int ok = 1;
        if (best >= 0 && pzc_member_bound[e] >= best_cost) break;  /* no later one is cheaper */
        c = pzc_member[e];{charge_skip(law, "(x[PZC_CHARGES_LEFT + 1] > 0.5 ? pzc_charges_closed[c] : pzc_charges_open[c])")}
        d = pzc_cand + c * PZC_CAND_WORDS;
        for (r = 0; r < PZC_ROWS && ok; ++r) {{
            pzc_real z = y[r];
            for (n = 0; n < PZC_NODES; ++n) z += d[r * PZC_NODES + n] * y[PZC_ROWS + n];
            ok = z >= d[PZC_CAND_WINDOW + 2 * r] && z <= d[PZC_CAND_WINDOW + 2 * r + 1];
        }}
        if (!ok) continue;
        cost = d[PZC_CAND_COST];
        for (n = 0; n < PZC_NODES; ++n) cost += d[PZC_CAND_COST + 1 + n] * y[PZC_ROWS + n];{quad}
        if (best < 0 || cost < best_cost) {{ best = c; best_cost = cost; }}
    }}
    *fallback = best >= 0 ? -1 : pzc_leaf_fallback[leaf];
    return best;
}}
"""
    if law.quadratic:
        body = body.replace("int r, i, n, c, e,", "int r, i, n, m, c, e,")
    if law.kind == "open-loop":
        body += """
static int pzc_chosen = -1;

int pzc_law_decide(int k, const pzc_real x[PZC_NX], int8_t *plan)
{
    int fallback;
    if (k < 0 || k >= PZC_STEPS) return PZC_NO_FEASIBLE;
    if (k == 0) {
        pzc_chosen = pzc_scan(0, x, &fallback);
        if (pzc_chosen < 0) {
            if (plan && fallback >= 0) pzc_write_plan(fallback, 0, 0, plan);
            return PZC_NO_FEASIBLE;
        }
    }
    if (pzc_chosen < 0) return PZC_NO_FEASIBLE;
    if (plan) pzc_write_plan(pzc_chosen, k, k, plan);
    return pzc_plan_action(pzc_chosen, k);
}
"""
    else:
        body += """
int pzc_law_decide(int k, const pzc_real x[PZC_NX], int8_t *plan)
{
    int fallback, c;
    if (k < 0 || k >= PZC_STEPS) return PZC_NO_FEASIBLE;
    c = pzc_scan(k, x, &fallback);
    if (c < 0) {
        if (plan && fallback >= 0) pzc_write_plan(fallback, 0, k, plan);
        return PZC_NO_FEASIBLE;
    }
    if (plan) pzc_write_plan(c, 0, k, plan);
    return pzc_plan_action(c, 0);
}
"""
    return body


def _main_affine(law, fmt: str) -> str:
    mid = np.concatenate([(law.box.lo + law.box.hi) / 2, entry_start(law)])
    items = ", ".join(_real(v, fmt) for v in mid)
    return example_main(items, "from the middle of the family box")
