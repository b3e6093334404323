"""Keep solver chatter off the user's terminal.

By default (:func:`solver_output_captured`, where the pipeline calls a back end) every
banner, log line and warning of the solver libraries is taken off both standard streams;
what matters about the answer (a solver's accuracy warning) is returned as structured
warnings for the Result instead. ``pzc -v`` / ``--solver-log``
(:func:`show_solver_output`, :func:`solver_output_shown_meanwhile`) lets all of it
through, on stderr.

HiGHS prints a banner from C++ on file descriptor 1 the first time a ``Highs`` object is
created in a process, before any option can switch it off. ``pzc ... --json`` must keep
stdout for the JSON document alone, so the CLI (and the back ends, around the first
solver object) redirect OS-level fd 1 to fd 2 while solver code runs.

Pyomo logs its warnings (deprecations, solver notes) through a handler of its own that
writes to ``sys.stdout``; while pzc calls Pyomo, those records go to stderr instead.
"""
from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import io
import logging
import os
import sys
import warnings
from contextlib import contextmanager
from pathlib import PurePath
from typing import Iterable, Iterator, Sequence

#: the loggers of the solver libraries whose records are captured
SOLVER_LOGGERS = ("pyomo", "cvxpy", "__cvxpy__", "highspy", "osqp", "pyscipopt")
#: warnings about the libraries' own APIs, not about an answer: dropped (shown with -v)
API_WARNINGS = (DeprecationWarning, PendingDeprecationWarning, FutureWarning)

_shown = False


def show_solver_output(shown: bool) -> None:
    """Let the solver libraries' output through (on stderr) for the rest of the process
    (`pzc -v` / `--solver-log` / `compile --verbose`), or capture it again."""
    global _shown
    _shown = bool(shown)


def solver_output_shown() -> bool:
    return _shown


@contextmanager
def solver_output_shown_meanwhile() -> Iterator[None]:
    """:func:`show_solver_output` while the block runs (one `pzc -v` command), captured
    again after it, so the API called next (tests, a notebook) is quiet."""
    show_solver_output(True)
    try:
        yield
    finally:
        show_solver_output(False)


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

    with fd_stdout_to_stderr() if _shown else _fds_to_devnull():
        highspy.Highs()
    _banner_shown = True


@contextmanager
def _fds_to_devnull() -> Iterator[None]:
    """File descriptors 1 and 2 sent to the null device meanwhile (C-level output)."""
    _flush_python_stdout()
    _flush_c_stdio()
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:
        yield
        return
    sink = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(sink, 1)
        os.dup2(sink, 2)
        yield
    finally:
        _flush_python_stdout()
        _flush_c_stdio()
        for fd, old in zip((1, 2), saved):
            os.dup2(old, fd)
            os.close(old)
        os.close(sink)


class _Recorder(logging.Handler):
    """Collects the solver libraries' log records of level WARNING and above."""

    def __init__(self, found: list):
        super().__init__(logging.WARNING)
        self.found = found

    def emit(self, record: logging.LogRecord) -> None:
        message = " ".join(record.getMessage().split())
        if not message.upper().startswith("DEPRECATED"):  # pyomo's API notices
            self.found.append({"source": record.name.strip("_").split(".")[0], "message": message})


@contextmanager
def solver_output_captured() -> Iterator[list]:
    """Around a back end: yields the list that receives, on exit, the structured warnings
    ``{"source": library, "message": text}`` (warnings and log records of the solver
    libraries, API deprecations left out, each once). Meanwhile their banners and logs
    reach neither stdout nor stderr: file descriptors 1 and 2 go to the null device, and
    Python's streams to a buffer. With :func:`show_solver_output` on, everything passes,
    fd 1 sent to stderr (stdout stays the report's), and the list stays empty."""
    found: list = []
    if _shown:
        with fd_stdout_to_stderr():
            yield found
        return
    recorder = _Recorder(found)
    loggers = [logging.getLogger(name) for name in SOLVER_LOGGERS]
    sink = io.StringIO()
    with warnings.catch_warnings(record=True) as caught, _fds_to_devnull(), \
            contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        warnings.simplefilter("always")
        for logger in loggers:
            logger.addHandler(recorder)
        try:
            yield found
        finally:
            for logger in loggers:
                logger.removeHandler(recorder)
            found += [_structured(w) for w in caught if not issubclass(w.category, API_WARNINGS)]
            found[:] = _once(found)


def _structured(w: warnings.WarningMessage) -> dict:
    """A caught warning as data: the package that issued it and the message, no path."""
    return {"source": _package(w.filename), "message": " ".join(str(w.message).split())}


def _package(filename: str) -> str:
    parts = PurePath(filename).parts
    for marker in ("site-packages", "dist-packages"):
        if marker in parts and parts.index(marker) + 1 < len(parts):
            return PurePath(parts[parts.index(marker) + 1]).stem
    return "pzc" if "pzc" in parts else PurePath(filename).stem


def _once(found: list) -> list:
    seen, out = set(), []
    for item in found:
        key = (item["source"], item["message"])
        if key not in seen:
            seen.add(key)
            out.append(item)
    return out


def by_step(found: Iterable[tuple[int, Sequence[dict]]]) -> list[dict]:
    """The structured warnings of several solves, ``(step, warnings)`` each, as one list:
    each ``{"source", "message"}`` once, with ``"steps"``, the steps that raised it, in
    the order first seen (a receding loop's re-solves, a schedule's update times)."""
    merged: dict = {}
    for step, warned in found:
        for item in warned:
            entry = merged.setdefault((item["source"], item["message"]), {**item, "steps": []})
            if step not in entry["steps"]:
                entry["steps"].append(step)
    return list(merged.values())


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
