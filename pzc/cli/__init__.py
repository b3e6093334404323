"""The `pzc` command: arguments -> one call -> rendering -> exit code (0 solved, 1
infeasible, solver failure or no answer, 2 bad input or usage, 3 internal error, 130
Ctrl-C). ``parser`` defines the arguments, ``commands`` runs one command each;
:func:`main` renders every error once."""
from __future__ import annotations

import contextlib
import os
import sys
from importlib import import_module

from pzc.cli import commands
from pzc.cli.commands import say
from pzc.cli.parser import make_parser
from pzc.diagnostics import (EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, PzcError,
                             Unanswered, UsageError, internal_error)
from pzc.grammar.source import render_error
from pzc.outputs import stdout_abandoned

__all__ = ["main", "UsageError"]


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MPLBACKEND", "agg")  # the CLI's own figures: a non-interactive backend
    argv, args = list(sys.argv[1:] if argv is None else argv), None
    words = [a for a in argv if a not in ("--debug", "-v", "--solver-log")]  # accepted anywhere on the line
    try:
        command = next((word for word in words if not word.startswith("-")), None)
        args = make_parser([command]).parse_args(words)  # only this command's options
        # -v, --solver-log or compile --verbose: the solver libraries' output on stderr meanwhile
        shown = bool({"-v", "--solver-log"} & set(argv)) or getattr(args, "verbose", False)
        with import_module("pzc.solvers.quiet").solver_output_shown_meanwhile() if shown else contextlib.nullcontext():
            return getattr(commands, "cmd_" + args.command)(args)
    except SystemExit as done:  # --help, --version
        return done.code or EXIT_OK
    except UsageError as exc:
        return say(f"pzc: error: {exc}\n(see `pzc --help`)", EXIT_BAD_INPUT, sys.stderr)
    except PzcError as exc:  # bad input (or a method's refusal): positioned diagnostics
        return say(render_error(exc), exc.exit_code, sys.stderr)
    except Unanswered as exc:  # a failed solve or a refused size: one line
        return say(f"pzc: {exc}", EXIT_FAILED, sys.stderr)
    except KeyboardInterrupt:  # Ctrl-C: one line, no traceback (a sweep keeps its finished rows)
        return say("pzc: interrupted", EXIT_INTERRUPTED, sys.stderr)
    except BrokenPipeError:  # `pzc ... | head`: the reader left; not an error of ours
        stdout_abandoned()
        return EXIT_OK
    except Exception as exc:  # a back end's refusal, else a bug of ours: never read as "infeasible"
        from pzc.solvers import refusal  # imported on failure only: `pzc --help` imports no solver

        refused = refusal(exc, getattr(args, "backend", None), getattr(args, "spec", ""))
        if refused is not None:  # not bad input: the task stands
            return say(render_error(refused), EXIT_FAILED, sys.stderr)
        traceback = "--debug" in argv or getattr(args, "verbose", False)  # else the line alone
        return say(internal_error(exc, vars(args) if args else {}, traceback), EXIT_INTERNAL, sys.stderr)
