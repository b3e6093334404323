"""The `pzc` command: arguments -> API calls -> exit codes (0 solved, 1 infeasible or
solver failure, 2 bad input or usage, 3 internal error, 130 interrupted by Ctrl-C).

``parser`` defines the arguments, ``commands`` runs one command each; :func:`main`
renders every error once: diagnostics (pzc.diagnostics.render, exit 2), a back end that
refused the task or is not installed (a diagnostic with a help line, exit 1), usage
errors, Ctrl-C, and anything else as an internal error (exit 3)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

from pzc.cli.commands import (EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERNAL, EXIT_INTERRUPTED,
                              EXIT_OK, COMMANDS)
from pzc.diagnostics import Diagnostic, PzcError, UsageError, render_all

__all__ = ["main", "UsageError"]


def main(argv: list[str] | None = None) -> int:
    from pzc.cli.parser import make_parser
    from pzc.solvers.base import BackendRefused, BackendUnavailable
    from pzc.solvers.quiet import show_solver_output

    argv, args = list(sys.argv[1:] if argv is None else argv), None
    show_solver_output(bool({"-v", "--solver-log", "--verbose"} & set(argv)))  # solver banners, logs
    try:  # --debug, -v and --solver-log are accepted anywhere on the line
        args = make_parser().parse_args([a for a in argv if a not in ("--debug", "-v", "--solver-log")])
        return COMMANDS[args.command](args)
    except UsageError as exc:
        print(f"pzc: error: {exc}\n(see `pzc --help`)", file=sys.stderr)
        return EXIT_BAD_INPUT
    except PzcError as exc:
        _render(exc)
        return EXIT_BAD_INPUT
    except (BackendRefused, BackendUnavailable) as exc:  # not bad input: the task stands
        from pzc.solvers import not_solved

        _render(not_solved(exc, args.backend, getattr(args, "spec", "")))
        return EXIT_FAILED
    except KeyboardInterrupt:  # Ctrl-C: one line, no traceback (a sweep keeps its finished rows)
        print("pzc: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `pzc ... | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except Exception as exc:  # last resort: a bug of ours must never read as "infeasible"
        return _internal_error(exc, args, "--debug" in argv)
    finally:  # the API called after main (tests, a notebook) is quiet again
        show_solver_output(False)


def _render(exc: PzcError) -> None:
    """The diagnostics with their source lines: the spec files', and the texts the error
    carries for spans outside them (command-line arguments)."""
    print(render_all(exc.diagnostics, {**_sources_for(exc.diagnostics), **exc.sources}), file=sys.stderr)


def _sources_for(diags: list[Diagnostic]) -> dict[str, str]:
    from pzc.grammar.source import for_display

    out = {}
    for d in diags:
        path = Path(d.span.file)
        if d.span.file not in out and path.is_file():
            out[d.span.file] = for_display(path)
    return out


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
