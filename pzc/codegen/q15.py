"""The integer arithmetic of a ``--format q15`` law, and the bound that makes it safe.

The law reads the state as int16: x_phys,i = x_i * s_i / 2^15 (s the per-entry scale of
``certificate.json`` ``state_scale``, |x_i| <= 2^15). Each final row r of a decision step
k is the linear form z_r = sum_i M_ri x_phys,i = sum_i a_i x_i, a_i = M_ri s_i 2^-15
(M = M_k, the free final response of eq 2.7, over the plant states). The row has its own
Q format, an exponent E chosen from that step's coefficients (:func:`row_format`): the
largest E with sum_i |c_i| <= 2^31 - 1, where c_i = round(a_i 2^E) is an int32 stored as an
int16 high half h_i = floor(c_i / 2^16) and a uint16 low half l_i = c_i - 2^16 h_i.

The C computes, exactly in integers (every product is int16 x int16 or uint16 x int16, so
it fits int32; see :data:`C_ROW`)::

    z_C = sum_i h_i x_i + floor(sum_i l_i x_i / 2^16) = floor(sum_i c_i x_i / 2^16)

(the floor is taken of a biased, non-negative sum, so no negative number is shifted), an
int32 since |sum c_i x_i| <= (2^31 - 1) 2^15. A candidate holds when L <= z_C <= U,
with, for a window [lo, hi] of z and P plant states (:func:`window`):

    L = ceil(lo 2^(E-16) + P/4),      U = floor(hi 2^(E-16) - P/4) - 1.

**The bound (exact, in rationals).** Let S = sum_i c_i x_i = 2^E z + e with
e = sum_i (c_i - a_i 2^E) x_i; |c_i - a_i 2^E| <= 1/2 and |x_i| <= 2^15 give
|e| <= P 2^14. Then

* z_C >= L means S >= 2^16 L >= lo 2^E + P 2^14, so 2^E z = S - e >= lo 2^E: z >= lo;
* z_C <= U means S < 2^16 (U + 1) <= hi 2^E - P 2^14, so 2^E z < hi 2^E: z < hi.

So a candidate the C finds feasible is feasible at the state it was given, with no
slack: whatever the law picks meets the final box from that state. Conversely, with the
row's unit u = 2^(16-E) (one step of z_C, in the units of z), every z with
lo + (P/2 + 1) u <= z <= hi - (P/2 + 1) u passes both tests (S >= 2^E z - P 2^14 >=
2^16 (L) when z >= lo + (P/2 + 1) u, likewise above): the C can only answer "not
feasible" within (P/2 + 1) u of a window's edge (:func:`sure_margin`). The exponent makes
sum |a_i| 2^E close to 2^31, so u is about 2^-30 of the row's largest |z|: 2.3e-7 rad/s
on the ω row of examples/onboard_micro.pzs against its ±1 rad/s window. The window ends
are converted with Python's exact rationals (:class:`fractions.Fraction` of the stored
floats), the coefficients likewise, so the proof holds for the numbers in the tables.
tests/test_codegen_q15.py checks both implications against exact rationals (hypothesis).

**What "the state it was given" means.** The bound is over the int16 state x. Rounding a
physical state to int16 (half an LSB, s_i / 2^16) is the caller's measurement of it, as
an estimate's error is: the law is exact at that measurement, and a plan it returns
misses the final box from the true state by at most the half LSB's effect on the final
rows, sum_i |M_ri| s_i / 2^16 (certificate.json ``q15``, ``input_half_lsb``). The
exactness check therefore draws its points on the int16 grid (:func:`on_grid`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

ONE = 1 << 15  # x_phys = x * scale / 2^15
INT32_MAX = (1 << 31) - 1

#: the C of one row's z_C (pzc_scan of pzc.codegen.emit_c): ``m`` the row's first
#: coefficient, the sum of the low halves biased by PZC_PLANT * 2^31 (>= 0) before the shift
C_ROW = """        int32_t high = 0;
        int64_t low = PZC_LOW_BIAS;  /* PZC_PLANT * 2^31: the sum stays >= 0, the shift is a floor */
        for (i = 0; i < PZC_PLANT; ++i) {
            high += (int32_t)pzc_map_high[m + i] * x[i];
            low += (int32_t)pzc_map_low[m + i] * x[i];
        }
        z[r] = high + (int32_t)(low >> 16) - (int32_t)(PZC_LOW_BIAS >> 16);"""


@dataclass(frozen=True)
class RowFormat:
    """One final row of one decision step in its own Q format: z ~ z_C 2^(16 - exponent)."""

    exponent: int
    coefficients: tuple[int, ...]  # c_i = round(a_i 2^E), int32

    @property
    def high(self) -> list[int]:
        return [c >> 16 for c in self.coefficients]

    @property
    def low(self) -> list[int]:
        return [c & 0xFFFF for c in self.coefficients]

    @property
    def unit(self) -> float:
        """One step of z_C in the units of z: u = 2^(16 - E)."""
        return math.ldexp(1.0, 16 - self.exponent)


def _per_lsb(m_row, scales) -> list[Fraction]:
    """a_i = M_ri s_i 2^-15 exactly (the stored floats as rationals)."""
    return [Fraction(float(m)) * Fraction(float(s)) / ONE for m, s in zip(m_row, scales)]


def _coefficients(a: list[Fraction], exponent: int) -> tuple[int, ...]:
    f = Fraction(2) ** exponent
    return tuple(round(v * f) for v in a)  # Fraction rounds half to even: |error| <= 1/2


def row_format(m_row, scales) -> RowFormat:
    """The largest exponent E with sum |round(a_i 2^E)| <= 2^31 - 1 (a zero row: E = 46,
    where a unit row would sit)."""
    a = _per_lsb(m_row, scales)
    total = sum(abs(v) for v in a)
    if total == 0:
        return RowFormat(46, tuple(0 for _ in a))
    fits = (lambda e: sum(abs(c) for c in _coefficients(a, e)) <= INT32_MAX)
    exponent = math.floor(math.log2(INT32_MAX) - math.log2(total))
    while not fits(exponent):
        exponent -= 1
    while fits(exponent + 1):
        exponent += 1
    return RowFormat(exponent, _coefficients(a, exponent))


def step_formats(Mk_plant: np.ndarray, scales) -> list[RowFormat]:
    """The formats of every final row of one step (``Mk_plant``: R x P, plant columns)."""
    return [row_format(row, scales) for row in Mk_plant]


def window(lo: float, hi: float, fmt: RowFormat, plant: int) -> tuple[int, int]:
    """(L, U) of the window [lo, hi] (module docstring), clipped to +-(2^31 - 1); an
    infinite end is no bound."""
    f = Fraction(2) ** (fmt.exponent - 16)
    quarter = Fraction(plant, 4)
    L = -INT32_MAX if not math.isfinite(lo) else math.ceil(Fraction(float(lo)) * f + quarter)
    U = INT32_MAX if not math.isfinite(hi) else math.floor(Fraction(float(hi)) * f - quarter) - 1
    clip = (lambda v: max(-INT32_MAX, min(INT32_MAX, v)))
    return clip(L), clip(U)


def z_c(fmt: RowFormat, x) -> int:
    """z_C as the C computes it (:data:`C_ROW`), in Python integers."""
    plant = len(fmt.coefficients)
    bias = plant << 31
    high = sum(h * int(v) for h, v in zip(fmt.high, x))
    low = bias + sum(lo * int(v) for lo, v in zip(fmt.low, x))
    return high + (low >> 16) - (bias >> 16)


def sure_margin(fmt: RowFormat, plant: int) -> float:
    """(P/2 + 1) u: within this of a window's ends the C may answer "not feasible"."""
    return (plant / 2 + 1) * fmt.unit


def rounding(Mk: np.ndarray, scales, plant: int) -> np.ndarray:
    """(R,) per final row of step k, twice the :func:`sure_margin` (pzc.codegen.law shrinks
    the stored windows by it and the tube counts a window sure 2x it inside its ends; the
    C's own shrink from those windows, :func:`window`, is inside that), slightly enlarged
    for the float rounding of the shrunk window ends."""
    fmts = step_formats(Mk[:, :plant], scales[:plant])
    return np.array([2 * sure_margin(f, plant) * (1 + 2.0 ** -16) for f in fmts])


def input_half_lsb(Mk_plant: np.ndarray, scales) -> np.ndarray:
    """(R,) the most half an LSB of each plant state moves each final row: sum_i |M_ri|
    s_i / 2^16."""
    return np.abs(Mk_plant) @ (np.asarray(scales, float) / (2 * ONE))


def encode(x: np.ndarray, scales) -> np.ndarray:
    """The int16 state of physical states ``x`` (..., nx): round(x 2^15 / s), saturated."""
    return np.clip(np.round(np.asarray(x, float) / scales * ONE), -ONE, ONE - 1).astype(int)


def decode(q: np.ndarray, scales) -> np.ndarray:
    return np.asarray(q, float) * scales / ONE


def on_grid(law, pts: list, scales, reach: int = 3) -> tuple[list, list]:
    """The verification points of a q15 law on its int16 grid, and the indices of ``pts``
    they come from: each (k, x) replaced by the decoded int16 state nearest to x (fewest
    LSBs away) whose free final response lies in a box of step k's tube after the same
    level (the boxes the law is exact over), searched among the grid points within
    ``reach`` LSBs of x's rounding, the node entry rounded as it is. A point without such
    a neighbour is dropped (none is at onboard_micro's box corners)."""
    out, kept = [], []
    P = law.box.plant
    offsets = np.array(list(np.ndindex(*(2 * reach + 1,) * P))) - reach
    order = np.argsort(np.abs(offsets).sum(axis=1), kind="stable")
    offsets = offsets[order]
    for n, (k, x) in enumerate(pts):
        prev = law.prev_mode(x)
        boxes = [b for b in law.tube[k] if b.prev == prev] if k < len(law.tube) else []
        q = encode(x, scales)
        cand = np.tile(q, (len(offsets), 1))
        cand[:, :P] += offsets
        cand[:, :P] = np.clip(cand[:, :P], -ONE, ONE - 1)
        xs = decode(cand, scales)
        z = xs @ law.M[k].T
        inside = np.zeros(len(cand), bool)
        for b in boxes:
            inside |= np.all((z >= b.lo) & (z <= b.hi), axis=1)
        if not boxes:
            inside[:] = True
        hits = np.flatnonzero(inside)
        if hits.size:  # the offsets are in order of their LSBs away
            out.append((k, xs[hits[0]]))
            kept.append(n)
    return out, kept
