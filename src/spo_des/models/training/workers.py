"""Training's worker processes: one function over items, the results in the items' order.

The demonstrations' batches and the ensemble's members run this way. A DAgger round's
episodes and the card's closed-loop scenes do not: on groceries an episode depends on
the episodes its world ran before (``dagger.run_round``). Workers are spawned (a fresh
interpreter: no PyBullet client or torch state crosses a fork), ignore Ctrl-C (the
parent alone acts on it and stops them), and are ended at once when anything goes
wrong.
"""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any


def ignore_ctrl_c() -> None:
    """In a worker: Ctrl-C reaches the whole process group, and the parent alone acts
    on it (it stops the workers), so no worker prints a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def stop_workers(pool: ProcessPoolExecutor) -> None:
    """End the workers now: shutting the pool down would wait for the batches they are
    running (10 s and more), so an interrupted run would not stop at once."""
    # The executor keeps its worker processes in ``_processes`` (Python 3.11-3.13; 3.14
    # has ``terminate_workers`` for this); shutting down forgets them, so read them first.
    workers = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in workers:
        process.terminate()
    for process in workers:
        process.join()


def ordered_map(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    jobs: int,
    progress: Callable[[int], Any] | None = None,
    size: Callable[[Any], int] = lambda item: 1,
) -> list[Any]:
    """``fn(item)`` for every item over up to ``jobs`` worker processes, in order;
    ``progress(size(item))`` as each result comes back. ``fn`` and the items must pickle
    (a module-level function, plain data)."""
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(
        max(1, min(jobs, len(items))), mp_context=context, initializer=ignore_ctrl_c
    )
    results: list[Any] = []
    try:
        futures = [pool.submit(fn, item) for item in items]
        for future, item in zip(futures, items, strict=True):
            results.append(future.result())
            if progress:
                progress(size(item))
    except BaseException:
        stop_workers(pool)
        raise
    pool.shutdown()
    return results
