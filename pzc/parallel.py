"""One parallel map for pzc's studies and Monte-Carlo grids: inline, on a local Dask
cluster of processes, or on an existing Dask scheduler (``--scheduler ADDRESS``)."""
from __future__ import annotations

import logging
from typing import Any, Callable, Optional, Sequence

#: on_result(done, total, index, result): called as results arrive (for progress bars)
OnResult = Callable[[int, int, int, Any], None]


def parallel_map(fn: Callable, items: Sequence, *, args: tuple = (), workers: int = 1,
                 scheduler: Optional[str] = None, on_result: Optional[OnResult] = None,
                 on_error: Optional[Callable[[BaseException], Any]] = None) -> list:
    """[fn(item, *args) for item in items], in order. ``workers`` 1 and no scheduler run
    inline; otherwise Dask. ``on_error`` turns a worker's exception into a result (else
    it is raised)."""
    if scheduler is None and (workers <= 1 or len(items) <= 1):
        out = []
        for i, item in enumerate(items):
            out.append(_call(fn, item, args, on_error))
            if on_result:
                on_result(i + 1, len(items), i, out[-1])
        return out
    return _dask_map(fn, items, args, min(workers, len(items)) or 1, scheduler, on_result, on_error)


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
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
        return Client(cluster), cluster
    try:
        return Client(scheduler, timeout="10s"), None
    except (OSError, TimeoutError, ValueError) as exc:
        from pzc.diagnostics import Diagnostic, PzcError

        raise PzcError(Diagnostic(
            "E-usage", f"cannot reach the Dask scheduler at {scheduler}: {exc}", text=scheduler,
            expected="the address of a running scheduler, e.g. tcp://127.0.0.1:8786",
            help="start one with `dask scheduler` and workers with `dask worker ADDRESS`, "
                 "or leave out --scheduler for local processes")) from None


def _dask_map(fn, items, args, workers, scheduler, on_result, on_error) -> list:
    from distributed import as_completed

    client, cluster = _client(workers, scheduler)
    try:
        futures = {client.submit(fn, item, *args, pure=False): i for i, item in enumerate(items)}
        out: dict[int, Any] = {}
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
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
