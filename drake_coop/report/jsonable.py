"""Conversion of results to plain JSON: numpy arrays and scalars, dataclasses, non-finite floats.

JSON has no NaN or infinity; :func:`to_jsonable` writes NaN as ``null`` and +-infinity as the
strings ``"inf"`` and ``"-inf"`` (:func:`from_jsonable_float` reads them back). Complex numbers
become ``{"re": ..., "im": ...}``. Nothing is pickled.
"""

from __future__ import annotations

import dataclasses
import datetime
import enum
import json
import math
from pathlib import PurePath

import numpy as np

__all__ = ["to_jsonable", "dumps", "from_jsonable_float", "from_jsonable"]


def _float(x: float):
    if math.isnan(x):
        return None
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def to_jsonable(obj, _path: str = "results"):
    """A copy of ``obj`` made only of dict, list, str, int, float, bool and None.

    Parameters
    ----------
    obj : object
        Nested dicts / lists / tuples of numbers, strings, numpy arrays and scalars, dataclasses,
        enums, paths and datetimes.

    Returns
    -------
    object
        JSON-serializable with ``json.dumps(..., allow_nan=False)``.

    Raises
    ------
    TypeError
        For an object of another type; the message gives its place, e.g. ``results['a'][2]``.

    Examples
    --------
    >>> import numpy as np
    >>> to_jsonable({"a": np.array([1.0, np.nan, np.inf]), "n": np.int64(3), "t": (1, 2)})
    {'a': [1.0, None, 'inf'], 'n': 3, 't': [1, 2]}
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _float(float(obj))
    if isinstance(obj, (complex, np.complexfloating)):
        return {"re": _float(float(obj.real)), "im": _float(float(obj.imag))}
    if isinstance(obj, np.ndarray):
        if obj.dtype == object:
            return [to_jsonable(v, f"{_path}[{i}]") for i, v in enumerate(obj.tolist())]
        return to_jsonable(obj.tolist(), _path)
    if isinstance(obj, enum.Enum):
        return to_jsonable(obj.value if isinstance(obj.value, (str, int, float)) else obj.name, _path)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name), f"{_path}.{f.name}") for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            key = k if isinstance(k, str) else str(to_jsonable(k, _path))
            out[key] = to_jsonable(v, f"{_path}[{k!r}]")
        return out
    if isinstance(obj, (list, tuple, set, frozenset)):
        items = sorted(obj, key=repr) if isinstance(obj, (set, frozenset)) else obj
        return [to_jsonable(v, f"{_path}[{i}]") for i, v in enumerate(items)]
    if isinstance(obj, PurePath):
        return str(obj)
    if isinstance(obj, (datetime.datetime, datetime.date)):
        return obj.isoformat()
    raise TypeError(f"{_path}: cannot convert a {type(obj).__name__} to JSON")


def dumps(obj, indent: int | None = 2) -> str:
    """``json.dumps(to_jsonable(obj))``, strictly valid JSON (no NaN / Infinity literals)."""
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False) + "\n"


def from_jsonable_float(value) -> float:
    """Inverse of the float conversion: None -> nan, "inf" / "-inf" -> +-inf, numbers -> float."""
    if value is None:
        return math.nan
    if isinstance(value, str):
        return float(value)
    return float(value)


def from_jsonable(obj):
    """Inverse of the infinities' conversion over a whole structure: the strings ``"inf"`` /
    ``"-inf"`` become floats again (NaN stays null: None).

    >>> from_jsonable({"g": "inf", "rows": [{"gamma": "-inf", "graph": "DP"}]})
    {'g': inf, 'rows': [{'gamma': -inf, 'graph': 'DP'}]}
    """
    if isinstance(obj, str):
        return float(obj) if obj in ("inf", "-inf") else obj
    if isinstance(obj, dict):
        return {k: from_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [from_jsonable(v) for v in obj]
    return obj

