"""One executor interface for per-agent work: in-process, a local process pool, or dask.distributed.

Distributed analyses, grid points and sweeps hand a module-level function and a list of items to
:meth:`Executor.map`; the same call runs

* in this process (:class:`InlineExecutor`, the default: no start-up cost, easy to debug),
* on a local pool of spawned processes (:class:`ProcessExecutor`), or
* on a dask.distributed cluster (:class:`DaskExecutor`), a private ``LocalCluster`` bound to
  127.0.0.1 or a running scheduler at ``tcp://host:8786`` when one machine is not enough.

Every executor returns the results in the order of the items, and re-raises the first failing
item's exception (lowest index) with ``item <k>:`` prefixed to its message and the attribute
``task_index`` set, keeping its type so ``except InfeasibleError`` still works.

``fn`` and the items are pickled for the process and dask executors: ``fn`` must be defined at
module level in an importable module (not a lambda or a closure), and scripts that use them need
the usual ``if __name__ == "__main__":`` guard (processes are *spawned*, never forked, because
forking a process that has loaded Drake is unsafe).

Examples
--------
>>> import math
>>> with get_executor("inline") as ex:
...     ex.map(math.sqrt, [1.0, 4.0, 9.0])
[1.0, 2.0, 3.0]
>>> from_spec("process:2")
<ProcessExecutor workers=2>
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
from abc import ABC, abstractmethod
from typing import Any, Callable, Iterable

from drake_coop.errors import DrakeCoopError, SolverUnavailableError

__all__ = ["map_on", "Executor", "InlineExecutor", "ProcessExecutor", "DaskExecutor", "ExecutorError",
           "ExecutorUnavailableError", "get_executor", "from_spec", "as_executor", "KINDS"]

KINDS = ("inline", "process", "dask")


class ExecutorError(DrakeCoopError, ValueError):
    """A bad executor specification, or a function or item that cannot be sent to a worker."""


class ExecutorUnavailableError(SolverUnavailableError):
    """The requested executor needs a package that is not installed (dask.distributed)."""


def _tag(exc: BaseException, index: int) -> BaseException:
    """Prefix ``item <index>:`` to the exception's message in place and record the index."""
    if getattr(exc, "task_index", None) is None:
        try:
            exc.task_index = index
        except AttributeError:  # pragma: no cover - exceptions with __slots__
            pass
        if exc.args and isinstance(exc.args[0], str):
            exc.args = (f"item {index}: {exc.args[0]}",) + tuple(exc.args[1:])
        else:
            exc.args = (f"item {index}: {exc!r}",) + tuple(exc.args)
    return exc


def _collect(futures) -> list:
    """Results of concurrent.futures / dask futures in order; the first failure (lowest index)
    re-raised tagged with its item index, the rest cancelled."""
    out = []
    try:
        for k, fut in enumerate(futures):
            try:
                out.append(fut.result())
            except Exception as exc:
                raise _tag(exc, k)
    finally:
        for fut in futures:
            fut.cancel()
    return out


def _check_picklable(fn, what: str):
    try:
        pickle.dumps(fn)
    except Exception as err:
        raise ExecutorError(f"{what}: the function {getattr(fn, '__qualname__', fn)!r} cannot be sent to a "
                            f"worker process ({err}); define it at module level in an importable module") from None


class Executor(ABC):
    """Maps a function over items; results in item order. Use as a context manager or call
    :meth:`close` when done.

    Attributes
    ----------
    kind : str
        ``"inline"``, ``"process"`` or ``"dask"``.
    workers : int
        Number of workers (1 for inline).
    """

    kind: str = ""
    workers: int = 1

    @abstractmethod
    def _map(self, fn: Callable, items: list) -> list:
        """Run ``fn`` on every item and return the results in order; raise the first failing
        item's exception tagged by :func:`_tag`."""

    def map(self, fn: Callable[[Any], Any], items: Iterable) -> list:
        """``[fn(item) for item in items]``, possibly in parallel, in the order of ``items``.

        Parameters
        ----------
        fn : callable
            One argument. For the process and dask executors a module-level function of an
            importable module (it is pickled by reference).
        items : iterable
            Arguments; each is pickled for the process and dask executors.

        Returns
        -------
        list
            The results in the order of ``items``.

        Raises
        ------
        Exception
            The exception of the lowest-index failing item, with its type kept, its message
            prefixed with ``item <k>:`` and ``task_index = k``.
        ExecutorError
            If ``fn`` cannot be pickled (process and dask executors).
        """
        items = list(items)
        if not items:
            return []
        return self._map(fn, items)

    def close(self) -> None:
        """Release workers (idempotent)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __repr__(self):
        return f"<{type(self).__name__} workers={self.workers}>"


class InlineExecutor(Executor):
    """Runs every item in this process, in order (the default; no pickling)."""

    kind = "inline"
    workers = 1

    def _map(self, fn, items):
        out = []
        for k, item in enumerate(items):
            try:
                out.append(fn(item))
            except Exception as exc:
                raise _tag(exc, k)
        return out


def _default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _workers(workers, what) -> int | None:
    if workers is None:
        return None
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ExecutorError(f"{what}: workers must be a positive integer or None, got {workers!r}")
    return workers


#: thread-pool variables of the numerical libraries a worker loads (OpenBLAS / MKL / OpenMP for numpy and
#: scipy, rayon for clarabel's faer)
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS")


def _share_cores(workers: int) -> dict:
    """Give spawned workers ``cores // workers`` threads each in their libraries' thread pools,
    through the environment they inherit (variables the user set are left alone; this process
    has loaded its libraries already and is not affected). Each worker otherwise starts one
    thread per core: two workers on two cores ran the per-agent syntheses of Table 2.4 only
    1.17-1.27x faster than one. Returns the variables set."""
    threads = str(max(1, _default_workers() // max(1, workers)))
    set_now = {}
    for var in THREAD_VARIABLES:
        if var not in os.environ or var in _SET_BY_US:
            os.environ[var] = set_now[var] = threads
            _SET_BY_US.add(var)
    return set_now


_SET_BY_US: set = set()


class ProcessExecutor(Executor):
    """A local pool of spawned worker processes (``concurrent.futures.ProcessPoolExecutor``).

    Parameters
    ----------
    workers : int, optional
        Pool size; by default the number of CPUs available to this process. The pool is started
        on the first :meth:`map` and reused until :meth:`close`.
    """

    kind = "process"

    def __init__(self, workers: int | None = None):
        self.workers = _workers(workers, "ProcessExecutor") or _default_workers()
        self._pool = None

    def _ensure(self):
        if self._pool is None:
            from concurrent.futures import ProcessPoolExecutor

            _share_cores(self.workers)
            self._pool = ProcessPoolExecutor(max_workers=self.workers,
                                             mp_context=multiprocessing.get_context("spawn"))
        return self._pool

    def _map(self, fn, items):
        _check_picklable(fn, "ProcessExecutor.map")
        pool = self._ensure()
        return _collect([pool.submit(fn, item) for item in items])

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskExecutor(Executor):
    """Items as dask.distributed tasks.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``"tcp://host:8786"``). None starts a private
        ``LocalCluster`` of worker *processes*, one thread each, listening on 127.0.0.1 only and
        without a dashboard; it is shut down by :meth:`close`.
    workers : int, optional
        Workers of the private cluster (default: the CPUs available, at most 4); ignored with
        ``scheduler``.

    Raises
    ------
    ExecutorUnavailableError
        If dask.distributed is not installed (``pip install "dask[distributed]"``, the ``dist``
        extra).
    """

    kind = "dask"

    def __init__(self, scheduler: str | None = None, workers: int | None = None):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as err:
            raise ExecutorUnavailableError(
                f"DaskExecutor needs dask.distributed, which is not installed ({err}); install it with "
                "pip install \"dask[distributed]\" (the drake-coop[dist] extra)") from None
        workers = _workers(workers, "DaskExecutor")
        self.scheduler = scheduler
        self._cluster = None
        if scheduler is None:
            n = workers or min(4, _default_workers())
            self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                         scheduler_port=0, dashboard_address=None)
            self._client = Client(self._cluster)
            self.workers = n
        else:
            if not isinstance(scheduler, str) or "://" not in scheduler:
                raise ExecutorError(f"DaskExecutor: scheduler must be an address like 'tcp://host:8786', "
                                    f"got {scheduler!r}")
            try:
                self._client = Client(scheduler, timeout="10s")
            except OSError as err:
                raise ExecutorUnavailableError(f"DaskExecutor: cannot reach the scheduler at {scheduler}: {err}") \
                    from None
            self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))

    def _map(self, fn, items):
        _check_picklable(fn, "DaskExecutor.map")
        return _collect([self._client.submit(fn, item, pure=False) for item in items])

    def close(self):
        if getattr(self, "_client", None) is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __repr__(self):
        where = self.scheduler or "local cluster"
        return f"<DaskExecutor {where} workers={self.workers}>"


def get_executor(kind: str | None = None, workers: int | None = None, scheduler: str | None = None) -> Executor:
    """An executor by kind.

    Parameters
    ----------
    kind : {"inline", "process", "dask"}, optional
        Default ``"dask"`` when ``scheduler`` is given, else ``"inline"``.
    workers : int, optional
        Process-pool size or private dask cluster size.
    scheduler : str, optional
        Dask scheduler address (``"tcp://host:8786"``); only with ``kind="dask"``.

    Examples
    --------
    >>> get_executor().kind
    'inline'
    """
    if kind is None:
        kind = "dask" if scheduler is not None else "inline"
    if kind not in KINDS:
        raise ExecutorError(f"get_executor: kind must be one of {KINDS}, got {kind!r}")
    if scheduler is not None and kind != "dask":
        raise ExecutorError(f"get_executor: a scheduler address is only used by kind='dask', not {kind!r}")
    if kind == "inline":
        _workers(workers, "get_executor")
        return InlineExecutor()
    if kind == "process":
        return ProcessExecutor(workers)
    return DaskExecutor(scheduler, workers)


def from_spec(spec) -> Executor:
    """An executor from a command-line style specification.

    Parameters
    ----------
    spec : str, Executor or None
        ``"inline"`` (or None / ""), ``"process"``, ``"process:<workers>"``, ``"dask"``,
        ``"dask:<workers>"`` (private local cluster), or a scheduler address ``"tcp://host:port"``
        (as a ``--scheduler`` flag gives). An :class:`Executor` is returned as it is.

    Raises
    ------
    ExecutorError
        On an unknown kind or a worker count that is not a positive integer.

    Examples
    --------
    >>> from_spec("inline").kind, from_spec("process:3").workers
    ('inline', 3)
    """
    if isinstance(spec, Executor):
        return spec
    if spec is None:
        return InlineExecutor()
    if not isinstance(spec, str):
        raise ExecutorError(f"from_spec: expected a string like 'process:2' or 'tcp://host:8786', got {spec!r}")
    text = spec.strip()
    if not text:
        return InlineExecutor()
    if "://" in text:
        return DaskExecutor(scheduler=text)
    kind, sep, count = text.partition(":")
    kind = kind.strip().lower()
    workers = None
    if sep:
        try:
            workers = int(count)
        except ValueError:
            raise ExecutorError(f"from_spec: worker count in {spec!r} is not an integer") from None
        if workers < 1:
            raise ExecutorError(f"from_spec: worker count in {spec!r} must be >= 1")
    if kind not in KINDS:
        raise ExecutorError(f"from_spec: unknown executor {kind!r} in {spec!r}; use one of {KINDS} "
                            "or a scheduler address tcp://host:port")
    return get_executor(kind, workers)


def as_executor(executor) -> tuple[Executor, bool]:
    """``(executor, owned)``: an Executor for an Executor, a spec string or None (inline);
    ``owned`` is True when it was created here and should be closed by the caller."""
    if isinstance(executor, Executor):
        return executor, False
    return from_spec(executor), True


def map_on(executor, fn: Callable[[Any], Any], items: Iterable) -> list:
    """``[fn(x) for x in items]`` on ``executor`` (an Executor, a spec string or None); an
    executor created here from a spec is closed afterwards, a given one is left open.

    >>> map_on("inline", abs, [-1, 2])
    [1, 2]
    """
    ex, owned = as_executor(executor)
    try:
        return ex.map(fn, items)
    finally:
        if owned:
            ex.close()
