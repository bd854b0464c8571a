"""Running a plan: serially in this process, or on Dask (a local cluster of processes or an
existing ``dask.distributed`` scheduler). The only dask import.

Both run the same function per unit (``part.run_part`` for ``convert``), one task per unit
(measured: dask.bag's default chunking put 4 tasks on one worker; one future per unit keeps
both workers busy). Results arrive as units complete; the first failure cancels what has not
started when ``fail_fast``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import Any

from .plan import Unit

OnDone = Callable[[Unit, Any], None]


def execute(units: Sequence[Unit], fn: Callable[[Unit], Any], on_done: OnDone, workers: int = 1,
            scheduler: str | None = None, fail_fast: bool = True) -> None:
    """Run ``fn(unit)`` for every unit (``fn`` must pickle, e.g. a functools.partial of a
    module-level function); ``on_done(unit, result)`` after each. Raises the first error
    (after cancelling the rest when ``fail_fast``)."""
    if not units:
        return
    if scheduler is None and workers <= 1:
        for u in units:
            on_done(u, fn(u))
        return
    _execute_dask(units, fn, on_done, workers, scheduler, fail_fast)


def _execute_dask(units, fn, on_done, workers, scheduler, fail_fast) -> None:
    from distributed import Client, LocalCluster, as_completed  # noqa: PLC0415

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
    try:
        with Client(scheduler or cluster) as client:
            futures = client.map(fn, list(units), pure=False, key=[f"unit-{u.part_id}" for u in units])
            by_key = {f.key: u for f, u in zip(futures, units)}
            first_error = None
            for fut in as_completed(futures):
                if fut.status == "cancelled":
                    continue
                try:
                    result = fut.result()
                except Exception as e:  # noqa: BLE001 - re-raised below
                    if first_error is None:
                        first_error = e
                    if fail_fast:
                        client.cancel([f for f in futures if not f.done()])
                    continue
                on_done(by_key[fut.key], result)
            if first_error is not None:
                raise first_error
    finally:
        if cluster is not None:
            cluster.close()
