"""Named signal groups: the bookkeeping behind :class:`~drake_coop.linear.StateSpace`.

A system's input (or output) vector is the concatenation of ordered, named *groups*; a group of
a stacked system carries an index suffix, ``"z[3]"``, and the members ``z[1], z[2], ...`` form
the *family* ``z``. This module parses group specifications, gives their offsets and validates
the matrices a system is built from; it knows nothing of dynamics.
"""

from __future__ import annotations

import re
from collections import OrderedDict
from typing import Mapping

import numpy as np

from drake_coop.errors import DimensionError, GroupError

__all__ = ["check_real", "check_magnitudes", "DEFAULT_INPUT", "DEFAULT_OUTPUT", "FAMILY_PATTERN", "as_matrix", "parse_groups", "group_offsets"]

#: The single group holding every input (output) when none are named.
DEFAULT_INPUT = "u"
DEFAULT_OUTPUT = "y"
#: A family member's name, ``base[index]`` (index 1-based).
FAMILY_PATTERN = re.compile(r"^(?P<base>.+)\[(?P<idx>\d+)\]$")


def as_matrix(name: str, value, rows: int | None = None, cols: int | None = None, owner: str = "") -> np.ndarray:
    """``value`` as a finite 2-D float matrix with the given numbers of rows / columns.

    A scalar is 1 x 1; a vector is a row when ``rows == 1`` (or its length is ``cols`` > 1), else a
    column. ``owner`` prefixes the error messages (e.g. ``"system 'G': "``).

    Raises
    ------
    DimensionError
        Wrong shape or non-finite entries, naming the matrix and the shapes.

    Examples
    --------
    >>> as_matrix("B", [1.0, 2.0], rows=2).shape
    (2, 1)
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    if arr.ndim == 1:
        as_row = rows == 1 or (cols is not None and cols == arr.size and cols != 1)
        arr = arr.reshape(1, -1) if as_row else arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise DimensionError(f"{owner}{name} must be a 2-D matrix, got an array of shape {arr.shape}")
    if rows is not None and arr.shape[0] != rows:
        raise DimensionError(f"{owner}{name} must have {rows} rows, got shape {arr.shape}")
    if cols is not None and arr.shape[1] != cols:
        raise DimensionError(f"{owner}{name} must have {cols} columns, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DimensionError(f"{owner}{name} contains non-finite entries")
    return arr


def parse_groups(spec, total: int, side: str, default: str, owner: str = "") -> OrderedDict:
    """Ordered ``name -> size`` of a group specification covering ``total`` signals.

    Parameters
    ----------
    spec : mapping or sequence of (name, size), or None
        None: one group ``default`` holding all ``total`` signals (none if ``total == 0``).
    total : int
        Number of signals the matrices have on this side.
    side : str
        ``"input"`` or ``"output"`` (error messages).
    default : str
        Name of the single group when ``spec`` is None.
    owner : str
        Prefix of the error messages.

    Raises
    ------
    GroupError
        An empty or repeated name.
    DimensionError
        A negative size, or sizes that do not add up to ``total``.

    Examples
    --------
    >>> dict(parse_groups({"w": 1, "u": 2}, 3, "input", "u"))
    {'w': 1, 'u': 2}
    """
    if spec is None:
        return OrderedDict([(default, total)]) if total > 0 else OrderedDict()
    items = list(spec.items()) if isinstance(spec, Mapping) else list(spec)
    out = OrderedDict()
    for name, size in items:
        if not isinstance(name, str) or not name:
            raise GroupError(f"{owner}{side} group names must be non-empty strings, got {name!r}")
        if name in out:
            raise GroupError(f"{owner}{side} group {name!r} appears twice")
        size = int(size)
        if size < 0:
            raise DimensionError(f"{owner}{side} group {name!r} has negative size {size}")
        out[name] = size
    if sum(out.values()) != total:
        raise DimensionError(
            f"{owner}{side} groups {dict(out)} add up to {sum(out.values())} signals, "
            f"but the matrices have {total}"
        )
    return out


def group_offsets(groups: Mapping[str, int]) -> dict:
    """``name -> (start, stop)`` of each group in the concatenated signal vector.

    Examples
    --------
    >>> group_offsets({"w": 1, "u": 2})
    {'w': (0, 1), 'u': (1, 3)}
    """
    offs, k = {}, 0
    for name, size in groups.items():
        offs[name] = (k, k + size)
        k += size
    return offs


def check_real(owner: str, **matrices) -> None:
    """Refuse matrices of text, complex numbers or objects, and ragged nested lists, naming them
    (DimensionError); None entries are skipped."""
    for label, M in matrices.items():
        if M is None:
            continue
        try:
            kind = np.asarray(M).dtype.kind
        except ValueError:  # ragged nested lists
            raise DimensionError(f"{owner}{label} must be a rectangular matrix of real numbers") from None
        if kind not in "biuf":
            raise DimensionError(f"{owner}{label} must be a matrix of real numbers, got "
                                 f"{'complex' if kind == 'c' else 'text' if kind in 'US' else 'objects'} entries")


def check_magnitudes(owner: str, limit: float = 1e100, **matrices) -> None:
    """Refuse entries above ``limit`` in size, where products overflow (DimensionError naming the matrix)."""
    for label, M in matrices.items():
        if M.size and float(np.max(np.abs(M))) > limit:
            raise DimensionError(f"{owner}{label} has entries of size {float(np.max(np.abs(M))):.3g}, above "
                                 f"{limit:g}, where products overflow; rescale the system's signals or states")
