"""One ``cmd_NAME`` per `pzc` command NAME: options -> one pipeline, analysis or study call ->
rendering -> exit code (pzc.cli.main renders the errors). The decisions and computations
are in the modules called."""
from __future__ import annotations

import contextlib
import sys

from pzc.cli.parser import make_parser
from pzc.outputs import writes

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a Ctrl-C


def quiet():
    """pzc.solvers.quiet (the solver libraries' output), imported only when a command asks
    for it: `pzc --help` imports no solver."""
    from pzc.solvers import quiet

    return quiet


def guarded(call, *arguments, guard: bool = True):
    """``call(*arguments)`` with C-level solver banners (HiGHS prints one on fd 1) kept off
    stdout (to stderr) when ``guard``."""
    with quiet().fd_stdout_to_stderr() if guard else contextlib.nullcontext():
        return call(*arguments)


def answer(args, document, text, ok: bool = True) -> int:
    """``document()`` as strict JSON with --json, else ``text()``, on stdout; exit 0 when
    ``ok``, else 1."""
    from pzc.report.strict_json import dumps

    return say(dumps(document()) if getattr(args, "json", False) else text(), EXIT_OK if ok else EXIT_FAILED)


def say(text: str, code: int = EXIT_OK, file=None, end: str = "\n") -> int:
    """``text`` on stdout (or ``file``); returns the exit code ``code``."""
    print(text, file=file, end=end)
    return code


def cmd_check(args) -> int:
    from pzc.semantic.load import load  # the parse and analyse stages only: a fast check

    spec = load(args.spec)
    return say(f"{spec.file if args.spec == '-' else args.spec}: ok — {len(spec.actuators)} actuator(s), "
               f"{len(spec.circuits)} circuit(s), {len(spec.tasks)} task(s): {', '.join(spec.tasks) or '-'}")


def cmd_explain(args) -> int:
    from pzc.diagnostics import explain_code

    return say(explain_code(args.code))


def cmd_graph(args) -> int:
    import pzc.pipeline as api
    from pzc.analysis.graph import spec_dot

    return say(spec_dot(api.load(args.spec), args.circuit, args.task))


@writes(plot="plot", emit="model")
def cmd_compile(args) -> int:
    from pzc.analysis.robust_compile import compile_spec
    from pzc.lower import LoweringOptions
    from pzc.solvers import SolveOptions

    lowering = LoweringOptions(args.transitions, args.dynamics, not args.no_scaling, args.products)
    options = SolveOptions(solver=args.solver, time_limit=args.time_limit,
                           verbose=quiet().solver_output_shown(),  # -v, --solver-log or --verbose
                           certify=not args.no_certify, reference=not args.no_reference,
                           warm_start=not args.no_warm_start)
    done = guarded(compile_spec, args.spec, args.task, args.backend, options, lowering, args.emit,
                   guard=not args.verbose)  # solver banners go to stderr, not the report
    if args.plot:
        done.plot(args.plot)
    return say(done.result.to_json() if args.json else done.text(), EXIT_OK if done.result.ok else EXIT_FAILED)


@writes(plot="directory")
def cmd_power(args) -> int:
    from pzc.analysis.power.from_spec import power_from_file, power_ok, text

    rep = guarded(power_from_file, args.spec, args.name, args.plot)
    return answer(args, lambda: rep, lambda: text(rep), power_ok(rep))


def cmd_gait(args) -> int:
    from pzc.analysis.power.gait import gait_from_file, gait_ok, text

    rep = guarded(gait_from_file, args.spec, args.name, args.backend)
    return answer(args, lambda: rep, lambda: text(rep), gait_ok(rep))


@writes(plot="plot", responses="plot", full_measurement="plot", table="json", header="header",
        table_plot="plot")
def cmd_schedule(args) -> int:
    from pzc.analysis.sensing.extras import Requests
    from pzc.analysis.sensing.schedule_task import schedule_from_file

    asked = Requests.of(args, progress=not args.json)
    done = guarded(schedule_from_file, args.spec, args.task, args.backend, asked)
    return answer(args, done.document, done.text, done.ok)


def cmd_lqr(args) -> int:
    from pzc.analysis.lqr import lqr_from_file

    study = guarded(lqr_from_file, args.spec, args.task, args.r, guard=args.json)
    return answer(args, study.table, study.text)


@writes(out="csv", plot="plot")
def cmd_sweep(args) -> int:
    """Exit 0 when every point solved and verified, 1 when some did not (the files still
    hold every row), 130 on Ctrl-C (the files then hold the finished points)."""
    from pzc.lower import LoweringOptions
    from pzc.solvers import SolveOptions
    from pzc.study import SweepInterrupted, progress_bar, sweep_to_files

    try:
        result, out = sweep_to_files(
            args.spec, args.variations + args.vary, args.task, out=args.out, plot=args.plot,
            workers=args.workers, progress=lambda: progress_bar(enabled=not args.quiet),
            zipped=args.zip or args.zip_group, backend=args.backend, scheduler=args.scheduler,
            solve_options=SolveOptions(solver=args.solver, time_limit=args.time_limit),
            lowering=LoweringOptions(args.transitions, args.dynamics, not args.no_scaling))
    except SweepInterrupted as stop:  # one line on stderr
        if stop.result.rows:
            print(stop.result.report(stop.csv_path, args.plot, args.json, interrupted=True))
        return say(stop.note(stop.csv_path, args.plot), EXIT_INTERRUPTED, sys.stderr)
    return say(result.report(out, args.plot, args.json), EXIT_OK if result.ok else EXIT_FAILED)


@writes(plot="plot")
def cmd_simulate(args) -> int:
    from pzc.codegen.closed_loop import simulate  # --law DIR: the compiled C law decides (docs/onboard.md)

    run = guarded(simulate, args.spec, args.task, args.offset, args.noise, args.seed, args.backend, args.law)
    if args.plot:
        run.plot(args.plot)
    return answer(args, run.document, run.text, run.ok)


def cmd_codegen(args) -> int:
    """0 when the law meets the final box on every feasible point checked, 1 when it does
    not, gcc is missing or the method refuses the family (E-refused: its deterministic
    candidate budget), 2 for bad input."""
    from pzc.codegen import generate_for_command

    gen = generate_for_command(args.spec, args.task, args.out, args.law, args.format, args.max_bytes)
    return answer(args, None, gen.text, gen.ok)  # no --json: the text


def cmd_schema(args) -> int:
    from pzc.report.schemas import schema_text

    return say(schema_text(args.of), end="")


def cmd_lsp(args) -> int:
    from pzc.lsp import main  # pygls: the [lsp] extra

    return main([])


def cmd_completion(args) -> int:
    import shtab  # spec arguments complete file names

    return say(shtab.complete(make_parser(files=shtab.FILE), args.shell))
