"""drake_coop.parallel: inline, process-pool and dask executors give identical, ordered results."""

import importlib.util
import math
import sys

import numpy as np
import pytest

from drake_coop.errors import DrakeCoopError, OptionError, SolverUnavailableError
from drake_coop.parallel import (DaskExecutor, Executor, ExecutorError, ExecutorSpec, ExecutorUnavailableError,
                                 InlineExecutor, ProcessExecutor, WorkerLostError, as_executor, check_spec, from_spec,
                                 get_executor)

HAVE_DASK = importlib.util.find_spec("dask") is not None and importlib.util.find_spec("distributed") is not None


def _poly(x):
    """A small pure function (module level: picklable by reference for spawned workers)."""
    return (x * x - 3 * x + 1, math.sin(x))


def _fail_on_three(x):
    if x == 3:
        raise ValueError(f"bad value {x}")
    return x


def _robust_agent_jobs(executor):
    from drake_coop.graphs import directed_path
    from drake_coop.iqc import Uncertainty
    from drake_coop.iqc.distributed import distributed_robust_performance
    from drake_coop.iqc.norm_bound import NormBound
    from drake_coop.network import add_uncertainty_channel
    from drake_coop.plants import chapter4_agent

    agents = [add_uncertainty_channel(chapter4_agent(), Bd=[[0.0], [0.2 + 0.1 * i]]) for i in range(3)]
    res = distributed_robust_performance(agents, directed_path(3, 0.4), Uncertainty(("d", "v"), [NormBound()]),
                                         executor=executor)
    return res


@pytest.fixture(scope="module")
def executors():
    made = {"inline": InlineExecutor(), "process": ProcessExecutor(workers=2)}
    if HAVE_DASK:
        made["dask"] = DaskExecutor(workers=2)
    yield made
    for ex in made.values():
        ex.close()


KINDS = ["inline", "process", pytest.param("dask", marks=pytest.mark.skipif(not HAVE_DASK,
                                                                          reason="dask.distributed not installed"))]


@pytest.mark.parametrize("kind", KINDS)
def test_pure_function_identical_and_ordered(executors, kind):
    items = list(range(-4, 9))
    assert executors[kind].map(_poly, items) == [_poly(x) for x in items]
    assert executors[kind].map(_poly, []) == []


@pytest.mark.parametrize("kind", KINDS)
def test_error_names_the_item_index(executors, kind):
    with pytest.raises(ValueError, match=r"item 3: bad value 3") as info:
        executors[kind].map(_fail_on_three, [0, 1, 2, 3, 4])
    assert info.value.task_index == 3
    # the executor is still usable after a failure
    assert executors[kind].map(_fail_on_three, [5, 6]) == [5, 6]


@pytest.mark.parametrize("kind", KINDS)
def test_robust_performance_jobs_identical(executors, kind):
    ref = _robust_agent_jobs(None)
    res = _robust_agent_jobs(executors[kind])
    assert res.executor == kind
    assert res.verify()
    np.testing.assert_allclose([rp.gamma for rp in res.agents], [rp.gamma for rp in ref.agents], rtol=1e-9)
    np.testing.assert_allclose(res.agent_gains, ref.agent_gains, rtol=1e-9)
    assert res.lumped_bound == pytest.approx(ref.lumped_bound, rel=1e-9)


@pytest.mark.skipif(not HAVE_DASK, reason="dask.distributed not installed")
def test_scheduler_address_spec(executors):
    address = executors["dask"]._cluster.scheduler_address
    assert address.startswith("tcp://127.0.0.1:")
    with from_spec(address) as ex:
        assert isinstance(ex, DaskExecutor) and ex.scheduler == address
        assert ex.map(_poly, [1, 2]) == [_poly(1), _poly(2)]


def test_specs():
    assert isinstance(from_spec("inline"), InlineExecutor)
    assert isinstance(from_spec(None), InlineExecutor) and isinstance(from_spec(""), InlineExecutor)
    p = from_spec("process")
    assert isinstance(p, ProcessExecutor) and p.workers >= 1
    assert from_spec("process:2").workers == 2
    assert from_spec(" Process:3 ").workers == 3
    ex = InlineExecutor()
    assert from_spec(ex) is ex
    assert as_executor(ex) == (ex, False)
    made, owned = as_executor("process:1")
    assert isinstance(made, ProcessExecutor) and owned
    assert get_executor().kind == "inline"
    assert get_executor("process", workers=2).workers == 2
    for bad in ("gpu", "process:0", "process:x", "inline:-1", 3, "process:100000", "dask:-1", "tcp://host",
                "udp://h:1", "tcp://h:0", "inline:2"):
        with pytest.raises(ExecutorError):
            from_spec(bad)
    with pytest.raises(ExecutorError):
        get_executor("process", scheduler="tcp://127.0.0.1:8786")
    with pytest.raises(ExecutorError):
        get_executor("threads")
    with pytest.raises(ExecutorError):
        ProcessExecutor(workers=0)
    assert issubclass(ExecutorError, DrakeCoopError) and issubclass(ExecutorError, ValueError)
    assert issubclass(ExecutorError, OptionError)


def test_check_spec_forms():
    assert check_spec("inline") == ExecutorSpec("inline")
    assert check_spec("process") == ExecutorSpec("process", None)
    assert check_spec("DASK:2") == ExecutorSpec("dask", 2)
    assert check_spec("tcp://10.0.0.1:8786") == ExecutorSpec("dask", None, "tcp://10.0.0.1:8786")
    with pytest.raises(ExecutorError, match="empty"):
        check_spec(" ")
    with pytest.raises(ExecutorError, match="unknown kind 'threads'.*process:N"):
        check_spec("threads")


def test_unpicklable_function_is_refused(executors):
    with pytest.raises(ExecutorError, match="module level"):
        executors["process"].map(lambda x: x, [1])
    # inline runs anything
    assert executors["inline"].map(lambda x: x + 1, [1]) == [2]


def test_executor_is_a_context_manager():
    with ProcessExecutor(workers=1) as ex:
        assert isinstance(ex, Executor)
        assert ex.map(_poly, [2]) == [_poly(2)]
    assert ex._pool is None
    ex.close()  # idempotent


def test_missing_dask_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(ExecutorUnavailableError, match="dask"):
        DaskExecutor()
    with pytest.raises(SolverUnavailableError):
        get_executor("dask")


def _thread_env(_):
    import os

    from drake_coop.parallel import THREAD_VARIABLES

    return {v: os.environ.get(v) for v in THREAD_VARIABLES}


def test_process_workers_share_the_cores(monkeypatch):
    """Spawned workers get cores // workers threads in their libraries' pools; a user's setting stays."""
    from drake_coop.parallel import process

    monkeypatch.setattr(process, "_SET_BY_US", set())
    for v in process.THREAD_VARIABLES:
        monkeypatch.delenv(v, raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "7")
    monkeypatch.setattr(process, "default_workers", lambda: 4)
    ex = process.ProcessExecutor(workers=2)
    try:
        env = ex.map(_thread_env, [0])[0]
    finally:
        ex.close()
    assert env["OPENBLAS_NUM_THREADS"] == "2" and env["OMP_NUM_THREADS"] == "2" and env["RAYON_NUM_THREADS"] == "2"
    assert env["MKL_NUM_THREADS"] == "7"


# ------------------------------------------------------------------------------- dead workers
def _kill_once(item):
    """Item ``(x, marker)``: the first worker to run an item with a marker path kills itself
    (SIGKILL, as the kernel's OOM killer would), the rerun computes ``_poly(x)``; ``(x, None)``
    computes at once (after a short sleep, so that several items are in flight)."""
    import os
    import signal
    import time

    x, marker = item
    if marker is not None:
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            pass
        else:
            os.close(fd)
            os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.05)
    return _poly(x)


def _kill_always(item):
    import os
    import signal

    x, die = item
    if die:
        os.kill(os.getpid(), signal.SIGKILL)
    return _poly(x)


DEAD_KINDS = ["process", pytest.param("dask", marks=pytest.mark.skipif(not HAVE_DASK, reason="no dask.distributed"))]


@pytest.mark.parametrize("kind", DEAD_KINDS)
def test_a_killed_worker_does_not_change_the_result(executors, kind, tmp_path):
    items = [(x, str(tmp_path / "killed") if x == 5 else None) for x in range(12)]
    seen = []
    got = executors[kind].map(_kill_once, items, on_result=lambda k, v: seen.append(k))
    assert (tmp_path / "killed").exists()  # a worker did die in the middle of the map
    assert got == InlineExecutor().map(_poly, [x for x, _ in items])  # exactly the undisturbed result
    assert sorted(seen) == list(range(12))
    assert executors[kind].map(_poly, [1, 2]) == [_poly(1), _poly(2)]  # and the executor still works


@pytest.mark.parametrize("kind", DEAD_KINDS)
def test_an_item_that_kills_every_worker_is_named(executors, kind):
    with pytest.raises(WorkerLostError, match="item 2: the worker process running it died") as info:
        executors[kind].map(_kill_always, [(0, False), (1, False), (2, True), (3, False)])
    assert info.value.task_index == 2
    assert executors[kind].map(_poly, [3]) == [_poly(3)]


def test_on_result_sees_every_item_inline():
    seen = {}
    assert InlineExecutor().map(_poly, [1, 2], on_result=seen.__setitem__) == [_poly(1), _poly(2)]
    assert seen == {0: _poly(1), 1: _poly(2)}


class _LegacyExecutor(InlineExecutor):
    """A subclass written for the older ``_map(fn, items)``."""

    def _map(self, fn, items):
        return [fn(x) for x in items]


def test_a_subclass_with_the_older_map_signature_still_works():
    seen = []
    assert _LegacyExecutor().map(_poly, [1, 2], on_result=lambda k, v: seen.append(k)) == [_poly(1), _poly(2)]
    assert seen == [0, 1]
