"""One executor interface for per-agent work: in-process, a local process pool, or dask.distributed.

Distributed analyses, grid points and sweeps hand a module-level function and a list of items to
:meth:`Executor.map`; the same call runs

* in this process (:class:`InlineExecutor`, the default: no start-up cost, easy to debug),
* on a local pool of spawned processes (:class:`ProcessExecutor`), or
* on a dask.distributed cluster (:class:`DaskExecutor`), a private ``LocalCluster`` bound to
  127.0.0.1 or a running scheduler at ``tcp://host:8786`` when one machine is not enough.

Every executor returns the results in the order of the items, and re-raises the first failing
item's exception (lowest index) with ``item <k>:`` prefixed to its message and the attribute
``task_index`` set, keeping its type so ``except InfeasibleError`` still works. A worker process
that dies (killed, out of memory) costs a rerun of the items it had not finished: the results are
those of an undisturbed run; an item whose worker dies again, also when run alone, raises
:class:`WorkerLostError` naming the item. ``map(..., on_result=f)`` calls ``f(index, value)`` as
each item finishes (studies checkpoint there).

The command-line form of an executor is a *spec* (``--executor SPEC``, the scenario key
``executor``), checked by :func:`check_spec`: ``inline``, ``process`` / ``process:N``, ``dask`` /
``dask:N`` (a private LocalCluster on 127.0.0.1) or a scheduler address ``tcp://host:port``.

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
>>> check_spec("dask:3")
ExecutorSpec(kind='dask', workers=3, address=None)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable, Literal, Optional

from drake_coop.parallel.base import (Executor, ExecutorError, ExecutorUnavailableError, InlineExecutor,
                                      WorkerLostError)
from drake_coop.parallel.dask_cluster import DaskExecutor, probe_scheduler
from drake_coop.parallel.process import MAX_WORKERS, THREAD_VARIABLES, ProcessExecutor, check_workers

__all__ = ["map_on", "Executor", "InlineExecutor", "ProcessExecutor", "DaskExecutor", "ExecutorError",
           "ExecutorUnavailableError", "WorkerLostError", "ExecutorSpec", "check_spec", "get_executor", "from_spec",
           "as_executor", "probe_scheduler", "KINDS", "ExecutorKind", "MAX_WORKERS", "THREAD_VARIABLES"]

KINDS = ("inline", "process", "dask")
#: the executor kinds, as a type
ExecutorKind = Literal["inline", "process", "dask"]
_FORMS = "inline, process, process:N, dask, dask:N (N in 1..{}) or a scheduler address tcp://host:port"


@dataclass(frozen=True)
class ExecutorSpec:
    """A checked executor specification (:func:`check_spec`).

    Attributes
    ----------
    kind : {"inline", "process", "dask"}
    workers : int or None
        ``N`` of ``process:N`` / ``dask:N``; None: the default.
    address : str or None
        The scheduler address of a ``tcp://host:port`` spec (kind ``"dask"``).
    """

    kind: ExecutorKind
    workers: Optional[int] = None
    address: Optional[str] = None

    def make(self) -> Executor:
        """The executor (a process pool or a dask cluster is started here)."""
        if self.address is not None:
            return DaskExecutor(scheduler=self.address)
        return get_executor(self.kind, self.workers)


def check_spec(spec) -> ExecutorSpec:
    """Check an executor specification without starting anything (the one check of the scenario
    key ``executor`` and of ``--executor``).

    Parameters
    ----------
    spec : str
        ``"inline"``, ``"process"``, ``"process:N"``, ``"dask"``, ``"dask:N"`` (N workers, 1 to
        :data:`MAX_WORKERS`) or a scheduler address ``"tcp://host:port"``; case and surrounding
        blanks are ignored.

    Raises
    ------
    ExecutorError
        (an :class:`~drake_coop.errors.OptionError`) naming the spec and the allowed forms.

    Examples
    --------
    >>> check_spec(" Process:2 ")
    ExecutorSpec(kind='process', workers=2, address=None)
    >>> check_spec("tcp://127.0.0.1:8786").address
    'tcp://127.0.0.1:8786'
    >>> check_spec("threads")
    Traceback (most recent call last):
    ...
    drake_coop.parallel.base.ExecutorError: executor 'threads': unknown kind 'threads'; use inline, process, ...
    """
    forms = _FORMS.format(MAX_WORKERS)
    if not isinstance(spec, str):
        raise ExecutorError(f"executor {spec!r}: expected a string, one of {forms}")
    text = spec.strip()
    if not text:
        raise ExecutorError(f"executor {spec!r}: an empty spec; use {forms}")
    if "://" in text:
        scheme, _, rest = text.partition("://")
        host, sep, port = rest.rpartition(":")
        if scheme != "tcp" or not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ExecutorError(f"executor {spec!r}: a scheduler address must be tcp://host:port (port 1-65535)")
        return ExecutorSpec("dask", None, text)
    kind, sep, count = text.partition(":")
    kind = kind.strip().lower()
    if kind not in KINDS:
        raise ExecutorError(f"executor {spec!r}: unknown kind {kind!r}; use {forms}")
    workers = None
    if sep:
        if kind == "inline":
            raise ExecutorError(f"executor {spec!r}: inline takes no worker count; use {forms}")
        try:
            workers = int(count.strip())
        except ValueError:
            raise ExecutorError(f"executor {spec!r}: the worker count {count!r} is not an integer; use {forms}") \
                from None
        if not 1 <= workers <= MAX_WORKERS:
            raise ExecutorError(f"executor {spec!r}: the worker count must be in 1..{MAX_WORKERS}, got {workers}")
    return ExecutorSpec(kind, workers, None)


def get_executor(kind: ExecutorKind | None = None, workers: int | None = None, scheduler: str | None = None) \
        -> Executor:
    """An executor by kind.

    Parameters
    ----------
    kind : {"inline", "process", "dask"}, optional
        Default ``"dask"`` when ``scheduler`` is given, else ``"inline"``.
    workers : int, optional
        Process-pool size or private dask cluster size.
    scheduler : str, optional
        Dask scheduler address (``"tcp://host:8786"``); only with ``kind="dask"``.

    Raises
    ------
    ExecutorError
        An unknown kind (an :class:`~drake_coop.errors.OptionError` naming the allowed ones), a
        bad worker count, or a scheduler with another kind.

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
        check_workers(workers, "get_executor")
        return InlineExecutor()
    if kind == "process":
        return ProcessExecutor(workers)
    return DaskExecutor(scheduler, workers)


def from_spec(spec) -> Executor:
    """An executor from a command-line style specification (:func:`check_spec`).

    Parameters
    ----------
    spec : str, Executor or None
        A spec as :func:`check_spec` accepts; None and ``""`` mean ``"inline"``. An
        :class:`Executor` is returned as it is.

    Raises
    ------
    ExecutorError
        On an unknown kind or a worker count that is not an integer in 1..MAX_WORKERS.
    ExecutorUnavailableError
        dask is missing, or the scheduler of an address cannot be reached.

    Examples
    --------
    >>> from_spec("inline").kind, from_spec("process:3").workers
    ('inline', 3)
    """
    if isinstance(spec, Executor):
        return spec
    if spec is None or (isinstance(spec, str) and not spec.strip()):
        return InlineExecutor()
    return check_spec(spec).make()


def as_executor(executor) -> tuple[Executor, bool]:
    """``(executor, owned)``: an Executor for an Executor, a spec string or None (inline);
    ``owned`` is True when it was created here and should be closed by the caller."""
    if isinstance(executor, Executor):
        return executor, False
    return from_spec(executor), True


def map_on(executor, fn: Callable[[Any], Any], items: Iterable, on_result=None) -> list:
    """``[fn(x) for x in items]`` on ``executor`` (an Executor, a spec string or None); an
    executor created here from a spec is closed afterwards, a given one is left open.

    >>> map_on("inline", abs, [-1, 2])
    [1, 2]
    """
    ex, owned = as_executor(executor)
    try:
        return ex.map(fn, items, on_result=on_result)
    finally:
        if owned:
            ex.close()
