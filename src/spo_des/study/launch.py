"""Which executor runs a study's episodes: the command line's ``--executor`` and ``--jobs``.

The two implementations of ``spo_des.study.executors.Executor`` sit side by side
(``spo_des.study.local``, ``spo_des.study.dask_cluster``); this chooses between them,
and Dask is imported only when it is chosen.
"""

from __future__ import annotations

import os

from spo_des.study.executors import Executor
from spo_des.study.local import local_executor

EXECUTORS = ("local", "dask")


def make_executor(
    kind: str = "local", workers: int | None = None, scheduler: str | None = None
) -> Executor:
    """The executor the command line names; ``workers`` defaults to the core count."""
    count = workers if workers is not None else (os.cpu_count() or 1)
    if kind == "dask":
        from spo_des.study.dask_cluster import DaskCluster  # dask loads only for a Dask run

        return DaskCluster(count, scheduler)
    if kind != "local":
        raise ValueError(f"unknown executor {kind!r}; expected one of {', '.join(EXECUTORS)}")
    if scheduler:
        raise ValueError("--scheduler needs --executor dask")
    return local_executor(count)
