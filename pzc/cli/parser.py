"""The `pzc` command line: one argparse sub-parser per command. Solver choices come from
the registry by capability (pzc.solvers.names_with), not from a list here."""
from __future__ import annotations

import argparse

from pzc.diagnostics import UsageError

IMAGE = "an image (.png, .svg, .pdf, ...)"


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse exits 2 as well; keep our wording
        raise UsageError(message)


def make_parser() -> argparse.ArgumentParser:
    p = Parser(prog="pzc", description="Energy-optimal switching control of piezoelectric actuators")
    p.add_argument("--debug", action="store_true",
                   help="show the Python traceback of an internal error (exit code 3); "
                   "accepted anywhere on the line")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for add in (_compile, _check, _explain, _graph, _lqr, _sweep, _power, _gait, _schedule, _simulate):
        add(sub)
    return p


def _compile(sub) -> None:
    from pzc.solvers import names_with

    c = sub.add_parser("compile", help="compile, solve, verify by simulation and report")
    c.add_argument("spec", help=".pzs file")
    c.add_argument("--task", help="task name (default: the first task)")
    c.add_argument("--backend", default="highs", choices=names_with())
    c.add_argument("--solver", help="solver of the back end (default HiGHS)")
    c.add_argument("--json", action="store_true", help="print the result as JSON only")
    c.add_argument("--plot", metavar="FILE.png", help="draw signals and input")
    c.add_argument("--emit", metavar="FILE", help="write the compiled model (.lp, .mps, .ir)")
    c.add_argument("--time-limit", type=float, help="solver time limit in seconds")
    c.add_argument("--transitions", choices=["edgeflow", "pairwise"], default=None,
                   help="transition rows (default chosen by measurement: pairwise)")
    c.add_argument("--products", choices=["hull", "bigm", "naive"], default="hull",
                   help="mode circuits: products w·c (hull, big-M from derived bounds, or "
                   "M = Vmax as in eq 3.19)")
    c.add_argument("--no-certify", action="store_true",
                   help="mode circuits: skip the exact DP certificate")
    c.add_argument("--no-reference", action="store_true",
                   help="--backend osqp: skip the exact reference solve behind its optimality gap")
    c.add_argument("--dynamics", choices=["condensed", "sparse"], default="condensed")
    c.add_argument("--no-scaling", action="store_true", help="solve the raw SI model")
    c.add_argument("--verbose", action="store_true", help="show the solver log (on stderr with --json)")


def _check(sub) -> None:
    sub.add_parser("check", help="parse and validate only").add_argument("spec")


def _explain(sub) -> None:
    x = sub.add_parser("explain", help="what a diagnostic code means (docs/diagnostics.md)")
    x.add_argument("code", help="a code as printed, e.g. E-overdamped")


def _graph(sub) -> None:
    g = sub.add_parser("graph", help="print the circuit automaton as Graphviz DOT")
    g.add_argument("spec")
    g.add_argument("--circuit", help="circuit name (default: the first circuit)")
    g.add_argument("--task", help="use this task's circuit, actuator and sample for edge costs")


def _lqr(sub) -> None:
    q = sub.add_parser("lqr", help="compare the on-off optimum with a discrete LQR over a sweep of r")
    q.add_argument("spec")
    q.add_argument("--task")
    q.add_argument("--r", help="comma-separated weights r (default: a log sweep)")
    q.add_argument("--json", action="store_true")


def _sweep(sub) -> None:
    from pzc.solvers import names_with

    w = sub.add_parser("sweep", help="solve a task over variations of spec values (docs/studies.md)")
    w.add_argument("spec")
    w.add_argument("variations", nargs="+", metavar="PATH=VALUES",
                   help="e.g. task.strict.horizon=1ms:3ms:0.5ms or circuit.onoff.supply=10V,20V")
    w.add_argument("--vary", action="append", default=[], metavar="PATH=VALUES",
                   help="one more variation (also between other options; repeatable)")
    w.add_argument("--task", help="task to solve (default: the task the paths name, else the first)")
    w.add_argument("--zip", action="store_true", help="vary equal-length lists together (default: product)")
    w.add_argument("--zip-group", action="append", metavar="PATH,PATH", default=[],
                   help="vary these paths together; product with the rest (repeatable)")
    w.add_argument("--backend", default="highs", choices=names_with())
    w.add_argument("--solver")
    w.add_argument("--time-limit", type=float, help="solver time limit per point, seconds")
    w.add_argument("--transitions", choices=["edgeflow", "pairwise"], default="pairwise")
    w.add_argument("--dynamics", choices=["condensed", "sparse"], default="condensed")
    w.add_argument("--no-scaling", action="store_true")
    w.add_argument("--workers", type=int, help="local processes (default: CPU count; 1 runs inline)")
    w.add_argument("--scheduler", metavar="ADDRESS", help="run on this Dask scheduler instead")
    w.add_argument("--out", metavar="FILE.csv", help="rows as CSV (default: <spec stem>_sweep.csv)")
    w.add_argument("--plot", metavar="FILE.png", help="objective, energy and power against the first value")
    w.add_argument("--json", action="store_true", help="print the summary and rows as JSON only")
    w.add_argument("--quiet", action="store_true", help="no progress bar")


def _power(sub) -> None:
    pw = sub.add_parser("power", help="the power system of a `power` block: storage, solar, battery, "
                        "battery life (thesis chapter V, docs/power.md)")
    pw.add_argument("spec")
    pw.add_argument("--name", help="the power block (default: the first)")
    pw.add_argument("--json", action="store_true", help="the computations as JSON on stdout")
    pw.add_argument("--plot", help="a directory for Figs 5.3, 5.6 and 5.7 of the block's solar array")


def _gait(sub) -> None:
    ga = sub.add_parser("gait", help="a gait against its power system: chargings per step, required "
                        "vs available switching frequency, source, range (thesis 5.2-5.4)")
    ga.add_argument("spec")
    ga.add_argument("--name", help="the gait block (default: the first)")
    ga.add_argument("--backend", default="highs")
    ga.add_argument("--json", action="store_true")


def _schedule(sub) -> None:
    h = sub.add_parser("schedule", help="sensor scheduling (thesis chapter IV): measurement times, "
                       "Monte Carlo with integer updates (docs/sensing.md)")
    h.add_argument("spec")
    h.add_argument("--task")
    h.add_argument("--backend", default="auto", help="step 1's solver: auto (default: enumerate "
                   "while it accepts the horizon, then the exact KD-tree search up to 40 steps, "
                   "then the outer approximation on HiGHS), kdtree, or a back end (highs, osqp, ...)")
    h.add_argument("--json", action="store_true", help="the schedule as JSON on stdout")
    h.add_argument("--plot", help=f"the reduced objective against the measurement time(s), {IMAGE}")
    h.add_argument("--reduce-updates", action="store_true",
                   help="the thesis's procedure for the fewest updates (4.3, case 2)")
    h.add_argument("--brute-force", action="store_true",
                   help="Monte Carlo over every (measurement, update) time pair (Fig 4.4)")
    h.add_argument("--workers", type=int, default=1, help="local processes for --brute-force and "
                   "for per-sample MILP re-solves (remainders over 40 steps)")
    h.add_argument("--scheduler", help="a Dask scheduler address for the same")
    h.add_argument("--responses", help=f"time responses open vs one/two measurements "
                   f"(Figs 4.7, 4.8), {IMAGE}")
    h.add_argument("--full-measurement", help=f"the full-measurement curve (eq 4.22, Fig 4.2), {IMAGE}")
    h.add_argument("--table", help="write the on-board update table as JSON, a .json (thesis 4.4.2.4)")
    h.add_argument("--header", help="write the update table as a C header (.h) for a microcontroller")
    h.add_argument("--table-plot", help=f"probability and cumulative probability of the stored "
                   f"updates (Figs 4.9-4.11), {IMAGE}")


def _simulate(sub) -> None:
    from pzc.solvers import names_with

    m = sub.add_parser("simulate", help="receding-horizon closed loop vs open loop on a disturbed "
                       "plant (docs/receding.md)")
    m.add_argument("spec")
    m.add_argument("--task")
    m.add_argument("--offset", help="constant input offset the plant sees, e.g. 2V "
                   "(negative: --offset=-4V); default: the task's `disturbance offset`, else 0 V")
    m.add_argument("--noise", help="process noise std per state signal, e.g. 0.001rad,0.1rad/s; "
                   "default: the task's `disturbance noise`")
    m.add_argument("--seed", type=int, help="seed of the process noise (default: the task's "
                   "`disturbance seed`)")
    m.add_argument("--law", metavar="DIR", help="the C law of `pzc codegen --out DIR` makes every "
                   "decision (host gcc), compared with the exact loop (docs/onboard.md)")
    # the loop shifts the rows of one compiled MILP: exact solvers of the IR alone
    m.add_argument("--backend", default="highs", choices=names_with("exact", without=("task",)))
    m.add_argument("--json", action="store_true", help="print the comparison as JSON only")
    m.add_argument("--plot", metavar="FILE.png", help="both responses and inputs (Figs 2.10-2.13)")
