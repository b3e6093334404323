"""One ``cmd_NAME`` per `pzc` command NAME: options -> one pipeline, analysis or study call ->
rendering -> exit code (pzc.cli.main renders the errors). The decisions and computations
are in the modules called."""
from __future__ import annotations

import sys

from pzc.cli.parser import make_parser
from pzc.diagnostics import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
from pzc.outputs import writes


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
    from pzc.semantic.load import check_line  # the parse and analyse stages only: a fast check

    return say(check_line(args.spec))


def cmd_explain(args) -> int:
    from pzc.diagnostics import explain_code

    return say(explain_code(args.code))


@writes(output="graph")
def cmd_graph(args) -> int:
    from pzc.analysis.graph import dot_from_file, render_dot

    text = dot_from_file(args.spec, args.circuit, args.task)
    if args.output:
        render_dot(text, args.output)
    return say(text)


@writes(plot="plot", emit="model", emit_unscaled="model")
def cmd_compile(args) -> int:
    from pzc.analysis.robust_compile import compile_spec
    from pzc.lower import LoweringOptions
    from pzc.solvers import SolveOptions

    lowering = LoweringOptions(args.transitions, args.dynamics, not args.no_scaling, args.products)
    options = SolveOptions(solver=args.solver, time_limit=args.time_limit, certify=not args.no_certify,
                           reference=not args.no_reference, warm_start=not args.no_warm_start)
    done = compile_spec(args.spec, args.task, args.backend, options, lowering, args.emit,
                        args.emit_unscaled)
    if args.plot:
        done.plot(args.plot)
    return answer(args, done.result.to_dict, done.text, done.result.ok)


@writes(plot="directory")
def cmd_power(args) -> int:
    from pzc.analysis.power.from_spec import power_from_file, power_ok, text

    rep = power_from_file(args.spec, args.name, args.plot)
    return answer(args, lambda: rep, lambda: text(rep), power_ok(rep))


def cmd_gait(args) -> int:
    from pzc.analysis.power.gait import gait_from_file, gait_ok, text

    rep = gait_from_file(args.spec, args.name, args.backend)
    return answer(args, lambda: rep, lambda: text(rep), gait_ok(rep))


@writes(plot="plot", responses="plot", full_measurement="plot", table="json", header="header",
        table_plot="plot")
def cmd_schedule(args) -> int:
    from pzc.analysis.sensing.extras import Requests
    from pzc.analysis.sensing.schedule_task import schedule_from_file

    asked = Requests.of(args, progress=not args.json)
    done = schedule_from_file(args.spec, args.task, args.backend, asked)
    return answer(args, done.document, done.text, done.ok)


def cmd_lqr(args) -> int:
    from pzc.analysis.lqr import lqr_from_file

    study = lqr_from_file(args.spec, args.task, args.r)
    return answer(args, study.table, study.text)


@writes(out="csv", plot="plot")
def cmd_sweep(args) -> int:
    """Exit 0 when every point solved and verified, 1 when some did not (the files still
    hold every row), 130 on Ctrl-C (the files then hold the finished points)."""
    from pzc.lower import LoweringOptions
    from pzc.solvers import SolveOptions
    from pzc.study import SweepInterrupted, sweep_to_files

    try:
        result, out = sweep_to_files(
            args.spec, args.variations + args.vary, args.task, out=args.out, plot=args.plot,
            workers=args.workers, progress=not args.quiet,
            zipped=args.zip or args.zip_group, backend=args.backend, scheduler=args.scheduler,
            solve_options=SolveOptions(solver=args.solver, time_limit=args.time_limit),
            lowering=LoweringOptions(args.transitions, args.dynamics, not args.no_scaling))
    except SweepInterrupted as stop:  # the finished points' report, then one line on stderr
        say(stop.report(args.json), end="")
        return say(stop.note(), EXIT_INTERRUPTED, sys.stderr)
    return say(result.report(out, args.plot, args.json), EXIT_OK if result.ok else EXIT_FAILED)


@writes(plot="plot")
def cmd_simulate(args) -> int:
    from pzc.codegen.closed_loop import simulate  # --law DIR: the compiled C law decides (docs/onboard.md)

    run = simulate(args.spec, args.task, args.offset, args.noise, args.seed, args.backend, args.law)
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


def cmd_examples(args) -> int:
    from pzc.util.examples import examples_text

    return say(examples_text(args.copy, args.force))


def cmd_schema(args) -> int:
    from pzc.report.schemas import schema_text

    return say(schema_text(args.of), end="")


def cmd_lsp(args) -> int:
    from pzc.lsp import main  # pygls: the [lsp] extra

    return main([])


def cmd_completion(args) -> int:
    import shtab  # spec arguments complete file names

    return say(shtab.complete(make_parser(files=shtab.FILE), args.shell))
