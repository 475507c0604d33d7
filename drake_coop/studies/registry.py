"""The study registry: which scenario dataclass and runner belong to a study name.

A scenario file names its study in the top-level key ``study:``; :func:`load_scenario` looks the
study up here and converts the rest of the file into that study's dataclass with the generic
loader (:mod:`drake_coop.scenario`). Each study family registers its dataclasses with
:func:`register_study` when its package is imported; the packages are listed in
:data:`STUDY_PACKAGES` and imported on the first lookup (scenario dataclasses only: runners are
imported when a study runs).

Examples
--------
>>> s = scenario_from_dict({"study": "demo", "sweep": {"points": 6}})
>>> s.sweep.points, s.sweep.a_max, s.flight_condition.h_ft
(6, 1.0, 1000.0)
>>> scenario_from_dict({"study": "nope"})
Traceback (most recent call last):
...
drake_coop.errors.ScenarioError: <dict>: key 'study': unknown study 'nope'; known studies are [...]
"""

from __future__ import annotations

import dataclasses
import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from drake_coop.errors import ScenarioError
from drake_coop.scenario import from_mapping, override_fields, read_yaml

__all__ = ["StudyInfo", "STUDY_PACKAGES", "register_study", "studies", "study_info", "scenario_from_dict",
           "load_scenario", "override_scenario", "bundled_scenario_path", "default_scenario", "SYSTEMS_DIR"]

#: The packages that register studies, one per study family.
STUDY_PACKAGES = (
    "drake_coop.studies.demo",
    "drake_coop.studies.dock",
    "drake_coop.studies.walk",
    "drake_coop.studies.edges",
    "drake_coop.studies.nested",
)

#: The repository's folder of scenario files (absent from an installed wheel).
SYSTEMS_DIR = Path(__file__).resolve().parents[2] / "systems"


@dataclass(frozen=True)
class StudyInfo:
    """A registered study: its scenario dataclass, its runner and its bundled scenario file.

    Attributes
    ----------
    name : str
        The study's name, the value of a scenario file's ``study:`` key.
    cls : type
        The frozen scenario dataclass.
    runner : str
        ``"module:function"``, imported only when the study is run, called as
        ``function(scenario, out_dir, source=...)`` (``source``: where the scenario came from).
    default_file : str or None
        A file name in the repository's top-level ``systems/`` folder (absent from an installed
        wheel; the dataclass defaults are then used).
    summary : str
        One line for ``drake-coop info`` and ``--help``.
    command : tuple of str
        The CLI path, e.g. ``("dock", "proximity")``; empty: only through ``drake-coop run``.
    options : tuple of str
        Top-level scenario fields the CLI exposes as ``--field`` overrides.
    """

    name: str
    cls: type
    runner: str
    default_file: Optional[str] = None
    summary: str = ""
    command: tuple = ()
    options: tuple = ()


_STUDIES: dict[str, StudyInfo] = {}
_loaded = False


def _load_study_packages() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    for mod in STUDY_PACKAGES:
        importlib.import_module(mod)


def register_study(name: str, runner: str, default_file: str | None = None, summary: str = "",
                   command: tuple = (), options: tuple = ()):
    """Class decorator registering a frozen scenario dataclass under the study ``name``.

    ``command`` is the study's CLI path, e.g. ``("dock", "proximity")`` for
    ``drake-coop dock proximity``; empty: reachable only through ``drake-coop run``.
    ``options`` names top-level scenario fields the CLI exposes as overrides, e.g. ``("runs",)``
    gives ``drake-coop edges distributed --runs 100`` (see :func:`override_scenario`).
    """

    def deco(cls):
        if not dataclasses.is_dataclass(cls):
            raise TypeError(f"register_study({name!r}): {cls.__name__} is not a dataclass")
        known = {f.name for f in dataclasses.fields(cls) if f.init}
        bad = [o for o in options if o not in known]
        if bad:
            raise TypeError(f"register_study({name!r}): options {bad} are not fields of {cls.__name__}")
        _STUDIES[name] = StudyInfo(name, cls, runner, default_file, summary, tuple(command), tuple(options))
        return cls

    return deco


def studies() -> list[str]:
    """Names of the registered studies."""
    _load_study_packages()
    return sorted(_STUDIES)


def study_info(name: str, source: str = "<dict>") -> StudyInfo:
    """The registry entry of a study; a ScenarioError naming the known studies otherwise."""
    _load_study_packages()
    if name not in _STUDIES:
        raise ScenarioError(f"{source}: key 'study': unknown study {name!r}; known studies are {studies()}")
    return _STUDIES[name]


def _got(value) -> str:
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) <= 40 else text[:37] + '...'}"


def scenario_from_dict(data: dict, source: str = "<dict>"):
    """Convert an already parsed scenario mapping (with its ``study`` key) to its dataclass."""
    if not isinstance(data, dict):
        what = "null" if data is None else _got(data)
        raise ScenarioError(f"{source}: expected a mapping with a 'study' key at the top level, got {what}")
    if "study" not in data:
        raise ScenarioError(f"{source}: key 'study': missing required key (expected str, one of {studies()})")
    if not isinstance(data["study"], str):
        raise ScenarioError(f"{source}: key 'study': expected str, got {_got(data['study'])}")
    info = study_info(data["study"], source)
    return from_mapping(info.cls, data, source)


def load_scenario(path) -> Any:
    """Read a YAML scenario file and return the dataclass of the study it names.

    Parameters
    ----------
    path : str or os.PathLike
        The YAML file.

    Returns
    -------
    dataclass instance
        Of the class registered for the file's ``study``.

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    ScenarioError
        Malformed YAML, unknown study, unknown / missing key, wrong type or value out of range.
    """
    if not str(path).strip():  # before Path(), which reads "" as "."
        raise ScenarioError("scenario file: an empty path; give a YAML file")
    path = Path(path)
    return scenario_from_dict(read_yaml(path), source=str(path))


def override_scenario(scenario, overrides: dict, source: str = "command line"):
    """A copy of ``scenario`` with top-level fields replaced by command-line text
    (:func:`drake_coop.scenario.override_fields`).

    >>> override_scenario(default_scenario("edges-nominal"), {"a0": "0.4"}).a0
    0.4
    """
    study_info(scenario.study)
    return override_fields(scenario, overrides, source)


def bundled_scenario_path(study: str) -> Path | None:
    """The study's scenario file in the repository's ``systems/`` folder, or None if absent."""
    info = study_info(study)
    if not info.default_file:
        return None
    path = SYSTEMS_DIR / info.default_file
    return path if path.is_file() else None


def default_scenario(study: str):
    """The bundled scenario file of a study if present, else its dataclass defaults."""
    path = bundled_scenario_path(study)
    return load_scenario(path) if path is not None else study_info(study).cls()
