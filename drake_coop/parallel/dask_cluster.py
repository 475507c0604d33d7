"""Items as dask.distributed tasks: a private LocalCluster on 127.0.0.1 or a running scheduler."""

from __future__ import annotations

import socket
from urllib.parse import urlsplit

from drake_coop.parallel.base import (Executor, ExecutorError, ExecutorUnavailableError, check_picklable,
                                      collect_with_retries)
from drake_coop.parallel.process import check_workers, default_workers

__all__ = ["DaskExecutor", "probe_scheduler", "CONNECT_TIMEOUT_S"]

#: How long the reachability probe of a scheduler address waits for a TCP connection.
CONNECT_TIMEOUT_S = 3.0


def probe_scheduler(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """Open (and close) a TCP connection to a ``tcp://host:port`` scheduler address, so that an
    unreachable scheduler is reported at once and by its cause ("connection refused", "timed
    out", "name not known") instead of dask's "Timed out trying to connect" after 10 s. Other
    schemes (``tls://``, ``inproc://``) are left to dask.

    Raises
    ------
    ExecutorError
        The address has no host or port.
    ExecutorUnavailableError
        Nothing listens there, or the host cannot be reached.
    """
    parts = urlsplit(address)
    if parts.scheme != "tcp":
        return
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if not host or port is None:
        raise ExecutorError(f"DaskExecutor: scheduler address {address!r} needs a host and a port, like "
                            "'tcp://127.0.0.1:8786'")
    where = f"DaskExecutor: cannot reach the scheduler at {address}"
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except ConnectionRefusedError:
        raise ExecutorUnavailableError(f"{where}: connection refused (is `dask scheduler` running there?)") from None
    except socket.timeout:
        raise ExecutorUnavailableError(f"{where}: no answer within {timeout:g} s") from None
    except OSError as exc:
        raise ExecutorUnavailableError(f"{where}: {exc.strerror or exc}") from None


def _is_killed_worker(exc: BaseException) -> bool:
    return type(exc).__name__ == "KilledWorker"


class DaskExecutor(Executor):
    """Items as dask.distributed tasks.

    A task whose worker dies is marked failed by the scheduler at once (the private cluster allows
    no silent reschedules) and run again by :meth:`map`, first with the others lost, then alone: an
    undisturbed result, or a :class:`~drake_coop.parallel.base.WorkerLostError` naming the item.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``"tcp://host:8786"``), checked for reachability first
        (:func:`probe_scheduler`). None starts a private ``LocalCluster`` of worker *processes*,
        one thread each, listening on 127.0.0.1 only and without a dashboard; it is shut down by
        :meth:`close`.
    workers : int, optional
        Workers of the private cluster (default: the CPUs available, at most 4); ignored with
        ``scheduler``.

    Raises
    ------
    ExecutorUnavailableError
        If dask.distributed is not installed (``pip install "dask[distributed]"``, the ``dist``
        extra), or the scheduler cannot be reached.
    """

    kind = "dask"

    def __init__(self, scheduler: str | None = None, workers: int | None = None):
        try:
            import dask
            from dask.distributed import Client, LocalCluster
        except ImportError as err:
            raise ExecutorUnavailableError(
                f"DaskExecutor needs dask.distributed, which is not installed ({err}); install it with "
                "pip install \"dask[distributed]\" (the drake-coop[dist] extra)") from None
        workers = check_workers(workers, "DaskExecutor")
        self.scheduler = scheduler
        self._cluster = None
        self._client = None
        if scheduler is None:
            n = workers or min(4, default_workers())
            # a dead worker's tasks fail at once (KilledWorker) and map() reruns them, once with the others
            # lost, then alone; the scheduler's default would silently retry up to 3 times
            with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
                self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                             scheduler_port=0, dashboard_address=None)
            self._client = Client(self._cluster)
            self.workers = n
        else:
            if not isinstance(scheduler, str) or "://" not in scheduler:
                raise ExecutorError(f"DaskExecutor: scheduler must be an address like 'tcp://host:8786', "
                                    f"got {scheduler!r}")
            probe_scheduler(scheduler)
            try:
                self._client = Client(scheduler, timeout="10s")
            except OSError as err:
                raise ExecutorUnavailableError(f"DaskExecutor: cannot reach the scheduler at {scheduler}: {err}") \
                    from None
            self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))

    def _map(self, fn, items, on_result=None):
        from distributed import wait

        check_picklable(fn, "DaskExecutor.map")
        client = self._client

        def submit(indices):
            return {client.submit(fn, items[k], pure=False): k for k in indices}

        def wait_first(futures):
            done, pending = wait(list(futures), return_when="FIRST_COMPLETED")
            return set(done), set(pending)

        def cancel(futures):
            if futures:
                client.cancel(list(futures))

        return collect_with_retries(len(items), submit, wait_first, cancel, _is_killed_worker, on_result,
                                    what="dask worker")

    def close(self):
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __repr__(self):
        where = self.scheduler or "local cluster"
        return f"<DaskExecutor {where} workers={self.workers}>"
