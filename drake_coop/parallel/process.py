"""A local pool of spawned worker processes; a pool broken by a dead worker is replaced and the
unfinished items are run again (:func:`~drake_coop.parallel.base.collect_with_retries`)."""

from __future__ import annotations

import multiprocessing
import os

from drake_coop.parallel.base import Executor, ExecutorError, check_picklable, collect_with_retries

__all__ = ["ProcessExecutor", "THREAD_VARIABLES", "default_workers", "check_workers", "share_cores", "MAX_WORKERS"]

#: The most workers a spec may ask for (``process:N``, ``dask:N``).
MAX_WORKERS = 256

#: thread-pool variables of the numerical libraries a worker loads (OpenBLAS / MKL / OpenMP for numpy and
#: scipy, rayon for clarabel's faer)
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS")

_SET_BY_US: set = set()


def default_workers() -> int:
    """The number of CPUs available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def check_workers(workers, what) -> int | None:
    """``workers`` if it is None or an integer in [1, MAX_WORKERS]; an ExecutorError otherwise."""
    if workers is None:
        return None
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise ExecutorError(f"{what}: workers must be an integer in [1, {MAX_WORKERS}] or None, got {workers!r}")
    return workers


def share_cores(workers: int) -> dict:
    """Give spawned workers ``cores // workers`` threads each in their libraries' thread pools,
    through the environment they inherit (variables the user set are left alone; this process
    has loaded its libraries already and is not affected). Each worker otherwise starts one
    thread per core: two workers on two cores ran the per-agent syntheses of Table 2.4 only
    1.17-1.27x faster than one. Returns the variables set."""
    threads = str(max(1, default_workers() // max(1, workers)))
    set_now = {}
    for var in THREAD_VARIABLES:
        if var not in os.environ or var in _SET_BY_US:
            os.environ[var] = set_now[var] = threads
            _SET_BY_US.add(var)
    return set_now


def _is_broken_pool(exc: BaseException) -> bool:
    from concurrent.futures.process import BrokenProcessPool

    return isinstance(exc, BrokenProcessPool)


def _wait_first(futures):
    from concurrent.futures import FIRST_COMPLETED, wait

    return wait(futures, return_when=FIRST_COMPLETED)


def _cancel(futures):
    for fut in futures:
        fut.cancel()


class ProcessExecutor(Executor):
    """A local pool of spawned worker processes (``concurrent.futures.ProcessPoolExecutor``).

    A worker that dies (killed, out of memory, a crash in native code) breaks the pool: the pool
    is replaced and the items that had not finished run again, which gives the same results as an
    undisturbed run; an item whose worker dies again, also alone, raises
    :class:`~drake_coop.parallel.base.WorkerLostError` naming it.

    Parameters
    ----------
    workers : int, optional
        Pool size (at most :data:`MAX_WORKERS`); by default the number of CPUs available to this
        process. The pool is started on the first :meth:`map` and reused until :meth:`close`.
    """

    kind = "process"

    def __init__(self, workers: int | None = None):
        self.workers = check_workers(workers, "ProcessExecutor") or default_workers()
        self._pool = None

    def _ensure(self):
        from concurrent.futures import ProcessPoolExecutor

        if self._pool is not None and getattr(self._pool, "_broken", False):
            self._pool.shutdown(wait=True, cancel_futures=True)  # a worker died: start a fresh pool
            self._pool = None
        if self._pool is None:
            share_cores(self.workers)
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"))
        return self._pool

    def _map(self, fn, items, on_result=None):
        check_picklable(fn, "ProcessExecutor.map")

        def submit(indices):
            pool = self._ensure()
            return {pool.submit(fn, items[k]): k for k in indices}

        return collect_with_retries(len(items), submit, _wait_first, _cancel, _is_broken_pool, on_result,
                                    what="process pool")

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
