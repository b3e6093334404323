"""One BLAS thread for pzc's small dense operations.

pzc's dense matrices are tiny (a plant's 2x2 or 3x3 ZOH exponential, the modes' n x n
maps): a second OpenBLAS thread cannot speed them up, but it is woken for every call
and, on a machine whose cores are busy, costs more than the work (measured: building a
level task's switched task 6.6 -> 0.6 ms CPU with one thread, docs/performance.md).
:func:`one_blas_thread` limits the BLAS pools for the duration of a call, so the
limit holds for pzc's own work and never for the caller's code around it.

The controller that finds the loaded BLAS libraries costs about 3 ms to build, so it
is kept, and built again only when numpy's or scipy's BLAS was loaded since.
"""
from __future__ import annotations

import sys

_controller = None
_seen: tuple = ()


def _loaded() -> tuple[bool, bool]:
    return "numpy" in sys.modules, "scipy.linalg" in sys.modules


def one_blas_thread(with_scipy: bool = False):
    """A context manager: every loaded BLAS pool at one thread inside it.
    ``with_scipy``: load scipy.linalg first (its BLAS is a library of its own), for work
    that will call it (the discretisation's matrix exponential)."""
    global _controller, _seen
    from threadpoolctl import ThreadpoolController

    if with_scipy:
        import scipy.linalg  # noqa: F401  (its BLAS must be loaded to be limited)
    if _controller is None or _loaded() != _seen:
        _controller, _seen = ThreadpoolController(), _loaded()
    return _controller.limit(limits=1, user_api="blas")


def in_one_blas_thread(fn):
    """Decorator: ``fn`` runs inside :func:`one_blas_thread`."""
    import functools

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        with one_blas_thread():
            return fn(*args, **kwargs)

    return wrapped
