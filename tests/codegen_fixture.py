"""A small hand-written law with the C interface of `pzc codegen` (docs/onboard.md), to
test the measuring side (host build, cross-compilation, emulation, certificate) apart
from the generator: four stored sequences over a 2-state box, each with one affine
feasibility row and an affine cost; the law returns the first action of the cheapest
feasible sequence (the shape of a generated receding law, in miniature).
:func:`reference_decision` is the same law in numpy."""
from __future__ import annotations

from pathlib import Path

import numpy as np

NX, STEPS = 2, 3
SEQUENCES = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 1]])
ROW = np.array([[1.0, 0.5], [-1.0, 0.25], [0.5, -1.0], [-0.5, -0.5]])  # row_i . x <= bound_i
BOUND = np.array([-0.3, -0.4, -0.4, -0.3])  # ~7 % of the box has no feasible sequence
COST = np.array([[0.2, -0.1], [-0.3, 0.4], [0.1, 0.3], [0.05, -0.2]])
COST0 = np.array([1.0, 0.9, 1.1, 0.95])
STEP_COST = 0.01  # cost of starting later: cost_i(k) = COST0_i + COST_i . x + k * STEP_COST * i
SCALE = (1, 2)  # q15 scale per state: x_phys = x * scale / 32768
REAL = {"double": "double", "float32": "float", "q15": "int16_t"}


def reference_decision(k: int, x) -> tuple[int, list[int]]:
    """The fixture law in double precision: (action, plan) or (-1, [])."""
    x = np.asarray(x, float)
    feasible = ROW @ x <= BOUND
    if not feasible.any():
        return -1, []
    cost = COST0 + COST @ x + k * STEP_COST * np.arange(len(COST0))
    best = int(np.argmin(np.where(feasible, cost, np.inf)))
    return int(SEQUENCES[best, k]), [int(v) for v in SEQUENCES[best, k:]]


def _table(name: str, ctype: str, rows) -> str:
    body = ",\n".join("    {" + ", ".join(repr(float(v)) for v in row) + "}" for row in rows)
    return f"static const {ctype} {name}[{len(rows)}][{len(rows[0])}] = {{\n{body}\n}};\n"


def write_law(out_dir: Path, fmt: str = "double") -> Path:
    """pzc_law.h and pzc_law.c of the fixture law in ``out_dir`` for ``fmt``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    real = REAL[fmt]
    (out_dir / "pzc_law.h").write_text(f"""#ifndef PZC_LAW_H
#define PZC_LAW_H
#include <stdint.h>
#define PZC_NX {NX}
#define PZC_STEPS {STEPS}
#define PZC_NO_FEASIBLE (-1)
typedef {real} pzc_real;
extern const char *const pzc_state_names[PZC_NX];
extern const pzc_real pzc_state_scale[PZC_NX];
int pzc_law_decide(int k, const pzc_real x[PZC_NX], int8_t *plan);
#endif
""")
    # the arithmetic is in double on every format (the fixture tests the measuring, not
    # the number format); q15 inputs are scaled back to physical units first
    to_phys = ("(double)x[i] * pzc_state_scale[i] / 32768.0" if fmt == "q15" else "(double)x[i]")
    (out_dir / "pzc_law.c").write_text(f"""#include "pzc_law.h"
const char *const pzc_state_names[PZC_NX] = {{"m.theta", "m.omega"}};
const pzc_real pzc_state_scale[PZC_NX] = {{{SCALE[0]}, {SCALE[1]}}};
static const int8_t seq[4][PZC_STEPS] = {{{{0, 0, 0}}, {{1, 0, 0}}, {{1, 1, 0}}, {{0, 1, 1}}}};
{_table("row", "double", ROW)}{_table("cost", "double", COST)}
static const double bound[4] = {{{", ".join(repr(float(v)) for v in BOUND)}}};
static const double cost0[4] = {{{", ".join(repr(float(v)) for v in COST0)}}};
int pzc_law_decide(int k, const pzc_real x[PZC_NX], int8_t *plan) {{
    double xp[PZC_NX];
    int best = PZC_NO_FEASIBLE;
    double best_cost = 0.0;
    for (int i = 0; i < PZC_NX; i++) xp[i] = {to_phys};
    for (int s = 0; s < 4; s++) {{
        double lhs = row[s][0] * xp[0] + row[s][1] * xp[1];
        double c = cost0[s] + cost[s][0] * xp[0] + cost[s][1] * xp[1] + k * {STEP_COST!r} * s;
        if (lhs <= bound[s] && (best < 0 || c < best_cost)) {{ best = s; best_cost = c; }}
    }}
    if (best < 0) return PZC_NO_FEASIBLE;
    if (plan) for (int j = k; j < PZC_STEPS; j++) plan[j - k] = seq[best][j];
    return seq[best][k];
}}
""")
    return out_dir
