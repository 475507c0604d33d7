"""The ``drake-coop`` command line.

Subcommands::

    drake-coop info                              versions and solver availability
    drake-coop demo [--out DIR] [--scenario F]   the demo study (gamma(a) of the three-F-16 system)
    drake-coop run SCENARIO.yaml [--out DIR]     any study, chosen by the file's `study:` key
    drake-coop report DIR                        summary of an existing results folder

Bad input (a malformed scenario, a value out of range, an unknown option, an empty, unreadable or
unwritable path) ends with exit code 2 and one line on stderr naming the file, the key path or the
option, without a traceback; an expected failure of the computation (an infeasible LMI, a missing
solver, an unreachable dask scheduler) with exit code 1 and one line; an interrupt with 130.

The results folder (``--out``, default ``results/<study>``) is created and probed for writing before
the study starts (and removed again if the run fails leaving it empty). A rerun replaces the previous
run's files and removes those it does not write again, never others (:mod:`drake_coop.report.writer`).
Per-agent studies take ``--executor SPEC`` (:func:`drake_coop.parallel.check_spec`); long ones
checkpoint to the folder's ``checkpoint.json`` and resume from it (``--resume``). Heavy modules
(pydrake) are imported only inside the subcommands, so ``drake-coop --help`` is fast.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import json
import os
import stat
import sys
import tempfile
import time
from pathlib import Path

from drake_coop.errors import DrakeCoopError, ScenarioError

__all__ = ["main", "build_parser", "run_study", "prepare_out_dir", "UsageError"]

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2
_SOLVERS = ("ClarabelSolver", "CsdpSolver", "ScsSolver", "MosekSolver", "OsqpSolver", "SnoptSolver",
            "IpoptSolver")
_PACKAGES = (("drake", "drake"), ("pin (pinocchio)", "pin"), ("numpy", "numpy"), ("scipy", "scipy"),
             ("clarabel", "clarabel"), ("matplotlib", "matplotlib"), ("pyyaml", "pyyaml"))


class UsageError(Exception):
    """Bad command-line input detected by the CLI itself (exit code 2)."""


_BAD_INPUT = (UsageError, FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError,
              json.JSONDecodeError)
#: OSErrors that come from a path the user gave (exit 2); others (a full disk, an I/O error) exit 1
_PATH_ERRNOS = {errno.ENOENT, errno.ENOTDIR, errno.EISDIR, errno.EACCES, errno.EPERM, errno.ENAMETOOLONG,
                errno.ELOOP, errno.EEXIST, errno.EROFS, errno.EINVAL}


def _is_bad_input(exc: BaseException) -> bool:
    """Bad user input (exit 2): our ValueError / KeyError kinds (ScenarioError, DimensionError,
    OptionError, GroupError, EnvelopeError, ...) and unreadable or unwritable user paths."""
    if isinstance(exc, _BAD_INPUT):
        return True
    if isinstance(exc, OSError):
        return exc.errno in _PATH_ERRNOS
    return isinstance(exc, DrakeCoopError) and isinstance(exc, (ValueError, KeyError))


# ------------------------------------------------------------------------------------ info
def _version(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def _solver_rows() -> list[tuple[str, str, str]]:
    try:
        solvers = importlib.import_module("pydrake.solvers")
    except ImportError as exc:  # pragma: no cover - drake is a dependency
        return [("pydrake", "not importable", str(exc))]
    rows = []
    for name in _SOLVERS:
        cls = getattr(solvers, name, None)
        if cls is None:
            rows.append((name, "absent", "absent"))
            continue
        solver = cls()
        rows.append((name, "yes" if solver.available() else "no", "yes" if solver.enabled() else "no"))
    return rows


def cmd_info(args) -> int:
    """Print package versions, registered studies and the solver table."""
    import platform

    from drake_coop import __version__
    from drake_coop.studies.registry import bundled_scenario_path, study_info, studies

    print(f"drake-coop {__version__} (Python {platform.python_version()}, {platform.platform()})")
    print("packages:")
    for label, dist in _PACKAGES:
        print(f"  {label:<16} {_version(dist)}")
    try:
        import clarabel

        sdp = f"clarabel {getattr(clarabel, '__version__', _version('clarabel'))} (PyPI package, faer)"
    except ImportError as exc:
        sdp = f"clarabel NOT importable ({exc}); falling back to pydrake solvers"
    print(f"fast SDP backend: {sdp}")
    print("pydrake solvers:")
    print(f"  {'solver':<16} {'available':<10} {'enabled':<8}")
    for name, avail, enabled in _solver_rows():
        print(f"  {name:<16} {avail:<10} {enabled:<8}")
    from drake_coop.lmi import available_backends

    print("drake_coop LMI backends:")
    for row in available_backends():
        print("  " + "  ".join(f"{k}={v}" for k, v in dict(row).items()))
    print("studies:")
    for name in studies():
        info = study_info(name)
        path = bundled_scenario_path(name)
        print(f"  {name:<10} {info.summary}  [scenario: {path or 'built-in defaults'}]")
    return EXIT_OK


# ------------------------------------------------------------------------------- studies
def run_study(scenario, out_dir, source: str = "") -> object:
    """Run the study a scenario belongs to and return the runner's result.

    The runner registered with the study is imported now and called as
    ``runner(scenario, out_dir, source=source)``.
    """
    from drake_coop.studies.registry import study_info

    info = study_info(scenario.study)
    module, func = info.runner.split(":")
    runner = getattr(importlib.import_module(module), func)
    return runner(scenario, out_dir, source=source)


def _out_dir(args, study: str) -> Path:
    """The results folder: ``--out`` (an empty value is an error) or ``results/<study>``."""
    if args.out is None:
        return Path("results") / study
    if not args.out.strip():
        raise UsageError("--out: an empty path; give a results folder (without --out: results/<study>)")
    return Path(args.out)


def _stat(path: Path, flag: str):
    """``os.stat(path)``, None if it does not exist; any other OSError is bad input naming ``flag``."""
    try:
        return os.stat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise UsageError(f"{flag} {path}: {exc.strerror or exc}") from None


def prepare_out_dir(out: Path) -> list:
    """Check, before any computation, that ``out`` is a writable folder or can be made one; the
    missing folders are created (returned, deepest last, so that a failed run can remove them
    again if it left them empty)."""
    flag = "--out"
    st = _stat(out, flag)
    if st is not None and not stat.S_ISDIR(st.st_mode):
        raise UsageError(f"{flag} {out}: exists and is not a folder")
    missing, p = [], out
    while _stat(p, flag) is None and p != p.parent:
        missing.append(p)
        p = p.parent
    created = []
    try:
        for d in reversed(missing):
            try:
                os.mkdir(d)
            except OSError as exc:
                raise UsageError(f"{flag} {out}: cannot create the folder {d} ({exc.strerror or exc})") from None
            created.append(d)
        try:
            fd, probe = tempfile.mkstemp(dir=out, prefix=".drake-coop-probe-")
            os.close(fd)
            os.unlink(probe)
        except OSError as exc:
            raise UsageError(f"{flag} {out}: the folder is not writable ({exc.strerror or exc})") from None
    except UsageError:
        _remove_if_empty(created)
        raise
    return created


def _remove_if_empty(created) -> None:
    for d in reversed(created):
        try:
            os.rmdir(d)  # only an empty folder is removed
        except OSError:
            break


def _run_and_report(scenario, args, source: str) -> int:
    from drake_coop.report import format_summary, read_results
    from drake_coop.scenario import ScenarioValueError

    out = _out_dir(args, scenario.study)
    created = prepare_out_dir(out)
    print(f"study {scenario.study!r} from {source} -> {out}", flush=True)
    t0 = time.perf_counter()
    try:
        run_study(scenario, out, source=source)
    except ScenarioValueError as exc:  # a range check the runner could make only now
        _remove_if_empty(created)
        raise ScenarioError(f"{source}: key {exc.key!r}: {exc.reason}") from None
    except BaseException:
        _remove_if_empty(created)
        raise
    elapsed = time.perf_counter() - t0
    print(format_summary(read_results(out)))
    print(f"results: {out / 'results.json'}, report: {out / 'index.html'} ({elapsed:.1f} s)")
    return EXIT_OK


def _scenario_option(args):
    """``--scenario FILE`` or None; an empty value is an error."""
    if args.scenario is None:
        return None
    if not args.scenario.strip():
        raise UsageError("--scenario: an empty path; give a scenario YAML file (without --scenario: the bundled one)")
    return args.scenario


def cmd_demo(args) -> int:
    """Run the demo study with the bundled (or a given) scenario."""
    from drake_coop.studies.registry import bundled_scenario_path, load_scenario, study_info

    if _scenario_option(args) is not None:
        scenario, source = load_scenario(args.scenario), args.scenario
        if scenario.study != "demo":
            raise UsageError(f"{args.scenario}: study is {scenario.study!r}, not 'demo'; "
                             f"use `drake-coop run {args.scenario}`")
    else:
        path = bundled_scenario_path("demo")
        if path is not None:
            scenario, source = load_scenario(path), str(path)
        else:
            scenario, source = study_info("demo").cls(), "built-in defaults"
    return _run_and_report(scenario, args, source)


def cmd_run(args) -> int:
    """Run the study named by a scenario file's ``study`` key."""
    from drake_coop.studies.registry import load_scenario

    return _run_and_report(load_scenario(args.scenario), args, args.scenario)


def cmd_report(args) -> int:
    """Print the summary of an existing results folder."""
    from drake_coop.report import format_summary, read_results

    try:
        doc = read_results(args.dir)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    print(format_summary(doc))
    figures = doc.get("figures") or []
    if figures:
        print("figures: " + ", ".join(figures))
    return EXIT_OK


# --------------------------------------------------------------------------------- parser
class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line on stderr (exit code 2), without the usage block."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``drake-coop``."""
    from drake_coop import __version__

    p = _Parser(prog="drake-coop",
                                description="Robust synthesis for cooperative systems, on Drake.")
    p.add_argument("--version", action="version", version=f"drake-coop {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    s = sub.add_parser("info", help="versions of drake, pinocchio, numpy, scipy, clarabel; solver table")
    s.set_defaults(func=cmd_info)

    s = sub.add_parser("demo", help="gamma(a) sweep of the chapter-3 three-F-16 system (A(a), 3.59)")
    s.add_argument("--out", metavar="DIR", help="results folder (default: results/demo)")
    s.add_argument("--scenario", metavar="FILE",
                   help="demo scenario YAML (default: the bundled systems/f16_three_agents.yaml)")
    s.set_defaults(func=cmd_demo)

    s = sub.add_parser("run", help="run the study named by a scenario file's `study:` key")
    s.add_argument("scenario", metavar="SCENARIO.yaml")
    s.add_argument("--out", metavar="DIR", help="results folder (default: results/<study>)")
    s.set_defaults(func=cmd_run)

    _add_study_commands(sub)

    s = sub.add_parser("report", help="print the summary of an existing results folder")
    s.add_argument("dir", metavar="DIR", help="results folder (or its results.json)")
    s.set_defaults(func=cmd_report)
    return p


def cmd_study(args) -> int:
    """Run a registered study from its bundled scenario (or ``--scenario FILE``)."""
    from drake_coop.studies.registry import default_scenario, load_scenario

    if _scenario_option(args) is not None:
        scenario, source = load_scenario(args.scenario), args.scenario
        if scenario.study != args.study:
            raise UsageError(f"{args.scenario}: study is {scenario.study!r}, not {args.study!r}")
    else:
        scenario, source = default_scenario(args.study), f"bundled scenario of {args.study!r}"
    overrides = {k: v for k, v in (getattr(args, "overrides", None) or {}).items()
                 if getattr(args, f"opt_{k}", None) is not None}
    if overrides:
        from drake_coop.studies.registry import override_scenario

        given = {k: getattr(args, f"opt_{k}") for k in overrides}
        scenario = override_scenario(scenario, given)
        source += " with " + " ".join(f"--{k.replace('_', '-')} {v}" for k, v in given.items())
    return _run_and_report(scenario, args, source)


_OPTION_HELP = {
    "executor": "where the per-agent work runs: inline, process:N, dask:N (a private cluster on 127.0.0.1) or "
                "tcp://host:port (a running dask scheduler)",
    "resume": "true: reuse the results folder's checkpoint.json (same settings); false: start afresh",
    "workers": "deprecated: N means --executor process:N",
}


def _add_study_commands(sub) -> None:
    """One subcommand per registered study with a ``command`` path: ``drake-coop dock proximity``."""
    from drake_coop.studies.registry import studies, study_info

    infos = [study_info(name) for name in studies()]
    leaves = {i.command[0]: i for i in infos if len(i.command) == 1}     # a head that is a study itself
    heads, groups = {}, {}
    for info in (i for i in infos if i.command):
        head, *rest = info.command
        if head not in heads:
            heads[head] = sub.add_parser(head, help=leaves[head].summary if head in leaves else f"{head} studies")
        if not rest:
            s = heads[head]
        else:
            if head not in groups:   # ``walk`` and ``walk sweep``: the case is optional under a study
                groups[head] = heads[head].add_subparsers(dest="case", metavar="CASE")
                groups[head].required = head not in leaves
            s = groups[head].add_parser(rest[0], help=info.summary)
        s.add_argument("--out", metavar="DIR", help=f"results folder (default: results/{info.name})")
        s.add_argument("--scenario", metavar="FILE", help="scenario YAML (default: the bundled one)")
        for opt in info.options:
            s.add_argument(f"--{opt.replace('_', '-')}", dest=f"opt_{opt}", metavar="VALUE",
                           help=_OPTION_HELP.get(opt, f"override the scenario's {opt!r} (comma-separated for a list)"))
        s.set_defaults(func=cmd_study, study=info.name, overrides={o: True for o in info.options})


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename is not None:
        text = f"{exc.strerror or text}: {exc.filename}"
    return text


def main(argv=None) -> int:
    """Entry point of the ``drake-coop`` console script; returns the exit code.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name (default: ``sys.argv[1:]``).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or EXIT_OK)
    except (DrakeCoopError, OSError, *_BAD_INPUT) as exc:
        # bad input: exit 2; an expected failure of the computation (InfeasibleError,
        # SolverUnavailableError, CertificateError): exit 1; both with one line, no traceback
        print(f"drake-coop {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE if _is_bad_input(exc) else EXIT_FAILURE
    except KeyboardInterrupt:
        print(f"drake-coop {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
