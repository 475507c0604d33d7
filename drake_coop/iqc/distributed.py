"""Distributed robust performance analysis of a cooperative system (dissertation 2.3.2).

Instead of one IQC analysis of the lumped ``F_L(S, A_bb)``, ``A_bb = A kron I_nz``, each agent
``G^i`` (uncertainty channel ``d -> v``, spatial channel ``w -> z``) becomes the system ``H-bar^i``
of (2.33), its ``z`` magnified by ``kappa``, ``kappa^2 = sqrt(N n_z) ||A_bb' A_bb||_inf`` (2.32,
``||.||_inf`` the maximum absolute row sum), and gets its own certified robust gain by
:func:`~drake_coop.iqc.analysis.robust_performance`; these independent problems run through
:mod:`drake_coop.parallel` (in-process, process pool or dask).

Why kappa: ``||A_bb||_2^2 = rho(A_bb' A_bb) <= ||A_bb' A_bb||_inf`` (the spectral radius is below
every induced norm) and ``sqrt(N n_z) >= 1``, so ``kappa >= ||A_bb||_2``. The dissertation
argues by norm equivalence (``||M||_2 <= sqrt(n) ||M||_inf``); for the symmetric ``A_bb' A_bb`` the
factor ``sqrt(N n_z)`` is not needed, and :attr:`DistributedResult.lumped_bound_spectral` gives
the tighter bound with ``||A_bb||_2`` itself.

The lumped bound (the ordering lumped <= distributed)
-----------------------------------------------------
Let ``g = max_i g_i`` with ``g_i`` the certified robust L2 gain of agent i from ``w^i`` to
``z^i`` (unscaled) over its uncertainty set, so ``||z^i||_T <= g ||w^i||_T`` on every horizon T
(causality). Stacking, ``||z||_T <= g ||w||_T``. Close the graph with an external input at the
spatial inputs, ``w = A_bb z + w_ext`` (:func:`lumped_interconnected`): ``||w||_T <= ||A_bb||
||z||_T + ||w_ext||_T <= kappa ||z||_T + ||w_ext||_T``, hence ``(1 - kappa g) ||z||_T <= g
||w_ext||_T``. When ``kappa g < 1`` the interconnection is robustly stable (small gain) and

    ||z|| <= g / (1 - kappa g) ||w_ext||          (:attr:`DistributedResult.lumped_bound`),

otherwise no bound (inf). For the fixed uncertainty set (``scaled=False``) the LMI is homogeneous
in the output scaling, so ``gamma_i = kappa g_i`` exactly and ``kappa g = gamma``: the
distributed gamma below one certifies robust stability of the whole cooperative system.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import DimensionError, GroupError
from drake_coop.graphs.graph import as_adjacency, kron_expand
from drake_coop.iqc.analysis import robust_performance
from drake_coop.iqc.core import extended_system
from drake_coop.iqc.uncertainty import StackedUncertainty, Uncertainty
from drake_coop.linear.statespace import StateSpace, append
from drake_coop.network.cooperative import CooperativeSystem
from drake_coop.parallel import as_executor

__all__ = ["kappa", "agent_system", "distributed_robust_performance", "DistributedResult",
           "lumped_interconnected", "StackedUncertainty", "stacked_uncertainty"]


def kappa(adjacency, n_z: int = 1) -> float:
    """The scalar kappa of (2.32): ``kappa^2 = sqrt(N n_z) ||A_bb' A_bb||_inf``, ``A_bb = A kron I_nz``.

    ``||M||_inf`` is the maximum absolute row sum. ``kappa >= ||A_bb||_2`` (module docstring),
    which is what the small-gain arguments need.

    Parameters
    ----------
    adjacency : array_like or Graph
        ``N x N`` weighted adjacency; ``n_z`` is the size of each agent's spatial signal.

    Examples
    --------
    >>> round(kappa([[0, 0], [1, 0]]), 6)   # directed path, N = 2: 2**(1/4)
    1.189207
    """
    AA = kron_expand(as_adjacency(adjacency, what="kappa adjacency"), n_z)
    return math.sqrt(math.sqrt(AA.shape[0]) * float(np.abs(AA.T @ AA).sum(axis=1).max()))


def _label(agent: StateSpace, index) -> str:
    return (f"agent {index}" if index is not None else "agent") + (f" ({agent.name!r})" if agent.name else "")


def agent_system(agent: StateSpace, kappa: float, d: str = "d", v: str = "v", w: str = "w", z: str = "z", *,
                 index: int | None = None) -> StateSpace:
    """The per-agent system ``H-bar^i`` of (2.33): inputs ``[d; w]``, outputs ``[v; kappa z]``.

    The input group keeps the name ``w``; it is the ``w-bar`` of (2.33). Other groups of the agent
    (``w1``, ``z1``, ``u`` ...) are dropped. For an agent extended by
    :func:`drake_coop.network.add_uncertainty_channel` (``v = w`` passed through) this is
    exactly (2.33); any other ``v`` (e.g. an actuator signal) is kept as the agent gives it.

    Parameters
    ----------
    agent : StateSpace
        With input groups ``d`` and ``w`` and output groups ``v`` and ``z``, ``size(w) = size(z)``.
    kappa : float
        Magnification of ``z`` (>= 0), normally :func:`kappa` of the graph.
    d, v, w, z : str
        Group names.
    index : int, optional
        Agent number used in error messages.

    Raises
    ------
    GroupError, DimensionError
        Naming the agent, the group and the sizes.

    Examples
    --------
    >>> from drake_coop.network import add_uncertainty_channel
    >>> G = StateSpace([[-1.0]], [[1.0]], [[1.0]], inputs={"w": 1}, outputs={"z": 1})
    >>> H = agent_system(add_uncertainty_channel(G, Bd=[[1.0]]), 2.0)
    >>> list(H.inputs), list(H.outputs), H["z", "w"].C
    (['d', 'w'], ['v', 'z'], array([[2.]]))
    """
    if not isinstance(agent, StateSpace):
        raise DimensionError(f"agent_system: agent {index or ''} is a {type(agent).__name__}, not a StateSpace")
    lab = _label(agent, index)
    k = float(kappa) if isinstance(kappa, (int, float, np.floating, np.integer)) else math.nan
    if not math.isfinite(k) or k < 0:
        raise DimensionError(f"agent_system({lab}): kappa must be a finite real number >= 0, got {kappa!r}")
    for side, groups, name, role in (("input", agent.inputs, d, "uncertainty"), ("input", agent.inputs, w, "spatial"),
                                     ("output", agent.outputs, v, "uncertainty"),
                                     ("output", agent.outputs, z, "spatial")):
        if name not in groups:
            raise GroupError(f"agent_system({lab}): no {side} group {name!r} ({role} {side}); its {side} groups "
                             f"are {list(groups)}")
        if groups[name] < 1:
            raise DimensionError(f"agent_system({lab}): the {role} {side} {name!r} is empty")
    if agent.inputs[w] != agent.outputs[z]:
        raise DimensionError(f"agent_system({lab}): spatial input {w!r} has {agent.inputs[w]} signals and spatial "
                             f"output {z!r} has {agent.outputs[z]}; they must be equal (w = A_bb z)")
    H = agent.subsystem(outputs=[v, z], inputs=[d, w])
    s = np.ones((H.n_outputs, 1))
    s[H.output_slice(z)] = k
    return H.copy(C=s * H.C, D=s * H.D)


def _agents_of(coop_or_agents, adjacency, spatial):
    if isinstance(coop_or_agents, CooperativeSystem):
        agents = list(coop_or_agents.agents)
        A = coop_or_agents.adjacency if adjacency is None else as_adjacency(adjacency)
        if spatial is not None and tuple(spatial) != tuple(coop_or_agents.spatial):
            raise GroupError(f"spatial={tuple(spatial)} differs from the cooperative system's spatial groups "
                             f"{tuple(coop_or_agents.spatial)}, through which its graph couples the agents")
        spatial = coop_or_agents.spatial
    else:
        spatial = ("w", "z") if spatial is None else spatial
        agents = list(coop_or_agents)
        if adjacency is None:
            raise DimensionError("give the adjacency matrix with a list of agents")
        A = as_adjacency(adjacency)
    if not agents or A.shape != (len(agents), len(agents)):
        raise DimensionError(f"adjacency must be {len(agents)}x{len(agents)} for {len(agents)} agents, "
                             f"got shape {A.shape}")
    w, z = (str(s) for s in spatial)
    for k, G in enumerate(agents, start=1):
        if not isinstance(G, StateSpace) or z not in G.outputs:
            raise GroupError(f"agent {k} is not a StateSpace with a spatial output group {z!r}: {G!r}")
        if G.outputs[z] != agents[0].outputs.get(z):
            raise DimensionError(f"{_label(G, k)}: spatial output {z!r} has {G.outputs[z]} signals, expected "
                                 f"{agents[0].outputs.get(z)} (the size in agent 1)")
    return agents, A, (w, z), int(agents[0].outputs[z])


def _per_agent(uncertainty_per_agent, N):
    if isinstance(uncertainty_per_agent, Uncertainty):
        return [uncertainty_per_agent] * N
    uncs = list(uncertainty_per_agent)
    bad = [k for k, u in enumerate(uncs, start=1) if not isinstance(u, Uncertainty)]
    if len(uncs) != N or bad:
        raise DimensionError(f"uncertainty_per_agent: need one Uncertainty or a list of {N}, got {len(uncs)} "
                             f"items" + (f" (agents {bad} are not Uncertainty objects)" if bad else ""))
    return uncs


def _agent_job(job: dict) -> dict:
    """One agent's analysis (module level, so process and dask workers can run it)."""
    t0 = time.perf_counter()
    scale, unc, perf = job["scale"], job["uncertainty"], job["performance"]
    H, H1 = job["system"], job["unscaled"]
    rp = robust_performance(H, unc, perf, scaled=job["scaled"], options=job["options"])
    build, solve = rp.build_s, rp.solve_s
    gain_cert = None
    if not job["scaled"]:  # homogeneity: (X, lambda, gamma) for kappa z <=> (X, lambda)/kappa^2, gamma/kappa for z
        c = rp.certificate
        gain_cert = dataclasses.replace(c, ext=extended_system(H1, unc, perf), X=c.X / scale**2,
                                        lambdas=np.asarray(c.lambdas) / scale**2, gamma=c.gamma / scale)
    if gain_cert is None or not gain_cert.verify():  # scaled notion (not homogeneous), or marginal numerics
        rp1 = robust_performance(H1, unc, perf, options=job["options"])
        gain_cert, build, solve = rp1.certificate, build + rp1.build_s, solve + rp1.solve_s
    return {"result": rp, "gain": float(gain_cert.gamma), "gain_certificate": gain_cert, "build_s": build,
            "solve_s": solve, "wall_s": time.perf_counter() - t0}


@dataclass
class DistributedResult:
    """Result of :func:`distributed_robust_performance` (see the module docstring for the bounds).

    ``kappa`` is (2.32); ``agents[i]`` the RobustPerformance of ``H-bar^i`` (z magnified by kappa)
    with its own certificate; ``agent_gains[i]`` the certified robust gain ``g_i`` of the unscaled
    agent ``w -> z``, certified by ``gain_certificates[i]``; ``interconnection_norm`` is
    ``||A_bb||_2 <= kappa``; ``wall_s`` the wall time of the map over agents (less than the sum of
    the per-agent times when run in parallel).
    """

    kappa: float
    n_z: int
    adjacency: np.ndarray
    agents: list
    agent_gains: np.ndarray
    gain_certificates: list = field(repr=False)
    scaled: bool
    interconnection_norm: float
    per_agent_build_s: list
    per_agent_solve_s: list
    per_agent_wall_s: list
    wall_s: float
    executor: str = "inline"

    @property
    def gamma(self) -> float:
        """The distributed gamma: max over agents of the robust gain of ``kappa H^i_zw``."""
        return 0.0 if self.kappa == 0.0 else float(max(rp.gamma for rp in self.agents))

    @property
    def agent_gain(self) -> float:
        """``g = max_i g_i`` (= gamma / kappa for ``scaled=False``)."""
        return float(np.max(self.agent_gains))

    def _bound(self, norm: float) -> float:
        g = self.agent_gain
        return g / (1.0 - norm * g) if norm * g < 1.0 else math.inf

    @property
    def lumped_bound(self) -> float:
        """``g / (1 - kappa g)`` when ``kappa g < 1``, else inf: a bound on the robust gain of the
        interconnection from ``w_ext`` to ``z`` (:func:`lumped_interconnected`)."""
        return self._bound(self.kappa)

    @property
    def lumped_bound_spectral(self) -> float:
        """The same bound with ``||A_bb||_2`` in place of kappa (tighter, equally valid)."""
        return self._bound(self.interconnection_norm)

    @property
    def robustly_stable(self) -> bool:
        """``kappa g < 1``: the small-gain condition of Lemma 2.3.4 with the uncertainty included."""
        return self.kappa * self.agent_gain < 1.0

    build_s = property(lambda self: float(sum(self.per_agent_build_s)), doc="Total model-building time (s).")
    solve_s = property(lambda self: float(sum(self.per_agent_solve_s)), doc="Total solver time (s).")

    def verify(self) -> bool:
        """Re-check every agent certificate and every gain certificate (LMI eigenvalues, lambdas,
        stability of the extended systems)."""
        return all(rp.certificate.verify() for rp in self.agents) and all(
            c.verify() for c in self.gain_certificates)

    def stats(self) -> dict:
        """Plain values for JSON."""
        keys = ("kappa", "n_z", "gamma", "agent_gain", "lumped_bound", "lumped_bound_spectral", "interconnection_norm",
                "robustly_stable", "scaled", "build_s", "solve_s", "wall_s", "per_agent_build_s",
                "per_agent_solve_s", "per_agent_wall_s", "executor")
        return {"n_agents": len(self.agents), "agent_gains": self.agent_gains.tolist(),
                "agent_gammas": [rp.gamma for rp in self.agents], **{k: getattr(self, k) for k in keys}}


def distributed_robust_performance(coop_or_agents, adjacency=None, uncertainty_per_agent=None, *, executor=None,
                                   scaled: bool = False, options=None, spatial=None) -> DistributedResult:
    """Distributed robust performance (2.33)-(2.39): one certified IQC analysis per agent.

    Parameters
    ----------
    coop_or_agents : CooperativeSystem or sequence of StateSpace
        Agents with the uncertainty channel of ``uncertainty_per_agent`` and the spatial groups
        (``coop.spatial`` or ``spatial``).
    adjacency : array_like or Graph, optional
        Needed with a list of agents; overrides a CooperativeSystem's own.
    uncertainty_per_agent : Uncertainty or sequence of N Uncertainty
    executor : Executor or str, optional
        Where the per-agent analyses run (:mod:`drake_coop.parallel`; ``"process:2"``,
        ``"tcp://host:8786"`` ...); default in-process. An executor created from a string is
        closed before returning.
    scaled : bool
        The notion of robust performance per agent (:func:`robust_performance`); with True the
        gains ``g_i`` need a second, fixed-set analysis per agent. ``options``: SolveOptions.
    spatial : (str, str), optional
        The spatial groups ``(w, z)`` each agent is analysed on. None (default): the object's
        own, ``coop.spatial`` of a CooperativeSystem (a different pair is refused) and
        ``("w", "z")`` for a list of agents.

    Returns
    -------
    DistributedResult

    Raises
    ------
    DimensionError, GroupError, StabilityError, CertificateError, InfeasibleError
        Naming the agent; errors of an agent's analysis carry ``item <i-1>:`` in the message.
    """
    if uncertainty_per_agent is None:
        raise DimensionError("distributed_robust_performance: give uncertainty_per_agent")
    agents, A, (w, z), n_z = _agents_of(coop_or_agents, adjacency, spatial)
    uncs = _per_agent(uncertainty_per_agent, len(agents))
    kap = kappa(A, n_z)
    scale = kap if kap > 0 else 1.0
    jobs = []
    for k, (G, u) in enumerate(zip(agents, uncs), start=1):
        H = agent_system(G, scale, u.d_group, u.v_group, w, z, index=k)
        jobs.append({"system": H, "uncertainty": u, "performance": (w, z), "scaled": bool(scaled),
                     "options": options, "scale": scale,
                     "unscaled": agent_system(G, 1.0, u.d_group, u.v_group, w, z, index=k)})
    ex, owned = as_executor(executor)
    t0 = time.perf_counter()
    try:
        outs = ex.map(_agent_job, jobs)
    finally:
        if owned:
            ex.close()
    wall, norm2 = time.perf_counter() - t0, float(np.linalg.norm(kron_expand(A, n_z), 2))
    return DistributedResult(kappa=kap, n_z=n_z, adjacency=A, agents=[o["result"] for o in outs],
                             agent_gains=np.array([o["gain"] for o in outs]),
                             gain_certificates=[o["gain_certificate"] for o in outs], scaled=bool(scaled),
                             interconnection_norm=norm2, per_agent_build_s=[o["build_s"] for o in outs],
                             per_agent_solve_s=[o["solve_s"] for o in outs],
                             per_agent_wall_s=[o["wall_s"] for o in outs], wall_s=wall, executor=ex.kind)


def lumped_interconnected(agents, adjacency=None, d: str = "d", v: str = "v", w: str = "w",
                          z: str = "z") -> StateSpace:
    """The lumped uncertain system ``F_L(stack, A_bb)`` with an external input at the spatial
    inputs, ``w = A_bb z + w_ext``.

    Parameters
    ----------
    agents : sequence of StateSpace or CooperativeSystem
        Each with groups ``d``, ``w`` (inputs) and ``v``, ``z`` (outputs); other groups are dropped.
    adjacency : array_like or Graph, optional
        Needed with a list; a CooperativeSystem's own by default.

    Returns
    -------
    StateSpace
        Inputs ``d[1] .. d[N]`` and ``w_ext`` (all ``N n_z`` spatial inputs), outputs
        ``v[1] .. v[N]`` and ``z`` (all spatial outputs); states agent 1, agent 2, ... So
        ``robust_performance(H, Uncertainty(("d", "v"), ...), performance=("w_ext", "z"))`` is the
        lumped robust gain that :attr:`DistributedResult.lumped_bound` bounds.

    Raises
    ------
    NotWellPosedError
        If ``I - A_bb D_zw`` is singular.
    """
    spatial = agents.spatial if isinstance(agents, CooperativeSystem) else (w, z)
    agents, A, (w, z), n_z = _agents_of(agents, adjacency, spatial)
    parts = [agent_system(G, 1.0, d, v, w, z, index=k) for k, G in enumerate(agents, start=1)]
    N = len(parts)
    S = append(*[H.rename(inputs={d: f"{d}[{k}]", w: f"{w}[{k}]"}, outputs={v: f"{v}[{k}]", z: f"{z}[{k}]"})
                 for k, H in enumerate(parts, start=1)])
    wi, zi = S.input_index(w), S.output_index(z)
    # w_ext enters where w does and z is read out twice: once kept, once (z[k]) closed through A_bb
    aug = StateSpace(S.A, np.hstack([S.B, S.B[:, wi]]), np.vstack([S.C, S.C[zi]]),
                     np.block([[S.D, S.D[:, wi]], [S.D[zi], S.D[np.ix_(zi, wi)]]]),
                     inputs=[*S.inputs.items(), (f"{w}_ext", N * n_z)], outputs=[*S.outputs.items(), (z, N * n_z)])
    H = aug.lft_lower(kron_expand(A, n_z), inputs=[f"{w}[{k}]" for k in range(1, N + 1)],
                      outputs=[f"{z}[{k}]" for k in range(1, N + 1)])  # NotWellPosedError if I - A_bb D_zw singular
    return H.copy(name="lumped interconnection")


def stacked_uncertainty(uncertainty_per_agent, agents, d: str = "d", v: str = "v") -> StackedUncertainty:
    """The lumped uncertainty of per-agent uncertainties, for :func:`lumped_interconnected`
    (channel ``(d, v)``, the families ``d[i]``, ``v[i]``)."""
    agents = list(agents.agents) if isinstance(agents, CooperativeSystem) else list(agents)
    uncs = _per_agent(uncertainty_per_agent, len(agents))
    blocks = []
    for k, (G, u) in enumerate(zip(agents, uncs), start=1):
        if u.v_group not in G.outputs or u.d_group not in G.inputs:
            raise GroupError(f"stacked_uncertainty: {_label(G, k)} has no channel {u.d_group!r} <- {u.v_group!r}")
        blocks.append((u, G.outputs[u.v_group], G.inputs[u.d_group]))
    return StackedUncertainty(blocks, channel=(d, v))
