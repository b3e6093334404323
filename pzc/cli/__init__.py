"""The `pzc` command: arguments -> one call -> rendering -> exit code (0 solved, 1
infeasible, solver failure or no answer, 2 bad input or usage, 3 internal error, 130
Ctrl-C). ``parser`` defines the arguments, ``commands`` runs one command each;
:func:`main` renders every error once."""
from __future__ import annotations

import os
import sys

from pzc.cli.commands import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK
from pzc.diagnostics import PzcError, Unanswered, UsageError, internal_error
from pzc.grammar.source import render_error

__all__ = ["main", "UsageError"]


def main(argv: list[str] | None = None) -> int:
    from pzc.cli import commands
    from pzc.cli.parser import make_parser

    argv, args = list(sys.argv[1:] if argv is None else argv), None
    # --debug, -v and --solver-log are accepted anywhere on the line
    words = [a for a in argv if a not in ("--debug", "-v", "--solver-log")]
    shown = bool({"-v", "--solver-log", "--verbose"} & set(argv))  # solver banners, logs
    if shown:  # imported only then: `pzc --help` imports no solver
        from pzc.solvers.quiet import show_solver_output

        show_solver_output(True)
    try:
        try:
            command = next((word for word in words if not word.startswith("-")), None)
            args = make_parser([command]).parse_args(words)  # only this command's options
        except SystemExit as done:  # --help, --version
            return done.code or EXIT_OK
        return getattr(commands, "cmd_" + args.command)(args)
    except UsageError as exc:
        print(f"pzc: error: {exc}\n(see `pzc --help`)", file=sys.stderr)
        return EXIT_BAD_INPUT
    except PzcError as exc:  # bad input: positioned diagnostics
        print(render_error(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except Unanswered as exc:  # a failed solve or a refused size: one line
        print(f"pzc: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:  # Ctrl-C: one line, no traceback (a sweep keeps its finished rows)
        print("pzc: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `pzc ... | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except Exception as exc:  # a back end's refusal, else a bug of ours: never read as "infeasible"
        from pzc.solvers import refusal  # imported on failure only: `pzc --help` imports no solver

        refused = refusal(exc, getattr(args, "backend", None), getattr(args, "spec", ""))
        if refused is not None:  # not bad input: the task stands
            print(render_error(refused), file=sys.stderr)
            return EXIT_FAILED
        return _internal_error(exc, args, "--debug" in argv or os.getenv("PZC_TRACEBACK") == "1"
                               or getattr(args, "verbose", False))
    finally:  # the API called after main (tests, a notebook) is quiet again
        if shown:
            show_solver_output(False)


def _internal_error(exc: Exception, args, traceback: bool) -> int:
    """One line on stderr (exit 3); the traceback above it only with --debug, --verbose or
    PZC_TRACEBACK=1. The fuzz harness (fuzz/) fails on any input that gets here."""
    if traceback:
        import traceback as tb

        tb.print_exc()
    where = {label: getattr(args, name, None) for label, name in (("spec", "spec"), ("task", "task"),
                                                                  ("block", "name"))}
    print(internal_error(exc, where), file=sys.stderr)
    return EXIT_INTERNAL
