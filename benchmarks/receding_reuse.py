"""Receding-horizon re-solves: rebuilding the remaining problem from text vs reusing
the compiled model (issue 4, item 4).

Both loops run the same closed loop (examples/receding.pzs, thesis 2.5.3) on the same
disturbed plant, one re-solve per step:

    text     edit the spec text (steps N-k, start at the measured signals, initial
             level, charges left), then loads + build + solve  (rebuild.TextStepSolver)
    reuse    the IR built once; per step new bounds on z[j] (j < k) and shifted final
             rows, then solve                          (resolve_ir.RowShiftSolver)

It checks that both take the same decision at every step and prints the median time
per re-solve of each and their ratio, in this one run.

The same comparison for a circuit with modes (thesis 3.3.5, examples/receding_recovery.pzs,
``--case modes``): both loops re-solve with the exact mode DP; they differ in where the
remaining problem comes from:

    text     the spec text edited (steps, start at the measured signals and the node
             voltages, initial mode, charges left), then loads + build (rebuild.TextStepSolver)
    reuse    the nominal task re-targeted with dataclasses.replace (resolve_dp.RetargetSolver)

    python benchmarks/receding_reuse.py              # both cases, +2 V and -4 V, 5 repeats
    python benchmarks/receding_reuse.py --quick      # fixed levels, +2 V, 1 repeat (smoke run)
    python benchmarks/receding_reuse.py --case modes --repeats 3
    python benchmarks/receding_reuse.py --cvxpy-parameters   # cvxpy: per-step canonicalisation vs DPP

``--cvxpy-parameters`` compares, on the fixed-level loop, the cvxpy back end building and
canonicalising a new problem at every re-solve (as before issue 13) with its parametric
problem (column and row bounds as ``cp.Parameter``, canonicalised once), HiGHS on the
same row shifts beside them; the "text" column is then "before" and "reuse" "after".
"""
from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "examples" / "receding.pzs"
MODE_SPEC = ROOT / "examples" / "receding_recovery.pzs"


def compare(loops, offsets, repeats: int) -> dict:
    """Run each offset ``repeats`` times with both step solvers; ``loops`` maps
    "text"/"reuse" to a function offset -> RecedingRun. Per-re-solve medians and their
    ratio, and whether both made the same decisions."""
    from pzc.analysis.receding import Disturbance

    rows, times = [], {"text": [], "reuse": []}
    for offset in offsets:
        dist = Disturbance(offset_V=offset)
        for _ in range(repeats):
            results = {name: loop(dist) for name, loop in loops.items()}
            for name, r in results.items():
                times[name] += r.solve_times
            same = bool(np.array_equal(results["text"].closed.levels, results["reuse"].closed.levels))
            rows.append({"offset_V": offset, "same_decisions": same,
                         "closed_final": results["reuse"].closed.final,
                         "fallbacks": results["reuse"].fallbacks,
                         "text_s": statistics.median(results["text"].solve_times),
                         "reuse_s": statistics.median(results["reuse"].solve_times)})
    text_s, reuse_s = statistics.median(times["text"]), statistics.median(times["reuse"])
    return {"rows": rows, "resolves": len(times["reuse"]), "text_s": text_s, "reuse_s": reuse_s,
            "ratio": text_s / reuse_s, "disagreements": sum(not r["same_decisions"] for r in rows)}


def run(offsets, repeats: int, backend: str = "highs") -> dict:
    """The fixed-level loop: text rebuild vs the reused compiled MILP."""
    import pzc
    from pzc.analysis.receding import run_receding, step_solver
    from pzc.analysis.receding.rebuild import TextStepSolver
    from pzc.solvers.quiet import fd_stdout_to_stderr

    compiled = pzc.build(pzc.load(SPEC))
    loops = {name: (lambda dist, make=make: run_receding(compiled, dist, solver=make(compiled, backend)))
             for name, make in (("text", TextStepSolver), ("reuse", step_solver))}
    with fd_stdout_to_stderr():  # HiGHS banners
        return compare(loops, offsets, repeats)


class _EveryStepCanonicalised:
    """The cvxpy back end as it was before parameters: every re-solve builds a new
    problem and cvxpy canonicalises it again (the structures it remembers are dropped
    before each solve)."""

    def __init__(self):
        from pzc.solvers import get_backend

        self.be = get_backend("cvxpy")

    def solve(self, ir, task, options):
        from pzc.solvers.cvxpy import forget_structures

        forget_structures()
        return self.be.solve(ir, task, options)


def run_cvxpy_parameters(offsets, repeats: int) -> dict:
    """The fixed-level loop on cvxpy: a new problem canonicalised at every re-solve
    ("text" column: before) against one DPP problem whose parameters change ("reuse":
    after), and HiGHS on the same row shifts as the reference of the same run."""
    import pzc
    from pzc.analysis.receding import run_receding
    from pzc.analysis.receding.resolve_ir import RowShiftSolver
    from pzc.solvers.quiet import fd_stdout_to_stderr

    compiled = pzc.build(pzc.load(SPEC))

    def before(c, _backend):
        solver = RowShiftSolver(c, "cvxpy")
        solver.be = _EveryStepCanonicalised()
        return solver

    loops = {name: (lambda dist, make=make: run_receding(compiled, dist, solver=make(compiled, "cvxpy")))
             for name, make in (("text", before), ("reuse", RowShiftSolver))}
    with fd_stdout_to_stderr():
        out = compare(loops, offsets, repeats)
        highs = [t for offset in offsets for _ in range(repeats) for t in run_receding(
            compiled, _disturbance(offset), solver=RowShiftSolver(compiled, "highs")).solve_times]
    out["highs_s"] = statistics.median(highs)
    return out


def _disturbance(offset: float):
    from pzc.analysis.receding import Disturbance

    return Disturbance(offset_V=offset)


def run_modes(offsets, repeats: int) -> dict:
    """The Case-2 loop: text rebuild vs the re-targeted task, both solved by the DP."""
    import pzc
    from pzc.analysis.receding import run_receding, step_solver
    from pzc.analysis.receding.rebuild import TextStepSolver

    compiled = pzc.build(pzc.load(MODE_SPEC))
    loops = {name: (lambda dist, make=make: run_receding(compiled, dist, solver=make(compiled)))
             for name, make in (("text", TextStepSolver), ("reuse", step_solver))}
    return compare(loops, offsets, repeats)


def _print(title: str, out: dict) -> None:
    print(title)
    print(f"{'offset':>8} {'same':>5} {'fallbacks':>12} {'text ms':>9} {'reuse ms':>9}")
    for r in out["rows"]:
        print(f"{r['offset_V']:>+7g}V {str(r['same_decisions']):>5} {len(r['fallbacks']):>12} "
              f"{1e3 * r['text_s']:>9.2f} {1e3 * r['reuse_s']:>9.2f}")
    print(f"median per re-solve: text {1e3 * out['text_s']:.2f} ms, reuse {1e3 * out['reuse_s']:.2f} ms, "
          f"ratio text/reuse {out['ratio']:.1f}x; decisions differ in {out['disagreements']} run(s)")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one offset, one repeat")
    ap.add_argument("--repeats", type=int, default=None)
    from pzc.analysis.choose import ir_exact_backends

    ap.add_argument("--backend", default="highs", choices=ir_exact_backends())
    ap.add_argument("--cvxpy-parameters", action="store_true",
                    help="instead: the fixed-level loop on cvxpy, a problem canonicalised per "
                    "re-solve (before) vs one DPP problem with parameters (after), HiGHS beside")
    ap.add_argument("--case", choices=["levels", "modes", "both"], default=None,
                    help="fixed levels (receding.pzs), modes (receding_recovery.pzs) or both "
                    "(default: both; levels with --quick)")
    args = ap.parse_args(argv)
    offsets = [2.0] if args.quick else [2.0, -4.0]
    repeats = args.repeats or (1 if args.quick else 5)
    case = args.case or ("levels" if args.quick else "both")
    if args.cvxpy_parameters:
        out = run_cvxpy_parameters(offsets, repeats)
        _print(f"receding horizon on {SPEC.name}, cvxpy: canonicalised per re-solve (text column: "
               f"before) vs parameters (reuse column: after), {out['resolves']} re-solves", out)
        print(f"highs on the same row shifts: {1e3 * out['highs_s']:.2f} ms per re-solve; cvxpy "
              f"before/highs {out['text_s'] / out['highs_s']:.2f}x, after/highs "
              f"{out['reuse_s'] / out['highs_s']:.2f}x")
        return out
    out = {"disagreements": 0}
    if case in ("levels", "both"):
        out = run(offsets, repeats, args.backend)
        _print(f"receding horizon on {SPEC.name}, back end {args.backend}, "
               f"{out['resolves']} re-solves", out)
    if case in ("modes", "both"):
        modes = run_modes(offsets, repeats)
        _print(f"receding horizon on {MODE_SPEC.name} (modes), exact mode DP, "
               f"{modes['resolves']} re-solves", modes)
        out = dict(out, modes=modes, disagreements=out["disagreements"] + modes["disagreements"])
    return out


if __name__ == "__main__":
    sys.exit(0 if main()["disagreements"] == 0 else 1)
