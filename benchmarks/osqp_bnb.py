"""The exact branch and bound over OSQP relaxations (``--backend osqp`` on
``minimize error``, pzc/solvers/osqp_bnb.py) against exact enumeration.

A fixed seeded set: random two-level tasks (Table 2.1 leg, N = 10..17) and three-level
tasks (off/mid/on, N = 7..10) built like tests/test_error_objective.py's
``random_error_task`` (theta a target only with weight 1, k/J or 5e4; omega a target,
boxed half the time; a charge limit 40 % of the time), plus examples/error.pzs
``settle``, ``settle_box`` and ``recovery`` (Case-1 levels). The B&B runs on the
relaxation the osqp back end picks (edge flow for several levels with a charge limit). Per task: the B&B's solve time, nodes, QP solves and ADMM
iterations per node; ``enumerate``'s solve time; the time ratio B&B / enumerate; and
agreement of the two optima (rel 1e-9). The same tasks also go to ``--backend highs``,
the outer approximation of pzc/solvers/highs_oa.py (HiGHS MILPs with tangent cuts, on
the default lowering that back end receives): its time, rounds, cuts and time ratio
OA / enumerate, and its agreement with enumerate. Lowering is not timed (the same IR
for all would be unfair to enumerate, which needs none).

    python benchmarks/osqp_bnb.py            # 16 + 8 random tasks + 3 examples
    python benchmarks/osqp_bnb.py --quick    # 3 + 2 random tasks + settle (seconds)
    python benchmarks/osqp_bnb.py --json out.json

The exit status is 1 when the exact solvers disagree.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for p in (str(ROOT), str(ROOT / "tests")):
    if p not in sys.path:
        sys.path.insert(0, p)

from brute import error_task  # noqa: E402

def random_task(seed: int, three: bool, steps: int):
    return error_task(np.random.default_rng(1000 + seed), steps, three, name=f"s{seed}")


def task_set(quick: bool):
    import pzc

    two = [(f"two{i:02d}(N={10 + i % 8})", random_task(i, False, 10 + i % 8))
           for i in range(3 if quick else 16)]
    three = [(f"three{i:02d}(N={7 + i % 4})", random_task(100 + i, True, 7 + i % 4))
             for i in range(2 if quick else 8)]
    spec = pzc.load(ROOT / "examples" / "error.pzs")
    examples = [(f"error.pzs:{t}", pzc.pipeline.build(spec, t).switched)
                for t in (("settle",) if quick else ("settle", "settle_box", "recovery"))]
    return two + three + examples


def run(name: str, task, time_limit: float) -> dict:
    from pzc.solvers import SolveOptions
    from pzc.solvers.enumerate import EnumerateBackend
    from pzc.solvers.osqp_bnb import edge_flow_pays, solve_bnb
    from pzc.lower import LoweringOptions, lower

    # the relaxation the pipeline lowers for the osqp branch and bound (pzc.pipeline), untimed
    ir = lower(task, LoweringOptions(transitions="edgeflow" if edge_flow_pays(task) else None)).ir
    t0 = time.perf_counter()
    b = solve_bnb(ir, task, SolveOptions(time_limit=time_limit))
    t_bnb = time.perf_counter() - t0
    t0 = time.perf_counter()
    e = EnumerateBackend().solve(None, task, SolveOptions())
    t_enum = time.perf_counter() - t0
    oa, t_oa = run_oa(task, time_limit)
    info = b.info
    return {"task": name, "steps": task.steps, "levels": len(task.modes),
            "limit": task.charge_limit, "bnb_status": b.status.value, "enum_status": e.status.value,
            "bnb_objective": b.objective, "enum_objective": e.objective,
            "agrees": bool(_agree(b.status.value, b.objective, e)
                           and _agree(oa["oa_status"], oa["oa_objective"], e)),
            "bnb_s": t_bnb, "enum_s": t_enum, "ratio": t_bnb / max(t_enum, 1e-9),
            "nodes": b.nodes, "qp_solves": info.get("qp_solves"),
            "admm_per_node": info.get("admm_iterations", 0) / max(1, b.nodes or 1),
            "incumbents": info.get("incumbents"), **oa, "oa_s": t_oa,
            "oa_ratio": t_oa / max(t_enum, 1e-9)}


def _agree(status: str, objective, e) -> bool:
    """Same status as enumerate and, when solved, the same optimum (rel 1e-9)."""
    if status == e.status.value == "infeasible":
        return True
    return (objective is not None and e.objective is not None
            and abs(objective - e.objective) <= 1e-9 * max(abs(e.objective), 1e-300))


def run_oa(task, time_limit: float) -> tuple[dict, float]:
    """The highs back end (outer approximation) on the default lowering, timed."""
    from pzc.solvers import SolveOptions
    from pzc.solvers.highs import HighsBackend
    from pzc.lower import lower

    ir = lower(task).ir
    t0 = time.perf_counter()
    sol = HighsBackend().solve(ir, task, SolveOptions(time_limit=time_limit))
    t_oa = time.perf_counter() - t0
    obj = None if sol.objective is None else sol.objective * ir.scaling.obj_scale
    return {"oa_status": sol.status.value, "oa_objective": obj,
            "rounds": sol.info.get("rounds"), "cuts": sol.info.get("cuts")}, t_oa


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--time-limit", type=float, default=120.0, help="per B&B solve, s")
    ap.add_argument("--json", help="write the records to this file")
    args = ap.parse_args(argv)
    records = [run(name, task, args.time_limit) for name, task in task_set(args.quick)]
    head = f"{'task':<22}{'N':>3}{'L':>3}{'lim':>4}  {'status':<9}{'objective':>14}" \
           f"{'bnb s':>9}{'enum s':>9}{'ratio':>9}{'nodes':>8}{'admm/node':>10}" \
           f"{'oa s':>9}{'oa ratio':>9}{'rounds':>7}{'cuts':>6}  agree"
    print(head)
    for r in records:
        obj = r["bnb_objective"]
        print(f"{r['task']:<22}{r['steps']:>3}{r['levels']:>3}{str(r['limit'] or '-'):>4}  "
              f"{r['bnb_status']:<9}{(f'{obj:.6g}' if obj is not None else '-'):>14}"
              f"{r['bnb_s']:>9.3f}{r['enum_s']:>9.3f}{r['ratio']:>9.1f}{r['nodes'] or 0:>8}"
              f"{r['admm_per_node']:>10.0f}{r['oa_s']:>9.3f}{r['oa_ratio']:>9.1f}"
              f"{r['rounds'] or 0:>7}{r['cuts'] or 0:>6}  {'yes' if r['agrees'] else 'NO'}")
    bnb_total = sum(r["bnb_s"] for r in records)
    enum_total = sum(r["enum_s"] for r in records)
    oa_total = sum(r["oa_s"] for r in records)
    nodes = [r["nodes"] or 0 for r in records]
    summary = {"tasks": len(records), "disagreements": sum(not r["agrees"] for r in records),
               "bnb_s": bnb_total, "enum_s": enum_total, "ratio": bnb_total / max(enum_total, 1e-9),
               "median_ratio": float(np.median([r["ratio"] for r in records])),
               "nodes_median": float(np.median(nodes)), "nodes_max": int(max(nodes)),
               "oa_s": oa_total, "oa_ratio": oa_total / max(enum_total, 1e-9),
               "oa_median_ratio": float(np.median([r["oa_ratio"] for r in records])),
               "oa_rounds_max": int(max(r["rounds"] or 0 for r in records))}
    print(f"total: B&B {bnb_total:.2f} s, enumerate {enum_total:.2f} s, ratio {summary['ratio']:.1f} "
          f"(median per task {summary['median_ratio']:.1f}); nodes median {summary['nodes_median']:.0f}, "
          f"max {summary['nodes_max']}; disagreements {summary['disagreements']}")
    print(f"outer approximation (highs): {oa_total:.2f} s, ratio to enumerate "
          f"{summary['oa_ratio']:.1f} (median per task {summary['oa_median_ratio']:.1f}); "
          f"rounds max {summary['oa_rounds_max']}")
    out = {"records": records, "summary": summary, "disagreements": summary["disagreements"]}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    sys.exit(1 if main()["disagreements"] else 0)
