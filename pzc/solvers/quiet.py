"""Keep solver chatter off standard output.

HiGHS prints a banner from C++ on file descriptor 1 the first time a ``Highs`` object is
created in a process, before any option can switch it off. ``pzc ... --json`` must keep
stdout for the JSON document alone, so the CLI (and the back ends, around the first
solver object) redirect OS-level fd 1 to fd 2 while solver code runs.

Pyomo logs its warnings (deprecations, solver notes) through a handler of its own that
writes to ``sys.stdout``; while pzc calls Pyomo, those records go to stderr instead.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import sys
from contextlib import contextmanager
from typing import Iterator

_libc = None


def _flush_c_stdio() -> None:
    """Flush the C library's stdio buffers (a banner may still sit in libc's buffer when
    stdout is a pipe; flushed later it would land on the restored fd 1)."""
    global _libc
    try:
        if _libc is None:
            name = ctypes.util.find_library("c") if os.name != "nt" else "msvcrt"
            _libc = ctypes.CDLL(name) if name else ctypes.CDLL(None)
        _libc.fflush(None)
    except Exception:  # no libc to flush (exotic platforms): nothing to do
        pass


def _flush_python_stdout() -> None:
    for stream in (sys.stdout, sys.__stdout__):
        try:
            if stream is not None:
                stream.flush()
        except Exception:
            pass


@contextmanager
def fd_stdout_to_stderr() -> Iterator[None]:
    """Send everything written to file descriptor 1 (Python or C) to fd 2 meanwhile.

    Nests safely. Output written by Python before entering stays on stdout; output
    written inside, at either level, goes to stderr.
    """
    _flush_python_stdout()
    _flush_c_stdio()
    try:
        saved = os.dup(1)
    except OSError:  # fd 1 is closed: nothing can pollute it
        yield
        return
    try:
        os.dup2(2, 1)
        yield
    finally:
        _flush_python_stdout()
        _flush_c_stdio()
        os.dup2(saved, 1)
        os.close(saved)


_banner_shown = False


def absorb_highs_banner() -> None:
    """Create one throwaway ``highspy.Highs`` with fd 1 sent to stderr, so the once-per-
    process banner never reaches stdout, whichever library creates the next HiGHS object
    (highspy directly, Pyomo or cvxpy)."""
    global _banner_shown
    if _banner_shown:
        return
    import highspy

    with fd_stdout_to_stderr():
        highspy.Highs()
    _banner_shown = True


class _CurrentStderrHandler(logging.StreamHandler):
    """A handler that writes to whatever ``sys.stderr`` is when a record arrives (so a
    test's captured stderr, or a redirected one, gets it)."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, _value) -> None:  # StreamHandler.__init__ assigns it; ignored
        pass


@contextmanager
def pyomo_log_to_stderr() -> Iterator[None]:
    """Meanwhile, Pyomo's default log handler (``pyomo.common.log.pyomo_handler``, bound to
    stdout) is swapped for one on stderr with the same format and filters. Nests safely;
    a handler the user attached to the ``pyomo`` logger is left alone."""
    from pyomo.common import log as pyomo_log

    logger = logging.getLogger("pyomo")
    default = pyomo_log.pyomo_handler
    if default not in logger.handlers:  # already swapped (nested) or removed by the user
        yield
        return
    to_stderr = _CurrentStderrHandler()
    to_stderr.setFormatter(default.formatter)
    for log_filter in default.filters:
        to_stderr.addFilter(log_filter)
    to_stderr.setLevel(default.level)
    logger.removeHandler(default)
    logger.addHandler(to_stderr)
    try:
        yield
    finally:
        logger.removeHandler(to_stderr)
        logger.addHandler(default)
