"""Running one function over many items on dask.distributed, with a progress bar.

A ``LocalCluster`` of single-threaded worker processes by default (``workers`` of them),
an existing cluster when a scheduler address is given, or plain in-process execution
with ``workers=0`` (for debugging and tiny inputs). :func:`dask_client` keeps one cluster
alive across several :func:`parallel_map` calls. :class:`BackgroundJobs` runs jobs on such
a cluster while the caller goes on (the learning loop's cascades).
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any, TypeVar

from .errors import ParameterError

T = TypeVar("T")
R = TypeVar("R")


def local_cluster(n_workers: int | None = None):
    """A dask ``LocalCluster`` of ``n_workers`` worker processes (default: the number of
    cores), one thread each, quiet, and with its HTTP endpoint on a free port (no clash
    with another cluster on 8787, no dashboard)."""
    from distributed import LocalCluster

    return LocalCluster(
        n_workers=n_workers or os.cpu_count() or 1,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        scheduler_kwargs={"dashboard": False},
        silence_logs=logging.ERROR,
    )


#: Seconds to wait for a scheduler given by address before saying it cannot be reached.
SCHEDULER_TIMEOUT_S = 10


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A dask ``Client``: to ``scheduler`` if given, else to a new ``LocalCluster`` of
    ``workers`` single-threaded processes (default: the number of cores); ``None`` is
    yielded for ``workers=0`` (run in this process)."""
    if scheduler is None and workers == 0:
        yield None
        return
    from distributed import Client

    cluster = None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as exc:  # a wrong or dead address
            raise ParameterError(
                f"cannot reach the dask scheduler {scheduler!r}: {exc}") from None
    else:
        cluster = local_cluster(workers)
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def parallel_map(
    fn: Callable[[T], R],
    items: Sequence[Any],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    desc: str = "working",
    progress: bool = True,
    scatter: bool = False,
    prepare: Callable[[Any], T] | None = None,
    in_flight: int | None = None,
) -> list[R]:
    """``[fn(x) for x in items]``, computed on a dask cluster, results in input order.

    Parameters
    ----------
    fn : callable
        A picklable (module-level) function.
    items : sequence
        Its arguments; keep them small (paths rather than arrays).
    workers : int or None
        Worker processes of a local cluster made for this call (default: the number of
        cores); 0 runs in this process.
    scheduler : str or None
        Address of an existing dask scheduler (``tcp://host:8786``); overrides workers.
    client : distributed.Client, optional
        Use this client (see :func:`dask_client`) instead of making one.
    desc : str
        Label of the progress bar.
    progress : bool
        Show a tqdm progress bar.
    scatter : bool
        Send the items to the workers first (``Client.scatter``), for large items
        (arrays) that should not travel inside the task graph.
    prepare : callable, optional
        ``fn(prepare(x))`` instead of ``fn(x)``: ``prepare`` runs in this process, just
        before its task is sent, so that large arguments (built from small ``items``)
        exist only for the tasks in flight, not all at once.
    in_flight : int, optional
        Most tasks sent and not yet finished. Default: all of them, or with ``prepare``
        two per worker thread of the cluster.
    """
    if in_flight is not None and in_flight < 1:
        raise ParameterError(f"in_flight must be >= 1, got {in_flight}")
    if client is None and not (scheduler is None and workers == 0):
        with dask_client(workers, scheduler) as own:
            return parallel_map(fn, items, client=own, desc=desc, progress=progress,
                                scatter=scatter, prepare=prepare, in_flight=in_flight)
    from tqdm import tqdm

    made = prepare or (lambda x: x)
    bar = tqdm(total=len(items), desc=desc, unit="item", disable=not progress)
    try:
        if client is None:
            out = []
            for x in items:
                out.append(fn(made(x)))
                bar.update(1)
            return out
        from distributed import as_completed

        # everything at once unless arguments are made per task (then two per thread)
        limit = in_flight or (len(items) if prepare is None
                              else max(1, 2 * sum(client.nthreads().values())))
        todo = iter(enumerate(items))
        sent: dict[str, tuple[int, Any]] = {}  # task key -> (index, scattered argument)
        done = as_completed()

        def send() -> None:  # the next item, if any
            nxt = next(todo, None)
            if nxt is None:
                return
            i, x = nxt
            arg = made(x)
            if scatter:  # in a list: a tuple would be scattered element by element
                arg = client.scatter([arg])[0]
            fut = client.submit(fn, arg, pure=False)
            sent[fut.key] = (i, arg if scatter else None)
            done.add(fut)

        for _ in range(limit):
            send()
        results: list[Any] = [None] * len(items)
        for fut in done:
            i, arg = sent.pop(fut.key)
            results[i] = fut.result()
            bar.update(1)
            fut.release()
            if arg is not None:
                arg.release()
            send()
        return results
    finally:
        bar.close()


def _apply(fn: Callable[..., R], args: tuple) -> R:
    return fn(*args)


class BackgroundJobs:
    """Jobs run on dask workers while the caller goes on, collected when they are done.

    The learning loop trains its Viola–Jones cascades this way, "offline" as the thesis
    did (§3.5.2.2): a training of up to a minute does not hold up the frames.

    Parameters
    ----------
    workers : int, default 1
        Worker processes of a local cluster (one thread each), made at the first
        :meth:`submit`.
    scheduler : str or None
        Address of an existing dask scheduler (``tcp://host:8786``); overrides workers.

    Notes
    -----
    A job is keyed by the caller (any hashable); its result (or the exception it
    raised) is returned by :meth:`finished` until :meth:`release` acknowledges it, so a
    caller that fails to store a result (a learning step rolled back) gets it again.
    """

    def __init__(self, workers: int = 1, scheduler: str | None = None) -> None:
        if scheduler is None and workers < 1:
            raise ParameterError(f"background workers must be >= 1, got {workers!r}")
        self.workers = int(workers)
        self.scheduler = scheduler
        self._stack: contextlib.ExitStack | None = None
        self._client: Any = None
        self._running: dict[Any, Any] = {}  # key -> dask future

    def start(self) -> None:
        """Make the local cluster, or connect to the scheduler, now rather than at the
        first :meth:`submit` (a wrong address is then refused before any work)."""
        self._ensure_client()

    def _ensure_client(self) -> Any:
        if self._client is None:
            stack = contextlib.ExitStack()
            self._client = stack.enter_context(dask_client(self.workers, self.scheduler))
            self._stack = stack
        return self._client

    @property
    def slots(self) -> int:
        """Jobs the workers run at once (their threads; ``workers`` before the cluster
        exists)."""
        if self._client is None:
            return self.workers if self.scheduler is None else 1
        return max(1, sum(self._client.nthreads().values()))

    def __len__(self) -> int:
        """Jobs submitted and not yet released."""
        return len(self._running)

    def keys(self) -> list[Any]:
        return list(self._running)

    def submit(self, key: Any, fn: Callable[..., R], *args: Any) -> None:
        """Run ``fn(*args)`` (a module-level function) on a worker, under ``key``. The
        arguments travel as one scattered object, not inside the task graph (a
        cascade's tens of MB of frames)."""
        if key in self._running:
            raise ParameterError(f"a background job {key!r} is already running")
        client = self._ensure_client()
        packed = client.scatter([args], hash=False)[0]  # in a list: scattered whole
        self._running[key] = (client.submit(_apply, fn, packed, pure=False), packed)

    def finished(self, wait: float | None = 0.0) -> list[tuple[Any, Any, BaseException | None]]:
        """The jobs that are done, as (key, result, error) in submission order, after
        waiting up to ``wait`` seconds for at least one (None: until one is done; 0: no
        wait). They stay listed until :meth:`release`."""
        if self._running and wait != 0.0:
            from distributed import wait as dask_wait

            futs = [fut for fut, _ in self._running.values()]
            try:
                dask_wait(futs, timeout=wait, return_when="FIRST_COMPLETED")
            except TimeoutError:
                pass
        out = []
        for key, (fut, _) in self._running.items():
            if fut.done():
                try:
                    out.append((key, fut.result(), None))
                except Exception as exc:  # a worker's failure is the caller's to report
                    out.append((key, None, exc))
        return out

    def release(self, keys: Iterable[Any]) -> None:
        """Forget finished (or unwanted) jobs; a running one is cancelled."""
        for key in keys:
            job = self._running.pop(key, None)
            if job is not None:
                job[0].cancel()
                job[1].release()

    def close(self) -> None:
        """Cancel what is still running and shut the local cluster down."""
        self.release(list(self._running))
        if self._stack is not None:
            self._stack.close()
        self._stack = self._client = None
