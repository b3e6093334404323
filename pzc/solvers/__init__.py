"""Registry of back ends: name -> module, imported only when the back end is used."""
from __future__ import annotations

import importlib

from pzc.solvers.base import Backend, BackendRefused, BackendUnavailable, SolveOptions

# name -> (module, class). Adding a back end is one module plus one line here.
REGISTRY: dict[str, tuple[str, str]] = {
    "highs": ("pzc.solvers.highs", "HighsBackend"),
    "pyomo": ("pzc.solvers.pyomo", "PyomoBackend"),
    "cvxpy": ("pzc.solvers.cvxpy", "CvxpyBackend"),
    "enumerate": ("pzc.solvers.enumerate", "EnumerateBackend"),
    "osqp": ("pzc.solvers.osqp", "OsqpBackend"),
}


class UnknownBackend(KeyError):
    def __init__(self, name: str, help: str):
        self.name, self.help = name, help
        super().__init__(f"unknown back end {name!r}. {help}")


def backend_names() -> list[str]:
    return list(REGISTRY)


def names_with(*capabilities: str, without: tuple = ()) -> list[str]:
    """Registered back ends declaring every one of ``capabilities`` and none of ``without``
    (pzc.solvers.base.CAPABILITIES), in registry order; e.g. the exact IR solvers are
    ``names_with("exact", without=("task",))``."""
    from pzc.solvers.base import CAPABILITIES

    unknown = (set(capabilities) | set(without)) - set(CAPABILITIES)
    if unknown:
        raise ValueError(f"unknown capabilities {sorted(unknown)}")
    return [name for name in REGISTRY if set(capabilities) <= (caps := get_backend(name).capabilities)
            and not caps & set(without)]


def not_solved(exc: BackendRefused | BackendUnavailable, backend: str, file: str = ""):
    """The diagnostic of a back end that refused the task or is not installed (the CLI
    renders it and exits 1), with a help line: what to install, or which other back ends
    prove their answers."""
    from pzc.codes import Code
    from pzc.diagnostics import NO_SPAN, Diagnostic, PzcError, Span

    be = get_backend(backend)
    if isinstance(exc, BackendUnavailable):
        code, help = Code.UNAVAILABLE, _install_help(be)
    else:
        others = [n for n in names_with("exact") if n != backend and get_backend(n).available()]
        code, help = Code.REFUSED, ("back ends that prove their answers: " + ", ".join(others)
                                    + " (`--backend NAME`)") if others else ""
    span = Span(file, 0, 0, 0, 0) if file else NO_SPAN  # the spec file, without a position
    return PzcError(Diagnostic(code, f"{backend}: {exc}", span, help=help))


def refusal(exc: BaseException, backend: str, spec: str = ""):
    """:func:`not_solved` for a back end that refused the task or is not installed (``spec``
    as given on the command line; ``-`` is standard input), None for any other exception."""
    if not isinstance(exc, (BackendRefused, BackendUnavailable)):
        return None
    from pzc.grammar.source import spec_name

    return not_solved(exc, backend, spec_name(spec) if spec else "")


def _install_help(be: Backend) -> str:
    if not be.available():
        return f"install the {be.name} back end's packages: pip install {' '.join(be.requires)}"
    return (f"without --solver the {be.name} back end runs {be.default_solver}; another solver "
            "must be installed first (pzc's `solvers` extra installs SCIP: pip install 'pzc[solvers]')")


def get_backend(name: str) -> Backend:
    """The back end called ``name``; raises UnknownBackend with close matches."""
    if name not in REGISTRY:
        from pzc.diagnostics import suggest

        hint = suggest(name, REGISTRY) or f"known back ends: {', '.join(REGISTRY)}"
        raise UnknownBackend(name, hint)
    module, cls = REGISTRY[name]
    return getattr(importlib.import_module(module), cls)()


__all__ = [
    "Backend",
    "BackendRefused",
    "BackendUnavailable",
    "SolveOptions",
    "REGISTRY",
    "UnknownBackend",
    "backend_names",
    "get_backend",
    "names_with",
    "not_solved",
]
