"""Write a results folder: ``results.json``, PNG figures and ``index.html``, each atomically.

A rerun into the same folder replaces the previous run's files and removes those of its files the
new run does not write (a figure that is no longer drawn), and nothing else. The rule: every run
records the names it wrote in ``.drake-coop-manifest.json``; the next run removes exactly the names
of that list it does not write again, after its own files are in place (an interrupted run leaves
the old files, and the old manifest still lists them). A folder written before manifests existed is
cleaned by the ``figures`` list of its ``results.json``. Files the package did not write (notes, a
checkpoint, anything of the user's) are never removed.
"""

from __future__ import annotations

import datetime
import io
import json
import os
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

from drake_coop.report.atomic import atomic_write_bytes, atomic_write_text
from drake_coop.report.html import format_value, render_index
from drake_coop.report.jsonable import dumps
from drake_coop.report.style import StyledFigure

__all__ = ["ResultsFolder", "new_figure", "write_results", "read_results", "format_summary", "MANIFEST_FILE"]

RESULTS_FILE = "results.json"
INDEX_FILE = "index.html"
#: the names the last run wrote into a results folder (see the module docstring)
MANIFEST_FILE = ".drake-coop-manifest.json"
_RESERVED = ("title", "summary", "meta", "figures")


@dataclass(frozen=True)
class ResultsFolder:
    """The files written by :func:`write_results`."""

    out_dir: Path
    results_json: Path
    index_html: Path
    figures: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)


def new_figure(width: float = 6.4, height: float = 4.0, dpi: int = 100):
    """A matplotlib Figure in the package's one style, drawn by the Agg backend.

    No pyplot, no display and no change to matplotlib's global state: the figure is a
    :class:`~drake_coop.report.style.StyledFigure` (constrained layout, the rc parameters of
    :data:`~drake_coop.report.style.STYLE` applied to its axes and its drawing).

    Parameters
    ----------
    width, height : float
        Size in inches.
    dpi : int
        Resolution on screen (:func:`write_results` chooses the PNG's).

    Returns
    -------
    StyledFigure

    Examples
    --------
    >>> fig = new_figure(4.0, 3.0)
    >>> ax = fig.add_subplot()
    >>> fig.get_layout_engine().__class__.__name__, ax.xaxis.get_gridlines()[0].get_visible()
    ('ConstrainedLayoutEngine', True)
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = StyledFigure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _png_bytes(fig, dpi) -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return buf.getvalue()


def _plain_names(value) -> list:
    """The plain file names (no folder part, no dot files) of a list read from a manifest."""
    if not isinstance(value, list):
        return []
    return [n for n in value if isinstance(n, str) and n and Path(n).name == n and not n.startswith(".")
            and n not in (".", "..")]


def _previous_files(out: Path) -> list:
    """The files the previous run wrote into ``out``: its manifest, else its results' figures."""
    try:
        doc = json.loads((out / MANIFEST_FILE).read_text(encoding="utf-8"))
        return _plain_names(doc.get("files") if isinstance(doc, dict) else None)
    except (OSError, ValueError):
        pass
    try:
        doc = json.loads((out / RESULTS_FILE).read_text(encoding="utf-8"))
        return [n for n in _plain_names(doc.get("figures") if isinstance(doc, dict) else None) if n.endswith(".png")]
    except (OSError, ValueError):
        return []


def _remove_stale(out: Path, previous: list, written: set) -> list:
    removed = []
    for name in previous:
        if name in written:
            continue
        path = out / name
        try:
            if path.is_file() or path.is_symlink():
                path.unlink()
                removed.append(name)
        except OSError:  # pragma: no cover - e.g. a read-only file: keep it, it is listed again below
            pass
    return removed


def write_results(out_dir, results: Mapping, figures: Mapping | None = None, summary: Mapping | None = None,
                  title: str = "drake_coop results", description: str = "", dpi: int = 120,
                  extra_files=()) -> ResultsFolder:
    """Write a results folder.

    Parameters
    ----------
    out_dir : str or os.PathLike
        Folder, created if missing; files of the same names are replaced, and the previous run's
        files that this run does not write are removed (module docstring); nothing else is.
    results : mapping
        The results, converted by :func:`~drake_coop.report.to_jsonable` (numpy arrays become
        lists, NaN becomes null, infinities the strings "inf" / "-inf"). The keys ``title``,
        ``summary``, ``meta`` and ``figures`` are added by this function and must not be used.
    figures : mapping of str to matplotlib.figure.Figure, optional
        Saved as ``<name>.png`` (a name may already end in ``.png``).
    summary : mapping of str to value, optional
        The key numbers, stored in ``results.json`` under ``summary`` and shown in ``index.html``.
    title, description : str
        For the HTML page.
    dpi : int
        Resolution of the PNG files.
    extra_files : sequence of str
        Names of other files the study wrote into the folder this run (a Meshcat recording), so
        that a later run which does not write them removes them.

    Returns
    -------
    ResultsFolder

    Examples
    --------
    >>> import tempfile, json, numpy as np
    >>> d = tempfile.mkdtemp()
    >>> f = write_results(d, {"x": np.arange(3)}, summary={"n": 3}, title="t")
    >>> json.loads(f.results_json.read_text())["x"]
    [0, 1, 2]
    """
    out = Path(out_dir)
    clash = [k for k in _RESERVED if k in results]
    if clash:
        raise ValueError(f"write_results: the results may not use the reserved keys {clash}")
    summary = dict(summary or {})
    pngs = {}
    for name, fig in (figures or {}).items():
        fname = name if name.endswith(".png") else f"{name}.png"
        if Path(fname).name != fname:
            raise ValueError(f"write_results: figure name {name!r} must be a plain file name")
        pngs[name] = (fname, _png_bytes(fig, dpi))
    try:
        from drake_coop import __version__
    except ImportError:  # pragma: no cover
        __version__ = "unknown"
    meta = {"drake_coop": __version__, "python": platform.python_version(),
            "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
    doc = dict(results)
    doc.update(title=title, summary=summary, meta=meta, figures=[f for f, _ in pngs.values()])
    text = dumps(doc)  # converted before anything is written: a bad value leaves the folder as it was
    page = render_index(title, summary, [f for f, _ in pngs.values()], files=[RESULTS_FILE],
                        description=description, meta=meta)
    extra = [str(n) for n in extra_files]
    if _plain_names(extra) != extra:
        raise ValueError(f"write_results: extra_files must be plain file names, got {extra}")
    out.mkdir(parents=True, exist_ok=True)
    previous = _previous_files(out)
    written = {name: atomic_write_bytes(out / fname, data) for name, (fname, data) in pngs.items()}
    results_json = atomic_write_text(out / RESULTS_FILE, text)
    index = atomic_write_text(out / INDEX_FILE, page)
    names = [f for f, _ in pngs.values()] + [RESULTS_FILE, INDEX_FILE] + extra
    kept = set(names)
    removed = set(_remove_stale(out, previous, kept))
    left = [n for n in previous if n not in kept and n not in removed and (out / n).exists()]  # could not remove
    atomic_write_text(out / MANIFEST_FILE, json.dumps({"files": names + left}, indent=1) + "\n")
    return ResultsFolder(out, results_json, index, written, summary)


def read_results(path) -> dict:
    """Read ``results.json`` from a results folder (or the file itself).

    Raises
    ------
    FileNotFoundError
        No such folder or file.
    ValueError
        The file is not valid JSON, not a JSON object, or its ``title`` (a string), ``summary`` (an
        object) or ``figures`` (a list of file names) has another shape.
    OSError
        The path cannot be read (a name too long, a symlink loop, no permission).
    """
    p = Path(path)
    try:
        os.stat(p)  # a symlink loop or a name too long is an OSError naming the path
    except FileNotFoundError:
        raise FileNotFoundError(f"no results file: {p}") from None
    if os.path.isdir(p):
        p = p / RESULTS_FILE
    if not os.path.isfile(p):
        raise FileNotFoundError(f"no results file: {p}")
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p}: not a valid results file ({exc})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{p}: not a valid results file (top level is not a JSON object)")
    shapes = (("title", str, "a string"), ("summary", dict, "a JSON object"), ("figures", list, "a list of file names"))
    for key, kind, what in shapes:
        if key in doc and doc[key] is not None and not isinstance(doc[key], kind):
            raise ValueError(f"{p}: not a valid results file ('{key}' must be {what}, got {_json_type(doc[key])})")
    bad = [f for f in doc.get("figures") or [] if not isinstance(f, str)]
    if bad:
        raise ValueError(f"{p}: not a valid results file ('figures' must be a list of file names, got {bad[0]!r})")
    return doc


def _json_type(value) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(value), "a number")


def format_summary(doc: Mapping) -> str:
    """Text lines ``key: value`` of a results document's title and summary."""
    lines = [str(doc.get("title", "results"))]
    summary = doc.get("summary") or {}
    width = max((len(str(k)) for k in summary), default=0)
    lines += [f"  {str(k):<{width}}  {format_value(v)}" for k, v in summary.items()]
    return "\n".join(lines)
