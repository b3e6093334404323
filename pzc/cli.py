"""The `pzc` command: arguments -> API calls -> exit codes (0 solved, 1 infeasible or
solver failure, 2 bad input or usage, 3 internal error, 130 interrupted by Ctrl-C).
Thin on purpose; the work is in pzc.pipeline."""
from __future__ import annotations

import argparse
import contextlib
import functools
import json
import math
import os
import sys
from pathlib import Path

from pzc.diagnostics import Diagnostic, PzcError, render_all, suggest

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a Ctrl-C


class UsageError(Exception):
    pass


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse exits 2 as well; keep our wording
        raise UsageError(message)


def make_parser() -> argparse.ArgumentParser:
    from pzc.solvers import backend_names

    p = Parser(prog="pzc", description="Energy-optimal switching control of piezoelectric actuators")
    p.add_argument("--debug", action="store_true",
                   help="show the Python traceback of an internal error (exit code 3); "
                   "accepted anywhere on the line")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)

    c = sub.add_parser("compile", help="compile, solve, verify by simulation and report")
    c.add_argument("spec", help=".pzs file")
    c.add_argument("--task", help="task name (default: the first task)")
    c.add_argument("--backend", default="highs", choices=backend_names())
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

    k = sub.add_parser("check", help="parse and validate only")
    k.add_argument("spec")

    g = sub.add_parser("graph", help="print the circuit automaton as Graphviz DOT")
    g.add_argument("spec")
    g.add_argument("--circuit", help="circuit name (default: the first circuit)")
    g.add_argument("--task", help="use this task's circuit, actuator and sample for edge costs")

    q = sub.add_parser("lqr", help="compare the on-off optimum with a discrete LQR over a sweep of r")
    q.add_argument("spec")
    q.add_argument("--task")
    q.add_argument("--r", help="comma-separated weights r (default: a log sweep)")
    q.add_argument("--json", action="store_true")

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
    w.add_argument("--backend", default="highs", choices=backend_names())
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
    pw = sub.add_parser("power", help="the power system of a `power` block: storage, solar, battery, "
                        "battery life (thesis chapter V, docs/power.md)")
    pw.add_argument("spec")
    pw.add_argument("--name", help="the power block (default: the first)")
    pw.add_argument("--json", action="store_true", help="the computations as JSON on stdout")
    pw.add_argument("--plot", help="a directory for Figs 5.3, 5.6 and 5.7 of the block's solar array")
    ga = sub.add_parser("gait", help="a gait against its power system: chargings per step, required "
                        "vs available switching frequency, source, range (thesis 5.2-5.4)")
    ga.add_argument("spec")
    ga.add_argument("--name", help="the gait block (default: the first)")
    ga.add_argument("--backend", default="highs")
    ga.add_argument("--json", action="store_true")
    h = sub.add_parser("schedule", help="sensor scheduling (thesis chapter IV): measurement times, "
                       "Monte Carlo with integer updates (docs/sensing.md)")
    h.add_argument("spec")
    h.add_argument("--task")
    h.add_argument("--backend", default="auto", help="step 1's solver: auto (default: enumerate "
                   "while it accepts the horizon, then the exact KD-tree search up to 40 steps, "
                   "then the outer approximation on HiGHS), kdtree, or a back end (highs, osqp, ...)")
    h.add_argument("--json", action="store_true", help="the schedule as JSON on stdout")
    h.add_argument("--plot", help="the reduced objective against the measurement time(s), "
                   "an image (.png, .svg, .pdf, ...)")
    h.add_argument("--reduce-updates", action="store_true",
                   help="the thesis's procedure for the fewest updates (4.3, case 2)")
    h.add_argument("--brute-force", action="store_true",
                   help="Monte Carlo over every (measurement, update) time pair (Fig 4.4)")
    h.add_argument("--workers", type=int, default=1, help="local processes for --brute-force and "
                   "for per-sample MILP re-solves (remainders over 40 steps)")
    h.add_argument("--scheduler", help="a Dask scheduler address for the same")
    h.add_argument("--responses", help="time responses open vs one/two measurements "
                   "(Figs 4.7, 4.8), an image (.png, .svg, .pdf, ...)")
    h.add_argument("--full-measurement", help="the full-measurement curve (eq 4.22, Fig 4.2), "
                   "an image (.png, .svg, .pdf, ...)")
    h.add_argument("--table", help="write the on-board update table as JSON, a .json (thesis 4.4.2.4)")
    h.add_argument("--header", help="write the update table as a C header (.h) for a microcontroller")
    h.add_argument("--table-plot", help="probability and cumulative probability of the stored "
                   "updates (Figs 4.9-4.11), an image (.png, .svg, .pdf, ...)")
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
    m.add_argument("--backend", default="highs", choices=["highs", "pyomo", "cvxpy"])
    m.add_argument("--json", action="store_true", help="print the comparison as JSON only")
    m.add_argument("--plot", metavar="FILE.png", help="both responses and inputs (Figs 2.10-2.13)")
    return p


def main(argv: list[str] | None = None) -> int:
    argv, args = list(sys.argv[1:] if argv is None else argv), None
    try:  # --debug is accepted anywhere on the line
        args = make_parser().parse_args([a for a in argv if a != "--debug"])
        return COMMANDS[args.command](args)
    except UsageError as exc:
        print(f"pzc: error: {exc}\n(see `pzc --help`)", file=sys.stderr)
        return EXIT_BAD_INPUT
    except PzcError as exc:
        sources = _sources_for(exc.diagnostics)
        print(render_all(exc.diagnostics, sources), file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:  # Ctrl-C: one line, no traceback (a sweep keeps its finished rows)
        print("pzc: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `pzc ... | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except Exception as exc:  # last resort: a bug of ours must never read as "infeasible"
        return _internal_error(exc, args, "--debug" in argv)


def _internal_error(exc: Exception, args, debug: bool) -> int:
    """One line on stderr naming the exception, the spec and the task (exit 3); the
    traceback only with --debug. The fuzz harness (fuzz/) fails on any input that gets here."""
    if debug:
        import traceback

        traceback.print_exc()
    where = ", ".join(f"{label} {value}" for label, value in
                      (("spec", getattr(args, "spec", None)), ("task", getattr(args, "task", None)),
                       ("block", getattr(args, "name", None)))
                      if value)
    message = " ".join(str(exc).split())[:300]
    print(f"pzc: internal error: {type(exc).__name__}: {message}" + (f" ({where})" if where else "")
          + "; please report it at the pzc issue tracker with the command and the spec; "
          "rerun with --debug for the traceback", file=sys.stderr)
    return EXIT_INTERNAL


def writes(**kinds: str):
    """Declare a command's output options (argument name -> kind of file, see
    :func:`pzc.outputs.check_output`). Every path given is checked before the command
    does any work, so a bad one is a usage error (exit 2), not a result lost after the
    solve; the writers then write atomically (:mod:`pzc.outputs`)."""
    def wrap(command):
        @functools.wraps(command)
        def checked(args) -> int:
            for name, kind in kinds.items():
                if getattr(args, name, None) is not None:
                    _check_output(getattr(args, name), kind, "--" + name.replace("_", "-"))
            return command(args)
        return checked
    return wrap


def _check_output(path: str, kind: str, option: str) -> None:
    from pzc.outputs import OutputPathError, check_output

    try:
        check_output(path, kind, option)
    except OutputPathError as exc:
        raise UsageError(str(exc)) from None


def _sources_for(diags: list[Diagnostic]) -> dict[str, str]:
    from pzc.grammar.source import for_display

    out = {}
    for d in diags:
        path = Path(d.span.file)
        if d.span.file not in out and path.is_file():
            out[d.span.file] = for_display(path)
    return out


def cmd_check(args) -> int:
    import pzc.pipeline as api

    spec = api.load(args.spec)
    print(f"{args.spec}: ok — {len(spec.actuators)} actuator(s), {len(spec.circuits)} "
          f"circuit(s), {len(spec.tasks)} task(s): {', '.join(spec.tasks) or '-'}")
    return EXIT_OK


def cmd_graph(args) -> int:
    import pzc.pipeline as api
    from pzc.task.automaton import build_automaton, to_dot
    from pzc.semantic.model import Electrical

    spec = api.load(args.spec)
    if args.circuit and not args.task:  # a task using that circuit gives capacitances and costs
        using = [t for t in spec.tasks.values() if t.circuit == args.circuit]
        args.task = using[0].name if using else None
    if args.task or not args.circuit:
        if spec.tasks:
            t = api.pick_task(spec, args.task)
            print(_task_dot(spec, t))
            return EXIT_OK
    name = args.circuit or next(iter(spec.circuits), None)
    if name not in spec.circuits:
        from pzc.diagnostics import suggest

        raise PzcError(Diagnostic("E-unknown-name", f"no circuit named '{name}'", text=str(name),
                                  help=suggest(str(name), spec.circuits)))
    circuit = spec.circuits[name]
    if not hasattr(circuit, "levels"):
        raise PzcError(Diagnostic("E-missing-field", f"circuit '{name}' has modes: drawing it needs "
                                  "a task that uses it (capacitances come from the actuators)",
                                  circuit.span, help="add a task, or pass --task"))
    storage = circuit.components.storage  # computed levels without an actuator: equal C
    print(to_dot(build_automaton(circuit, Electrical(capacitance=storage), 1.0)))
    return EXIT_OK


def _task_dot(spec, t) -> str:
    """The task's automaton; built through api.build so per-task errors (an overdamped
    loop, a node without capacitance) are positioned diagnostics."""
    import pzc.pipeline as api
    from pzc.task.automaton import to_dot
    from pzc.task.dot import to_dot_modes
    from pzc.task.from_levels import is_level_task

    compiled = api.build(spec, t.name)
    return to_dot_modes(compiled.discrete) if not is_level_task(compiled.switched) else to_dot(compiled.discrete.graph)


@contextlib.contextmanager
def _stdout_guard(enabled: bool):
    """Keep C-level solver banners (HiGHS prints one on fd 1) off stdout: to stderr."""
    if not enabled:
        yield
        return
    from pzc.solvers.quiet import fd_stdout_to_stderr

    with fd_stdout_to_stderr():
        yield


@writes(plot="plot", emit="model")
def cmd_compile(args) -> int:
    import pzc.pipeline as api
    from pzc.solvers import BackendRefused, BackendUnavailable, SolveOptions
    from pzc.lower.levels import LoweringOptions
    from pzc.report import plot, render_text

    lowering = LoweringOptions(args.transitions, args.dynamics, not args.no_scaling, args.products)
    options = SolveOptions(solver=args.solver, time_limit=args.time_limit, verbose=args.verbose,
                           certify=not args.no_certify, reference=not args.no_reference)
    spec = api.load(args.spec)
    if api.pick_task(spec, args.task).robust is not None and not args.emit:
        return _compile_robust(args, spec, lowering, options)
    with _stdout_guard(not args.verbose):  # solver banners go to stderr, not the report
        compiled = api.build(spec, args.task, lowering)
        if args.emit:
            _emit(compiled, args.emit)
        try:
            sol, levels = api.solve(compiled, args.backend, options)
        except (BackendRefused, BackendUnavailable) as exc:
            print(f"pzc: {args.backend}: {exc}", file=sys.stderr)
            return EXIT_FAILED
        result = api.finish(compiled, args.backend, sol, levels)
    if args.plot and result.sequence:
        plot(result, args.plot)
    if args.json:
        sys.stdout.write(result.to_json() + "\n")
    else:
        print(render_text(result))
    return EXIT_OK if result.ok else EXIT_FAILED


def _compile_robust(args, spec, lowering, options) -> int:
    """A task with a ``robust`` line: the loop of thesis Fig 2.8, then its report."""
    from pzc.analysis.robust_report import plot_robust, robust_text
    from pzc.analysis.robust_compile import compile_robust
    from pzc.report import render_text

    from pzc.solvers import BackendRefused, BackendUnavailable

    with _stdout_guard(not args.verbose):
        try:
            result, outcome = compile_robust(spec, args.task, args.backend, options, lowering)
        except (BackendRefused, BackendUnavailable) as exc:
            print(f"pzc: {args.backend}: {exc}", file=sys.stderr)
            return EXIT_FAILED
    if args.plot and outcome.inputs is not None:
        plot_robust(outcome, args.plot)
    if args.json:
        sys.stdout.write(result.to_json() + "\n")
    else:
        print(render_text(result))
        print(robust_text(outcome))
    return EXIT_OK if result.ok else EXIT_FAILED


def _emit(compiled, path: str) -> None:
    if compiled.lowered is None:
        raise PzcError(Diagnostic("E-usage", f"task '{compiled.task.name}' has no MILP model to "
                                  f"write: {compiled.lowering_note}", text=path,
                                  expected="a task with `energy drawn`, a final-node or a "
                                  "switches objective"))
    if path.endswith(".ir"):
        from pzc.outputs import write_text

        write_text(path, compiled.lowered.ir.dump() + "\n")
        return
    from pzc.solvers.emit import emit_model

    try:
        emit_model(compiled.lowered.ir, path)
    except ValueError as exc:
        raise PzcError(Diagnostic("E-usage", str(exc), text=path,
                                  expected="a file name ending in .lp, .mps or .ir")) from None


def _named_block(blocks: dict, name, kind: str, file: str, shape: str, example: str):
    """The block called ``name`` (the first when None) of a file's power or gait blocks."""
    if not blocks:
        raise PzcError(Diagnostic("E-missing-field", f"{file} declares no {kind} block",
                                  expected=shape, help=f"see {example}"))
    if name is not None and name not in blocks:
        hint = suggest(name, blocks) or f"{kind} blocks: " + ", ".join(blocks)
        raise PzcError(Diagnostic("E-unknown-name", f"no {kind} block named '{name}'", text=name,
                                  expected="one of: " + ", ".join(blocks), help=hint))
    return blocks[name or next(iter(blocks))]


@writes(plot="directory")
def cmd_power(args) -> int:
    """Thesis chapter V: what a `power` block's storage, solar array and battery give."""
    import pzc.pipeline as api
    from pzc.analysis.power.from_spec import report, text

    spec = api.load(args.spec)
    chosen = _named_block(spec.powers, args.name, "power", spec.file,
                          "a `power NAME { storage ... window ... }` block", "examples/power.pzs")
    with _stdout_guard(True):
        rep = report(chosen)
    if args.plot:
        from pzc.analysis.power.from_spec import write_plots

        rep["plots"] = [str(p) for p in write_plots(chosen, args.plot)]
    if args.json:
        sys.stdout.write(json.dumps(rep, indent=2, default=float) + "\n")
    else:
        print(text(rep))
    return EXIT_FAILED if rep.get("battery", {}).get("warnings") else EXIT_OK


def cmd_gait(args) -> int:
    """Thesis 5.2-5.4 and Fig 5.8: a gait's tasks against its power system."""
    import pzc.pipeline as api
    from pzc.analysis.power.gait import gait_report, text

    _check_backend(args.backend)  # before any task is solved
    spec = api.load(args.spec)
    gait = _named_block(spec.gaits, args.name, "gait", spec.file,
                        "a `gait NAME { power P rate R move TASK, ... }` block", "examples/tripod.pzs")
    with _stdout_guard(True):
        rep = gait_report(spec, gait, args.backend)
    if args.json:
        sys.stdout.write(json.dumps(rep, indent=2, default=float) + "\n")
    else:
        print(text(rep))
    return EXIT_OK if rep["source"] != "neither" and not rep["failed"] else EXIT_FAILED


def _check_backend(name: str) -> None:
    """A usage error naming close matches (the registry's) for an unknown --backend."""
    from pzc.solvers import UnknownBackend, get_backend

    try:
        get_backend(name)
    except UnknownBackend as exc:
        raise UsageError(f"--backend: unknown back end {exc.name!r}; {exc.help}") from None


@writes(plot="plot", responses="plot", full_measurement="plot", table="json", header="header",
        table_plot="plot")
def cmd_schedule(args) -> int:
    """Sensor scheduling (thesis chapter IV): the three steps of section 4.3."""
    import pzc.pipeline as api
    from pzc.analysis.sensing.step_one import step_one_backends
    from pzc.analysis.sensing.schedule_task import schedule

    if args.backend not in step_one_backends():
        raise UsageError(f"unknown back end {args.backend!r} for --backend: "
                         + (suggest(args.backend, step_one_backends())
                            or f"expected one of {', '.join(step_one_backends())}"))
    spec = api.load(args.spec)
    try:
        with _stdout_guard(True):
            found, result = schedule(spec, args.task, backend=args.backend, workers=args.workers,
                                     scheduler=args.scheduler)
        return _schedule_report(args, spec, found, result)
    except _schedule_failures() as exc:  # a refusal or a failed solve: a message, no traceback
        print(f"pzc: schedule: {exc}", file=sys.stderr)
        return EXIT_FAILED


def _schedule_failures() -> tuple:
    """What makes `pzc schedule` exit 1 with its message: step 1 refused or failed, a
    per-sample re-solve failed, an exact search refused its size (HorizonTooLong,
    TableTooLarge: remainders beyond 40 steps without the compiler's task)."""
    from pzc.analysis.sensing.milp_resolve import ResolveFailed
    from pzc.analysis.sensing.step_one import StepOneFailed
    from pzc.analysis.sensing_solve import HorizonTooLong, TableTooLarge

    return StepOneFailed, ResolveFailed, HorizonTooLong, TableTooLarge


def _schedule_report(args, spec, found, result) -> int:
    """Plots, tables, extras and the report of `pzc schedule` (steps 1-3 done)."""
    from pzc.analysis.sensing.schedule_task import summary, text

    if args.plot:
        from pzc.analysis.sensing.plots import plot_single_measurement, plot_two_measurements

        draw = plot_single_measurement if len(found.times) == 1 else plot_two_measurements
        draw(found.plant, args.plot)  # Fig 4.3, or Fig 4.5 for two measurements
    if args.table or args.header or args.table_plot:
        _write_update_table(args, spec, found)
    extras = _schedule_extras(args, spec, found)
    if args.json:
        extra = {k: v for k, v in extras.items() if k != "lines"}
        sys.stdout.write(json.dumps({**summary(found, result), **extra}, indent=2, default=float) + "\n")
    else:
        print(text(found, result))
        for line in extras.get("lines", []):
            print("  " + line)
    return EXIT_OK if found.assumption_holds else EXIT_FAILED


def _schedule_extras(args, spec, found) -> dict:
    """--reduce-updates, --brute-force (with --workers/--scheduler), --responses,
    --full-measurement: the rest of thesis 4.3-4.4 on request."""
    import numpy as np

    from pzc.analysis.sensing import schedule as sch

    import pzc.pipeline as api

    out: dict = {"lines": []}
    task = api.pick_task(spec, args.task)
    delay = task.sensing.delay
    if args.reduce_updates:
        plan = sch.reduce_updates(found.plant, found.times, found.nominal, found.samples, found.seed,
                                  delay, found.expected,
                                  resolver_for=found.resolvers(args.workers, args.scheduler))
        out["update_reduction"] = {"update_times": list(plan.update_times), "holds": plan.holds,
                                   "monte_carlo_error": plan.monte_carlo.mean,
                                   "assumption_term": plan.monte_carlo.assumption_mean, "note": plan.note}
        out["lines"].append(f"update reduction (4.3 case 2): updates at "
                            f"{', '.join(map(str, plan.update_times))}: {plan.note}")
    if args.brute_force:
        brute = _brute_force(args, found)
        out["brute_force"] = brute["brute_force"]
        out["lines"] += brute["lines"]
    if args.responses:
        from pzc.analysis.sensing.responses import plot_responses, responses

        plot_responses(responses(found.plant, found.nominal, found.samples, found.seed, delay,
                                 resolver_for=found.resolvers(args.workers, args.scheduler)),
                       args.responses, task.sample)
    if args.full_measurement:
        from pzc.analysis.sensing.plots import plot_full_measurement_mc

        formula, mc = sch.full_measurement_mc(found.plant, found.nominal, found.samples, found.seed,
                                              resolver_for=found.resolvers(args.workers, args.scheduler))
        plot_full_measurement_mc(formula, mc, args.full_measurement, first=8)
        best = int(np.argmin(mc)) + 8
        out["full_measurement"] = {"first": 8, "formula": formula.tolist(), "monte_carlo": mc.tolist()}
        out["lines"].append(f"full measurement (Fig 4.2): the Monte Carlo with on-off updates is "
                            f"lowest at T_l = {best} ({mc.min():.4g}); eq 4.22 alone keeps falling")
    return out


def _brute_force(args, found) -> dict:
    """Fig 4.4: every (T_l, T_u) pair, with a progress bar on stderr."""
    import numpy as np

    from pzc.analysis.sensing.schedule import brute_force_pairs, brute_force_problems
    from pzc.study.progress import progress_bar

    with progress_bar(not args.json, label="pairs") as bar:
        on = (lambda done, total, i, row: bar(done, total, {"status": "optimal", "checked": True})) \
            if bar else None
        grid = brute_force_pairs(found.plant, found.nominal, found.samples, found.seed,
                                 workers=args.workers, scheduler=args.scheduler, on_result=on,
                                 discrete=found.discrete)
    T_l, T_u = (int(v) for v in np.unravel_index(np.nanargmin(grid), grid.shape))
    best = float(grid[T_l, T_u])
    problems = brute_force_problems(found.plant, found.samples)
    line = (f"brute force (Fig 4.4): best pair T_l = {T_l}, T_u = {T_u}: {best:.4g}; "
            f"{problems} integer problems against the reduced strategy's {found.integer_problems}")
    return {"brute_force": {"best": [T_l, T_u], "error": best, "integer_problems": problems,
                            "grid": [[None if np.isnan(v) else float(v) for v in row] for row in grid]},
            "lines": [line]}


def _write_update_table(args, spec, found) -> None:
    """--table FILE.json, --header FILE.h, --table-plot FILE.png (thesis 4.4.2.4)."""
    import pzc.pipeline as api
    from pzc.analysis.sensing.tables import c_header, plot_table, table_json
    from pzc.analysis.sensing.schedule_task import update_table
    from pzc.outputs import write_text

    task = api.pick_task(spec, args.task)
    plant = api.build(spec, task.name).discrete.plant
    sensor = task.sensing.sensors[0].signal
    unit = plant.signal_units[plant.signal_index(sensor)]
    table = update_table(found)
    if args.table:
        write_text(args.table, json.dumps(table_json(table, task.name, sensor), indent=2) + "\n")
    if args.header:
        if table.lower is None:
            raise UsageError("--header needs one scalar measurement and one update "
                             "(an interval table); use --table for the sampled one")
        write_text(args.header, c_header(table, task.name, sensor, unit))
    if args.table_plot:
        plot_table(table, args.table_plot)


def cmd_lqr(args) -> int:
    import pzc.pipeline as api
    from pzc.analysis.lqr import default_r_values, lqr_sweep
    from pzc.report import format_si
    from pzc.task.from_levels import is_level_task

    r_values = _lqr_weights(args.r) if args.r else None  # bad weights fail before the solve
    spec = api.load(args.spec)
    compiled = api.build(spec, args.task)
    if not is_level_task(compiled.switched):
        raise PzcError(Diagnostic("E-usage", f"`pzc lqr` compares an on-off controller with LQR; "
                                  f"task '{compiled.task.name}' drives a charge-recovery circuit "
                                  "with a continuous state", compiled.task.span,
                                  expected="a task on a circuit with fixed levels"))
    with _stdout_guard(args.json):
        sol, levels = api.solve(compiled, "highs")
    if r_values is None:
        r_values = default_r_values(compiled.discrete)
    study = lqr_sweep(compiled.discrete, r_values, onoff_levels=levels)
    rows = study.table()
    if args.json:
        sys.stdout.write(json.dumps(rows, indent=2, default=float) + "\n")
        return EXIT_OK
    keys = [k for k in rows[0] if k not in ("controller",)]
    print("controller  " + "  ".join(f"{k:>14}" for k in keys))
    for row in rows:
        cells = []
        for k in keys:
            v = row.get(k)
            cells.append(f"{v:>14.4g}" if isinstance(v, (int, float)) and v is not None else f"{str(v):>14}")
        print(f"{row.get('controller', ''):<10}  " + "  ".join(cells))
    return EXIT_OK


def _lqr_weights(text: str) -> list[float]:
    """--r: comma-separated weights, each a finite number r > 0: the input-change weight
    R_du = r C/2 must be positive for the LQR's Riccati equation (pzc.analysis.lqr)."""
    values = []
    for item in text.split(","):
        try:
            r = float(item)
        except ValueError:
            raise UsageError(f"--r expects comma-separated numbers, got {item.strip()!r} "
                             f"in {text!r}") from None
        if not (math.isfinite(r) and r > 0):
            raise UsageError(f"--r {text!r}: the LQR weight {item.strip()!r} is not allowed; "
                             "expected a finite number r > 0, e.g. --r 1,10,100")
        values.append(r)
    return values


@writes(out="csv", plot="plot")
def cmd_sweep(args) -> int:
    """`pzc sweep`: plan (all points checked first), run, write CSV/plot; exit 0 when every
    point solved and verified, 1 when some did not (the files still hold every row), 130
    on Ctrl-C (the files then hold the rows of the points that had finished)."""
    from pzc.solvers import SolveOptions
    from pzc.lower.levels import LoweringOptions
    from pzc.study import SweepInterrupted, progress_bar, sweep
    from pzc.study.plan import argument_sources

    out = args.out or f"{Path(args.spec).stem}_sweep.csv"
    _check_output(out, "csv", "--out")  # the default, in the current directory
    if args.workers is not None and args.workers < 1:
        raise UsageError("--workers must be at least 1")
    try:
        with progress_bar(enabled=not args.quiet) as on_done:
            zipped = args.zip or [[p.strip() for p in g.split(",")] for g in args.zip_group]
            variations = args.variations + args.vary
            result = sweep(args.spec, variations, args.task, zipped=zipped, backend=args.backend,
                           solve_options=SolveOptions(solver=args.solver, time_limit=args.time_limit),
                           lowering=LoweringOptions(args.transitions, args.dynamics, not args.no_scaling),
                           workers=args.workers, scheduler=args.scheduler, on_done=on_done)
    except PzcError as exc:  # positions may point into the PATH=VALUES arguments
        sources = _sources_for(exc.diagnostics)
        sources.update(argument_sources(args.variations + args.vary))
        print(render_all(exc.diagnostics, sources), file=sys.stderr)
        return EXIT_BAD_INPUT
    except SweepInterrupted as stop:
        return _sweep_interrupted(args, stop, out)
    _sweep_outputs(args, result, out)
    if not args.json:
        print(f"{result.solved}/{len(result.rows)} points solved "
              f"and verified in {result.elapsed_s:.1f} s; rows in {out}"
              + (f", plot in {args.plot}" if args.plot else ""))
    return EXIT_OK if result.ok else EXIT_FAILED


def _sweep_outputs(args, result, out: str, interrupted: bool = False) -> None:
    """The CSV, the plot if asked, and the JSON summary or the text table on stdout."""
    from pzc.util.parallel import interrupts_deferred

    with interrupts_deferred():  # a second Ctrl-C must not cut the files short
        result.write_csv(out)
        if args.plot:
            result.write_plot(args.plot)
    if args.json:
        summary = {**result.summary(out, args.plot), "interrupted": interrupted}
        sys.stdout.write(json.dumps(summary, indent=2, default=float) + "\n")
    else:
        print(result.table())


def _sweep_interrupted(args, stop, out: str) -> int:
    """Ctrl-C: keep the finished points (CSV, plot, JSON), one line on stderr, exit 130."""
    finished = len(stop.result.rows)
    if finished:
        _sweep_outputs(args, stop.result, out, interrupted=True)
        kept = f"their rows are in {out}" + (f", the plot in {args.plot}" if args.plot else "")
    else:
        kept = "nothing written"
    print(f"pzc: interrupted: {finished} of {stop.total} points had finished; {kept}", file=sys.stderr)
    return EXIT_INTERRUPTED


def _simulate_plant(compiled):
    """What the disturbance arguments refer to: the plant, or for a circuit with modes
    the actuators' mechanics (signal names, units, S)."""
    from pzc.task.from_levels import is_level_task

    if not is_level_task(compiled.switched):
        from pzc.analysis.receding_modes import mechanics

        return mechanics(compiled.discrete)
    return compiled.discrete.plant


@writes(plot="plot")
def cmd_simulate(args) -> int:
    """`pzc simulate`: 0 when the closed loop ends inside every final box, 1 when it
    misses one or the nominal task has no solution, 2 for bad input."""
    import pzc.pipeline as api
    from pzc.analysis import receding as rh
    from pzc.analysis import receding_report as rr
    from pzc.task.from_levels import is_level_task

    spec = api.load(args.spec)
    try:
        compiled = api.build(spec, args.task)
        spec_dist = compiled.task.disturbance  # the spec's values; flags override them
        if compiled.task.objective.kind == "error":
            raise PzcError(Diagnostic(
                "E-usage", "`pzc simulate` re-solves the task's final boxes with a linear "
                "objective at every step (by shifting the rows of one compiled MILP); it does not "
                "take `minimize error`", compiled.task.spans.get("objective", compiled.task.span),
                expected="a task with `minimize energy` or `minimize switches` and final boxes",
                help="give every final line a tolerance and minimise energy for the closed loop"))
        if spec_dist.input_noise and args.noise is None:
            raise PzcError(Diagnostic(
                "E-usage", "`pzc simulate` applies process noise per state signal; the task's "
                "`disturbance noise input` (noise through the input, thesis eq 4.1) is for sensor "
                "scheduling", spec_dist.span, expected="`disturbance noise SIGNAL STD, ...` or --noise",
                help="give the noise per signal with --noise, e.g. --noise 0.001rad,0.1rad/s"))
        offset = rr.parse_offset(args.offset) if args.offset is not None else spec_dist.offset
        if not is_level_task(compiled.switched) and args.backend != "highs":
            raise UsageError("on a circuit with modes (Case 2) the re-solves use the exact "
                             "mode DP; --backend does not apply")
        plant, std = _simulate_plant(compiled), None
        if args.noise is not None:
            std = rr.parse_noise(args.noise, plant.signal_names, plant.signal_units)
        elif spec_dist.noise:
            named = {sv.signal: sv.value for sv in spec_dist.noise}
            std = tuple(named.get(name, 0.0) for name in plant.signal_names)
        if std is not None:
            try:
                std = rr.noise_on_state(std, plant.S)
            except ValueError as exc:
                raise UsageError(str(exc)) from None
    except PzcError as exc:
        sources = _sources_for(exc.diagnostics)
        sources.update(rr.argument_sources(args.offset, args.noise))
        print(render_all(exc.diagnostics, sources), file=sys.stderr)
        return EXIT_BAD_INPUT
    with _stdout_guard(True):
        try:
            seed = args.seed if args.seed is not None else spec_dist.seed
            dist = rh.Disturbance(offset, std, seed)
            if not is_level_task(compiled.switched):
                from pzc.analysis.receding_modes import run_receding_modes

                result = run_receding_modes(compiled, dist)
            else:
                result = rh.run_receding(compiled, dist, args.backend)
        except rh.RecedingInfeasible as exc:
            print(f"pzc: task '{compiled.task.name}': {exc}; nothing to compare "
                  f"(`pzc compile` diagnoses the nominal task)", file=sys.stderr)
            return EXIT_FAILED
    if args.plot:
        rr.plot(result, args.plot)
    if args.json:
        sys.stdout.write(json.dumps(result.to_dict(), indent=2, default=float) + "\n")
    else:
        print(rr.render_text(result))
    return EXIT_OK if result.closed.ok else EXIT_FAILED


COMMANDS = {"compile": cmd_compile, "check": cmd_check, "graph": cmd_graph, "lqr": cmd_lqr,
            "sweep": cmd_sweep, "simulate": cmd_simulate, "schedule": cmd_schedule,
            "power": cmd_power, "gait": cmd_gait}


if __name__ == "__main__":
    sys.exit(main())
