"""The Drake Diagram of the nested cooperative F-16 system (dissertation 2.4, Figs. 2.10-2.13).

:func:`MakeNestedFlightDiagram` builds the cooperative closed loop of N F-16 short-period agents as
the synthesis models it (:mod:`drake_coop.plants.f16_cooperative`), with the real uncertainties in
place of their IQCs (:mod:`drake_coop.systems.nested_flight` simulates it):

* plant i: the short period with actuator at the *current* Mach number ``M(t)``
  (:func:`~drake_coop.systems.f16_scheduled.MakeScheduledF16Plant`); ``M(t)`` is a
  ``TrajectorySource`` of the piecewise linear schedule (first-order hold through the breakpoints,
  held after the last);
* inner controller K_s (reads ``[ref_i, alpha_i]``, gives ``u_s``): LTI, or a Mach-grid
  :class:`~drake_coop.linear.GridLPV` scheduled by M(t) (:class:`LpvAgentSystem`);
* actuator dead zone (optional, the placement of ``drake-coop nested single``): the elevator is
  commanded with ``u_s - dz(u_s)``;
* edges: ``w_i = sum_j a_ij alpha_j`` delayed by the constant delay Delta_i of agent i (2.56)
  (all edges into agent i share it, so the sum is delayed once: a ``DiscreteTimeDelay`` of
  ``round(Delta_i / period)`` periods, sample and hold, zero history);
* leader G_0: a unit step ``r0`` (default 1) to every agent; target ``t_i = (1 - s_i) r0 + w_i``
  (``s_i = sum_j a_ij``); cooperative control ``u_i`` added to the inner reference,
  ``ref_i = t_i + u_i``; measurement ``y_i = [t_i; alpha_i]`` (noise ``n = 0``);
* cooperative controller: ``"distributed"``, one K^i per agent (``y_i -> u_i``), or
  ``"lumped"``, one K for the stacked ``y = [t_1, alpha_1, t_2, alpha_2, ...] -> u = [u_1 .. u_N]``
  (the agent-major order of :func:`~drake_coop.synthesis.g_hat`).

Every block is a Drake primitive (``LinearSystem``, ``SymbolicVectorSystem``, ``MatrixGain``,
``Adder``, ``DiscreteTimeDelay``, ``Multiplexer`` ...) except scheduled grid controllers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import DimensionError, EnvelopeError, GroupError, OptionError
from drake_coop.linear.lpv import GridLPV
from drake_coop.linear.statespace import StateSpace
from drake_coop.systems.f16_scheduled import MakeScheduledF16Plant, mach_schedule

__all__ = ["MakeNestedFlightDiagram", "NestedFlightDiagram", "METHODS"]

#: the cooperative controllers a Diagram can hold
METHODS = ("distributed", "lumped")


@dataclass
class NestedFlightDiagram:
    """What :func:`MakeNestedFlightDiagram` builds.

    Attributes
    ----------
    diagram : pydrake.systems.framework.Diagram
    logs : dict of str to VectorLogSink
        ``alpha``, ``elevator`` (command into the actuator, after the dead zone), ``reference``
        (W_ref r0), ``target`` (t_i), ``received`` (w_i after its delay), ``u_coop`` (u_i), ``mach``
        (M(t)); per-agent signals stacked agent by agent.
    info : dict
        The run's settings as plain data: ``method, n_agents, adjacency, delays_s, delay_steps,
        period_s, h_ft, mach_trajectory, dead_zone, r0, leader_weights``.
    alpha_system : Multiplexer
        The multiplexer of every agent's alpha (a subsystem of ``diagram``).
    alpha_port : OutputPort
        Its output port (e.g. to monitor divergence).
    """

    diagram: object
    logs: dict
    info: dict = field(default_factory=dict)
    alpha_system: object = None
    alpha_port: object = None


def _ports(K, who, n_in, n_out):
    """Check a controller's groups: exactly ``y`` (n_in signals) in and ``u`` (n_out) out."""
    if not isinstance(K, (StateSpace, GridLPV)):
        raise DimensionError(f"{who}: must be a StateSpace or a Mach GridLPV, got a {type(K).__name__}")
    ref = K.reference if isinstance(K, GridLPV) else K
    if dict(ref.inputs) != {"y": n_in} or dict(ref.outputs) != {"u": n_out}:
        raise GroupError(f"{who}: needs input group 'y' ({n_in} signals) and output group 'u' ({n_out}); got "
                         f"inputs {dict(ref.inputs)}, outputs {dict(ref.outputs)}")
    if isinstance(K, GridLPV) and K.names != ("M",):
        raise GroupError(f"{who}: a grid controller must be scheduled on the single parameter 'M', got {K.names}")
    return K


def _controller(b, K, name):
    """A Drake system for K: LinearSystem (LTI) or LpvAgentSystem (grid); returns (sys, in, out, rho)."""
    from pydrake.systems.primitives import LinearSystem

    from drake_coop.systems.lpv_agent import LpvAgentSystem

    if isinstance(K, GridLPV):
        s = b.AddSystem(LpvAgentSystem(K))
        s.set_name(name)
        return s, s.GetInputPort("y"), s.GetOutputPort("u"), s.GetInputPort("rho")
    s = b.AddSystem(LinearSystem(K.A, K.B, K.C, K.D) if K.n_states else
                    LinearSystem(np.zeros((0, 0)), np.zeros((0, K.n_inputs)), np.zeros((K.n_outputs, 0)), K.D))
    s.set_name(name)
    return s, s.get_input_port(), s.get_output_port(), None


def _grid_range(K):
    return K.ranges()["M"] if isinstance(K, GridLPV) else None


def _check(adjacency, inner, cooperative, method, delays, period, dead_zone, N_hint=None):
    A = np.asarray(getattr(adjacency, "adjacency", adjacency), dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0 or not np.all(np.isfinite(A)):
        raise DimensionError(f"nested flight: adjacency must be a finite nonempty N x N matrix, got shape {A.shape}")
    N = A.shape[0]
    s = A.sum(axis=1)
    if np.any(A < 0) or np.any(s > 1 + 1e-12):
        i = int(np.argmax(s))
        raise DimensionError(f"nested flight: adjacency needs weights >= 0 and row sums <= 1 (the leader gets "
                             f"1 - s_i); row {i + 1} sums to {s[i]:.6g}")
    if method not in METHODS:
        raise OptionError(f"nested flight: method must be one of {METHODS}, got {method!r}")
    inner = list(inner) if isinstance(inner, (list, tuple)) else [inner] * N
    if len(inner) != N:
        raise DimensionError(f"nested flight: {len(inner)} inner controllers for N = {N} agents (adjacency)")
    inner = [_ports(K, f"inner controller of agent {i + 1}", 2, 1) for i, K in enumerate(inner)]
    if method == "distributed":
        if not isinstance(cooperative, (list, tuple)) or len(cooperative) != N:
            got = len(cooperative) if isinstance(cooperative, (list, tuple)) else type(cooperative).__name__
            raise DimensionError(f"nested flight: distributed needs one cooperative controller per agent "
                                 f"(N = {N} from the adjacency), got {got}")
        coop = [_ports(K, f"cooperative controller K^{i + 1}", 2, 1) for i, K in enumerate(cooperative)]
    else:
        if isinstance(cooperative, (list, tuple)):
            if len(cooperative) != 1:
                raise DimensionError(f"nested flight: lumped needs one controller, got a list of {len(cooperative)}")
            cooperative = cooperative[0]
        coop = [_ports(cooperative, "lumped cooperative controller K", 2 * N, N)]
    d = np.asarray(delays, dtype=float).ravel() if delays is not None else np.zeros(N)
    if d.size != N:
        raise DimensionError(f"nested flight: {d.size} delays for N = {N} agents (one Delta_i per receiving agent)")
    if not np.all(np.isfinite(d)) or np.any(d < 0):
        i = int(np.flatnonzero(~np.isfinite(d) | (d < 0))[0])
        raise DimensionError(f"nested flight: delay of agent {i + 1} is {d[i]}; delays must be finite and >= 0 s")
    period = float(period)
    if not (math.isfinite(period) and period > 0):
        raise DimensionError(f"nested flight: period must be > 0 s, got {period}")
    steps = np.rint(d / period).astype(int)
    off = np.abs(steps * period - d)
    if np.any(off > 1e-9 * max(1.0, d.max())):
        i = int(np.argmax(off))
        raise DimensionError(f"nested flight: delay {d[i]:g} s of agent {i + 1} is not a whole number of "
                             f"periods ({period:g} s); choose a period that divides the delays")
    if dead_zone is not None and not (math.isfinite(float(dead_zone)) and float(dead_zone) >= 0):
        raise DimensionError(f"nested flight: dead_zone must be None or a half width >= 0, got {dead_zone}")
    return A, N, inner, coop, steps


def MakeNestedFlightDiagram(adjacency, inner, cooperative, *, method="distributed", h_ft=15000.0,
                            mach_trajectory=0.6, delays=None, period=0.01, dead_zone=None, r0=1.0,
                            leader_weights=None, log_period=0.01, name="nested flight"):
    """Build the Diagram of the module docstring.

    Parameters
    ----------
    adjacency : (N, N) array_like
        Edge weights ``a_ij`` (edge from j to i), >= 0 with row sums <= 1; fixes N.
    inner : StateSpace or GridLPV, or a list of N of them
        Single-agent controller K_s (groups ``y`` (2) -> ``u`` (1)); a GridLPV on ``"M"`` is
        scheduled by M(t).
    cooperative : list of N controllers (distributed) or one controller (lumped)
        Distributed K^i: ``y`` (2) -> ``u`` (1); lumped K: ``y`` (2N) -> ``u`` (N).
    method : {"distributed", "lumped"}
    h_ft : float
        Altitude of the F-16 agents (ft).
    mach_trajectory : float or sequence of (time, Mach)
        Piecewise linear Mach schedule (:func:`mach_schedule`), inside the F-16 envelope and
        inside the grid of every scheduled controller.
    delays : sequence of N floats, optional
        Delta_i [s] on the signals received by agent i (default none; (2.56): :func:`paper_delays`);
        whole multiples of ``period``.
    period : float
        Sample period of the delay lines [s].
    dead_zone : float, optional
        Half width of the actuator dead zone; None: linear loop.
    r0 : float
        Height of the leader's step (at t = 0).
    leader_weights : sequence of N floats, optional
        Gain of r0 in each target; default ``1 - s_i`` (the model of the synthesis). Given
        explicitly only for experiments, e.g. an agent cut from its neighbours
        (zero adjacency row) that keeps its leader gain.
    log_period : float
        Publish period of the logs [s].

    Returns
    -------
    NestedFlightDiagram
        The Diagram, its log sinks, the run's settings and the port of all alpha.
    """
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import (Adder, ConstantVectorSource, Demultiplexer, DiscreteTimeDelay, Gain,
                                            LogVectorOutput, MatrixGain, Multiplexer, TrajectorySource)
    from pydrake.trajectories import PiecewisePolynomial

    from drake_coop.plants.f16 import F16_ENVELOPE, f16_short_period
    from drake_coop.plants.f16_cooperative import f16_weight
    from drake_coop.systems.iqc import MakeDeadZone

    A, N, inner, coop, steps = _check(adjacency, inner, cooperative, method, delays, period, dead_zone)
    f16_short_period(h_ft, 0.6)  # altitude inside the envelope of (2.52), else EnvelopeError
    lo, hi = F16_ENVELOPE["M"]
    for K, who in [(K, f"inner controller of agent {i + 1}") for i, K in enumerate(inner)] + \
                  [(K, "cooperative controller") for K in coop]:
        rg = _grid_range(K)
        if rg is not None:
            lo, hi = max(lo, rg[0]), min(hi, rg[1])
            if lo > hi:
                raise EnvelopeError(f"nested flight: the Mach grid {rg} of the {who} does not meet the envelope")
    times, machs = mach_schedule(mach_trajectory, (lo, hi))
    if not (math.isfinite(float(r0))):
        raise DimensionError(f"nested flight: r0 must be finite, got {r0}")
    lw = 1.0 - A.sum(axis=1) if leader_weights is None else np.asarray(leader_weights, dtype=float).ravel()
    if lw.size != N or not np.all(np.isfinite(lw)):
        raise DimensionError(f"nested flight: leader_weights needs N = {N} finite entries, got {lw.tolist()}")
    b = DiagramBuilder()
    if times.size == 1:
        mach = b.AddSystem(ConstantVectorSource([float(machs[0])]))
    else:
        mach = b.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(times, machs.reshape(1, -1))))
    mach.set_name("mach schedule")
    lead = b.AddSystem(ConstantVectorSource([float(r0)]))
    lead.set_name("leader r0")
    wref = b.AddSystem(f16_weight("W_ref").to_drake())
    wref.set_name("W_ref")
    b.Connect(lead.get_output_port(), wref.get_input_port())
    alpha_mux = b.AddSystem(Multiplexer([1] * N))
    edges = b.AddSystem(MatrixGain(A))
    edges.set_name("edges A")
    b.Connect(alpha_mux.get_output_port(), edges.get_input_port())
    w_demux = b.AddSystem(Demultiplexer(N, 1))
    b.Connect(edges.get_output_port(), w_demux.get_input_port())
    muxes = {k: b.AddSystem(Multiplexer([1] * N)) for k in ("elevator", "target", "received", "u_coop")}
    targets, alphas, u_in = [], [], []
    for i in range(N):
        tag = f"[{i + 1}]"
        plant = b.AddSystem(MakeScheduledF16Plant(h_ft))
        plant.set_name("plant" + tag)
        pin = b.AddSystem(Multiplexer([1, 1]))  # [delta_ec, M]
        b.Connect(pin.get_output_port(), plant.get_input_port())
        b.Connect(mach.get_output_port(), pin.get_input_port(1))
        b.Connect(plant.get_output_port(), alpha_mux.get_input_port(i))
        ks, ks_in, ks_out, ks_rho = _controller(b, inner[i], "inner controller" + tag)
        if ks_rho is not None:
            b.Connect(mach.get_output_port(), ks_rho)
        if dead_zone is None:
            elevator = ks_out
        else:
            dz = b.AddSystem(MakeDeadZone(float(dead_zone)))
            dz.set_name("dead_zone" + tag)
            neg = b.AddSystem(Gain(-1.0, 1))
            add = b.AddSystem(Adder(2, 1))
            b.Connect(ks_out, dz.GetInputPort("v"))
            b.Connect(dz.GetOutputPort("d"), neg.get_input_port())
            b.Connect(ks_out, add.get_input_port(0))
            b.Connect(neg.get_output_port(), add.get_input_port(1))
            elevator = add.get_output_port()
        b.Connect(elevator, pin.get_input_port(0))
        b.Connect(elevator, muxes["elevator"].get_input_port(i))
        # received w_i (delayed by Delta_i), target t_i = (1 - s_i) r0 + w_i
        recv = w_demux.get_output_port(i)
        if steps[i] > 0:
            dl = b.AddSystem(DiscreteTimeDelay(float(period), int(steps[i]), 1))
            dl.set_name("delay" + tag)
            b.Connect(recv, dl.get_input_port())
            recv = dl.get_output_port()
        b.Connect(recv, muxes["received"].get_input_port(i))
        lg = b.AddSystem(Gain(float(lw[i]), 1))
        b.Connect(lead.get_output_port(), lg.get_input_port())
        tsum = b.AddSystem(Adder(2, 1))
        b.Connect(lg.get_output_port(), tsum.get_input_port(0))
        b.Connect(recv, tsum.get_input_port(1))
        b.Connect(tsum.get_output_port(), muxes["target"].get_input_port(i))
        # inner reference ref_i = t_i + u_i, inner controller reads [ref_i, alpha_i]
        rsum = b.AddSystem(Adder(2, 1))
        b.Connect(tsum.get_output_port(), rsum.get_input_port(0))
        kin = b.AddSystem(Multiplexer([1, 1]))
        b.Connect(rsum.get_output_port(), kin.get_input_port(0))
        b.Connect(plant.get_output_port(), kin.get_input_port(1))
        b.Connect(kin.get_output_port(), ks_in)
        targets.append(tsum.get_output_port())
        alphas.append(plant.get_output_port())
        u_in.append(rsum.get_input_port(1))
    # cooperative controller(s): y_i = [t_i; alpha_i]
    if method == "distributed":
        for i, K in enumerate(coop):
            kc, kc_in, kc_out, kc_rho = _controller(b, K, f"cooperative controller[{i + 1}]")
            if kc_rho is not None:
                b.Connect(mach.get_output_port(), kc_rho)
            y = b.AddSystem(Multiplexer([1, 1]))
            b.Connect(targets[i], y.get_input_port(0))
            b.Connect(alphas[i], y.get_input_port(1))
            b.Connect(y.get_output_port(), kc_in)
            b.Connect(kc_out, u_in[i])
            b.Connect(kc_out, muxes["u_coop"].get_input_port(i))
    else:
        kc, kc_in, kc_out, kc_rho = _controller(b, coop[0], "lumped cooperative controller")
        if kc_rho is not None:
            b.Connect(mach.get_output_port(), kc_rho)
        y = b.AddSystem(Multiplexer([1] * (2 * N)))
        for i in range(N):
            b.Connect(targets[i], y.get_input_port(2 * i))
            b.Connect(alphas[i], y.get_input_port(2 * i + 1))
        b.Connect(y.get_output_port(), kc_in)
        u_dm = b.AddSystem(Demultiplexer(N, 1))
        b.Connect(kc_out, u_dm.get_input_port())
        for i in range(N):
            b.Connect(u_dm.get_output_port(i), u_in[i])
            b.Connect(u_dm.get_output_port(i), muxes["u_coop"].get_input_port(i))
    logs = {"alpha": LogVectorOutput(alpha_mux.get_output_port(), b, log_period),
            "reference": LogVectorOutput(wref.get_output_port(), b, log_period),
            "mach": LogVectorOutput(mach.get_output_port(), b, log_period)}
    logs.update({k: LogVectorOutput(m.get_output_port(), b, log_period) for k, m in muxes.items()})
    diagram = b.Build()
    diagram.set_name(name)

    info = {"method": method, "n_agents": N, "adjacency": A.tolist(), "delays_s": (steps * float(period)).tolist(),
            "delay_steps": steps.tolist(), "period_s": float(period), "h_ft": float(h_ft),
            "mach_trajectory": np.column_stack([times, machs]).tolist(), "dead_zone": dead_zone, "r0": float(r0),
            "leader_weights": lw.tolist()}
    return NestedFlightDiagram(diagram, logs, info, alpha_mux, alpha_mux.get_output_port())
