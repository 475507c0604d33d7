"""The walking loop of 6.4: contact QP -> swing QP -> cooperative force QP, phase after phase.

Each phase (one step) starts from the current state: the contact foot and the base velocity give
the LIPM state of the contact QP, which minimizes the phase horizon N_1 and places the next
foothold; the swing QP connects the swing foot to it; the nominal trajectories (LIPM base velocity,
contact foot by inverse kinematics, swing foot on the Bezier curve) seed the force QP, whose base
velocities, joint rates and forces are executed for N_1 steps of dt. Like the dissertation's 6.4,
:func:`walk` runs on the planner's own prediction (no physics); :class:`PhasePlanner` is the per-phase
planning step it uses, which :mod:`drake_coop.systems.aslb_walk` runs against the ASLB
MultibodyPlant with the measured state (and :func:`drake_coop.systems.aslb.play_back` plays the
predicted gait back open loop).

Coordinates: body frame F_B (x forward, y up); inertial frame F_I y up. The CoM is taken fixed in
F_B at its value in the initial posture (the dissertation's assumption in 6.3.1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drake_coop.errors import DimensionError
from scipy.linalg import expm

from drake_coop.biped.agents import agent_terms
from drake_coop.biped.contact_qp import ContactQP
from drake_coop.biped.dynamics import GRAVITY, AslbDynamics, base_configuration, skew
from drake_coop.biped.force_qp import ForceQP, ForceWeights, friction_margin
from drake_coop.biped.rotations import matrix_to_quat_xyzw, matrix_to_rotvec
from drake_coop.biped.swing_qp import SwingQP

__all__ = ["WalkSettings", "WalkLog", "PhasePlan", "PhasePlanner", "walk"]

_OTHER = {"R": "L", "L": "R"}
_AGENT = {"R": 2, "L": 3}


@dataclass(frozen=True)
class WalkSettings:
    """Settings of the walking loop; defaults are the dissertation's (6.4) where it gives them.

    ``n_min``: shortest phase (a swing of 0.25 s at dt = 0.05; the dissertation's shortest was 6).
    ``bounds_x`` / ``bounds_z``: contact box of the right leg relative to the CoM (the left one is
    mirrored in z); ``swing_height``: the box's height above the ground for the swing foot; ``mu``:
    friction coefficient (not given in the dissertation); ``n_future``: horizon of the planned
    phases p >= 2 (None: ``n_n``, see :class:`~drake_coop.biped.contact_qp.ContactQP`).

    Ours, beyond the dissertation (None, the default, switches each off; the walk study turns them
    on with ``n_future = 6``: with 1 s future phases no foot can stay in its box while the capture
    point lies outside it):
    ``capture_margin`` [m]: in every planned phase the lateral capture point lies at least this far
    on the stance leg's side of its foot (see ContactQP), so each step turns the sideways motion
    back; ``attitude_tau`` [s]: the force QP's ``q_omega`` term tracks ``-log(R_IB) / tau`` instead
    of 0, so the base attitude that (6.57) leaves free is driven back to level (a tilt of the body
    frame puts a sideways component of gravity into the body-frame LIPM).

    Ours, for the closed loop on the plant (:mod:`drake_coop.systems.aslb_walk`):
    ``lipm_discretization``: ``"euler"`` ((6.31), the default) or ``"exact"`` (``expm(dt A)``);
    ``lipm_friction``: keep the planned contact points inside the friction pyramid (6.55) mapped
    into the LIPM at ``mu`` times ``lipm_friction_margin`` (the normal force dips to ~0.7 m g after a
    touchdown, when the lateral force is largest); ``recovery_min``: after a push, the shortest recovery step instead of
    no plan (None: off); ``yaw_tau``: time constant of the force QP's heading term (default
    ``attitude_tau``); ``qp_backend``: ``"workspace"`` (persistent OSQP workspaces) or ``"drake"``.
    """

    dt: float = 0.05
    n_n: int = 20
    n_p: int = 4
    q_s: float = 5.0
    q_p: float = 2.0
    q_0: float = 12.5
    q_f: float = 12.5
    q_t: float = 30.0
    q_u: float = 100.0
    q_w: float = 5.0
    u_ref: tuple = (0.1, 0.0, 0.0)
    steps: int = 10
    n_min: int = 5
    n_b: int = 6
    mu: float = 0.7
    bounds_x: tuple = (-0.10, 0.10)
    bounds_z: tuple = (0.0, 0.25)
    swing_height: float = 0.10
    second_term: str = "position"
    n_future: int | None = None
    attitude_tau: float | None = None
    capture_margin: float | None = None
    lipm_discretization: str = "euler"
    lipm_friction: bool = False
    lipm_friction_margin: float = 1.0
    recovery_min: int | None = None
    qp_backend: str = "workspace"
    yaw_tau: float | None = None
    weights: ForceWeights = field(default_factory=ForceWeights)


@dataclass
class WalkLog:
    """Everything the loop computed, per phase (lists) and per executed time step (arrays)."""

    phases: list = field(default_factory=list)
    t: list = field(default_factory=list)
    u_B: list = field(default_factory=list)
    w_B: list = field(default_factory=list)
    r_B: list = field(default_factory=list)
    R_IB: list = field(default_factory=list)
    feet_B: list = field(default_factory=list)
    joints: list = field(default_factory=list)
    joint_rates: list = field(default_factory=list)
    torques: list = field(default_factory=list)
    contact: list = field(default_factory=list)
    qp_ms: dict = field(default_factory=lambda: {"contact": [], "swing": [], "force": [], "contact_per_solve": [],
                                                 "force_cpu": []})
    stopped: str = ""


def _bounds(s: WalkSettings, leg: str):
    sign = 1.0 if leg == "R" else -1.0
    z = sorted([sign * s.bounds_z[0], sign * s.bounds_z[1]])
    return np.array([s.bounds_x[0], z[0]]), np.array([s.bounds_x[1], z[1]])


@dataclass
class PhasePlan:
    """One phase (step) as planned from a state: the three QPs' results and the nominal trajectories.

    ``r_c``, ``r_s`` (N, 3): contact and swing foot in F_B per sample (N = n1 + 1); ``th_c``, ``th_s``
    (N, 3): their actuated joints (inverse kinematics); ``nominal`` (N, 24): the force QP's nominal
    states; ``terms``: the agents' terms per sample; ``fplan``: the force QP's solution.
    """

    contact: str
    swing: str
    n1: int
    cplan: object
    splan: object
    fplan: object
    nominal: np.ndarray
    terms: list
    r_c: np.ndarray
    r_s: np.ndarray
    th_c: np.ndarray
    th_s: np.ndarray
    omega_ref: np.ndarray | None
    com: np.ndarray | None = None
    u_ref: np.ndarray | None = None
    heading: tuple | None = None


class PhasePlanner:
    """The three QPs of 6.3 and the nominal trajectories between them, for one phase at a time.

    :func:`walk` calls :meth:`plan` with its own prediction of the state; the physics closed loop
    (:mod:`drake_coop.systems.aslb_walk`) calls it, and :meth:`replan_force`, with the state
    measured on the MultibodyPlant.
    """

    def __init__(self, settings: WalkSettings | None = None, dyn: AslbDynamics | None = None):
        s = WalkSettings() if settings is None else settings
        self.s = s
        self.dyn = AslbDynamics() if dyn is None else dyn
        q = self.dyn.default_configuration()
        #: actuated joints of the initial posture (6.4)
        self.th0 = {leg: q[leg].copy() for leg in "RL"}
        #: CoM in F_B (fixed, 6.3.1) and the ground height in F_B
        self.com = self.dyn.com_in_base(q)
        self.ground_y = self.dyn.legs["R"].fk(self.th0["R"])[1]
        self.h = self.com[1] - self.ground_y
        self.omega0 = np.sqrt(GRAVITY / self.h)
        self.cqp = ContactQP(self.omega0, s.dt, s.n_n, s.n_p, s.q_s, s.q_p, {leg: _bounds(s, leg) for leg in "RL"},
                             n_min=s.n_min, second_term=s.second_term, n_future=s.n_future,
                             capture_margin=s.capture_margin, discretization=s.lipm_discretization,
                             friction=s.mu * s.lipm_friction_margin if s.lipm_friction else None,
                             recovery_min=s.recovery_min,
                             backend=s.qp_backend)
        self.sqp = SwingQP(s.n_b, s.dt, s.q_0, s.q_f, s.q_t, backend=s.qp_backend)
        self.fqp = ForceQP(s.dt, s.mu, s.weights, backend=s.qp_backend)
        self.u_ref = np.asarray(s.u_ref, float)

    def plan(self, contact: str, th: dict, v_B, w_B, r_B, R_IB, lipm_state=None, com=None, u_ref=None,
             heading=None) -> PhasePlan:
        """Plan the phase with ``contact`` in stance from the state (joints ``th`` per leg, base
        velocity ``v_B``, ``w_B`` in F_B, pose ``r_B``, ``R_IB`` in F_I).

        ``lipm_state``: the contact QP's initial state ``[dr_x, dr_z, dr_x_dot, dr_z_dot]`` if not
        the default (contact foot relative to the CoM in F_B, ``-v_B``); ``com``: the CoM in F_B
        the plan is made about (default: the fixed one of the initial posture); ``u_ref``: the
        body-frame velocity reference of this phase (default ``settings.u_ref``); ``heading``:
        ``(psi_ref, psi_dot_ref)``, the heading the force QP's yaw term tracks (default: the
        attitude term alone, which drives the whole rotation, yaw included, to the identity).

        Raises
        ------
        InfeasibleError, KinematicsError
        """
        s, dyn, ground_y = self.s, self.dyn, self.ground_y
        com = self.com if com is None else np.asarray(com, float)
        v_B, w_B = np.asarray(v_B, float), np.asarray(w_B, float)
        swing = _OTHER[contact]
        kc, ks = dyn.legs[contact], dyn.legs[swing]
        rc, rs = kc.fk(th[contact]), ks.fk(th[swing])
        x0 = np.r_[rc[[0, 2]] - com[[0, 2]], -v_B[[0, 2]]] if lipm_state is None else np.asarray(lipm_state, float)
        u_ref = self.u_ref if u_ref is None else np.asarray(u_ref, float)
        cplan = self.cqp.solve(x0, contact, u_ref[[0, 2]])
        n1 = cplan.n1
        lo, hi = _bounds(s, swing)
        goal = np.array([cplan.next_foothold[0], ground_y - com[1], cplan.next_foothold[1]])
        splan = self.sqp.solve(rs - com, goal, n1 + 1, [lo[0], ground_y - com[1], lo[1]],
                               [hi[0], ground_y - com[1] + s.swing_height, hi[1]])
        # nominal trajectories of the N = n1 + 1 samples
        lipm = np.vstack([cplan.phases[0], self.cqp.powers[n1] @ x0])
        if cplan.relaxed:   # a recovery phase: its contact trajectory may leave the box; keep the nominal in it
            lo_c, hi_c = self.cqp.bounds[contact]
            lipm[1:, 0:2] = np.clip(lipm[1:, 0:2], lo_c, hi_c)
        nominal, terms, r_c, r_s, th_c, th_s = [], [], [], [], [], []
        for k in range(n1 + 1):
            vB = np.array([-lipm[k, 2], 0.0, -lipm[k, 3]])
            rck = np.array([lipm[k, 0] + com[0], rc[1], lipm[k, 1] + com[2]]) if k else rc
            tc = kc.ik(rck) if k else np.asarray(th[contact], float)
            rsk = splan.points[k] + com if k else rs
            ts = ks.ik(rsk) if k else np.asarray(th[swing], float)
            dtc = np.linalg.solve(kc.jacobian(tc), -vB)
            dts = np.linalg.solve(ks.jacobian(ts), splan.velocities[k])
            if k == 0:
                vB, wB = v_B, w_B
                dtc = np.linalg.solve(kc.jacobian(tc), -(vB + np.cross(wB, rc)))
            else:
                wB = np.zeros(3)
            base = np.r_[vB, wB]
            nominal.append(np.r_[base, base, dtc, base, dts])
            qk = {"base": base_configuration(r_B, _quat(R_IB)), contact: tc, swing: ts}
            terms.append((agent_terms(dyn, 1, qk, base), agent_terms(dyn, _AGENT[contact], qk, np.r_[base, dtc]),
                          agent_terms(dyn, _AGENT[swing], qk, np.r_[base, dts])))
            r_c.append(rck), r_s.append(rsk), th_c.append(tc), th_s.append(ts)
        wref = self.omega_ref(R_IB, heading)
        nominal = np.array(nominal)
        fplan = self.fqp.solve(terms, nominal, u_ref[[0, 2]], wref, slot=contact)
        return PhasePlan(contact, swing, n1, cplan, splan, fplan, nominal, terms, np.array(r_c), np.array(r_s),
                         np.array(th_c), np.array(th_s), wref, com, u_ref, heading)

    def omega_ref(self, R_IB, heading=None):
        """Reference of the force QP's base angular velocity (F_B) at the attitude ``R_IB``.

        ``-log(R_IB) / attitude_tau`` without a heading; with ``heading = (psi_ref, psi_dot_ref)``
        the tilt part ``-log(R_tilt) / attitude_tau`` plus, about the body y axis,
        ``psi_dot_ref - (psi - psi_ref) / yaw_tau`` (``settings.yaw_tau``, default attitude_tau).
        None when ``attitude_tau`` is None and no heading is given.
        """
        s = self.s
        if heading is None:
            return None if s.attitude_tau is None else -_rotvec(R_IB) / s.attitude_tau
        from drake_coop.biped.heading import wrap_angle

        R_IB = np.asarray(R_IB, float)
        psi = float(np.arctan2(-R_IB[2, 0], R_IB[0, 0]))
        c, sn = np.cos(psi), np.sin(psi)
        R_tilt = np.array([[c, 0.0, -sn], [0.0, 1.0, 0.0], [sn, 0.0, c]]) @ R_IB
        tau = s.attitude_tau if s.attitude_tau is not None else 0.3
        tau_yaw = s.yaw_tau if s.yaw_tau is not None else tau
        w = -_rotvec(R_tilt) / tau if s.attitude_tau is not None else np.zeros(3)
        w[1] += float(heading[1]) - wrap_angle(psi - float(heading[0])) / tau_yaw
        return w

    def replan_foothold(self, plan: PhasePlan, k: int, lipm_state, u_ref=None) -> np.ndarray:
        """The next foothold (x, z relative to the CoM, level F_B) replanned at sample ``k`` of ``plan``
        from a measured LIPM state, the rest of the phase (``n1 - k`` samples) kept (ours).

        Raises
        ------
        InfeasibleError
        """
        if not 1 <= k <= plan.n1 - 1:
            raise DimensionError(f"replan_foothold: sample k must be in [1, {plan.n1 - 1}], got {k}")
        u = (self.u_ref if plan.u_ref is None else plan.u_ref) if u_ref is None else np.asarray(u_ref, float)
        return self.cqp.solve(lipm_state, plan.contact, u[[0, 2]], n1=plan.n1 - k).next_foothold

    def replan_force(self, plan: PhasePlan, k: int, th: dict, th_dot: dict, v_B, w_B, r_B, R_IB):
        """Re-solve the force QP over the rest of ``plan`` (samples k..n1) from a measured state.

        The first sample's state (base velocity, joint rates of both legs) and agent terms are the
        measured ones; the later samples keep the phase plan's nominal trajectories. Needs
        ``k <= n1 - 1`` (a horizon of at least 2 samples).
        """
        if not 0 <= k <= plan.n1 - 1:
            raise DimensionError(f"replan_force: sample k must be in [0, {plan.n1 - 1}], got {k}")
        dyn, c, sw = self.dyn, plan.contact, plan.swing
        base = np.r_[np.asarray(v_B, float), np.asarray(w_B, float)]
        dtc, dts = np.asarray(th_dot[c], float), np.asarray(th_dot[sw], float)
        nominal = plan.nominal[k:].copy()
        nominal[0] = np.r_[base, base, dtc, base, dts]
        qk = {"base": base_configuration(r_B, _quat(R_IB)), c: np.asarray(th[c], float), sw: np.asarray(th[sw], float)}
        terms = [(agent_terms(dyn, 1, qk, base), agent_terms(dyn, _AGENT[c], qk, np.r_[base, dtc]),
                  agent_terms(dyn, _AGENT[sw], qk, np.r_[base, dts]))] + list(plan.terms[k + 1:])
        u_ref = self.u_ref if plan.u_ref is None else plan.u_ref
        return self.fqp.solve(terms, nominal, u_ref[[0, 2]], self.omega_ref(R_IB, plan.heading), slot=c)


def walk(settings: WalkSettings | None = None, dyn: AslbDynamics | None = None, progress=None) -> WalkLog:
    """Run the walking loop for ``settings.steps`` phases from the dissertation's initial state.

    The loop stops early (``log.stopped`` says why) when a QP is infeasible or a foot leaves the
    workspace; the phases planned until then are kept.
    """
    from drake_coop.biped.kinematics import KinematicsError
    from drake_coop.errors import InfeasibleError

    s = WalkSettings() if settings is None else settings
    planner = PhasePlanner(s, dyn)
    dyn = planner.dyn
    th = {leg: planner.th0[leg].copy() for leg in "RL"}
    v_B, w_B = np.zeros(3), np.zeros(3)
    r_B, R_IB = np.zeros(3), np.eye(3)
    contact, t = "R", 0.0
    log = WalkLog()
    log.t.append(t), log.u_B.append(v_B.copy()), log.w_B.append(w_B.copy()), log.r_B.append(r_B.copy())
    log.R_IB.append(R_IB.copy()), log.contact.append(contact)
    log.feet_B.append({leg: dyn.legs[leg].fk(th[leg]) for leg in "RL"})
    log.joints.append({leg: dyn.legs[leg].full(th[leg]) for leg in "RL"})
    for step in range(s.steps):
        swing = _OTHER[contact]
        try:
            pp = planner.plan(contact, th, v_B, w_B, r_B, R_IB)
        except (InfeasibleError, KinematicsError) as exc:
            log.stopped = f"phase {step + 1}: {exc}"
            break
        cplan, splan, fplan, n1 = pp.cplan, pp.splan, pp.fplan, pp.n1
        log.qp_ms["contact"].append(cplan.solve_ms)     # all N_1 candidates of this replan
        log.qp_ms["contact_per_solve"].append(cplan.solve_ms / max(cplan.n_solves, 1))
        log.qp_ms["swing"].append(splan.solve_ms)
        log.qp_ms["force"].append(fplan.solve_ms)
        log.qp_ms["force_cpu"].append(fplan.solve_cpu_ms)     # CPU time: the wall time less waiting for a core
        margin = friction_margin(fplan.F, s.mu)
        log.phases.append(dict(step=step + 1, contact=contact, n1=n1, contact_plan=cplan.phases, costs=cplan.costs,
                               foothold=cplan.next_foothold, swing=splan.points, swing_control=splan.control_points,
                               F=fplan.F, F0=fplan.F0, x_B=fplan.x_B, tau_C=fplan.tau_C, tau_S=fplan.tau_S,
                               min_friction_margin=float(margin.min()), dynamics_residual=fplan.dynamics_residual,
                               contact_solves=cplan.n_solves, contact_ms_total=cplan.solve_ms, t0=t))
        # execute the force plan for n1 steps
        for k in range(n1):
            th[contact] = th[contact] + s.dt * fplan.x_C[k, 6:9]
            th[swing] = th[swing] + s.dt * fplan.x_S[k, 6:9]
            r_B = r_B + s.dt * R_IB @ fplan.x_B[k, 0:3]
            R_IB = R_IB @ expm(skew(fplan.x_B[k, 3:6]) * s.dt)
            t += s.dt
            v_B, w_B = fplan.x_B[k + 1, 0:3].copy(), fplan.x_B[k + 1, 3:6].copy()
            try:
                feet = {leg: dyn.legs[leg].fk(th[leg]) for leg in "RL"}
                joints = {leg: dyn.legs[leg].full(th[leg]) for leg in "RL"}
            except KinematicsError as exc:
                log.stopped = f"phase {step + 1}, t = {t:.2f} s: {exc}"
                return log
            log.t.append(t), log.u_B.append(v_B), log.w_B.append(w_B), log.r_B.append(r_B.copy())
            log.R_IB.append(R_IB.copy()), log.feet_B.append(feet), log.joints.append(joints)
            log.joint_rates.append({contact: fplan.x_C[k, 6:9], swing: fplan.x_S[k, 6:9]})
            log.torques.append({contact: fplan.tau_C[k], swing: fplan.tau_S[k], "F": fplan.F[k]})
            log.contact.append(contact)
        if progress is not None:
            progress(step + 1)
        contact = swing
    return log


_quat = matrix_to_quat_xyzw
_rotvec = matrix_to_rotvec
