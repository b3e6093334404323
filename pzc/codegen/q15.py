"""The integer arithmetic of a ``--format q15`` law, and the bound that makes it safe.

The law reads the state as int16: x_phys,i = x_i * s_i / 2^15 (s the per-entry scale of
``certificate.json`` ``state_scale``, |x_i| <= 2^15). Each final row r of a decision step
k is the linear form z_r = sum_i M_ri x_phys,i = sum_i a_i x_i, a_i = M_ri s_i 2^-15
(M = M_k, the free final response of eq 2.7, over the plant states). The row has its own
Q format, a rational factor F chosen from that step's coefficients (:func:`step_formats`):
c_i = round(a_i F) is an int32, stored as an int16 high half h_i = floor(c_i / 2^16) and a
uint16 low half l_i = c_i - 2^16 h_i, and F is at most :func:`largest_factor`, so that
sum_i |c_i| <= 2^31 - 1. F_r = 2^16 K / tol_r with one K per step: a step of z_C is the
same share of every row's tolerance, so the fallback compares violations without weights.

The C computes, exactly in integers (every product is int16 x int16 or uint16 x int16, so
it fits int32; see :data:`C_ROW`)::

    z_C = sum_i h_i x_i + floor(sum_i l_i x_i / 2^16) = floor(sum_i c_i x_i / 2^16)

(the floor is taken of a biased, non-negative sum, so no negative number is shifted), an
int32 since |sum c_i x_i| <= (2^31 - 1) 2^15. A candidate holds when L <= z_C <= U,
with, for a window [lo, hi] of z and P plant states (:func:`window`):

    L = ceil(lo F / 2^16 + P/4),      U = floor(hi F / 2^16 - P/4) - 1.

**The bound (exact, in rationals).** Let S = sum_i c_i x_i = F z + e with
e = sum_i (c_i - a_i F) x_i; |c_i - a_i F| <= 1/2 and |x_i| <= 2^15 give |e| <= P 2^14.
Then

* z_C >= L means S >= 2^16 L >= lo F + P 2^14, so F z = S - e >= lo F: z >= lo;
* z_C <= U means S < 2^16 (U + 1) <= hi F - P 2^14, so F z < hi F: z < hi.

So a candidate the C finds feasible is feasible at the state it was given, with no
slack: whatever the law picks meets the final box from that state. Conversely, with the
row's unit u = 2^16 / F (one step of z_C, in the units of z), every z with
lo + (P/2 + 1) u <= z <= hi - (P/2 + 1) u passes both tests (then S >= F z - P 2^14 >=
lo F + P 2^14 + 2^16 > 2^16 L, and likewise above): the C can only answer "not feasible"
within (P/2 + 1) u of a window's end (:func:`sure_margin`). F makes sum |a_i| F close to
2^31 on the row that limits K, so u is about 2^-30 of the largest |z| over the tolerance:
on examples/onboard_micro.pzs 2.3e-10 rad and 4.8e-7 rad/s against windows of ±0.001 rad
and ±1 rad/s. The window ends, the coefficients and F are exact rationals
(:class:`fractions.Fraction` of the stored floats), so the proof holds for the numbers in
the tables. tests/test_codegen_q15.py checks both implications against exact rationals
(hypothesis) and the compiled C against these integers.

**What "the state it was given" means.** The bound is over the int16 state x. Rounding a
physical state to int16 (half an LSB, s_i / 2^16) is the caller's measurement of it, as
an estimate's error is: the law is exact at that reading, and a plan it returns misses
the final box from the true state by at most the half LSB's effect on the final rows,
sum_i |M_ri| s_i / 2^16 (certificate.json ``q15``, ``input_half_lsb``). The exactness
check therefore draws its points on the int16 grid (:func:`on_grid`), and the law's tube
holds the readings of its closed loop (:func:`read_as_given`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Optional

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
    """One final row of one decision step in its own Q format: z ~ z_C 2^16 / factor."""

    factor: Fraction  # F: c_i = round(a_i F)
    coefficients: tuple[int, ...]  # int32

    @property
    def high(self) -> list[int]:
        return [c >> 16 for c in self.coefficients]

    @property
    def low(self) -> list[int]:
        return [c & 0xFFFF for c in self.coefficients]

    @property
    def unit(self) -> float:
        """One step of z_C in the units of z: u = 2^16 / F."""
        return float(Fraction(1 << 16) / self.factor)


def _per_lsb(m_row, scales) -> list[Fraction]:
    """a_i = M_ri s_i 2^-15 exactly (the stored floats as rationals)."""
    return [Fraction(float(m)) * Fraction(float(s)) / ONE for m, s in zip(m_row, scales)]


def largest_factor(m_row, scales) -> Optional[Fraction]:
    """(2^31 - 1 - P) / sum_i |a_i|: any F up to it keeps sum_i |round(a_i F)| <= 2^31 - 1
    (each rounding adds at most 1/2); None for a zero row (any F fits)."""
    total = sum(abs(v) for v in _per_lsb(m_row, scales))
    return None if total == 0 else (INT32_MAX - len(m_row)) / total


def row_format(m_row, scales, factor: Fraction) -> RowFormat:
    """The row at factor F (at most :func:`largest_factor`)."""
    return RowFormat(factor, tuple(round(v * factor) for v in _per_lsb(m_row, scales)))


def step_formats(Mk_plant: np.ndarray, scales, tolerance) -> list[RowFormat]:
    """The formats of every final row of one step (``Mk_plant``: R x P, plant columns),
    with one step of z_C the same share 1/K of each row's ``tolerance`` (the half width
    of its final window): F_r = 2^16 K / tol_r, K the largest that every row fits
    (:func:`largest_factor`). A violation of a window is then in units of the tolerance
    on every row, as the fallback compares them."""
    tol = [Fraction(float(t)) for t in tolerance]
    fits = [largest_factor(row, scales) for row in Mk_plant]
    K = min((f * t / (1 << 16) for f, t in zip(fits, tol) if f is not None), default=Fraction(1 << 20))
    return [row_format(row, scales, Fraction(1 << 16) * K / t) for row, t in zip(Mk_plant, tol)]


def window(lo: float, hi: float, fmt: RowFormat, plant: int) -> tuple[int, int]:
    """(L, U) of the window [lo, hi] (module docstring), clipped to +-(2^31 - 1); an
    infinite end is no bound."""
    f = fmt.factor / (1 << 16)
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


def rounding(Mk: np.ndarray, scales, plant: int, tolerance) -> np.ndarray:
    """(R,) per final row of step k, twice the :func:`sure_margin` (pzc.codegen.law shrinks
    the stored windows by it and the tube counts a window sure 2x it inside its ends; the
    C's own shrink from those windows, :func:`window`, is inside that), slightly enlarged
    for the float rounding of the shrunk window ends."""
    fmts = step_formats(Mk[:, :plant], scales[:plant], tolerance)
    return np.array([2 * sure_margin(f, plant) * (1 + 2.0 ** -16) for f in fmts])


def input_half_lsb(Mk_plant: np.ndarray, scales) -> np.ndarray:
    """(R,) the most half an LSB of each plant state moves each final row: sum_i |M_ri|
    s_i / 2^16."""
    return np.abs(Mk_plant) @ (np.asarray(scales, float) / (2 * ONE))


def half_lsb(scales, plant: int) -> np.ndarray:
    """(P,) half an LSB of each plant state, s_i / 2^16 (the emitter's scale, 32768/32767
    times the magnitude ``scales``)."""
    s = np.asarray(scales, float)[:plant]
    return np.where(s > 0, s, 1.0) * (32768.0 / 32767.0) / (2 * ONE)


def read_as_given(box, scales, A: np.ndarray):
    """The family box widened so that the law's tube holds the int16 states it is given,
    not only the true ones (``scales``: magnitudes at least the law's, so the widening is
    at least its half LSB h). A state of the box reads as one within h of it, so the box
    grows by h per plant state. In the closed loop the law decides from x + e (|e| <= h)
    while the plant moves from x, so the next true state is A x + B u = A (x + e) + B u -
    A e, and it is read with another e': the per-step margin grows by |A| h + h, which
    |M_(k+1)| turns into at least |M_k| h + |M_(k+1)| h on the free final response
    (M_k = M_(k+1) A, eq 2.7). A family without a margin keeps none: its law serves the
    widened box at every step."""
    from dataclasses import replace

    P = box.plant
    h = half_lsb(scales, P)
    lo, hi = box.lo.copy(), box.hi.copy()
    lo[:P], hi[:P] = lo[:P] - h, hi[:P] + h
    margin = None
    if box.margin is not None:
        margin = box.margin.copy()
        margin[:P] = margin[:P] + np.abs(A) @ h + h
    return replace(box, lo=lo, hi=hi, margin=margin)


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
        z = xs[:, :law.M[k].shape[1]] @ law.M[k].T  # the charge-limit entries after the box have no row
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


def certificate_part(law, scales) -> dict:
    """certificate.json ``q15``: per final line, over the decision steps, the largest unit
    u of its rows' Q formats, the proved margin (P/2 + 1) u within which the law may answer
    "not feasible" near a window's end, and ``input_half_lsb``, the most half an LSB of the
    plant states moves that final signal (the reading's effect: a plan from the int16
    state misses the final box from the true state by at most it), with its share of the
    line's tolerance."""
    P = law.box.plant
    ks = sorted({k for k, _ in law.tables})
    units = np.array([[f.unit for f in step_formats(law.M[k][:, :P], scales[:P], law.tolerance)] for k in ks])
    lsb = np.array([input_half_lsb(law.M[k][:, :P], scales[:P]) for k in ks])
    tol = law.tolerance
    out = {}
    for r, row in enumerate(law.rows):
        name = law.box.names[int(row)]
        item = {"unit": float(units[:, r].max()), "margin": float(units[:, r].max() * (P / 2 + 1)),
                "input_half_lsb": float(lsb[:, r].max())}
        item["input_half_lsb_share_of_tolerance"] = float(lsb[:, r].max() / tol[r])
        out[name] = item
    return {"arithmetic": "exact integers at the int16 state, each final row in its own Q format "
                          "(pzc.codegen.q15)", "rows": out}
