"""The ``drake-coop`` command line.

Subcommands::

    drake-coop info                              versions and solver availability
    drake-coop demo [--out DIR] [--scenario F]   the demo study (gamma(a) of the three-F-16 system)
    drake-coop run SCENARIO.yaml [--out DIR]     any study, chosen by the file's `study:` key
    drake-coop report DIR                        summary of an existing results folder

Bad input (a malformed scenario, a missing file, a wrong dimension) ends with exit code 2 and a
one-line message on stderr, without a traceback; an expected failure of the computation (an
infeasible LMI, a missing solver) with exit code 1 and one line. Heavy modules (pydrake) are imported only inside
the subcommands, so ``drake-coop --help`` is fast.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

from drake_coop.errors import DrakeCoopError

__all__ = ["main", "build_parser", "run_study", "UsageError"]

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2
_SOLVERS = ("ClarabelSolver", "CsdpSolver", "ScsSolver", "MosekSolver", "OsqpSolver", "SnoptSolver",
            "IpoptSolver")
_PACKAGES = (("drake", "drake"), ("pin (pinocchio)", "pin"), ("numpy", "numpy"), ("scipy", "scipy"),
             ("clarabel", "clarabel"), ("matplotlib", "matplotlib"), ("pyyaml", "pyyaml"))


class UsageError(Exception):
    """Bad command-line input detected by the CLI itself (exit code 2)."""


_BAD_INPUT = (UsageError, FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError,
              json.JSONDecodeError)


def _is_bad_input(exc: BaseException) -> bool:
    """Bad user input (exit 2): our ValueError / KeyError kinds (ScenarioError, DimensionError,
    GroupError, EnvelopeError, ...) and unreadable user files."""
    if isinstance(exc, _BAD_INPUT):
        return True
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
    from drake_coop.scenario import bundled_scenario_path, study_info, studies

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
    try:
        from drake_coop.lmi import available_backends  # may not exist yet
    except ImportError:
        available_backends = None
    if callable(available_backends):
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
    from drake_coop.scenario import study_info

    info = study_info(scenario.study)
    module, func = info.runner.split(":")
    runner = getattr(importlib.import_module(module), func)
    return runner(scenario, out_dir, source=source)


def _out_dir(args, study: str) -> Path:
    out = Path(args.out) if args.out else Path("results") / study
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    return out


def _run_and_report(scenario, args, source: str) -> int:
    from drake_coop.report import format_summary, read_results

    out = _out_dir(args, scenario.study)
    print(f"study {scenario.study!r} from {source} -> {out}", flush=True)
    t0 = time.perf_counter()
    run_study(scenario, out, source=source)
    elapsed = time.perf_counter() - t0
    print(format_summary(read_results(out)))
    print(f"results: {out / 'results.json'}, report: {out / 'index.html'} ({elapsed:.1f} s)")
    return EXIT_OK


def cmd_demo(args) -> int:
    """Run the demo study with the bundled (or a given) scenario."""
    from drake_coop.scenario import bundled_scenario_path, load_scenario, study_info

    if args.scenario:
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
    from drake_coop.scenario import load_scenario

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
def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``drake-coop``."""
    from drake_coop import __version__

    p = argparse.ArgumentParser(prog="drake-coop",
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
    from drake_coop.scenario import default_scenario, load_scenario

    if args.scenario:
        scenario, source = load_scenario(args.scenario), args.scenario
        if scenario.study != args.study:
            raise UsageError(f"{args.scenario}: study is {scenario.study!r}, not {args.study!r}")
    else:
        scenario, source = default_scenario(args.study), f"bundled scenario of {args.study!r}"
    overrides = {k: v for k, v in (getattr(args, "overrides", None) or {}).items()
                 if getattr(args, f"opt_{k}", None) is not None}
    if overrides:
        from drake_coop.scenario import override_scenario

        given = {k: getattr(args, f"opt_{k}") for k in overrides}
        scenario = override_scenario(scenario, given)
        source += " with " + " ".join(f"--{k.replace('_', '-')} {v}" for k, v in given.items())
    return _run_and_report(scenario, args, source)


def _add_study_commands(sub) -> None:
    """One subcommand per registered study with a ``command`` path: ``drake-coop dock proximity``."""
    from drake_coop.scenario import studies, study_info

    infos = [study_info(name) for name in studies()]
    leaves = {i.command[0]: i for i in infos if len(i.command) == 1}     # a head that is a study itself
    heads: dict = {}
    groups: dict = {}
    for info in infos:
        if not info.command:
            continue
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
        name = info.name
        s.add_argument("--out", metavar="DIR", help=f"results folder (default: results/{name})")
        s.add_argument("--scenario", metavar="FILE", help="scenario YAML (default: the bundled one)")
        for opt in info.options:
            s.add_argument(f"--{opt.replace('_', '-')}", dest=f"opt_{opt}", metavar="VALUE",
                           help=f"override the scenario's {opt!r} (comma-separated for a list)")
        s.set_defaults(func=cmd_study, study=name, overrides={o: True for o in info.options})


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    if isinstance(exc, (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError)) \
            and exc.filename is not None and str(exc.filename) not in text:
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
    except (DrakeCoopError, *_BAD_INPUT) as exc:
        # bad input: exit 2; an expected failure of the computation (InfeasibleError,
        # SolverUnavailableError, CertificateError): exit 1; both with one line, no traceback
        print(f"drake-coop {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE if _is_bad_input(exc) else EXIT_FAILURE
    except KeyboardInterrupt:
        print(f"drake-coop {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
