"""The relaxed penalty method (osqp back end, thesis 2.3.1) against exact HiGHS.

For every task of a fixed set -- random on-off tasks on the Table 2.1 simulation system
(tests/brute.py builders; the final box is centred near the end state of a random
legal sequence, so every task is feasible) and the thesis tasks (examples/table21.pzs
loose, strict, strict_switches; examples/brief.pzs step) -- it solves

    highs      direct HiGHS on the compiled IR: the exact optimum (the reference)
    faithful   the thesis's method: fixed w1, w2 continuation, rounding at 1/2
    improved   the same, then enumeration of the most fractional coordinates and a
               1-/2-flip repair

and prints per method and per class of task (one-pulse: the optimum charges once;
multi-pulse: more than once; thesis): the success rate (rounded sequence passes the
independent check AND its objective equals the optimum, rel 1e-7), the feasible rate,
the mean gap (objective - optimum) / optimum over the feasible answers, and the speed
ratio (total osqp solve time / total HiGHS solve time; HiGHS's build included; the
back end never computes a gap itself, pzc.certify does that above it, so nothing else is timed).

    python benchmarks/osqp_penalty.py              # 80 random tasks + 4 thesis tasks
    python benchmarks/osqp_penalty.py --quick      # 4 random tasks + table21 loose
    python benchmarks/osqp_penalty.py --random 200 --json out.json

Mode circuits (thesis Case 2, the mode-IR relaxation of ``pzc/solvers/penalty.py``): a second section runs
both methods on random mode tasks (tests/mode_tasks.py ``random_mode_task``, N = 6..9,
eq 3.12 replaced by the drawn energy, the MILP's) and on examples/recovery_dynamic.pzs
least_energy. The reference optimum there is the exact mode DP (``enumerate``); the
speed ratio is against HiGHS on the same mode IR (lowering included, ``--mode-highs-limit``
seconds at most: on recovery_dynamic HiGHS does not close its gap in minutes, and its
time is then the limit). Success = a FEASIBLE answer whose objective equals the DP's
(rel 1e-7); gap = shortfall / |optimum| (energy: above it; final us: below it).

    python benchmarks/osqp_penalty.py --modes 30   # the mode section's size (default 24)

The exit status is 1 when a method returns a sequence better than the optimum or a
FEASIBLE answer that fails the independent check (either is a bug).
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

from brute import make_task, onoff_graph, random_legal_sequence, simulate  # noqa: E402

METHODS = ("faithful", "improved")
THESIS = (("examples/table21.pzs", "loose"), ("examples/table21.pzs", "strict"),
          ("examples/table21.pzs", "strict_switches"), ("examples/brief.pzs", "step"))


def random_tasks(n: int, seed: int = 2026):
    """``n`` feasible on-off tasks, N = 10..24, energy objective (a few with switches)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        steps = int(rng.integers(10, 25))
        probe = make_task(steps, [(0, 0.0, 1.0), (1, 0.0, 1.0)], graph=onoff_graph())
        s = simulate(probe, random_legal_sequence(probe, rng))
        tol = np.abs(s) * rng.uniform(0.03, 0.3, size=2) + np.array([1e-3, 1.0])
        target = s + rng.uniform(-0.5, 0.5, size=2) * tol
        objective = "switches" if i % 5 == 4 else "energy"
        out.append((f"random{i:03d}(N={steps})",
                    make_task(steps, [(0, target[0], tol[0]), (1, target[1], tol[1])],
                              objective=objective, name=f"random{i}")))
    return out


def thesis_tasks(quick: bool):
    import pzc

    picks = THESIS[:1] if quick else THESIS
    return [(f"{Path(f).stem}:{t}", pzc.build(pzc.load(ROOT / f), t).switched) for f, t in picks]


def run_highs(task):
    from pzc.solvers import SolveOptions, get_backend
    from pzc.lower import lower
    from pzc.ir import Status

    t0 = time.perf_counter()
    lowered = lower(task)
    sol = get_backend("highs").solve(lowered.ir, task, SolveOptions())
    dt = time.perf_counter() - t0
    if sol.status != Status.OPTIMAL:
        return {"status": sol.status.value, "time_s": dt, "objective": None, "charges": None}
    from pzc.check import sequence_cost

    sol = lowered.invert(sol)
    return {"status": "optimal", "time_s": dt, "objective": sol.objective,
            "charges": sequence_cost(task, sol.levels).charges}


def run_osqp(task, method: str):
    from pzc.check import check
    from pzc.solvers import SolveOptions
    from pzc.solvers.osqp import OsqpBackend

    t0 = time.perf_counter()
    sol = OsqpBackend().solve(None, task, SolveOptions(solver=method))
    dt = time.perf_counter() - t0
    checked = bool(sol.levels is not None and check(task, sol.levels).ok)
    return {"status": sol.status.value, "time_s": dt, "objective": sol.objective, "checked": checked,
            "qp_solves": sol.info.get("iterations", {}).get("qp_solves")}


def same(a, b) -> bool:
    return a is not None and b is not None and abs(a - b) <= 1e-7 * max(abs(a), abs(b)) + 1e-15


def random_mode_tasks(n: int, seed: int = 2026, steps=(6, 10)):
    """``n`` feasible random mode tasks (final box around a random legal sequence),
    N in [steps[0], steps[1]), energy drawn (eq 3.12 has no MILP, so no relaxation)."""
    from dataclasses import replace

    from mode_tasks import random_mode_task

    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        n_steps = int(rng.integers(*steps))
        task = random_mode_task(int(rng.integers(0, 2**31)), n_steps)
        if task.objective == "energy":
            task = replace(task, energy_convention="drawn")
        out.append((f"mode{i:03d}(N={n_steps},{task.objective})", task))
    return out


def mode_example_tasks():
    import pzc

    return [("recovery_dynamic:least_energy",
             pzc.build(pzc.load(ROOT / "examples/recovery_dynamic.pzs"), "least_energy").switched)]


def run_mode_reference(task, highs_limit: float):
    """The DP's certified optimum and HiGHS's time on the mode IR (lowering included)."""
    from pzc.solvers import SolveOptions, get_backend
    from pzc.solvers.dp_circuit import solve_circuit
    from pzc.lower import lower
    from pzc.ir import Status

    dp = solve_circuit(task, SolveOptions(time_limit=60.0))
    t0 = time.perf_counter()
    lowered = lower(task)
    sol = get_backend("highs").solve(lowered.ir, task, SolveOptions(time_limit=highs_limit))
    return {"status": dp.status.value, "objective": dp.objective if dp.status == Status.OPTIMAL else None,
            "dp_s": dp.solve_s, "time_s": time.perf_counter() - t0, "highs_status": sol.status.value,
            "sense": task.sense, "ir": lowered.ir}


def run_osqp_modes(task, ir, method: str):
    from pzc.check import check
    from pzc.solvers import SolveOptions
    from pzc.solvers.osqp import OsqpBackend

    t0 = time.perf_counter()
    sol = OsqpBackend().solve(ir, task, SolveOptions(solver=method))
    dt = time.perf_counter() - t0
    checked = bool(sol.levels is not None and task.legal(sol.levels)
                   and check(task, sol.levels).ok)
    return {"status": sol.status.value, "time_s": dt, "objective": sol.objective, "checked": checked}


def mode_gap(run, ref) -> float:
    sign = -1.0 if ref["sense"] == "maximize" else 1.0
    return sign * (run["objective"] - ref["objective"]) / max(abs(ref["objective"]), 1e-300)


def summarise_by(records, classes, ref_key: str, optimal, gap):
    """Per class and method: tasks, optimal (``optimal(run, ref)``), feasible, success
    rate, mean ``gap(run, ref)`` (None: left out) and the time ratio against the reference."""
    rows = []
    for cls in classes:
        recs = [r for r in records if cls == "all" or r["class"] == cls]
        if not recs:
            continue
        t_ref = sum(r[ref_key]["time_s"] for r in recs)
        for m in METHODS:
            feas = [r for r in recs if r[m]["status"] == "feasible"]
            succ = [r for r in feas if optimal(r[m], r[ref_key])]
            gaps = [g for g in (gap(r[m], r[ref_key]) for r in feas) if g is not None]
            t_m = sum(r[m]["time_s"] for r in recs)
            rows.append({"class": cls, "method": m, "tasks": len(recs), "optimal": len(succ),
                         "feasible": len(feas), "success_rate": len(succ) / len(recs),
                         "mean_gap": float(np.mean(gaps)) if gaps else None,
                         "speed_ratio": t_m / t_ref if t_ref > 0 else None})
    return rows


def summarise_modes(records):
    return summarise_by(
        records, ("random", "example", "all"), "reference",
        lambda run, ref: same(run["objective"], ref["objective"]) or run["objective"] == 0.0 == ref["objective"],
        lambda run, ref: mode_gap(run, ref) if ref["objective"] != 0.0 else None)


def run_mode_section(n_random: int, seed: int, examples: bool, highs_limit: float, console,
                     steps=(6, 10)):
    """Both methods on the mode tasks; (records, summary, bugs)."""
    tasks = [(n, t, "random") for n, t in random_mode_tasks(n_random, seed, steps)]
    tasks += [(n, t, "example") for n, t in (mode_example_tasks() if examples else [])]
    records, bugs = [], 0
    for i, (name, task, cls) in enumerate(tasks):
        ref = run_mode_reference(task, highs_limit)
        if ref["status"] != "optimal":
            console.print(f"[mode {i + 1}/{len(tasks)}] {name}: DP {ref['status']}, skipped")
            continue
        ir = ref.pop("ir")
        rec = {"task": name, "N": task.steps, "objective_kind": task.objective, "class": cls,
               "reference": ref}
        for m in METHODS:
            r = run_osqp_modes(task, ir, m)
            if r["status"] == "feasible" and (not r["checked"] or mode_gap(r, ref) < -1e-7):
                bugs += 1
            rec[m] = r
        records.append(rec)
        console.print(f"[mode {i + 1}/{len(tasks)}] {name}: optimum {ref['objective']:.6g} "
                      f"(HiGHS {ref['highs_status']} in {ref['time_s']:.2f} s); "
                      + "; ".join(f"{m} {rec[m]['status']} {rec[m]['objective']}" for m in METHODS))
    return records, summarise_modes(records), bugs


def print_summary(console, title, summary):
    from rich.table import Table

    table = Table(title=title)
    for col in ("class", "method", "tasks", "optimal", "feasible", "success", "mean gap", "time osqp/highs"):
        table.add_column(col)
    for s in summary:
        table.add_row(s["class"], s["method"], str(s["tasks"]), str(s["optimal"]), str(s["feasible"]),
                      f"{s['success_rate']:.0%}",
                      "-" if s["mean_gap"] is None else f"{s['mean_gap']:.1%}",
                      "-" if s["speed_ratio"] is None else f"{s['speed_ratio']:.2f}")
    console.print(table)


def summarise(records):
    return summarise_by(
        records, ("one-pulse", "multi-pulse", "thesis", "all"), "highs",
        lambda run, ref: same(run["objective"], ref["objective"]),
        lambda run, ref: (run["objective"] - ref["objective"]) / ref["objective"])


def main(argv=None, console=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="4 random tasks + table21 loose")
    p.add_argument("--random", type=int, default=80, help="number of random tasks")
    p.add_argument("--seed", type=int, default=2026)
    p.add_argument("--json", default=None)
    p.add_argument("--modes", type=int, default=24, help="number of random mode tasks")
    p.add_argument("--mode-highs-limit", type=float, default=60.0,
                   help="seconds HiGHS gets per mode task (its time for the speed ratio)")
    args = p.parse_args(argv)
    from rich.console import Console

    console = console or Console(width=160)
    tasks = [(n, t, None) for n, t in random_tasks(4 if args.quick else args.random, args.seed)]
    tasks += [(n, t, "thesis") for n, t in thesis_tasks(args.quick)]
    run_highs(tasks[0][1])  # warm-up: imports, banner
    records, bugs = [], 0
    for i, (name, task, cls) in enumerate(tasks):
        ref = run_highs(task)
        if ref["status"] != "optimal":
            console.print(f"[{i + 1}/{len(tasks)}] {name}: HiGHS {ref['status']}, skipped")
            continue
        rec = {"task": name, "N": task.steps, "objective_kind": task.objective,
               "class": cls or ("one-pulse" if ref["charges"] <= 1 else "multi-pulse"), "highs": ref}
        for m in METHODS:
            r = run_osqp(task, m)
            if r["status"] == "feasible" and (not r["checked"] or r["objective"] < ref["objective"]
                                              * (1 - 1e-7) - 1e-15):
                bugs += 1
            rec[m] = r
        records.append(rec)
        console.print(f"[{i + 1}/{len(tasks)}] {name} ({rec['class']}): optimum {ref['objective']:.6g}; "
                      + "; ".join(f"{m} {rec[m]['status']} {rec[m]['objective']}" for m in METHODS))
    summary = summarise(records)
    print_summary(console, "relaxed penalty method (osqp) vs exact HiGHS", summary)
    # mode circuits: --quick runs two random tasks of N = 4, 5 and no example (the smoke
    # test's path)
    mode_records, mode_summary, mode_bugs = run_mode_section(
        2 if args.quick else args.modes, args.seed, not args.quick, args.mode_highs_limit, console,
        (4, 6) if args.quick else (6, 10))
    print_summary(console, "osqp on mode circuits (Case 2) vs the exact mode DP; time vs HiGHS",
                  mode_summary)
    out = {"records": records, "summary": summary, "bugs": bugs + mode_bugs,
           "mode_records": mode_records, "mode_summary": mode_summary}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=str))
    return out


if __name__ == "__main__":
    sys.exit(1 if main()["bugs"] else 0)
