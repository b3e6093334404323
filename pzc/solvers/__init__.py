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


def get_backend(name: str) -> Backend:
    """The back end called ``name``; raises UnknownBackend with close matches."""
    if name not in REGISTRY:
        from pzc.diagnostics import suggest

        hint = suggest(name, REGISTRY) or f"known back ends: {', '.join(REGISTRY)}"
        raise UnknownBackend(name, hint)
    module, cls = REGISTRY[name]
    return getattr(importlib.import_module(module), cls)()


def names_with(capability: str) -> list[str]:
    """The registered back ends that declare ``capability`` (base.CAPABILITIES), in order."""
    return [name for name in REGISTRY if capability in get_backend(name).capabilities]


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
]
