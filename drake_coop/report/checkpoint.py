"""Checkpoints of long studies: one JSON file written atomically after every finished unit of work
(a table row, a grid point, a run), read back by a rerun with ``resume``.

A checkpoint is a JSON object with a ``key``: a hash of the settings its entries depend on
(:func:`checkpoint_key`). A rerun reuses it only under the same key. A file that is not a
checkpoint (truncated, not JSON, not an object) is never discarded silently: it is moved aside to
``<name>.corrupt-<timestamp>`` and a line on stderr says so; the run then starts afresh. Infinities
are stored as the strings ``"inf"`` / ``"-inf"`` (strict JSON) and read back as floats.

Examples
--------
>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "checkpoint.json"
>>> save_checkpoint(p, {"key": "k1", "entries": {"0": {"gamma": float("inf")}}})
>>> load_checkpoint(p, "k1")["entries"]
{'0': {'gamma': inf}}
>>> load_checkpoint(p, "other settings", quiet=True)
{}
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path

from drake_coop.report.atomic import atomic_write_text
from drake_coop.report.jsonable import dumps, from_jsonable

__all__ = ["load_checkpoint", "save_checkpoint", "checkpoint_key", "CHECKPOINT_FILE"]

CHECKPOINT_FILE = "checkpoint.json"


def checkpoint_key(settings: dict, drop=()) -> str:
    """A short hash of ``settings`` (plain data) without the keys in ``drop`` (run-only fields
    such as ``resume``, the executor, the number of runs)."""
    d = {k: v for k, v in settings.items() if k not in set(drop)}
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _set_aside(path: Path, reason: str) -> None:
    stamp = time.strftime("%Y%m%dT%H%M%S")
    aside = path.with_name(f"{path.name}.corrupt-{stamp}")
    k = 1
    while aside.exists():
        aside = path.with_name(f"{path.name}.corrupt-{stamp}-{k}")
        k += 1
    try:
        os.replace(path, aside)
        where = f"moved aside to {aside.name}"
    except OSError as exc:  # pragma: no cover - e.g. a read-only folder
        where = f"could not be moved aside ({exc.strerror})"
    print(f"drake-coop: checkpoint {path} is corrupt ({reason}); {where}; starting afresh", file=sys.stderr,
          flush=True)


def load_checkpoint(path, key: str, quiet: bool = False) -> dict:
    """The checkpoint at ``path`` when it was written under ``key``, else ``{}``.

    Parameters
    ----------
    path : str or os.PathLike
    key : str
        The settings' :func:`checkpoint_key`.
    quiet : bool
        Do not report a checkpoint of other settings on stderr (a corrupt one is always reported).

    Returns
    -------
    dict
        The checkpoint (infinities as floats), or ``{}`` when there is none, it is of other settings
        or it was corrupt (then moved aside, see the module docstring).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return {}
    except (OSError, UnicodeDecodeError) as exc:
        _set_aside(path, getattr(exc, "strerror", None) or str(exc))
        return {}
    try:
        doc = json.loads(text)
    except ValueError as exc:
        _set_aside(path, f"not valid JSON: {exc}")
        return {}
    if not isinstance(doc, dict) or not isinstance(doc.get("key"), str):
        _set_aside(path, "not a checkpoint object with a 'key'")
        return {}
    if doc["key"] != key:
        if not quiet:
            print(f"drake-coop: checkpoint {path} was written for other settings; not resumed (it is replaced "
                  "by this run's)", file=sys.stderr, flush=True)
        return {}
    return from_jsonable(doc)


def save_checkpoint(path, doc: dict) -> None:
    """Write the checkpoint ``doc`` (with its ``key``) atomically; the folder is created if needed."""
    atomic_write_text(Path(path), dumps(doc))
