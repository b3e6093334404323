"""Calibration of ``--backend auto`` (pzc/solvers/choose.py): the exact search against
the MILP on a grid, the fitted cost of each and their crossover.

Two grids, both on level circuits (thesis Case 1), where the choice is a threshold on a
predicted count (``pzc.solvers.choose.predicted_work``):

    energy   the section 4.4 joint of benchmarks/onoff_scaling.py, Tf = 8 ms, 0.12 rad,
             loose and tight boxes, N = 12 ... 40: the legal paths in the larger half
             of the meet-in-the-middle split (2^(N/2) on the on-off circuit)
    error    examples/error.pzs `settle` (Table 2.1 leg, least weighted final error)
             without its charge limit, N = 8 ... 24: the head-tail pairs of the
             exhaustive join

Each instance is solved by ``enumerate`` and by ``highs`` through the pipeline (same
optimum checked, rel 1e-6), and solved times are fitted as log t = a + b log W per back
end; the crossover W* (where the two fits meet) is printed beside the constant in
pzc/solvers/choose.py, with each instance's choice under that constant and its regret
(time of the chosen back end over the faster one). Circuits with a continuous state
are not a threshold (the circuit DP runs first within the certificate's budget):
``--circuits`` times both on the example circuit tasks for the record.

    python benchmarks/auto_choice.py                 # both grids (~2 min on 2 cores)
    python benchmarks/auto_choice.py --quick         # N <= 24 / 16 (seconds)
    python benchmarks/auto_choice.py --circuits      # plus the example circuits (~1 min)
    python benchmarks/auto_choice.py --json out.json
    python benchmarks/auto_choice.py --steps 12,16 --error-steps 8   # a smoke run
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))

ENERGY_STEPS = (12, 16, 20, 24, 28, 32, 36, 40)
ERROR_STEPS = (8, 12, 16, 20, 24)
CIRCUITS = (("table33.pzs", "recovery"), ("recovery_dynamic.pzs", "dynamic"),
            ("receding_recovery.pzs", "closed"), ("two_actuators.pzs", "coordinated"))
TIME_LIMIT_S = 60.0
REL_TOL = 1e-6


def energy_specs(steps) -> list[tuple[str, str]]:
    """(label, spec text) of the on-off study's instances (benchmarks/onoff_scaling.py)."""
    from onoff_scaling import Instance

    return [(f"energy N={n} {tol}", Instance(n, 0.12, tol).spec_text())
            for n in steps for tol in ("loose", "tight")]


def error_specs(steps) -> list[tuple[str, str]]:
    """examples/error.pzs `settle` alone, without its charge limit, at N steps of 0.1 ms."""
    text = (ROOT / "examples" / "error.pzs").read_text(encoding="utf-8")
    head = text[:text.index("# Table 2.1 leg, one pulse")]
    task = ("task settle {\n    actuator leg\n    circuit  onoff\n    sample   0.1 ms\n"
            "    steps    {N}\n    final    theta 0.3 rad\n    final    omega 0 rad/s\n"
            "    weight   theta 2.2857e6 s^-2\n    minimize error\n}\n")
    return [(f"error N={n}", head + task.replace("{N}", str(n))) for n in steps]


def solve_both(label: str, source: str) -> dict:
    """Both back ends on one instance: times, objectives, agreement, prediction."""
    import pzc.pipeline as api
    from pzc import certify
    from pzc.solvers import BackendRefused, SolveOptions
    from pzc.solvers.choose import choose, predicted_work

    compiled = api.build(api.loads(source))
    work = predicted_work(compiled.switched, certify.CERTIFICATE_MAX_EXPANDED)
    row = {"instance": label, "work": work.amount, "unit": work.unit,
           "auto": choose(compiled.switched, True, certify.CERTIFICATE_MAX_EXPANDED).backend}
    for backend in ("enumerate", "highs"):
        t0 = time.perf_counter()
        try:
            sol, _ = api.solve(compiled, backend, SolveOptions(time_limit=TIME_LIMIT_S))
            row[backend] = {"status": sol.status.value, "objective": sol.objective,
                            "s": time.perf_counter() - t0}
        except BackendRefused as exc:
            row[backend] = {"status": "refused", "objective": None, "s": time.perf_counter() - t0,
                            "message": str(exc).split(";")[0]}
    e, h = row["enumerate"], row["highs"]
    row["agree"] = (e["status"] == h["status"] == "optimal"
                    and abs(e["objective"] - h["objective"]) <= REL_TOL * max(abs(e["objective"]), 1e-300))
    return row


def fit(rows: list, backend: str) -> tuple[float, float]:
    """(a, b) of log t = a + b log W over the instances the back end proved."""
    pts = [(math.log(r["work"]), math.log(r[backend]["s"])) for r in rows
           if r[backend]["status"] == "optimal"]
    if len({x for x, _ in pts}) < 2:  # one size only: no slope to fit
        return float("nan"), float("nan")
    x, y = np.array(pts).T
    b, a = np.polyfit(x, y, 1)
    return float(a), float(b)


def crossover(fe: tuple, fh: tuple) -> float:
    """W where the two fitted lines meet (inf when enumerate's grows no faster)."""
    (ae, be), (ah, bh) = fe, fh
    if not be > bh:
        return float("inf")
    return math.exp((ah - ae) / (be - bh))


def summarise(name: str, rows: list, limit: int) -> dict:
    fe, fh = fit(rows, "enumerate"), fit(rows, "highs")
    w_star = crossover(fe, fh)
    regret = []
    for r in rows:
        times = {b: r[b]["s"] for b in ("enumerate", "highs") if r[b]["status"] == "optimal"}
        if times and r["auto"] in times:
            regret.append(times[r["auto"]] / min(times.values()))
    return {"grid": name, "enumerate_fit": fe, "highs_fit": fh, "crossover": w_star,
            "constant": limit, "worst_regret": max(regret, default=float("nan")),
            "sum_auto_s": sum(r[r["auto"]]["s"] for r in rows),
            "sum_highs_s": sum(r["highs"]["s"] for r in rows),
            "sum_enumerate_s": sum(r["enumerate"]["s"] for r in rows)}


def _fmt_s(run: dict) -> str:
    return f"{run['s']:.3f}" if run["status"] == "optimal" else f"{run['status']}"


def print_grid(rows: list, summary: dict) -> None:
    print(f"\n{summary['grid']} grid")
    print(f"{'instance':<22} {'predicted':>10} {'enumerate s':>12} {'highs s':>9} {'e/h':>7} "
          f"{'agree':>6} {'auto':>10}")
    for r in rows:
        e, h = r["enumerate"], r["highs"]
        ratio = (f"{e['s'] / h['s']:.2f}" if "optimal" == e["status"] == h["status"] else "-")
        print(f"{r['instance']:<22} {r['work']:>10.3g} {_fmt_s(e):>12} {_fmt_s(h):>9} {ratio:>7} "
              f"{str(r['agree']):>6} {r['auto']:>10}")
    (ae, be), (ah, bh) = summary["enumerate_fit"], summary["highs_fit"]
    print(f"fit log t = a + b log W: enumerate a = {ae:.3f}, b = {be:.3f} (t ~ {math.exp(ae):.3g}·W^{be:.2f} s); "
          f"highs a = {ah:.3f}, b = {bh:.3f}")
    w = summary["crossover"]
    print(f"crossover W* = {w:.3g} (2^{math.log2(w):.1f}); constant in pzc/solvers/choose.py: "
          f"{summary['constant']:,} (2^{math.log2(summary['constant']):.1f})" if math.isfinite(w) else
          f"no crossover on this grid (enumerate grows no faster); constant {summary['constant']:,}")
    print(f"sum of solve times: auto {summary['sum_auto_s']:.2f} s, highs {summary['sum_highs_s']:.2f} s, "
          f"enumerate {summary['sum_enumerate_s']:.2f} s; worst regret of auto "
          f"{summary['worst_regret']:.2f}x")


def circuits() -> list[dict]:
    """The example circuit tasks: the circuit DP alone vs highs (DP certificate + MILP)."""
    import pzc.pipeline as api
    from pzc.solvers import SolveOptions

    rows = []
    for path, task in CIRCUITS:
        compiled = api.build(api.load(ROOT / "examples" / path), task)
        row = {"instance": f"{path} {task}"}
        for backend in ("auto", "enumerate", "highs"):
            t0 = time.perf_counter()
            sol, _ = api.solve(compiled, backend, SolveOptions(time_limit=TIME_LIMIT_S))
            row[backend] = {"status": sol.status.value, "objective": sol.objective,
                            "s": time.perf_counter() - t0}
        rows.append(row)
    return rows


def print_circuits(rows: list) -> None:
    print("\ncircuits with a continuous state (auto runs the circuit DP first)")
    for row in rows:
        print(f"{row['instance']:<36} auto {row['auto']['s']:.3f} s, enumerate {row['enumerate']['s']:.3f} s, "
              f"highs {row['highs']['s']:.3f} s (DP certificate + MILP), objectives "
              f"{row['auto']['objective']:.6g} / {row['enumerate']['objective']:.6g} / "
              f"{row['highs']['objective']:.6g}")


def main(argv=None) -> dict:
    from pzc.solvers import choose
    from pzc.solvers.quiet import fd_stdout_to_stderr

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="N <= 24 (energy), N <= 16 (error)")
    ap.add_argument("--circuits", action="store_true", help="also the example circuit tasks")
    ap.add_argument("--steps", help="energy grid steps, comma-separated (default 12..40 by 4)")
    ap.add_argument("--error-steps", help="error grid steps, comma-separated (default 8..24 by 4)")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    e_steps = [n for n in ENERGY_STEPS if n <= 24] if args.quick else ENERGY_STEPS
    r_steps = [n for n in ERROR_STEPS if n <= 16] if args.quick else ERROR_STEPS
    if args.steps:
        e_steps = [int(n) for n in args.steps.split(",")]
    if args.error_steps:
        r_steps = [int(n) for n in args.error_steps.split(",")]
    out: dict = {"disagreements": 0}
    with fd_stdout_to_stderr():  # HiGHS banners
        grids = {"energy": [solve_both(*s) for s in energy_specs(e_steps)],
                 "error": [solve_both(*s) for s in error_specs(r_steps)]}
    for name, limit in (("energy", choose.MAX_HALF_PATHS), ("error", choose.MAX_PAIRS)):
        rows = grids[name]
        summary = summarise(name, rows, limit)
        print_grid(rows, summary)
        out[name] = {"rows": rows, "summary": summary}
        out["disagreements"] += sum(not r["agree"] for r in rows
                                    if "optimal" == r["enumerate"]["status"] == r["highs"]["status"])
    if args.circuits:
        with fd_stdout_to_stderr():
            out["circuits"] = circuits()
        print_circuits(out["circuits"])
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2, default=float), encoding="utf-8")
    return out


if __name__ == "__main__":
    sys.exit(0 if main()["disagreements"] == 0 else 1)
