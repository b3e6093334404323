"""Exact integer re-solves of the chapter IV Monte Carlo (pzc.analysis.sensing_solve).

The thesis section 4.4 joint (20 V, N = 25, x_d = (0.1 rad, 0), W = diag(5.3141e4, 1)),
inputs re-optimised at T_u = 16 (m = 9 remaining steps, eq 4.7) for S estimates x̂(16).
The estimates: the nominal open-loop optimum of eq 4.17 (solved exactly here, m = 25,
meet in the middle) gives the mean state at 16 (eq 4.19); the spread is the prior
covariance of eq 4.6 (P0 = diag(0.1², 10²), Q = 10 V², B_w = B). Timed, for the same S:

    reuse        the KD-tree table built once, all S samples in one batched query
    rebuild      a new table per sample (2^m points, KD-tree, one query)
    exhaustive   per sample, all 2^m errors by numpy (points precomputed), argmin
    batched      all S x 2^m errors in one numpy broadcast, argmin per row
    pzc osqp     the product's exact B&B (`--backend osqp`, minimize error) per sample,
                 the spec text edited per sample (start = x̂); a few samples, scaled to S
    pzc enumerate  the same with `--backend enumerate`

(HiGHS has no MIQP, so no MILP of the same problem exists; a linear proxy would be
another problem.) Every method's optimal error must equal the table's (rel 1e-9; ties
may pick another sequence). It also times the meet-in-the-middle search for longer
remaining horizons (m = 23 .. 40) against nothing but itself (no other exact method
finishes there), checking its sequences by direct simulation.

    python benchmarks/sensing_resolve.py            # S = 1000, 5 repeats (~40 s)
    python benchmarks/sensing_resolve.py --quick    # S = 50, 1 repeat, no long horizons
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

A = np.array([[0.984, 9.795e-5], [-270.343, 0.955]])
B = np.array([1.273e-4, 2.527])
U_ON, N, X_D, W = 20.0, 25, np.array([0.1, 0.0]), np.diag([5.3141e4, 1.0])
P0, Q = np.diag([0.1 ** 2, 10.0 ** 2]), 10.0
REL = 1e-9

SPEC = """
actuator joint {{
    A      [[0.984, 9.795e-5], [-270.343, 0.955]]
    B      [1.273e-4, 2.527]
    sample 0.1 ms
    states theta rad, omega rad/s
}}
circuit onoff {{
    supply 20 V
    level off 0 V
    level on  20 V
    off -> on   charge
    on  -> off  drain
}}
task update {{
    actuator joint
    circuit  onoff
    sample   0.1 ms
    steps    {m}
    start    theta {theta!r} rad, omega {omega!r} rad/s
    final    theta 0.1 rad
    final    omega 0 rad/s
    weight   theta 5.3141e4 s^-2
    minimize error
}}
"""


def estimates(t_u: int, samples: int, seed: int = 0) -> np.ndarray:
    """x̂(T_u) around the nominal trajectory (eqs 4.17, 4.19, 4.6)."""
    from pzc.analysis.sensing_solve import resolve

    nominal = resolve(np.zeros((1, 2)), A, B, U_ON, W, N, X_D).sequences[0]
    mean = np.zeros(2)
    for k in range(t_u):
        mean = A @ mean + B * U_ON * nominal[k]
    Ak = np.linalg.matrix_power(A, t_u)
    P = Ak @ P0 @ Ak.T + sum(np.linalg.matrix_power(A, i) @ np.outer(B, B) * Q
                             @ np.linalg.matrix_power(A, i).T for i in range(t_u))
    return np.random.default_rng(seed).multivariate_normal(mean, P, size=samples)


def _timed(fn, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def exhaustive_loop(table, x):
    P, best = table.points, np.empty(len(x))
    q = table.problem.queries(x)
    for s in range(len(x)):
        best[s] = np.min(np.sum((P - q[s]) ** 2, axis=1))
    return best


def exhaustive_batch(table, x):
    q = table.problem.queries(x)
    d = (table.points[None, :, 0] - q[:, None, 0]) ** 2
    for i in range(1, q.shape[1]):
        d += (table.points[None, :, i] - q[:, None, i]) ** 2
    return d.min(axis=1)


def rebuild_loop(m, x):
    from pzc.analysis.sensing_solve import ErrorTable

    return np.concatenate([ErrorTable(A, B, U_ON, W, m, X_D).solve_batch(x[s:s + 1])[1]
                           for s in range(len(x))])


def pzc_per_sample(backend: str, m: int, x) -> tuple[float, np.ndarray]:
    import pzc
    from pzc.solvers.quiet import fd_stdout_to_stderr

    def spec(theta, omega):
        return pzc.loads(SPEC.format(m=m, theta=float(theta), omega=float(omega)))

    times, objs = [], []
    with fd_stdout_to_stderr():  # HiGHS banners
        pzc.compile(spec(*x[0]), backend=backend)  # warm-up: imports, first HiGHS model
        for theta, omega in x:
            t = time.perf_counter()
            r = pzc.compile(spec(theta, omega), backend=backend)
            times.append(time.perf_counter() - t)
            objs.append(r.objective if r.status == "optimal" else np.nan)
    return statistics.median(times), np.array(objs)


def run(t_u: int, samples: int, repeats: int, pzc_samples: int) -> dict:
    from pzc.analysis.sensing_solve import ErrorTable

    m, x = N - t_u, estimates(t_u, samples)
    build_s, table = _timed(lambda: ErrorTable(A, B, U_ON, W, m, X_D), repeats)
    reuse_s, (seqs, ref) = _timed(lambda: table.solve_batch(x), repeats)
    rows = {"reuse": (reuse_s, ref)}
    rows["rebuild"] = _timed(lambda: rebuild_loop(m, x), max(1, repeats // 2))
    rows["exhaustive"] = _timed(lambda: exhaustive_loop(table, x), max(1, repeats // 2))
    rows["batched"] = _timed(lambda: exhaustive_batch(table, x), repeats)
    out = {"m": m, "samples": samples, "build_s": build_s, "rows": {}, "disagreements": 0,
           "distinct_sequences": int(len(np.unique(seqs, axis=0))),
           "checked": bool(np.allclose(table.problem.errors(x, seqs), ref, rtol=REL, atol=0))}
    out["disagreements"] += not out["checked"]
    for name, (t, errs) in rows.items():
        agree = bool(np.allclose(errs, ref, rtol=REL, atol=1e-15))
        out["rows"][name] = {"total_s": t, "per_sample_s": t / samples, "agrees": agree}
        out["disagreements"] += not agree
    for backend in ("osqp", "enumerate") if pzc_samples else ():
        k = min(pzc_samples, samples)
        per, objs = pzc_per_sample(backend, m, x[:k])
        agree = bool(np.allclose(objs, ref[:k], rtol=1e-7, atol=1e-12))
        out["rows"][f"pzc {backend}"] = {"total_s": per * samples, "per_sample_s": per,
                                         "agrees": agree, "measured_samples": k}
        out["disagreements"] += not agree
    return out


def run_long(ms, samples: int) -> list[dict]:
    """Meet in the middle above the table's limit: build and per-sample query time
    (`samples` estimates up to m = 30, 3 above; beyond N = 25 from x(0) = 0)."""
    from pzc.analysis.sensing_solve import Resolver

    rows = []
    for m in ms:
        k = samples if m <= 30 else min(samples, 3)
        x = estimates(N - m, k, seed=m) if m <= N else np.zeros((k, 2))
        build_s, res = _timed(lambda: Resolver(A, B, U_ON, W, m, X_D, samples_hint=k), 1)
        solve_s, sol = _timed(lambda: res.solve(x), 1)
        ok = bool(np.allclose(res.problem.errors(x, sol.sequences), sol.errors, rtol=REL, atol=1e-15))
        rows.append({"m": m, "samples": k, "method": sol.method, "split": (res.solver.m1, res.solver.m2),
                     "build_s": build_s, "per_sample_s": solve_s / k, "checked": ok})
    return rows


def _print(out: dict, long_rows: list) -> None:
    reuse = out["rows"]["reuse"]["total_s"]
    print(f"thesis 4.4 joint, update at T_u = {N - out['m']} (m = {out['m']}), {out['samples']} "
          f"re-solves; table build {1e3 * out['build_s']:.2f} ms (once), "
          f"{out['distinct_sequences']} distinct optimal sequences")
    print(f"{'method':>15} {'total ms':>10} {'per sample us':>14} {'ratio to reuse':>15} {'agrees':>7}")
    for name, r in out["rows"].items():
        note = f"  (median of {r['measured_samples']}, scaled)" if "measured_samples" in r else ""
        print(f"{name:>15} {1e3 * r['total_s']:>10.2f} {1e6 * r['per_sample_s']:>14.1f} "
              f"{r['total_s'] / reuse:>14.1f}x {str(r['agrees']):>7}{note}")
    per1000 = 1000 * out["rows"]["reuse"]["per_sample_s"]
    print(f"1000 re-solves with the table reused: {1e3 * per1000:.2f} ms "
          f"(+ {1e3 * out['build_s']:.2f} ms build), target < 100 ms: {'met' if per1000 < 0.1 else 'MISSED'}")
    for r in long_rows:
        print(f"m = {r['m']:>2} {r['method']} split {r['split'][0]}+{r['split'][1]}: build "
              f"{r['build_s']:.2f} s, {1e3 * r['per_sample_s']:.3f} ms per sample "
              f"({r['samples']} samples), checked by simulation {r['checked']}")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="S = 50, 1 repeat, 2 pzc samples, no long horizons")
    ap.add_argument("--samples", type=int, default=None)
    ap.add_argument("--update", type=int, default=16, help="T_u (m = 25 - T_u)")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--pzc-samples", type=int, default=None, help="samples solved by the pzc back ends")
    ap.add_argument("--long", default=None, help="comma-separated m for meet in the middle (default 23,26,30,34,40)")
    args = ap.parse_args(argv)
    samples = args.samples or (50 if args.quick else 1000)
    repeats = args.repeats or (1 if args.quick else 5)
    pzc_samples = args.pzc_samples if args.pzc_samples is not None else (2 if args.quick else 20)
    long_ms = [int(v) for v in (args.long or ("" if args.quick else "23,26,30,34,40")).split(",") if v]
    out = run(args.update, samples, repeats, pzc_samples)
    out["long"] = run_long(long_ms, 5 if args.quick else 20)
    out["disagreements"] += sum(not r["checked"] for r in out["long"])
    _print(out, out["long"])
    return out


if __name__ == "__main__":
    sys.exit(0 if main()["disagreements"] == 0 else 1)
