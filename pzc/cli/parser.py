"""The `pzc` command line as data: per command its help, one example and its options. A new
command is one entry in :data:`COMMANDS` and a ``cmd_NAME`` in pzc.cli.commands; a new option
is one line. Only the command being run gets its options (`pzc --help` imports no solver);
back-end choices come from the registry by capability (pzc.solvers.names_with)."""
from __future__ import annotations

import argparse
import textwrap

from pzc.diagnostics import UsageError
from pzc.util.version import VERSION

IMAGE = "an image (.png, .svg, .pdf, ...)"


def a(*names: str, **kwargs) -> tuple:
    """One argument: its names and argparse keyword arguments."""
    return names, kwargs


def flag(name: str, help: str) -> tuple:
    return a(name, action="store_true", help=help)


def backend(*capabilities: str, without: tuple = (), help: str = "the back end that solves the task"):
    """``--backend``: :func:`pzc.solvers.choose.choices` of ``capabilities``, when the parser is built."""
    def option() -> tuple:
        from pzc.solvers.choose import AUTO, choices

        return a("--backend", default=AUTO, choices=choices(*capabilities, without=without), help=help)
    return option


def schema_of() -> tuple:
    from pzc.report.schemas import schema_names

    names = schema_names()
    return a("of", metavar="COMMAND", choices=names, nargs="?", default="compile",
             help=f"one of: {', '.join(names)} (default: compile)")


SPEC = a("spec", help="the .pzs file; - reads it from standard input")
TASK = a("--task", help="task name (default: the first task)")
TRANSITIONS = ("edgeflow", "pairwise")
DYNAMICS = a("--dynamics", choices=["condensed", "sparse"], default="condensed",
             help="level circuits: the plant as condensed rows or as state variables")
SOLVER = a("--solver", help="solver of the back end (default: the back end's own, HiGHS)")
NO_SCALING = flag("--no-scaling", "solve the raw SI model")

#: name -> (help, example, arguments); an argument is an :func:`a` tuple or a function returning one
COMMANDS: dict[str, tuple[str, str, list]] = {
    "compile": ("compile, solve, verify by simulation and report", "pzc compile examples/brief.pzs --json", [
        SPEC, TASK, backend(), SOLVER, flag("--json", "print the result as JSON only"),
        a("--plot", metavar="FILE.png", help="draw signals and input"),
        a("--emit", metavar="FILE", help="write the compiled model (.lp, .mps, .ir)"),
        a("--emit-unscaled", metavar="FILE", help="write the model before scaling: objective in physical units"),
        a("--time-limit", type=float, metavar="SECONDS", help="solver time limit in seconds"),
        a("--transitions", choices=TRANSITIONS, help="transition rows (default chosen by measurement: pairwise)"),
        a("--products", choices=["hull", "bigm", "naive"], default="hull", help="mode circuits: products "
          "w·c (hull, big-M from derived bounds, or M = Vmax as in eq 3.19)"),
        flag("--no-certify", "mode circuits: skip the exact DP certificate"),
        flag("--no-warm-start", "MILP back ends: no starting solution (pulse search, DP incumbent)"),
        flag("--no-reference", "--backend osqp: skip the exact reference solve behind its optimality gap"),
        DYNAMICS, NO_SCALING, flag("--verbose", "show the solver log (on stderr with --json)")]),
    "check": ("parse and validate only", "cat examples/brief.pzs | pzc check -", [SPEC]),
    "explain": ("what a diagnostic code means (docs/diagnostics.md)", "pzc explain E-unit",
                [a("code", help="a code as printed, e.g. E-overdamped")]),
    "graph": ("print the circuit automaton as Graphviz DOT", "pzc graph examples/recovery_dynamic.pzs", [
        SPEC, a("--circuit", help="circuit name (default: the first circuit)"),
        a("--task", help="use this task's circuit, actuator and sample for edge costs"),
        a("--output", metavar="FILE.svg", help="also draw it into FILE (.svg, .png, .pdf) with Graphviz's dot")]),
    "lqr": ("compare the on-off optimum with a discrete LQR over a sweep of r",
            "pzc lqr examples/brief.pzs --r 1,100,10000", [
        SPEC, TASK, a("--r", help="comma-separated weights r (default: a log sweep)"),
        flag("--json", "print the controllers as JSON only")]),
    "sweep": ("solve a task over variations of spec values (docs/studies.md)",
              "pzc sweep examples/table21.pzs task.strict.horizon=1ms:3ms:0.5ms --workers 2", [
        SPEC, a("variations", nargs="+", metavar="PATH=VALUES",
                help="e.g. task.strict.horizon=1ms:3ms:0.5ms or circuit.onoff.supply=10V,20V"),
        a("--vary", action="append", default=[], metavar="PATH=VALUES",
          help="one more variation (also between other options; repeatable)"),
        a("--task", help="task to solve (default: the task the paths name, else the first)"),
        flag("--zip", "vary equal-length lists together (default: product)"),
        a("--zip-group", action="append", metavar="PATH,PATH", default=[],
          type=lambda group: [path.strip() for path in group.split(",")],
          help="vary these paths together; product with the rest (repeatable)"),
        backend(), SOLVER, DYNAMICS, NO_SCALING,
        a("--time-limit", type=float, metavar="SECONDS", help="solver time limit per point"),
        a("--transitions", choices=TRANSITIONS, default="pairwise", help="transition rows"),
        a("--workers", type=int, help="local processes (default: CPU count; 1 runs inline)"),
        a("--scheduler", metavar="ADDRESS", help="run on this Dask scheduler instead"),
        a("--out", metavar="FILE.csv", help="rows as CSV (default: <spec stem>_sweep.csv)"),
        a("--plot", metavar="FILE.png", help="objective, energy and power against the first value"),
        flag("--json", "print the summary and rows as JSON only"), flag("--quiet", "no progress bar")]),
    "power": ("the power system of a `power` block: storage, solar, battery, battery life (thesis chapter V, "
              "docs/power.md)", "pzc power examples/power.pzs --plot figs", [
        SPEC, a("--name", help="the power block (default: the first)"),
        flag("--json", "the computations as JSON on stdout"),
        a("--plot", metavar="DIR", help="a directory for Figs 5.3, 5.6 and 5.7 of the block's solar array")]),
    "gait": ("a gait against its power system: chargings per step, required vs available switching "
             "frequency, source, range (thesis 5.2-5.4)", "pzc gait examples/tripod.pzs --name fast", [
        SPEC, a("--name", help="the gait block (default: the first)"),
        a("--backend", default="auto", help="the back end that solves the gait's tasks"),
        flag("--json", "the gait against its power system as JSON on stdout")]),
    "schedule": ("sensor scheduling (thesis chapter IV): measurement times, Monte Carlo with integer "
                 "updates (docs/sensing.md)", "pzc schedule examples/sensing.pzs --task single --json", [
        SPEC, TASK, a("--backend", default="auto", help="step 1's solver: auto (default: enumerate while it "
                      "accepts the horizon, then the exact KD-tree search up to 40 steps, then the outer "
                      "approximation on HiGHS), kdtree, or a back end (highs, osqp, ...)"),
        flag("--json", "the schedule as JSON on stdout"),
        a("--plot", help=f"the reduced objective against the measurement time(s), {IMAGE}"),
        flag("--reduce-updates", "the thesis's procedure for the fewest updates (4.3, case 2)"),
        flag("--brute-force", "Monte Carlo over every (measurement, update) time pair (Fig 4.4)"),
        a("--workers", type=int, default=1, help="local processes for --brute-force and for per-sample "
          "MILP re-solves (remainders over 40 steps)"),
        a("--scheduler", help="a Dask scheduler address for the same"),
        a("--responses", help=f"time responses open vs one/two measurements (Figs 4.7, 4.8), {IMAGE}"),
        a("--full-measurement", help=f"the full-measurement curve (eq 4.22, Fig 4.2), {IMAGE}"),
        a("--table", help="write the on-board update table as JSON, a .json (thesis 4.4.2.4)"),
        a("--header", help="write the update table as a C header (.h) for a microcontroller"),
        a("--table-plot", help=f"probability and cumulative probability of the stored updates "
          f"(Figs 4.9-4.11), {IMAGE}")]),
    "simulate": ("receding-horizon closed loop vs open loop on a disturbed plant (docs/receding.md)",
                 "pzc simulate examples/receding.pzs --offset 2V --json", [
        SPEC, TASK, a("--offset", help="constant input offset the plant sees, e.g. 2V (negative: "
                      "--offset=-4V); default: the task's `disturbance offset`, else 0 V"),
        a("--noise", help="process noise std per state signal, e.g. 0.001rad,0.1rad/s; default: the task's "
          "`disturbance noise`"),
        a("--seed", type=int, help="seed of the process noise (default: the task's `disturbance seed`)"),
        # the loop shifts the rows of one compiled MILP: exact solvers of the IR alone
        backend("exact", without=("task",), help="the exact solver of each re-solve"),
        flag("--json", "print the comparison as JSON only"),
        a("--plot", metavar="FILE.png", help="both responses and inputs (Figs 2.10-2.13)"),
        a("--law", metavar="DIR", help="the C law of `pzc codegen --out DIR` makes every decision "
          "(host gcc), compared with the exact loop (docs/onboard.md)")]),
    "codegen": ("compile a task family to an on-board C law (docs/onboard.md)",
                "pzc codegen examples/onboard_micro.pzs --out law --format float32", [
        SPEC, TASK, a("--out", required=True, help="the directory to write (replaced whole)"),
        a("--law", default="receding", choices=("receding", "open-loop"), help="decide at every step, or once"),
        a("--format", default="double", choices=("double", "float32", "q15"), help="the C number format"),
        a("--max-bytes", type=int, default=16384, help="largest table size accepted")]),
    "examples": ("list the examples shipped with pzc, or copy them (docs/tutorial.md)", "pzc examples --copy ex", [
        a("--copy", metavar="DIR", help="copy them into DIR"), flag("--force", "--copy: overwrite files")]),
    "schema": ("print the JSON Schema of a command's --json output", "pzc schema compile", [schema_of]),
    "lsp": ("serve the .pzs language server to an editor over stdin/stdout (docs/editors.md)",
            "pzc lsp --stdio", [flag("--stdio", "talk LSP over stdin/stdout (the default and only transport)")]),
    "completion": ("print a shell completion script (shtab)", "pzc completion bash > ~/.pzc-completion",
                   [a("shell", choices=["bash", "zsh", "tcsh"], help="the shell to complete in")]),
}


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse exits 2 as well; keep our wording
        raise UsageError(message)


class Formatter(argparse.RawDescriptionHelpFormatter):
    """Every option's help ends with its default, unless the text already says it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if not action.option_strings or "default" in text or action.nargs == 0:
            return text  # positionals, flags, and texts that say the default in words
        return text + (" (default: none)" if action.default in (None, []) else " (default: %(default)s)")


def make_parser(commands=None, files=None) -> argparse.ArgumentParser:
    """The parser, with the options of ``commands`` (default: all; the others are listed
    by name only). ``files``: shtab's completion marker for the spec arguments."""
    p = Parser(prog="pzc", description="Energy-optimal switching control of piezoelectric actuators",
               formatter_class=Formatter)
    p.add_argument("--version", action="version", version=f"pzc {VERSION}", help="print the version")
    p.add_argument("-v", "--solver-log", action="store_true", help="show the solver libraries' banners, logs "
                   "and warnings on stderr (default: captured; accuracy warnings in the report); accepted "
                   "anywhere on the line")
    p.add_argument("--debug", action="store_true", help="show the Python traceback of an internal "
                   "error (exit code 3; also PZC_TRACEBACK=1); accepted anywhere on the line")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name, (summary, example, arguments) in COMMANDS.items():
        c = sub.add_parser(name, help=summary, description=textwrap.fill(summary, 79),
                           epilog=f"example:\n  {example}", formatter_class=Formatter)
        for argument in arguments if commands is None or name in commands else ():
            names, kwargs = argument() if callable(argument) else argument
            action = c.add_argument(*names, **kwargs)
            if files is not None and names == ("spec",):
                action.complete = files
    return p
