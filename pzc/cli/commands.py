"""One function per `pzc` command: arguments -> API or analysis call -> output -> exit code
(0 solved, 1 infeasible or solver failure, 2 bad input or usage; pzc.cli.main renders
errors). The decisions and the computations are in the modules each command calls."""
from __future__ import annotations

import contextlib
import json
import sys
from pathlib import Path

from pzc.diagnostics import PzcError, UsageError, suggest
from pzc.outputs import checked_option, writes

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a Ctrl-C


@contextlib.contextmanager
def stdout_guard(enabled: bool = True):
    """Keep C-level solver banners (HiGHS prints one on fd 1) off stdout: to stderr."""
    if not enabled:
        yield
        return
    from pzc.solvers.quiet import fd_stdout_to_stderr

    with fd_stdout_to_stderr():
        yield


def print_json(document) -> None:
    sys.stdout.write(json.dumps(document, indent=2, default=float) + "\n")


def cmd_check(args) -> int:
    import pzc.pipeline as api

    spec = api.load(args.spec)
    print(f"{args.spec}: ok — {len(spec.actuators)} actuator(s), {len(spec.circuits)} "
          f"circuit(s), {len(spec.tasks)} task(s): {', '.join(spec.tasks) or '-'}")
    return EXIT_OK


def cmd_explain(args) -> int:
    from pzc.codes import close_matches, explain, lookup

    code = lookup(args.code)
    if code is None:
        near = close_matches(args.code)
        raise UsageError(f"unknown diagnostic code {args.code!r}; " + (
            f"did you mean {' or '.join(near)}?" if near else "the codes are listed in docs/diagnostics.md"))
    print(explain(code))
    return EXIT_OK


def cmd_graph(args) -> int:
    import pzc.pipeline as api
    from pzc.analysis.graph import spec_dot

    print(spec_dot(api.load(args.spec), args.circuit, args.task))
    return EXIT_OK


@writes(plot="plot", emit="model")
def cmd_compile(args) -> int:
    import pzc.pipeline as api
    from pzc.lower import LoweringOptions
    from pzc.pipeline import write_model
    from pzc.report import plot, render_text
    from pzc.solvers import SolveOptions

    lowering = LoweringOptions(args.transitions, args.dynamics, not args.no_scaling, args.products)
    options = SolveOptions(solver=args.solver, time_limit=args.time_limit, verbose=args.verbose,
                           certify=not args.no_certify, reference=not args.no_reference)
    spec = api.load(args.spec)
    if api.pick_task(spec, args.task).robust is not None and not args.emit:
        return _compile_robust(args, spec, lowering, options)
    with stdout_guard(not args.verbose):  # solver banners go to stderr, not the report
        compiled = api.build(spec, args.task, lowering)
        if args.emit:
            write_model(compiled, args.emit)
        result = api.finish(compiled, args.backend, *api.solve(compiled, args.backend, options))
    if args.plot and result.sequence:
        plot(result, args.plot)
    print(result.to_json() if args.json else render_text(result))
    return EXIT_OK if result.ok else EXIT_FAILED


def _compile_robust(args, spec, lowering, options) -> int:
    """A task with a ``robust`` line: the loop of thesis Fig 2.8, then its report."""
    from pzc.analysis.robust.report import plot_robust, robust_text
    from pzc.analysis.robust_compile import compile_robust
    from pzc.report import render_text

    with stdout_guard(not args.verbose):
        result, outcome = compile_robust(spec, args.task, args.backend, options, lowering)
    if args.plot and outcome.inputs is not None:
        plot_robust(outcome, args.plot)
    print(result.to_json() if args.json else render_text(result) + "\n" + robust_text(outcome))
    return EXIT_OK if result.ok else EXIT_FAILED


@writes(plot="directory")
def cmd_power(args) -> int:
    """Thesis chapter V: what a `power` block's storage, solar array and battery give."""
    import pzc.pipeline as api
    from pzc.analysis.power.from_spec import named_block, report, text, write_plots

    spec = api.load(args.spec)
    chosen = named_block(spec.powers, args.name, "power", spec.file,
                          "a `power NAME { storage ... window ... }` block", "examples/power.pzs")
    with stdout_guard():
        rep = report(chosen)
    if args.plot:
        rep["plots"] = [str(p) for p in write_plots(chosen, args.plot)]
    print_json(rep) if args.json else print(text(rep))
    return EXIT_FAILED if rep.get("battery", {}).get("warnings") else EXIT_OK


def cmd_gait(args) -> int:
    """Thesis 5.2-5.4 and Fig 5.8: a gait's tasks against its power system."""
    import pzc.pipeline as api
    from pzc.analysis.power.from_spec import named_block
    from pzc.analysis.power.gait import gait_report, text
    from pzc.solvers import UnknownBackend, get_backend

    try:  # before any task is solved
        get_backend(args.backend)
    except UnknownBackend as exc:
        raise UsageError(f"--backend: unknown back end {exc.name!r}; {exc.help}") from None
    spec = api.load(args.spec)
    gait = named_block(spec.gaits, args.name, "gait", spec.file,
                        "a `gait NAME { power P rate R move TASK, ... }` block", "examples/tripod.pzs")
    with stdout_guard():
        rep = gait_report(spec, gait, args.backend)
    print_json(rep) if args.json else print(text(rep))
    return EXIT_OK if rep["source"] != "neither" and not rep["failed"] else EXIT_FAILED


@writes(plot="plot", responses="plot", full_measurement="plot", table="json", header="header",
        table_plot="plot")
def cmd_schedule(args) -> int:
    """Sensor scheduling (thesis chapter IV): the three steps of section 4.3, then what
    the flags ask for; exit 1 when step 1 or a re-solve fails or refuses its size."""
    import pzc.pipeline as api
    from pzc.analysis.sensing.extras import Requests, schedule_extras
    from pzc.analysis.sensing.milp_resolve import ResolveFailed
    from pzc.analysis.sensing.step_one import StepOneFailed, step_one_backends
    from pzc.analysis.sensing_solve import HorizonTooLong, TableTooLarge
    from pzc.analysis.sensing.schedule_task import schedule, summary, text

    if args.backend not in step_one_backends():
        raise UsageError(f"unknown back end {args.backend!r} for --backend: "
                         + (suggest(args.backend, step_one_backends())
                            or f"expected one of {', '.join(step_one_backends())}"))
    spec = api.load(args.spec)
    try:
        with stdout_guard():
            found, result = schedule(spec, args.task, backend=args.backend, workers=args.workers,
                                     scheduler=args.scheduler)
        extras = schedule_extras(found, api.pick_task(spec, args.task), Requests(
            args.plot, args.table, args.header, args.table_plot, args.reduce_updates, args.brute_force,
            args.responses, args.full_measurement, args.workers, args.scheduler, progress=not args.json))
    except (StepOneFailed, ResolveFailed, HorizonTooLong, TableTooLarge) as exc:
        print(f"pzc: schedule: {exc}", file=sys.stderr)  # a refusal or a failed solve
        return EXIT_FAILED
    lines = extras.pop("lines")
    if args.json:
        print_json({**summary(found, result), **extras})
    else:
        print("\n".join([text(found, result)] + ["  " + line for line in lines]))
    return EXIT_OK if found.assumption_holds else EXIT_FAILED


def cmd_lqr(args) -> int:
    import pzc.pipeline as api
    from pzc.analysis.lqr import default_r_values, levels_only, lqr_sweep, parse_r_values

    try:  # bad weights fail before the solve
        r_values = parse_r_values(args.r) if args.r else None
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    compiled = levels_only(api.build(api.load(args.spec), args.task))
    with stdout_guard(args.json):
        _, levels = api.solve(compiled, "highs")
    study = lqr_sweep(compiled.switched, r_values or default_r_values(compiled.switched),
                      onoff_levels=levels)
    print_json(study.table()) if args.json else print(study.text())
    return EXIT_OK


@writes(out="csv", plot="plot")
def cmd_sweep(args) -> int:
    """`pzc sweep`: plan (all points checked first), run, write CSV/plot; exit 0 when every
    point solved and verified, 1 when some did not (the files still hold every row), 130
    on Ctrl-C (the files then hold the rows of the points that had finished)."""
    from pzc.lower import LoweringOptions
    from pzc.solvers import SolveOptions
    from pzc.study import SweepInterrupted, progress_bar, sweep
    from pzc.study.plan import argument_sources

    out = args.out or f"{Path(args.spec).stem}_sweep.csv"
    checked_option(out, "csv", "--out")  # the default, in the current directory
    if args.workers is not None and args.workers < 1:
        raise UsageError("--workers must be at least 1")
    variations = args.variations + args.vary
    try:
        with progress_bar(enabled=not args.quiet) as on_done:
            zipped = args.zip or [[p.strip() for p in g.split(",")] for g in args.zip_group]
            result = sweep(args.spec, variations, args.task, zipped=zipped, backend=args.backend,
                           solve_options=SolveOptions(solver=args.solver, time_limit=args.time_limit),
                           lowering=LoweringOptions(args.transitions, args.dynamics, not args.no_scaling),
                           workers=args.workers, scheduler=args.scheduler, on_done=on_done)
    except PzcError as exc:  # positions may point into the PATH=VALUES arguments
        exc.sources.update(argument_sources(variations))
        raise
    except SweepInterrupted as stop:  # keep the finished points, one line on stderr
        if stop.result.rows:
            stop.result.write(out, args.plot)
            print(stop.result.report(out, args.plot, args.json, interrupted=True))
        print(stop.note(out, args.plot), file=sys.stderr)
        return EXIT_INTERRUPTED
    result.write(out, args.plot)
    print(result.report(out, args.plot, args.json))
    if not args.json:
        print(f"{result.solved}/{len(result.rows)} points solved and verified in "
              f"{result.elapsed_s:.1f} s; rows in {out}" + (f", plot in {args.plot}" if args.plot else ""))
    return EXIT_OK if result.ok else EXIT_FAILED


@writes(plot="plot")
def cmd_simulate(args) -> int:
    """`pzc simulate`: 0 when the closed loop ends inside every final box, 1 when it
    misses one or the nominal task has no solution, 2 for bad input."""
    import pzc.pipeline as api
    from pzc.analysis import closed_loop
    from pzc.analysis.receding import report as rr
    from pzc.analysis.receding import RecedingInfeasible

    compiled = api.build(api.load(args.spec), args.task)
    dist = closed_loop.disturbance(compiled, args.offset, args.noise, args.seed, args.backend)
    with stdout_guard():
        try:
            result = closed_loop.run(compiled, dist, args.backend)
        except RecedingInfeasible as exc:
            print(f"pzc: task '{compiled.task.name}': {exc}; nothing to compare "
                  f"(`pzc compile` diagnoses the nominal task)", file=sys.stderr)
            return EXIT_FAILED
    if args.plot:
        rr.plot(result, args.plot)
    print_json(result.to_dict()) if args.json else print(rr.render_text(result))
    return EXIT_OK if result.closed.ok else EXIT_FAILED


def cmd_codegen(args) -> int:
    """`pzc codegen`: 0 when the law meets the final box on every feasible point checked,
    1 when it does not, gcc is missing or the method refuses the family (E-refused: its
    deterministic candidate budget ran out), 2 for bad input."""
    from pzc.codegen import generate, progress_bar, render
    from pzc.codegen.exactness import ToolchainMissing
    from pzc.codegen.law import LawRefused
    from pzc.diagnostics import render_all

    try:
        with progress_bar() as progress:
            gen = generate(args.spec, args.task, args.out, args.law, args.format, args.max_bytes,
                           progress=progress)
    except ToolchainMissing as exc:
        print(f"pzc: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except LawRefused as exc:  # the method's budget, not the input: exit 1 (docs/diagnostics.md)
        print(render_all(exc.diagnostics), file=sys.stderr)
        return EXIT_FAILED
    print(render(gen))
    return EXIT_OK if gen.ok else EXIT_FAILED


COMMANDS = {"codegen": cmd_codegen, "compile": cmd_compile, "check": cmd_check, "explain": cmd_explain, "graph": cmd_graph,
            "lqr": cmd_lqr, "sweep": cmd_sweep, "simulate": cmd_simulate, "schedule": cmd_schedule,
            "power": cmd_power, "gait": cmd_gait}
