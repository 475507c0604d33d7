"""YAML scenario files -> documented, frozen dataclasses (the generic loader).

:func:`load_dataclass` reads a YAML file and converts it into a given frozen dataclass,
recursively for nested dataclasses; :func:`from_mapping` does the same for data already parsed.
The conversion is strict: unknown keys, missing required keys and values of the wrong type are
:class:`~drake_coop.errors.ScenarioError` s whose message names the file, the key path
(``sweep.points``) and the expected type. Range checks live in each dataclass's
``__post_init__`` (:func:`require`), and are reported with the full key path.

Which dataclass a file belongs to (its ``study:`` key) is decided by the study registry,
:mod:`drake_coop.studies.registry`; this module knows nothing of studies.

Supported field types: ``int``, ``float`` (an integer is accepted), ``bool``, ``str``,
``list[float]``, ``list[int]``, ``tuple[...]``, ``Optional[...]``, ``Literal[...]`` and nested
dataclasses. Numbers such as ``1e-6`` are accepted for float fields (PyYAML reads them as strings) and
a key given twice in one mapping is an error. Two generic rules hold for every field: a float must be
finite (``.nan``, ``.inf`` are refused) unless the field says otherwise (``metadata=NONFINITE``), and
an integer must fit int64. Sizes that set the run time (grid points, samples, runs, simulated time)
are bounded in each dataclass with :func:`require_size`.

Examples
--------
>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class Grid:
...     points: int = 21
...     a_max: float = 1.0
...     def __post_init__(self):
...         require(self.points >= 3, "points", f"must be >= 3, got {self.points}")
>>> from_mapping(Grid, {"points": 6})
Grid(points=6, a_max=1.0)
>>> from_mapping(Grid, {"points": "six"}, source="grid.yaml", prefix="sweep")
Traceback (most recent call last):
...
drake_coop.errors.ScenarioError: grid.yaml: key 'sweep.points': expected int, got str 'six'
>>> from_mapping(Grid, {"points": 2}, source="grid.yaml", prefix="sweep")
Traceback (most recent call last):
...
drake_coop.errors.ScenarioError: grid.yaml: key 'sweep.points': must be >= 3, got 2
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from pathlib import Path
from typing import Any, Literal

import yaml

from drake_coop.errors import ScenarioError

__all__ = ["ScenarioValueError", "require", "require_size", "read_yaml", "from_mapping", "load_dataclass",
           "scenario_to_dict", "override_fields", "NONFINITE", "MAX_INT"]

#: ``field(metadata=NONFINITE)``: a float field (or list / tuple of floats) that may hold NaN and
#: +-infinity; every other float must be finite (the loader refuses ``.nan`` / ``.inf`` by key).
NONFINITE = {"nonfinite": True}
#: Integers beyond int64 are refused by the loader (numpy would overflow on them).
MAX_INT = 2**63 - 1


class ScenarioValueError(ScenarioError):
    """A value of the right type but outside its allowed range; ``key`` is relative to its dataclass."""

    def __init__(self, key: str, message: str):
        super().__init__(f"key {key!r}: {message}")
        self.key = key
        self.reason = message


def require(ok: bool, key: str, message: str) -> None:
    """In a scenario dataclass's ``__post_init__``: raise :class:`ScenarioValueError` for the field
    ``key`` (relative to the dataclass) unless ``ok``; the loader adds the file and key path."""
    if not ok:
        raise ScenarioValueError(key, message)


def require_size(value, key: str, limit: int, what: str = "items", seconds_each: float | None = None) -> None:
    """In ``__post_init__``: refuse a size (grid points, samples, runs, simulated steps) above
    ``limit``; with ``seconds_each`` (a rough cost of one item on a 2-core machine) the message
    gives the estimated run time of the size asked for.

    >>> require_size(5000, "points", 1000, "grid points", seconds_each=20.0)
    Traceback (most recent call last):
    ...
    drake_coop.scenario.ScenarioValueError: key 'points': 5000 grid points is above the limit of 1000 (about 27.8 h at ~20 s each)
    """
    if value > limit:
        t = value * (seconds_each or 0.0)
        extra = "" if seconds_each is None else (f" (about {t / 3600:.3g} h" if t >= 3600 else f" (about {t / 60:.3g} min") \
            + f" at ~{seconds_each:g} s each)"
        raise ScenarioValueError(key, f"{value:g} {what} is above the limit of {limit:g}{extra}")


# ----------------------------------------------------------------------------- YAML reading
# YAML 1.1 (PyYAML) resolves ``1e-6`` (no dot) as a string; a field typed float accepts such a
# string when it spells a decimal number, so scenario authors can write exponents naturally.
_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*\.?[0-9_]*|\.[0-9_]+)(?:[eE][-+]?[0-9]+)?$")


def _reject_duplicate_keys(root) -> None:
    """yaml.safe_load keeps the last of repeated keys silently; scan the node tree (composed by
    the safe loader, no objects constructed) and refuse them. Each node is visited once, so a
    tree of aliases (a "billion laughs" file) is scanned in time linear in the file, not in its
    expansion."""
    seen_nodes = set()
    stack = [root]
    while stack:
        node = stack.pop()
        if id(node) in seen_nodes:
            continue
        seen_nodes.add(id(node))
        if isinstance(node, yaml.MappingNode):
            keys = set()
            for key_node, value_node in node.value:
                key = key_node.value if isinstance(key_node, yaml.ScalarNode) else id(key_node)
                if key in keys:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"key {key!r} appears twice in one mapping", key_node.start_mark)
                keys.add(key)
                stack.append(value_node)
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(node.value)


#: The largest number of nodes a scenario file may expand to through aliases (a scenario has a
#: few hundred; an alias bomb billions).
MAX_EXPANDED_NODES = 1_000_000


def _expanded_size(root) -> int:
    """The number of nodes of the tree once every alias is expanded, capped just above the limit
    (counted with memoized subtree sizes, so the count itself stays linear in the file)."""
    sizes: dict = {}
    order, stack = [], [root]
    while stack:
        node = stack.pop()
        if id(node) in sizes:
            continue
        sizes[id(node)] = None
        order.append(node)
        if isinstance(node, yaml.MappingNode):
            stack.extend(v for kv in node.value for v in kv)
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(node.value)
    for node in reversed(order):  # children are sized before their parents
        if isinstance(node, yaml.MappingNode):
            kids = [v for kv in node.value for v in kv]
        elif isinstance(node, yaml.SequenceNode):
            kids = node.value
        else:
            kids = []
        sizes[id(node)] = min(1 + sum(sizes[id(k)] or 0 for k in kids), MAX_EXPANDED_NODES + 1)
    return sizes[id(root)] if root is not None else 0


def read_yaml(path) -> Any:
    """Parse a YAML file with the safe loader, refusing repeated keys and alias bombs.

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    ScenarioError
        Not a UTF-8 text file, a directory, unreadable (a name too long, a symlink loop, no
        permission), malformed YAML, a key given twice in one mapping, or
        more than ``MAX_EXPANDED_NODES`` nodes once aliases are expanded.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(f"scenario file not found: {path}") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a directory, not a scenario file") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    except OSError as exc:  # a name too long, a symlink loop, no permission ...
        raise ScenarioError(f"{path}: cannot read the scenario file ({exc.strerror or exc})") from None
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        _reject_duplicate_keys(root)
        if _expanded_size(root) > MAX_EXPANDED_NODES:
            raise ScenarioError(f"{path}: expands to more than {MAX_EXPANDED_NODES} nodes through YAML aliases; "
                                "a scenario file needs no such nesting")
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{path}: malformed YAML{where}: {problem}") from None


# ----------------------------------------------------------------------------- conversion
def _type_name(tp) -> str:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        return f"mapping ({tp.__name__})"
    if origin in (typing.Union, types.UnionType):
        return " or ".join("null" if a is type(None) else _type_name(a) for a in args)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin in (list, tuple):
        inner = ", ".join("..." if a is Ellipsis else _type_name(a) for a in args)
        return f"{origin.__name__}[{inner}]" if args else origin.__name__
    return getattr(tp, "__name__", str(tp))


def _got(value) -> str:
    text = repr(value)
    text = text if len(text) <= 40 else text[:37] + "..."
    return f"{type(value).__name__} {text}" if value is not None else "null"


_SCALARS = {bool: (bool,), int: (int,), float: (int, float), str: (str,)}  # bool is never an int here


def _convert(value, tp, key: str, source: str, finite: bool = True):
    def bad():
        return ScenarioError(f"{source}: key {key!r}: expected {_type_name(tp)}, got {_got(value)}")

    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any:
        return value
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, key, source)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        errors = []
        for a in options:
            try:
                return _convert(value, a, key, source, finite)
            except ScenarioError as exc:
                errors.append(exc)
        inner = options[0] if len(options) == 1 else None
        if inner is not None and (dataclasses.is_dataclass(inner) or typing.get_origin(inner) in (list, tuple)) \
                and isinstance(value, (dict, list)):
            raise errors[0]  # an error inside a structured value says more
        raise bad()
    if origin is Literal:
        if any(value == a and type(value) is type(a) for a in args):
            return value
        raise bad()
    if tp is float and isinstance(value, str) and _FLOAT.match(value.strip()):
        value = float(value.replace("_", ""))
    if tp in _SCALARS:
        if isinstance(value, _SCALARS[tp]) and (tp is bool or not isinstance(value, bool)):
            if tp is float:
                value = float(value)
                if finite and not math.isfinite(value):
                    raise ScenarioError(f"{source}: key {key!r}: must be a finite number, got {value}")
            elif tp is int and not -MAX_INT <= value <= MAX_INT:
                raise ScenarioError(f"{source}: key {key!r}: {value} is out of range (|value| <= 2**63 - 1)")
            return value
        raise bad()
    if origin is list or tp is list:
        if not isinstance(value, list):
            raise bad()
        item = args[0] if args else Any
        return [_convert(v, item, f"{key}[{i}]", source, finite) for i, v in enumerate(value)]
    if origin is tuple or tp is tuple:
        if not isinstance(value, (list, tuple)):
            raise bad()
        if not args:
            return tuple(value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]", source, finite) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ScenarioError(f"{source}: key {key!r}: expected {_type_name(tp)} "
                                f"({len(args)} items), got {len(value)} items")
        return tuple(_convert(v, a, f"{key}[{i}]", source, finite) for i, (v, a) in enumerate(zip(value, args)))
    raise TypeError(f"scenario field {key!r}: unsupported annotation {tp!r}")


def _build(cls, data, prefix: str, source: str):
    where = f"key {prefix!r}" if prefix else "top level"
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: {where}: expected mapping ({cls.__name__}), got {_got(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    path = (lambda k: f"{prefix}.{k}") if prefix else (lambda k: str(k))
    unknown = [k for k in data if k not in fields]
    if unknown:
        raise ScenarioError(f"{source}: key {path(unknown[0])!r}: unknown key; "
                            f"{cls.__name__} accepts {sorted(fields)}")
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _convert(data[name], hints[name], path(name), source,
                                    finite=not f.metadata.get("nonfinite", False))
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ScenarioError(f"{source}: key {path(name)!r}: missing required key "
                                f"(expected {_type_name(hints[name])})")
    try:
        return cls(**kwargs)
    except ScenarioValueError as exc:
        raise ScenarioError(f"{source}: key {path(exc.key)!r}: {exc.reason}") from None


def from_mapping(cls, data, source: str = "<dict>", prefix: str = ""):
    """Convert parsed YAML data (a mapping) into the frozen dataclass ``cls``, strictly.

    Parameters
    ----------
    cls : type
        A dataclass; nested dataclass fields are converted recursively.
    data : mapping
        The parsed data; unknown keys and missing required keys are errors.
    source : str
        Where the data came from (a file name), used in error messages.
    prefix : str
        The key path of ``data`` inside its file (empty at the top level).

    Raises
    ------
    ScenarioError
        Naming ``source``, the key path and what was expected.
    """
    return _build(cls, data, prefix, source)


def load_dataclass(path, cls):
    """Read the YAML file ``path`` and convert it into the dataclass ``cls`` (:func:`from_mapping`).

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    ScenarioError
        Malformed YAML, unknown / missing key, wrong type or value out of range.
    """
    path = Path(path)
    return from_mapping(cls, read_yaml(path), source=str(path))


def scenario_to_dict(scenario) -> dict:
    """The scenario as plain data (tuples become lists), e.g. to record it with results."""

    def plain(v):
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return v

    return plain(dataclasses.asdict(scenario))


def override_fields(scenario, overrides: dict, source: str = "command line"):
    """A copy of the dataclass ``scenario`` with top-level fields replaced by command-line text.

    Each value is parsed with ``yaml.safe_load`` (``"100"`` -> 100, ``"true"`` -> True); for a
    list field, a comma-separated text becomes a list (``"1,4"`` -> [1, 4]). The result is checked
    like a scenario file: a wrong type or value is a ScenarioError naming ``--<field>``.

    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class S:
    ...     a0: float = 0.3
    ...     rows: tuple[int, ...] = (1,)
    >>> override_fields(S(), {"a0": "0.4", "rows": "1,4"})
    S(a0=0.4, rows=(1, 4))
    >>> override_fields(S(), {"a0": "[1"})
    Traceback (most recent call last):
    ...
    drake_coop.errors.ScenarioError: command line: --a0: not a valid value ('[1': ...
    """
    cls = type(scenario)
    hints = typing.get_type_hints(cls)
    data = scenario_to_dict(scenario)
    for key, text in overrides.items():
        flag = f"--{key.replace('_', '-')}"
        if key not in data:
            raise ScenarioError(f"{source}: {flag}: {cls.__name__} has no field {key!r}")
        if isinstance(text, str) and not text.strip():
            raise ScenarioError(f"{source}: {flag}: an empty value; give a {_type_name(hints[key])}")
        is_list = typing.get_origin(hints[key]) in (list, tuple)
        try:
            if is_list and isinstance(text, str):
                value = [yaml.safe_load(part) for part in text.split(",") if part.strip()]
            else:
                value = yaml.safe_load(text) if isinstance(text, str) else text
        except yaml.YAMLError as exc:
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise ScenarioError(f"{source}: {flag}: not a valid value ({text!r}: {problem})") from None
        data[key] = value
    try:
        return from_mapping(cls, data, source=source)
    except ScenarioError as exc:
        msg = str(exc)
        for key in overrides:  # "key 'rows[1]'" -> "--rows[1]"
            msg = re.sub(rf"key '{re.escape(key)}((?:\[\d+\])*)'", lambda m, k=key: f"--{k.replace('_', '-')}{m[1]}",
                         msg)
        raise ScenarioError(msg) from None
