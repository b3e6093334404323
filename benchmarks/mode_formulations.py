"""Formulation comparison for the dynamic (Case-2) automaton: MILP variants and the exact DP.

For each instance (the thesis section 3.3.4 task: seven modes w1..w7 on the Table 3.2
micro-actuator, final box 0.14 +- 0.001 rad / 0 +- 1 rad/s) and each LoweringOptions
variant

    transitions  pairwise (w[k-1,a] + w[k,b] <= 1) | edgeflow (time-expanded binary flows)
    products     naive (eq 3.19, M = Vmax, m = Vmin) | bigm (M, m from pzc.task.bounds)
                 | hull (disaggregated)

it lowers the task once and reports, using the highs back end:

    size        variables / rows / nonzeros of the IR
    lp          LP-relaxation bound: the same IR with every kind set to continuous
                (V for "maximize final us", J for "minimize energy")
    status      optimal (proven) | not proven (the time limit: incumbent and bound shown)
                | no incumbent (the time limit before any feasible solution)
    nodes       branch-and-bound nodes
    solve_s     MILP solve time (the same limit for every variant)

and the exact mode DP (pzc.solvers.dp_circuit, the enumerate back end): time to
the certified optimum (median of --dp-repeats warm calls, plus the first call), states
kept and expanded. Ratios are to the reference formulation (--reference, by default the
LoweringOptions default) measured in the same run. The DP is the certificate: every
MILP optimum is compared with it (rel 1e-6), and an unproven MILP's bound must not cut it
off; the exit status is 1 otherwise.

Instances (both objectives of section 3.3.4, horizon 2 ms):

    max_us      maximize final us, at most one closing of the supply switch (eq 3.20-3.21)
    energy      minimize energy drawn (C·Vs·(Vs - u(k-1)) per supplied step), no limit
    at Ts = 0.1 ms (N = 20, the thesis's) and Ts = 0.2 ms (N = 10, --coarse)

    python benchmarks/mode_formulations.py                 # both objectives, N = 20 and 10
    python benchmarks/mode_formulations.py --quick         # N = 8 only, 2 s limit
    python benchmarks/mode_formulations.py --time-limit 120 --instances max_us
    python benchmarks/mode_formulations.py --examples      # the DP alone on the example tasks

``--examples`` times only the exact DP on the circuit examples (EXAMPLE_TASKS: the
largest searches of examples/recovery_dynamic.pzs and examples/two_actuators.pzs),
median of --dp-repeats calls, wall and process CPU, with the states it expanded.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

#: the section 3.3.4 spec: task `dynamic` (max us, one closing) and `least_energy`
SPEC = ROOT / "examples" / "recovery_dynamic.pzs"

TRANSITIONS = ("pairwise", "edgeflow")
PRODUCTS = ("naive", "bigm", "hull")
REL_TOL = 1e-6


@dataclass(frozen=True)
class Instance:
    objective: str  # "max_us" | "energy"
    steps: int
    Ts: float

    @property
    def name(self) -> str:
        return f"{self.objective} N={self.steps} Ts={self.Ts * 1e3:g}ms"

    @property
    def unit(self) -> str:
        return "V" if self.objective == "max_us" else "nJ"

    def display(self, value):
        """Objective value in the table's unit (V, or nJ for energies in J)."""
        if value is None:
            return None
        return value if self.objective == "max_us" else value * 1e9

    def task(self):
        """The SwitchedTask, built through the language from the shipped example with this
        instance's sample time and number of steps."""
        import pzc

        text = SPEC.read_text(encoding="utf-8")
        text = text.replace("sample   0.1 ms", f"sample   {self.Ts * 1e3:g} ms")
        text = text.replace("horizon  2 ms", f"steps    {self.steps}")
        name = "dynamic" if self.objective == "max_us" else "least_energy"
        return pzc.build(pzc.loads(text, str(SPEC)), name).switched


def label(v) -> str:
    return f"{v[0]}/{v[1]}"


def variants() -> list[tuple[str, str]]:
    return [(t, p) for t in TRANSITIONS for p in PRODUCTS]


def default_variant() -> tuple[str, str]:
    from pzc.lower import LoweringOptions

    d = LoweringOptions().resolved()
    return d.transitions, d.products


def lp_relaxation(ir):
    """The IR with integrality dropped (every kind continuous; binaries keep [0, 1])."""
    return replace(ir, kinds=np.zeros_like(ir.kinds))


def measure_milp(inst: Instance, task, variant, time_limit: float) -> dict:
    from pzc.solvers import SolveOptions, get_backend
    from pzc.lower import LoweringOptions, lower

    t0 = time.perf_counter()
    lowered = lower(task, LoweringOptions(transitions=variant[0], products=variant[1]))
    compile_s = time.perf_counter() - t0
    ir = lowered.ir
    highs = get_backend("highs")
    lp = highs.solve(lp_relaxation(ir), task, SolveOptions(time_limit=time_limit))
    lp_val = lowered.invert(lp).objective if lp.status.value == "optimal" else None
    mip = lowered.invert(highs.solve(ir, task, SolveOptions(time_limit=time_limit)))
    status = mip.status.value
    if "time limit" in mip.message:  # with an incumbent (feasible) or without one (error)
        status = "not proven" if mip.status.has_solution else "no incumbent"
    obj = mip.objective if mip.status.has_solution else None
    bound = mip.bound
    return {"variant": label(variant), "status": status, "objective": obj, "bound": bound,
            "lp": lp_val, "nodes": mip.nodes, "solve_s": mip.solve_s, "lp_solve_s": lp.solve_s,
            "compile_s": compile_s, "n_vars": ir.n_vars, "n_rows": ir.n_rows,
            "nnz": int(ir.A.nnz)}


def measure_dp(task, repeats: int) -> dict:
    """The exact DP: first call, then the median of ``repeats`` further calls (each on a
    freshly built task, so no per-task cache carries over)."""
    from pzc.solvers.dp_circuit import solve_circuit

    times, cpu, sol = [], [], None
    for i in range(repeats + 1):
        t = task if i == 0 else replace(task)
        c0, w0 = time.process_time(), time.perf_counter()
        sol = solve_circuit(t)
        times.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return {"status": sol.status.value, "objective": sol.objective,
            "certified": bool(sol.info.get("certified")), "first_s": times[0],
            "solve_s": statistics.median(times[1:]) if repeats else times[0],
            "cpu_s": statistics.median(cpu[1:]) if repeats else cpu[0],
            "states": sol.info.get("states"), "expanded": sol.info.get("expanded"),
            "incumbent_from": sol.info.get("incumbent_from"),
            "sequence": None if sol.levels is None else [int(m) for m in sol.levels]}


EXAMPLE_TASKS = (("recovery_dynamic", "dynamic"), ("recovery_dynamic", "least_energy"),
                 ("two_actuators", "coordinated"), ("two_actuators", "hot_start"))


def run_examples(repeats: int, console) -> list[dict]:
    """measure_dp on each of EXAMPLE_TASKS, built from the example files."""
    import pzc.pipeline as api

    root = Path(__file__).resolve().parent.parent / "examples"
    rows = []
    for file, name in EXAMPLE_TASKS:
        spec = api.load(root / f"{file}.pzs")
        dp = measure_dp(api.switched_task(spec, api.pick_task(spec, name)), repeats)
        rows.append(dict(dp, task=f"{file} {name}"))
        console.print(f"{file} {name}: {dp['status']} {dp['objective']:.6g}, "
                      f"{1e3 * dp['solve_s']:.1f} ms wall, {1e3 * dp['cpu_s']:.1f} ms CPU, "
                      f"{dp['expanded']:,} expanded", highlight=False)
    return rows


def check(inst: Instance, row: dict, dp: dict) -> bool | None:
    """True/False: the MILP's proven optimum equals the DP's, or its bound does not cut off
    the DP's optimum (not proven); None when there is nothing to compare."""
    if dp["status"] == "infeasible":  # proven by the DP: no MILP may find a solution
        return row["status"] in ("infeasible", "no incumbent")
    if dp["status"] != "optimal" or dp["objective"] is None:
        return None
    ref = dp["objective"]
    tol = REL_TOL * max(abs(ref), 1e-12)
    maximize = inst.objective == "max_us"
    if row["status"] == "optimal":
        return abs(row["objective"] - ref) <= tol
    ok = True
    if row["bound"] is not None:
        ok &= (row["bound"] >= ref - tol) if maximize else (row["bound"] <= ref + tol)
    if row["objective"] is not None:  # an incumbent can never beat a certified optimum
        ok &= (row["objective"] <= ref + tol) if maximize else (row["objective"] >= ref - tol)
    return bool(ok)


def run(insts, vs, time_limit, dp_repeats, progress=None) -> list[dict]:
    records = []
    for i, inst in enumerate(insts):
        task = inst.task()
        dp = measure_dp(task, dp_repeats)
        rows = {}
        for v in vs:
            r = measure_milp(inst, task, v, time_limit)
            r["agrees"] = check(inst, r, dp)
            rows[label(v)] = r
            if progress:
                progress(inst, r)
        records.append({"name": inst.name, "objective": inst.objective, "N": inst.steps,
                        "Ts": inst.Ts, "unit": inst.unit, "dp": dp, "variants": rows})
    return records


def summarise(records, vs, reference) -> list[dict]:
    """Per instance and variant: ratios of time and nodes to the reference variant."""
    ref = label(reference)
    out = []
    for rec in records:
        base = rec["variants"][ref]
        for v in vs:
            x = rec["variants"][label(v)]
            out.append({"instance": rec["name"], "variant": label(v),
                        "time_ratio": x["solve_s"] / base["solve_s"] if base["solve_s"] else None,
                        "node_ratio": (x["nodes"] / base["nodes"]) if base["nodes"] else None,
                        "status": x["status"]})
        out.append({"instance": rec["name"], "variant": "exact DP",
                    "time_ratio": rec["dp"]["solve_s"] / base["solve_s"] if base["solve_s"] else None,
                    "node_ratio": None, "status": rec["dp"]["status"]})
    return out


def _fmt(v, digits=4):
    if v is None:
        return "-"
    return f"{v:.{digits}g}"


def print_tables(insts, records, summary, vs, reference, time_limit, console) -> None:
    from rich.table import Table

    ratios = {(s["instance"], s["variant"]): s for s in summary}
    for inst, rec in zip(insts, records):
        dp = rec["dp"]
        t = Table(title=f"{rec['name']} ({'maximize final us' if inst.objective == 'max_us' else 'minimize energy drawn'}"
                        f", {inst.unit}); DP optimum {_fmt(inst.display(dp['objective']), 7)}; "
                        f"ratios to {label(reference)}; MILP limit {time_limit:g} s")
        for col in ("formulation", "vars x rows / nnz", "LP bound", "status", "incumbent",
                    "MILP bound", "nodes", "solve s", "time ratio", "node ratio", "DP check"):
            t.add_column(col, justify="right")
        for v in vs:
            x = rec["variants"][label(v)]
            s = ratios[(rec["name"], label(v))]
            bad = "[red]" if x["agrees"] is False else ""
            t.add_row(label(v) + (" (ref)" if v == reference else ""),
                      f"{x['n_vars']}x{x['n_rows']}/{x['nnz']}", _fmt(inst.display(x["lp"])),
                      x["status"], _fmt(inst.display(x["objective"]), 7),
                      _fmt(inst.display(x["bound"]), 7), str(x["nodes"]), f"{x['solve_s']:.2f}",
                      _fmt(s["time_ratio"], 3), _fmt(s["node_ratio"], 3),
                      bad + {True: "ok", False: "DISAGREE", None: "-"}[x["agrees"]])
        s = ratios[(rec["name"], "exact DP")]
        t.add_row("exact DP", "-", "-", "certified" if dp["certified"] else dp["status"],
                  _fmt(inst.display(dp["objective"]), 7), _fmt(inst.display(dp["objective"]), 7),
                  f"{dp['states']} kept / {dp['expanded']} expanded",
                  f"{dp['solve_s']:.3f} (first {dp['first_s']:.3f})", _fmt(s["time_ratio"], 3),
                  "-", "-")
        console.print(t)


def main(argv=None, console=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true",
                   help="N = 8 at Ts = 0.25 ms only, 2 s limit, one DP repeat")
    p.add_argument("--instances", default="max_us,energy", help="max_us,energy")
    p.add_argument("--steps", default="20,10",
                   help="N values over the same 2 ms horizon (Ts = 2 ms / N)")
    p.add_argument("--horizon-ms", type=float, default=2.0)
    p.add_argument("--time-limit", type=float, default=60.0, help="per MILP solve, seconds")
    p.add_argument("--dp-repeats", type=int, default=5)
    p.add_argument("--reference", default=None,
                   help="TRANSITIONS/PRODUCTS the ratios refer to (default: LoweringOptions())")
    p.add_argument("--variants", default=None, help="comma list, e.g. pairwise/hull,edgeflow/hull")
    p.add_argument("--json", default=None)
    p.add_argument("--examples", action="store_true",
                   help="only the exact DP on the example tasks (EXAMPLE_TASKS)")
    args = p.parse_args(argv)
    steps = tuple(int(s) for s in args.steps.split(","))
    time_limit, repeats = args.time_limit, args.dp_repeats
    if args.quick:
        steps, time_limit, repeats = (8,), min(time_limit, 2.0), 1
    objectives = tuple(args.instances.split(","))
    insts = [Instance(o, N, args.horizon_ms * 1e-3 / N) for N in steps for o in objectives]
    vs = variants() if args.variants is None else [tuple(v.split("/")) for v in args.variants.split(",")]
    reference = tuple(args.reference.split("/")) if args.reference else default_variant()
    if reference not in vs:
        vs = [reference] + vs

    from rich.console import Console

    console = console or Console(width=220)
    if args.examples:
        out = {"examples": run_examples(repeats, console), "disagreements": 0}
        if args.json:
            Path(args.json).write_text(json.dumps(out, indent=1, default=str))
        return out

    def progress(inst, r):
        console.print(f"{inst.name} {r['variant']}: {r['status']} {r['solve_s']:.2f}s "
                      f"{r['nodes']} nodes", highlight=False)

    records = run(insts, vs, time_limit, repeats, progress)
    summary = summarise(records, vs, reference)
    print_tables(insts, records, summary, vs, reference, time_limit, console)
    disagreements = sum(x["agrees"] is False for r in records for x in r["variants"].values())
    uncertified = sum(not r["dp"]["certified"] for r in records)
    console.print(f"{disagreements} disagreement(s) with the exact DP; "
                  f"{uncertified} instance(s) the DP did not certify", highlight=False)
    out = {"records": records, "summary": summary, "reference": label(reference),
           "time_limit": time_limit, "disagreements": disagreements}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=str))
    return out


if __name__ == "__main__":
    sys.exit(1 if main()["disagreements"] else 0)
