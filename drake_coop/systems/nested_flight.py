"""Drake runs of the nested cooperative F-16 system (dissertation 2.4, Figs. 2.10-2.13).

:func:`simulate_nested_flight` builds the Diagram of
:func:`~drake_coop.systems.nested_flight_diagram.MakeNestedFlightDiagram` (N F-16 agents at the
current Mach number, inner and cooperative controllers, delayed edges, the leader's step) and
simulates it; :func:`step_metrics` reads a step response; :func:`paper_delays` are the edge delays
of (2.56).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.systems.nested_flight_diagram import MakeNestedFlightDiagram

__all__ = ["paper_delays", "simulate_nested_flight", "NestedFlightRun", "step_metrics"]


def paper_delays(N: int) -> np.ndarray:
    """The constant edge delays Delta_i of (2.56): ``0.25 (i mod 3)``, 0.75 when ``i mod 3 = 0``.

    Examples
    --------
    >>> paper_delays(4).tolist()
    [0.25, 0.5, 0.75, 0.25]
    """
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1:
        raise DimensionError(f"paper_delays: N must be a positive integer, got {N!r}")
    return np.array([0.25 * (i % 3) if i % 3 else 0.75 for i in range(1, int(N) + 1)])


@dataclass
class NestedFlightRun:
    """Logged signals of one run (arrays ``(N, T)`` for per-agent signals, ``(T,)`` otherwise)."""

    t: np.ndarray
    alpha: np.ndarray
    elevator: np.ndarray
    reference: np.ndarray
    target: np.ndarray
    received: np.ndarray
    u_coop: np.ndarray
    mach: np.ndarray
    info: dict = field(default_factory=dict)
    wall_s: float = 0.0

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return float(self.t[-1] / self.wall_s) if self.wall_s > 0 else math.inf


def simulate_nested_flight(adjacency, inner, cooperative, *, t_final=20.0, samples=2001, accuracy=1e-6,
                           divergence_limit=100.0, **kwargs) -> NestedFlightRun:
    """Build (:func:`MakeNestedFlightDiagram`, same keywords) and simulate from rest to ``t_final``.

    ``samples`` logged samples (publish period ``t_final / (samples - 1)``); the integrator is
    Drake's default (RK3, error controlled) at ``accuracy``. The run stops early when some
    ``|alpha_i|`` exceeds ``L = divergence_limit * max(|r0|, 1)`` or some state exceeds ``1e4 L``
    (a diverging loop, e.g. an unstable controller winding up behind a saturated elevator, which
    also makes the error-controlled steps collapse); ``info["diverged_at_s"]`` says when (None if not).
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import EventStatus

    t_final = float(t_final)
    if not (math.isfinite(t_final) and t_final > 0) or int(samples) < 2:
        raise DimensionError(f"nested flight: need t_final > 0 and samples >= 2, got {t_final}, {samples}")
    built = MakeNestedFlightDiagram(adjacency, inner, cooperative, log_period=t_final / (int(samples) - 1), **kwargs)
    diagram, mux, port = built.diagram, built.alpha_system, built.alpha_port
    limit = float(divergence_limit) * max(abs(float(kwargs.get("r0", 1.0))), 1.0)
    diverged = []

    state_limit = 1e4 * limit

    def monitor(context):
        a = port.Eval(mux.GetMyContextFromRoot(context))
        x = context.get_continuous_state_vector().CopyToVector()
        if not (np.all(np.abs(a) <= limit) and np.all(np.abs(x) <= state_limit)):
            diverged.append(float(context.get_time()))
            return EventStatus.ReachedTermination(diagram, f"|alpha| > {limit:g} or a state beyond "
                                                           f"{state_limit:g}: the loop diverges")
        return EventStatus.Succeeded()

    sim = Simulator(diagram)
    sim.get_mutable_integrator().set_target_accuracy(float(accuracy))
    sim.set_monitor(monitor)
    t0 = time.perf_counter()
    sim.AdvanceTo(t_final)
    wall = time.perf_counter() - t0
    ctx = sim.get_context()
    built.info["diverged_at_s"] = diverged[0] if diverged else None
    data = {k: lg.FindLog(ctx).data() for k, lg in built.logs.items()}
    return NestedFlightRun(t=built.logs["alpha"].FindLog(ctx).sample_times().copy(), alpha=data["alpha"],
                           elevator=data["elevator"], reference=data["reference"][0], target=data["target"],
                           received=data["received"], u_coop=data["u_coop"], mach=data["mach"][0],
                           info=built.info, wall_s=wall)


def step_metrics(t, y, final=1.0, band=0.02, tail=0.05) -> dict:
    """Step-response figures of one signal against the leader's value ``final``.

    Returns ``settling_time_s`` (first time after which ``|y - final| <= band |final|``; inf if
    the last sample is outside), ``overshoot`` (``max(y) / final - 1``, >= 0), and
    ``steady_state_error`` (``final`` minus the mean of the last ``tail`` fraction of the run).
    """
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    scale = abs(float(final)) or 1.0
    out = np.flatnonzero(np.abs(y - final) > band * scale)
    if out.size == 0:
        ts = float(t[0])
    elif out[-1] == y.size - 1:
        ts = math.inf
    else:
        ts = float(t[out[-1] + 1])
    k = max(1, int(round(tail * y.size)))
    return {"settling_time_s": ts, "overshoot": max(0.0, float(np.max(y * np.sign(final or 1.0))) / scale - 1.0),
            "steady_state_error": float(final - np.mean(y[-k:]))}
