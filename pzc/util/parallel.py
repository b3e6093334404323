"""One parallel map for pzc's studies and Monte-Carlo grids: inline, on a local Dask
cluster of processes, or on an existing Dask scheduler (``--scheduler ADDRESS``).

Ctrl-C: the map stops, shuts its cluster down without a traceback and raises
:class:`Interrupted` carrying the results that had arrived, so a caller can keep
them. A local cluster's worker processes are spawned with SIGINT blocked in their
signal mask (a mask survives fork and exec, and Python does not unblock it), so the
Ctrl-C of a terminal, sent to the whole process group, reaches only this process and
no worker prints a traceback of its own; the workers end when the cluster is closed.
A Ctrl-C while the cluster starts is held until it is up (a half-started cluster
cannot be closed cleanly), then acted on.
"""
from __future__ import annotations

import contextlib
import logging
import signal
import threading
from typing import Any, Callable, Iterator, Optional, Sequence

from pzc.codes import Code

#: on_result(done, total, index, result): called as results arrive (for progress bars)
OnResult = Callable[[int, int, int, Any], None]


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`parallel_map`; ``finished`` maps the index of each item
    that had finished to its result."""

    def __init__(self, finished: dict):
        super().__init__(f"interrupted with {len(finished)} item(s) finished")
        self.finished = dict(finished)


def parallel_map(fn: Callable, items: Sequence, *, args: tuple = (), workers: int = 1,
                 scheduler: Optional[str] = None, on_result: Optional[OnResult] = None,
                 on_error: Optional[Callable[[BaseException], Any]] = None) -> list:
    """[fn(item, *args) for item in items], in order. ``workers`` 1 and no scheduler run
    inline; otherwise Dask. ``on_error`` turns a worker's exception into a result (else
    it is raised)."""
    if scheduler is None and (workers <= 1 or len(items) <= 1):
        return _inline_map(fn, items, args, on_result, on_error)
    if scheduler is None and _importing_main_again():
        raise SystemExit(f"pzc: {UNGUARDED}")  # one line from this worker, not a dozen tracebacks
    return _dask_map(fn, items, args, min(workers, len(items)) or 1, scheduler, on_result, on_error)


#: why local worker processes cannot start from a script that maps at its top level
UNGUARDED = ('a parallel map (sweep, Monte Carlo) started at the top level of a script: Dask\'s '
             'worker processes import the script again, so call it under `if __name__ == "__main__":` '
             '(docs/api.md, "Parameter studies")')


def _importing_main_again() -> bool:
    """True in a process that multiprocessing is starting (a local Dask worker) while it
    imports the user's script again (multiprocessing's own test before it refuses to start
    a process: the bootstrapping phase): the script has no ``__main__`` guard."""
    import multiprocessing

    return bool(getattr(multiprocessing.current_process(), "_inheriting", False))


def _inline_map(fn, items, args, on_result, on_error) -> list:
    out: dict[int, Any] = {}
    try:
        for i, item in enumerate(items):
            out[i] = _call(fn, item, args, on_error)
            if on_result:
                on_result(i + 1, len(items), i, out[i])
    except KeyboardInterrupt:
        raise Interrupted(out) from None
    return [out[i] for i in range(len(items))]


def _call(fn, item, args, on_error):
    if on_error is None:
        return fn(item, *args)
    try:
        return fn(item, *args)
    except Exception as exc:  # noqa: BLE001 - the caller asked to keep going
        return on_error(exc)


def _client(workers: int, scheduler: Optional[str]):
    from distributed import Client, LocalCluster

    if scheduler is None:
        # Workers' log records stay off the terminal: a task's failure comes back through
        # its future (run_point records it, on_error a dead worker), and a shutdown after
        # Ctrl-C makes workers log lost heartbeats that are expected then.
        try:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.CRITICAL)
        except RuntimeError as exc:  # "Nanny failed to start": say the likely cause
            raise RuntimeError(f"{exc} If this runs from a script: {UNGUARDED}") from None
        return Client(cluster), cluster
    try:
        return Client(scheduler, timeout="10s"), None
    except (OSError, TimeoutError, ValueError) as exc:
        from pzc.diagnostics import Diagnostic, PzcError

        raise PzcError(Diagnostic(
            Code.SCHEDULER, f"cannot reach the Dask scheduler at {scheduler}: {exc}", text=scheduler,
            expected="the address of a running scheduler, e.g. tcp://127.0.0.1:8786",
            help="start one with `dask scheduler` and workers with `dask worker ADDRESS`, "
                 "or leave out --scheduler for local processes")) from None


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Ctrl-C is held back in the block and raised as KeyboardInterrupt after it, so
    what the block does (start a cluster, write a file) is not cut short. Main thread
    only (signal handlers belong to it); elsewhere a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pressed: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pressed.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if pressed:
        raise KeyboardInterrupt


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored in the block, for the shutdown after a Ctrl-C (only the main thread
    may change handlers; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def _quiet_logs() -> Iterator[None]:
    """No log records from Dask while a cluster is torn down mid-work (workers killed
    while computing, connections closed): they are expected then, not news."""
    loggers = [logging.getLogger(name) for name in ("distributed", "tornado", "asyncio")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


@contextlib.contextmanager
def _spawned_without_sigint() -> Iterator[None]:
    """Processes that multiprocessing spawns in the block (Dask's local workers) start
    with SIGINT blocked. The spawn runs in a Dask thread, where Python may not change
    signal handlers, so the mask of the spawning thread is set around the spawn call
    (multiprocessing.util.spawnv_passfds, through which the "spawn" start method, Dask's
    default, starts every process); the child inherits it. This process keeps its own
    Ctrl-C handling."""
    from multiprocessing import util

    spawn = util.spawnv_passfds

    def spawn_blocked(path, args, passfds):
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            return spawn(path, args, passfds)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)

    util.spawnv_passfds = spawn_blocked
    try:
        yield
    finally:
        util.spawnv_passfds = spawn


def _close(client, cluster, interrupted: bool) -> None:
    quiet = _quiet_logs() if interrupted else contextlib.nullcontext()
    with _sigint_ignored(), quiet:  # a second Ctrl-C must not break the shutdown
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def _dask_map(fn, items, args, workers, scheduler, on_result, on_error) -> list:
    from distributed import as_completed

    client = cluster = None
    out: dict[int, Any] = {}
    interrupted = False
    try:
        with interrupts_deferred(), _spawned_without_sigint():  # see the module docstring
            client, cluster = _client(workers, scheduler)
        futures = {client.submit(fn, item, *args, pure=False): i for i, item in enumerate(items)}
        for done, fut in enumerate(as_completed(futures), 1):
            i = futures[fut]
            try:
                out[i] = fut.result()
            except Exception as exc:  # the worker died or could not import pzc
                if on_error is None:
                    raise
                out[i] = on_error(exc)
            if on_result:
                on_result(done, len(items), i, out[i])
        return [out[i] for i in range(len(items))]
    except KeyboardInterrupt:
        interrupted = True
        raise Interrupted(out) from None
    finally:
        _close(client, cluster, interrupted)
