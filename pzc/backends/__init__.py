"""Registry of back ends: name -> module, imported only when the back end is used."""
from __future__ import annotations

import importlib

from pzc.backends.base import Backend, BackendRefused, BackendUnavailable, SolveOptions

# name -> (module, class). Adding a back end is one module plus one line here.
REGISTRY: dict[str, tuple[str, str]] = {
    "highs": ("pzc.backends.highs", "HighsBackend"),
    "pyomo": ("pzc.backends.pyomo", "PyomoBackend"),
    "cvxpy": ("pzc.backends.cvxpy", "CvxpyBackend"),
    "enumerate": ("pzc.backends.enumerate", "EnumerateBackend"),
    "osqp": ("pzc.backends.osqp", "OsqpBackend"),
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


__all__ = [
    "Backend",
    "BackendRefused",
    "BackendUnavailable",
    "SolveOptions",
    "REGISTRY",
    "UnknownBackend",
    "backend_names",
    "get_backend",
]
