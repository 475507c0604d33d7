"""The executor interface, the in-process executor, and the collection of results with retries of
items whose worker died (shared by the process-pool and dask executors)."""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from typing import Any, Callable, Iterable

from drake_coop.errors import DrakeCoopError, OptionError, SolverUnavailableError

__all__ = ["Executor", "InlineExecutor", "ExecutorError", "ExecutorUnavailableError", "WorkerLostError",
           "tag_item", "check_picklable", "collect_with_retries"]


class ExecutorError(OptionError):
    """A bad executor specification (names the spec and the allowed forms), or a function or item
    that cannot be sent to a worker."""


class ExecutorUnavailableError(SolverUnavailableError):
    """The requested executor cannot be used here: dask.distributed is not installed, or its
    scheduler cannot be reached (the message says why: "connection refused", a timeout, ...)."""


class WorkerLostError(DrakeCoopError, RuntimeError):
    """The worker process running an item died (a crash, a kill, out of memory) on the first try
    and again when the item ran alone on a fresh worker. ``task_index`` is the item's index."""

    def __init__(self, message, task_index=None):
        super().__init__(message)
        self.task_index = task_index


def tag_item(exc: BaseException, index: int) -> BaseException:
    """Prefix ``item <index>:`` to the exception's message in place and record ``task_index``."""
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


def check_picklable(fn, what: str):
    """An ExecutorError unless ``fn`` can be pickled (by reference) for a worker process: the
    check serializes it with the pickler multiprocessing sends tasks with (nothing is loaded)."""
    from multiprocessing.reduction import ForkingPickler

    try:
        ForkingPickler.dumps(fn)
    except Exception as err:
        raise ExecutorError(f"{what}: the function {getattr(fn, '__qualname__', fn)!r} cannot be sent to a "
                            f"worker process ({err}); define it at module level in an importable module") from None


def _drain(futures: dict, wait_first, cancel, is_lost, on_result) -> tuple[dict, dict]:
    """Wait for ``futures`` (future -> item index) as they finish: ``(results, errors)`` by index.

    ``on_result(index, value)`` is called for every success as it arrives. After an item fails
    (not by a lost worker), the items of higher index that have not finished are cancelled: the
    reported failure is the lowest-index one, as in an in-process loop.
    """
    results, errors = {}, {}
    pending = set(futures)
    while pending:
        done, pending = wait_first(pending)
        pending = set(pending)
        for fut in sorted(done, key=futures.get):
            k = futures[fut]
            try:
                value = fut.result()
            except Exception as exc:  # noqa: BLE001 - re-raised by the caller, tagged
                if type(exc).__name__ == "CancelledError":
                    continue
                errors[k] = exc
                if not is_lost(exc):
                    later = [f for f in pending if futures[f] > k]
                    cancel(later)
                    pending -= set(later)
            else:
                results[k] = value
                if on_result is not None:
                    on_result(k, value)
    return results, errors


def collect_with_retries(n: int, submit_batch, wait_first, cancel, is_lost, on_result=None,
                         what: str = "executor") -> list:
    """Run items ``0..n-1`` on workers and return their results in order.

    ``submit_batch(indices)`` submits those items (on a healthy pool: it replaces a broken one) and
    returns ``{future: index}``; ``wait_first(futures)`` returns ``(done, pending)`` as soon as one
    finishes; ``cancel(futures)`` cancels; ``is_lost(exc)`` tells a dead worker (the item itself did
    not fail) from the item's own exception.

    Items whose worker died are run once more, together; those lost again are run one at a time,
    each alone, and an item whose worker dies then is reported as a :class:`WorkerLostError` naming
    it. The item's own exceptions are never retried: the lowest-index one is re-raised, its type
    kept, with ``item <k>:`` prefixed (:func:`tag_item`).
    """
    results: dict = {}
    errors: dict = {}
    batches = [list(range(n))]
    attempt = 0
    while batches:
        attempt += 1
        batch = batches.pop(0)
        got, errs = _drain(submit_batch(batch), wait_first, cancel, is_lost, on_result)
        results.update(got)
        for k in got:
            errors.pop(k, None)
        errors.update(errs)
        own = [k for k, e in errors.items() if not is_lost(e)]
        lost = sorted(k for k, e in errs.items() if is_lost(e))
        if own:  # only lost items below the lowest failure can still change which failure is reported
            lost = [k for k in lost if k < min(own)]
        if not lost:
            continue
        if attempt == 1:
            batches.append(lost)  # once more, together
        elif attempt == 2:
            batches.extend([k] for k in lost)  # then each alone, to find the item that kills its worker
        else:
            k = lost[0]
            raise WorkerLostError(f"item {k}: the worker process running it died, also when the item ran alone "
                                  f"on a fresh worker ({what}: {errors[k]!r})", task_index=k)
    own = [k for k, e in errors.items() if not is_lost(e)]
    if own:
        k = min(own)
        raise tag_item(errors[k], k)
    missing = [k for k in range(n) if k not in results]
    if missing:  # pragma: no cover - every item either returned or raised above
        raise WorkerLostError(f"item {missing[0]}: no result ({what})", task_index=missing[0])
    return [results[k] for k in range(n)]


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
    def _map(self, fn: Callable, items: list, on_result=None) -> list:
        """Run ``fn`` on every item and return the results in order, calling ``on_result(k, value)``
        (if not None) as each finishes; raise the first failing item's exception tagged by
        :func:`tag_item`. (A subclass may define ``_map(fn, items)``; ``on_result`` is then called
        for every item once all are done.)"""

    def map(self, fn: Callable[[Any], Any], items: Iterable, on_result: Callable[[int, Any], None] | None = None) \
            -> list:
        """``[fn(item) for item in items]``, possibly in parallel, in the order of ``items``.

        Parameters
        ----------
        fn : callable
            One argument. For the process and dask executors a module-level function of an
            importable module (it is pickled by reference).
        items : iterable
            Arguments; each is pickled for the process and dask executors.
        on_result : callable, optional
            ``on_result(index, value)``, called in this process as each item finishes (in the
            order they finish), e.g. to checkpoint.

        Returns
        -------
        list
            The results in the order of ``items``.

        Raises
        ------
        Exception
            The exception of the lowest-index failing item, with its type kept, its message
            prefixed with ``item <k>:`` and ``task_index = k``.
        WorkerLostError
            An item's worker process died on its first run and again when it ran alone (process
            and dask executors: a worker that dies once only costs a rerun; results are unchanged).
        ExecutorError
            If ``fn`` cannot be pickled (process and dask executors).
        """
        items = list(items)
        if not items:
            return []
        if len(inspect.signature(self._map).parameters) >= 3:
            return self._map(fn, items, on_result)
        out = self._map(fn, items)  # a subclass written for _map(fn, items): on_result at the end
        for k, value in enumerate(out):
            if on_result is not None:
                on_result(k, value)
        return out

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

    def _map(self, fn, items, on_result=None):
        out = []
        for k, item in enumerate(items):
            try:
                value = fn(item)
            except Exception as exc:
                raise tag_item(exc, k)
            out.append(value)
            if on_result is not None:
                on_result(k, value)
        return out
