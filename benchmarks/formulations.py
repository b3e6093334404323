"""Formulation comparison: transition and dynamics passes on the on-off study instances.

For each instance of benchmarks/onoff_scaling.py and each LoweringOptions variant

    transitions  edgeflow | pairwise
    dynamics     condensed | sparse
    scale        on (default) | off (with --scale-variants)

it builds the IR once and reports, using the highs back end:

    size        variables / rows / nonzeros of the IR
    lp_J        LP-relaxation bound: the same IR with every kind set to continuous
    root_gap    (optimum - lp) / optimum
    nodes       branch-and-bound nodes of the MILP
    solve_s     MILP solve time (same time limit for all)

and ratios of time and nodes to the default (edgeflow + condensed, scaled). The hand-
written reference of onoff_scaling.py is listed as a yardstick. HiGHS's branch and bound
varies a lot from instance to instance, so compare sums over many instances, not
single rows.

    python benchmarks/formulations.py                  # N = 20, 40, 80; both tolerances
    python benchmarks/formulations.py --quick          # N = 20, one angle, loose
    python benchmarks/formulations.py --steps 20,40,80,160,320 --scale-variants
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for p in (str(ROOT), str(ROOT / "benchmarks")):
    if p not in sys.path:
        sys.path.insert(0, p)

from onoff_scaling import ANGLES, REL_TOL, TOLERANCES, Instance, solve_reference  # noqa: E402

DEFAULT = ("edgeflow", "condensed", True)


def variants(scale_variants: bool) -> list[tuple[str, str, bool]]:
    out = [(t, d, True) for t in ("edgeflow", "pairwise") for d in ("condensed", "sparse")]
    if scale_variants:
        out += [(t, d, False) for t in ("edgeflow", "pairwise") for d in ("condensed", "sparse")]
    return out


def label(v) -> str:
    t, d, s = v
    return f"{t}/{d}" + ("" if s else "/unscaled")


def lp_relaxation(ir):
    """The IR with integrality dropped (every kind continuous; binaries keep [0, 1])."""
    return replace(ir, kinds=np.zeros_like(ir.kinds))


def measure(inst: Instance, variant, time_limit: float) -> dict:
    import pzc.pipeline as api
    from pzc.solvers import SolveOptions, get_backend
    from pzc.lower import LoweringOptions

    t, d, s = variant
    spec = api.loads(inst.spec_text())
    compiled = api.build(spec, None, LoweringOptions(transitions=t, dynamics=d, scale=s))
    ir = compiled.lowered.ir
    highs = get_backend("highs")
    options = SolveOptions(time_limit=time_limit)
    lp = highs.solve(lp_relaxation(ir), compiled.switched, options)
    lp_J = compiled.lowered.invert(lp).objective if lp.status.value == "optimal" else None
    mip, _ = api.solve(compiled, "highs", options)
    status = mip.status.value
    if status == "feasible" and "time limit" in mip.message:
        status = "timeout"
    opt = mip.objective if mip.status.has_solution else None
    gap = None
    if opt is not None and lp_J is not None and opt > 0:
        gap = (opt - lp_J) / opt
    return {"variant": label(variant), "status": status, "objective_J": opt, "lp_J": lp_J,
            "root_gap": gap, "nodes": mip.nodes, "solve_s": mip.solve_s,
            "lp_solve_s": lp.solve_s, "compile_s": compiled.compile_s,
            "n_vars": ir.n_vars, "n_rows": ir.n_rows, "nnz": int(ir.A.nnz)}


def run(insts, vs, time_limit, progress=None) -> list[dict]:
    records = []
    for i, inst in enumerate(insts):
        ref = solve_reference(inst, time_limit)
        rows = {label(v): measure(inst, v, time_limit) for v in vs}
        for r in rows.values():
            r["agrees"] = (r["objective_J"] is not None and ref.objective_J is not None
                           and abs(r["objective_J"] - ref.objective_J)
                           <= REL_TOL * max(ref.objective_J, 1e-12)) if ref.status == "optimal" \
                and r["status"] == "optimal" else None
        rec = {"name": inst.name, "N": inst.N, "tolerance": inst.tolerance,
               "reference": {"objective_J": ref.objective_J, "nodes": ref.nodes,
                             "solve_s": ref.solve_s, "status": ref.status},
               "variants": rows}
        records.append(rec)
        if progress:
            progress(i + 1, len(insts), rec)
    return records


def summarise(records, vs) -> list[dict]:
    """Per variant: totals over all instances and ratios to the default variant."""
    base = label(DEFAULT)
    tot_base_t = sum(r["variants"][base]["solve_s"] for r in records)
    tot_base_n = sum(r["variants"][base]["nodes"] or 0 for r in records)
    out = []
    for v in vs:
        name = label(v)
        rows = [r["variants"][name] for r in records]
        t = sum(x["solve_s"] for x in rows)
        n = sum(x["nodes"] or 0 for x in rows)
        gaps = [x["root_gap"] for x in rows if x["root_gap"] is not None]
        wins = sum(x["solve_s"] < r["variants"][base]["solve_s"] for x, r in zip(rows, records))
        out.append({"variant": name, "solve_s": t, "nodes": n,
                    "time_ratio": t / tot_base_t if tot_base_t else None,
                    "node_ratio": n / tot_base_n if tot_base_n else None,
                    "mean_root_gap": float(np.mean(gaps)) if gaps else None,
                    "faster_than_default": wins, "instances": len(rows),
                    "timeouts": sum(x["status"] == "timeout" for x in rows),
                    "disagree": sum(x["agrees"] is False for x in rows),
                    "size": f"{rows[-1]['n_vars']}x{rows[-1]['n_rows']}/{rows[-1]['nnz']}"})
    ref_t = sum(r["reference"]["solve_s"] for r in records)
    out.append({"variant": "reference (hand-written)", "solve_s": ref_t,
                "nodes": sum(r["reference"]["nodes"] or 0 for r in records),
                "time_ratio": ref_t / tot_base_t if tot_base_t else None,
                "node_ratio": (sum(r["reference"]["nodes"] or 0 for r in records) / tot_base_n
                               if tot_base_n else None),
                "mean_root_gap": None, "faster_than_default": sum(
                    r["reference"]["solve_s"] < r["variants"][base]["solve_s"] for r in records),
                "instances": len(records), "timeouts": 0, "disagree": 0, "size": "-"})
    return out


def print_tables(records, summary, vs, console) -> None:
    from rich.table import Table

    detail = Table(title="per instance: solve s / nodes / LP bound (J) / root gap")
    detail.add_column("instance")
    detail.add_column("ref s/nodes", justify="right")
    for v in vs:
        detail.add_column(label(v), justify="right")
    for r in records:
        cells = [f"{r['reference']['solve_s']:.2f}/{r['reference']['nodes']}"]
        for v in vs:
            x = r["variants"][label(v)]
            bad = "[red]DISAGREE " if x["agrees"] is False else ""
            lp = "-" if x["lp_J"] is None else f"{x['lp_J']:.3g}"
            gap = "-" if x["root_gap"] is None else f"{100 * x['root_gap']:.0f}%"
            cells.append(f"{bad}{x['solve_s']:.2f}/{x['nodes']}/{lp}/{gap}")
        detail.add_row(r["name"], *cells)
    console.print(detail)

    t = Table(title=f"totals over {len(records)} instances; ratios to {label(DEFAULT)}")
    for col in ("variant", "size (last inst.)", "solve s", "time ratio", "nodes", "node ratio",
                "mean root gap", "faster than default", "timeouts", "disagree"):
        t.add_column(col, justify="right")
    for s in summary:
        t.add_row(s["variant"], s["size"], f"{s['solve_s']:.2f}",
                  "-" if s["time_ratio"] is None else f"{s['time_ratio']:.2f}", str(s["nodes"]),
                  "-" if s["node_ratio"] is None else f"{s['node_ratio']:.2f}",
                  "-" if s["mean_root_gap"] is None else f"{100 * s['mean_root_gap']:.1f}%",
                  f"{s['faster_than_default']}/{s['instances']}", str(s["timeouts"]),
                  str(s["disagree"]))
    console.print(t)


def main(argv=None, console=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="N = 20, one angle, loose tolerance")
    p.add_argument("--steps", default="20,40,80")
    p.add_argument("--angles", default=None)
    p.add_argument("--tolerances", default=None)
    p.add_argument("--time-limit", type=float, default=60.0)
    p.add_argument("--scale-variants", action="store_true", help="also the unscaled IR")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    steps = tuple(int(s) for s in args.steps.split(","))
    angles = ANGLES
    tolerances = tuple(TOLERANCES)
    if args.quick:
        steps, angles, tolerances = (20,), (0.12,), ("loose",)
    if args.angles:
        angles = tuple(float(a) for a in args.angles.split(","))
    if args.tolerances:
        tolerances = tuple(args.tolerances.split(","))

    from rich.console import Console

    console = console or Console(width=220)
    vs = variants(args.scale_variants)
    insts = [Instance(N, a, t) for t in tolerances for N in steps for a in angles]
    solve_reference(Instance(20, 0.12, "loose"), 10)  # warm-up: imports, banner

    def progress(i, n, rec):
        ok = [x for x in rec["variants"].values() if x["agrees"] is not False] or [None]
        best = min(ok, key=lambda x: x["solve_s"]) if ok[0] else {"variant": "none agrees",
                                                                  "solve_s": float("nan")}
        console.print(f"[{i}/{n}] {rec['name']}: fastest {best['variant']} {best['solve_s']:.2f}s",
                      highlight=False)

    records = run(insts, vs, args.time_limit, progress)
    summary = summarise(records, vs)
    print_tables(records, summary, vs, console)
    # the unscaled IR is a diagnostic variant: its wrong optima (HiGHS tolerances against
    # objective coefficients of 4e-7 J) are a finding, not a failure of the script
    disagreements = sum(s["disagree"] for s in summary if "unscaled" not in s["variant"])
    unscaled = sum(s["disagree"] for s in summary if "unscaled" in s["variant"])
    if unscaled:
        console.print(f"unscaled IR: {unscaled} wrong optima (expected: see docs/performance.md)")
    out = {"records": records, "summary": summary, "disagreements": disagreements,
           "unscaled_disagreements": unscaled}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=str))
    return out


if __name__ == "__main__":
    sys.exit(1 if main()["disagreements"] else 0)
