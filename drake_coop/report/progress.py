"""Progress of long loops on stderr: a tqdm bar (only on a terminal) and one-line messages.

Long loops of the studies (Table 2.4 rows and agents, flight-envelope points, repeated runs,
sweeps) wrap their iterable in :func:`progress`; the command line says which row or point it is on
with :func:`say`. Work handed to a :class:`~drake_coop.parallel.Executor` is followed by wrapping
the executor in :class:`ProgressExecutor`, which counts the items as they finish (in any worker).
Everything is written to stderr, so that stdout (summaries, ``--help``) stays clean.
"""

from __future__ import annotations

import inspect
import sys
from typing import Any, Callable

from drake_coop.parallel import Executor

__all__ = ["progress", "say", "ProgressExecutor"]


def progress(iterable=None, desc: str = "", total: int | None = None, **kwargs):
    """A tqdm progress bar on stderr, shown only when stderr is a terminal.

    Parameters
    ----------
    iterable : iterable, optional
        What to loop over (or None, then call ``update`` by hand).
    desc : str
        The bar's label, e.g. ``"table 2.4 rows"``.
    total : int, optional
        Number of items when ``len(iterable)`` does not give it.
    **kwargs
        Passed to ``tqdm.tqdm`` (e.g. ``leave=False`` for an inner loop).

    Returns
    -------
    tqdm.tqdm
        Iterate over it as over ``iterable``. Disabled (a plain iteration, nothing printed) when
        stderr is not a terminal: in tests, logs and pipes.

    Examples
    --------
    >>> [k * k for k in progress(range(3), "squares")]
    [0, 1, 4]
    """
    from tqdm import tqdm

    kwargs.setdefault("disable", not _isatty(sys.stderr))
    kwargs.setdefault("dynamic_ncols", True)
    kwargs.setdefault("leave", True)
    return tqdm(iterable, desc=desc, total=total, file=sys.stderr, **kwargs)


def say(message: str) -> None:
    """Print one line to stderr (flushed), for the command line's "now at row 4" messages.

    Examples
    --------
    >>> say("row 4 (DG, N = 3): distributed")
    """
    from tqdm import tqdm

    tqdm.write(str(message), file=sys.stderr)  # does not break a running bar
    sys.stderr.flush()


class ProgressExecutor(Executor):
    """An executor that runs every ``map`` on another one and shows the items as they finish.

    Parameters
    ----------
    inner : Executor
        Does the work (inline, process pool, dask); closed by :meth:`close`.
    desc : str
        Label of the bar and of the messages, e.g. ``"envelope points"``.
    describe : callable, optional
        ``describe(index, item) -> str``: when given, every finished item is also said on stderr
        (:func:`say`) as ``"<desc> k/n: <describe(...)> done"``, also when stderr is no terminal.

    Examples
    --------
    >>> from drake_coop.parallel import InlineExecutor
    >>> with ProgressExecutor(InlineExecutor(), "squares") as ex:
    ...     ex.map(abs, [-1, 2, -3])
    [1, 2, 3]
    """

    def __init__(self, inner: Executor, desc: str, describe: Callable[[int, Any], str] | None = None):
        self.inner = inner
        self.kind = inner.kind
        self.workers = inner.workers
        self.desc = str(desc)
        self.describe = describe

    def _map(self, fn, items, on_result=None):
        bar = progress(total=len(items), desc=self.desc, leave=False)
        count = [0]

        def finished(k, value):
            bar.update(1)
            count[0] += 1
            if self.describe is not None:
                say(f"{self.desc} {count[0]}/{len(items)}: {self.describe(k, items[k])} done")
            if on_result is not None:
                on_result(k, value)

        try:
            if "on_result" in inspect.signature(self.inner.map).parameters:
                return self.inner.map(fn, items, on_result=finished)
            out = self.inner.map(fn, items)  # an executor that reports nothing before the end
            for k, value in enumerate(out):
                finished(k, value)
            return out
        finally:
            bar.close()

    def close(self) -> None:
        """Close the inner executor."""
        self.inner.close()

    def __repr__(self):
        return f"<ProgressExecutor {self.desc!r} of {self.inner!r}>"


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # closed or replaced streams
        return False
