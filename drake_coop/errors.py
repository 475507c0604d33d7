"""One exception hierarchy for drake_coop.

Every error raised on bad user input or on a failed numerical step derives from
:class:`DrakeCoopError` *and* from the built-in exception that best describes it, so
callers may catch either.
"""

__all__ = [
    "DrakeCoopError",
    "DimensionError",
    "GroupError",
    "ScenarioError",
    "StabilityError",
    "InfeasibleError",
    "SolverUnavailableError",
    "CertificateError",
    "NotWellPosedError",
    "EnvelopeError",
    "GraphError",
    "OptionError",
]


class DrakeCoopError(Exception):
    """Base class of all drake_coop errors."""


class DimensionError(DrakeCoopError, ValueError):
    """A matrix or signal has the wrong size, or is not a finite real matrix; the message names it
    with expected and actual sizes (or the offending entries)."""


class GroupError(DrakeCoopError, KeyError):
    """A named signal group does not exist or clashes with another."""

    def __str__(self):  # KeyError quotes its argument; keep messages readable
        return str(self.args[0]) if self.args else ""


class ScenarioError(DrakeCoopError, ValueError):
    """A scenario file is malformed: names the file, the key and what was expected."""


class StabilityError(DrakeCoopError, ValueError):
    """A system that must be stable (Hurwitz) is not."""


class NotWellPosedError(DrakeCoopError, ValueError):
    """An interconnection has a singular algebraic loop (I - D K not invertible)."""


class EnvelopeError(DrakeCoopError, ValueError):
    """A model is evaluated outside its validity envelope without ``extrapolate=True``."""


class InfeasibleError(DrakeCoopError, RuntimeError):
    """An optimization problem was reported infeasible, or no backend found a verified solution."""

    def __init__(self, message, status=None, result=None):
        super().__init__(message)
        self.status = status
        self.result = result


class SolverUnavailableError(DrakeCoopError, RuntimeError):
    """A requested solver is not installed or not enabled here."""


class CertificateError(DrakeCoopError, RuntimeError):
    """A certificate failed its independent re-check."""


class GraphError(DrakeCoopError, ValueError):
    """A graph or adjacency matrix is invalid (negative weight, self loop, repeated edge ...)."""


class OptionError(DrakeCoopError, ValueError):
    """An option (a string choice or a setting), or a part of a problem handed to a backend, is not
    among the allowed ones; the message names the option (or the offending part), the value given
    and the allowed values."""
