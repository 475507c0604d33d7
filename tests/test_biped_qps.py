"""Contact (LIPM), swing (Bezier) and cooperative force QPs: constraints hold at the solutions."""

from __future__ import annotations

import numpy as np
import pytest

from drake_coop.biped.contact_qp import ContactQP
from drake_coop.biped.force_qp import FRICTION_SCALE, friction_margin
from drake_coop.biped.swing_qp import SwingQP, bezier_matrices
from drake_coop.biped.walking import WalkSettings, walk

BOUNDS = {"R": ([-0.1, 0.0], [0.1, 0.25]), "L": ([-0.1, -0.25], [0.1, 0.0])}


def test_contact_qp_continuity_bounds_and_minimized_horizon():
    qp = ContactQP(np.sqrt(9.81 / 0.33), 0.05, 20, 4, 5.0, 2.0, BOUNDS, n_min=3)
    plan = qp.solve([0.01, 0.066, 0.0, 0.0], "R", [0.1, 0.0])
    assert plan.n1 == min(plan.costs, key=lambda n: (plan.costs[n], n))
    assert len(plan.phases[0]) == plan.n1
    end = qp.powers[plan.n1] @ plan.phases[0][0]
    assert np.allclose(end[2:], plan.phases[1][0][2:], atol=1e-5)              # (6.34)
    for p in range(1, 3):
        assert np.allclose((qp.Phi @ plan.phases[p][-1])[2:], plan.phases[p + 1][0][2:], atol=1e-5)
    for p, ph in enumerate(plan.phases):
        lo, hi = BOUNDS["R" if p % 2 == 0 else "L"]
        assert np.all(ph[:, :2] >= np.array(lo) - 1e-5) and np.all(ph[:, :2] <= np.array(hi) + 1e-5)  # (6.35)
    with pytest.raises(ValueError):
        ContactQP(5.0, 0.05, 20, 1, 5.0, 2.0, BOUNDS)


def test_swing_qp_endpoints_and_bounds():
    qp = SwingQP(n_b=6, dt=0.05)
    start, goal = np.array([0.04, -0.33, -0.24]), np.array([-0.01, -0.33, -0.06])
    lo, hi = [-0.1, -0.33, -0.25], [0.1, -0.23, 0.0]
    plan = qp.solve(start, goal, 7, lo, hi)
    assert np.allclose(plan.points[0], start) and np.allclose(plan.points[-1], goal)
    assert np.all(plan.points >= np.array(lo) - 1e-5) and np.all(plan.points <= np.array(hi) + 1e-5)
    assert plan.points[1:-1, 1].max() > -0.33                                  # the foot lifts (n_0)
    B, dB = bezier_matrices(6, 7, 0.3)
    assert np.allclose(B.sum(axis=1), 1.0) and np.allclose(dB.sum(axis=1), 0.0)
    assert np.allclose(plan.velocities, dB @ plan.control_points, atol=1e-9)


@pytest.fixture(scope="module")
def two_steps():
    return walk(WalkSettings(steps=2))


def test_force_qp_friction_pyramid_and_dynamics(two_steps):
    log = two_steps
    assert len(log.phases) == 2
    mu = WalkSettings().mu
    for ph in log.phases:
        F = ph["F"]
        assert np.all(F[:, 1] >= -1e-5)                                        # normal force >= 0
        c = FRICTION_SCALE * mu * F[:, 1]
        assert np.all(np.abs(F[:, 0]) <= c + 1e-5) and np.all(np.abs(F[:, 2]) <= c + 1e-5)   # (6.55)
        assert np.all(np.abs(F[:, 0] + F[:, 2]) <= 2 * c + 1e-5)
        assert np.all(friction_margin(F, mu) >= -1e-5)
        assert ph["dynamics_residual"] < 1e-6                                    # (6.46) at the solution
        # the planned total normal force carries the robot's weight on average (5.92 kg)
        assert 0.7 * 5.92 * 9.81 < F[:, 1].mean() < 1.3 * 5.92 * 9.81


def test_contact_foot_does_not_slip_in_the_inertial_frame(two_steps):
    log = two_steps
    ph = log.phases[0]
    k0 = 0
    k1 = ph["n1"]
    leg = ph["contact"]
    p0 = log.r_B[k0] + log.R_IB[k0] @ log.feet_B[k0][leg]
    p1 = log.r_B[k1] + log.R_IB[k1] @ log.feet_B[k1][leg]
    assert np.linalg.norm(p1 - p0) < 5e-3    # Euler integration of the planned rates over n1 steps


def test_eliminated_force_qp_equals_the_full_program(monkeypatch):
    """The default QP (cooperation and initial state substituted) has the solution of the full program."""
    from drake_coop.biped import force_qp

    calls = []
    orig = force_qp.ForceQP.solve

    def capture(self, terms, x0, u, omega_ref=None, slot=None):
        calls.append((terms, x0, u))
        return orig(self, terms, x0, u, omega_ref, slot)

    monkeypatch.setattr(force_qp.ForceQP, "solve", capture)
    walk(WalkSettings(steps=1))
    terms, x0, u = calls[0]
    red = force_qp.ForceQP(0.05, 0.7).solve(terms, x0, u)
    full = force_qp.ForceQP(0.05, 0.7, eliminate=False).solve(terms, x0, u)
    for name in ("x_B", "x_C", "x_S", "F", "W_C", "W_S", "tau_C", "tau_S"):
        assert np.allclose(getattr(red, name), getattr(full, name), atol=1e-6), name
    assert red.cooperation_residual == 0.0 and full.cooperation_residual < 1e-6
    assert red.dynamics_residual < 1e-6 and full.dynamics_residual < 1e-6
    assert np.allclose(red.x_B[0], x0[0, 0:6]) and np.allclose(full.x_B[0], x0[0, 0:6], atol=1e-6)


def test_walk_with_lateral_capture_and_attitude_feedback():
    """The walk study's planner (n_future 6, capture margin, attitude feedback): every planned phase meets
    the capture condition, the force plans meet the friction pyramid and the dynamics."""
    s = WalkSettings(steps=6, n_future=6, capture_margin=0.04, attitude_tau=0.3)
    log = walk(s)
    assert len(log.phases) == 6, log.stopped
    w0 = np.sqrt(9.81 / 0.32769)          # LIPM height of the initial posture
    for ph in log.phases:
        for p, st in enumerate(ph["contact_plan"][1:], start=1):
            side = 1.0 if (ph["contact"] == "R") == (p % 2 == 0) else -1.0
            assert side * (st[0, 1] + st[0, 3] / w0) >= 0.04 - 1e-3      # capture point beyond the foot
        assert np.all(friction_margin(ph["F"], s.mu) >= -1e-5) and ph["dynamics_residual"] < 1e-6
