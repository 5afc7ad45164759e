"""Running one function over many items on dask.distributed, with a progress bar.

A ``LocalCluster`` of single-threaded worker processes by default (``workers`` of them),
an existing cluster when a scheduler address is given, or plain in-process execution
with ``workers=0`` (for debugging and tiny inputs).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")


def parallel_map(
    fn: Callable[[T], R],
    items: Sequence[T],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    desc: str = "working",
    progress: bool = True,
) -> list[R]:
    """``[fn(x) for x in items]``, computed on a dask cluster, results in input order.

    Parameters
    ----------
    fn : callable
        A picklable (module-level) function.
    items : sequence
        Its arguments; keep them small (paths rather than arrays).
    workers : int or None
        Worker processes of the local cluster (default: the number of cores); 0 runs
        in this process.
    scheduler : str or None
        Address of an existing dask scheduler (``tcp://host:8786``); overrides workers.
    desc : str
        Label of the progress bar.
    progress : bool
        Show a tqdm progress bar.
    """
    from tqdm import tqdm

    bar = tqdm(total=len(items), desc=desc, unit="item", disable=not progress)
    try:
        if scheduler is None and workers == 0:
            out = []
            for x in items:
                out.append(fn(x))
                bar.update(1)
            return out
        import warnings

        from distributed import Client, LocalCluster, as_completed

        # A second cluster on this machine finds the dashboard port taken; no dashboard
        # is wanted anyway.
        warnings.filterwarnings("ignore", message=".*Port .* is already in use.*")
        cluster = None
        if scheduler is not None:
            client = Client(scheduler)
        else:
            cluster = LocalCluster(
                n_workers=workers or os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            client = Client(cluster)
        try:
            futures = client.map(fn, list(items), pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            results: list[Any] = [None] * len(items)
            for fut in as_completed(futures):
                results[index[fut.key]] = fut.result()
                bar.update(1)
                fut.release()
            return results
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    finally:
        bar.close()
