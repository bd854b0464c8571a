"""Running a plan: serially in this process, on Dask's local multiprocessing scheduler
(``workers`` processes), or on an existing ``dask.distributed`` cluster (``scheduler``).
The only dask import.

All run the same function per unit (``part.run_part`` for ``convert``), one task per unit
(measured: dask.bag's default chunking put 4 tasks on one worker; ``chunksize=1`` keeps
both workers busy). Locally the multiprocessing scheduler is used rather than a
``LocalCluster``: tasks run in the workers' main threads with no event loop beside them,
measured 1.6x faster on 2 cores for the same units. Results arrive as units complete;
the first failure stops what has not started.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from .plan import Unit

OnDone = Callable[[Unit, Any], None]


def execute(units: Sequence[Unit], fn: Callable[[Unit], Any], on_done: OnDone, workers: int = 1,
            scheduler: str | None = None, fail_fast: bool = True) -> None:
    """Run ``fn(unit)`` for every unit (``fn`` must pickle, e.g. a functools.partial of a
    module-level function), started in the order given; ``on_done(unit, result)`` after
    each. Raises the first error (after cancelling the rest when ``fail_fast``)."""
    if not units:
        return
    if scheduler is None and workers <= 1:
        for u in units:
            on_done(u, fn(u))
        return
    if scheduler is None:
        _execute_local(units, fn, on_done, workers)
        return
    _execute_distributed(units, fn, on_done, scheduler, fail_fast)


def _execute_local(units, fn, on_done, workers) -> None:
    import dask  # noqa: PLC0415
    from dask.callbacks import Callback  # noqa: PLC0415

    # the local scheduler runs independent tasks in descending key order: rank the keys so
    # that units run in the order given (convert gives the biggest first)
    n = len(units)
    by_key = {f"unit-{n - i:07d}-{u.part_id}": u for i, u in enumerate(units)}

    class _Done(Callback):
        def _posttask(self, key, result, dsk, state, worker_id):
            if key in by_key:
                on_done(by_key[key], result)

    tasks = [dask.delayed(fn, pure=False)(u, dask_key_name=k) for k, u in by_key.items()]
    with _Done(), dask.config.set({"multiprocessing.context": _start_method()}):
        dask.compute(*tasks, scheduler="processes", num_workers=workers, chunksize=1)


def _start_method() -> str:
    """fork when it is safe: workers then start in milliseconds with everything imported
    (spawn costs ~1 s per worker of imports). TensorFlow (imported for URL inputs) runs
    threads that make fork unsafe, so then spawn."""
    import multiprocessing  # noqa: PLC0415
    import sys  # noqa: PLC0415

    if "tensorflow" in sys.modules or "fork" not in multiprocessing.get_all_start_methods():
        return "spawn"
    return "fork"


def _execute_distributed(units, fn, on_done, scheduler, fail_fast) -> None:
    from distributed import Client, as_completed  # noqa: PLC0415

    with Client(scheduler, set_as_default=True) as client:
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
