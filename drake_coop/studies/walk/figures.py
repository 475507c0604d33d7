"""Figures of the walk studies: the planner's (like Figs. 6.10-6.15), the closed loop's, the sweep's.

Every figure uses matplotlib's constrained layout, one quantity per axes (no twin axes), so axis
labels, tick labels and titles do not overlap; :func:`label_overlaps` checks that on the drawn
figure (the tests run it on every figure of the studies).
"""

from __future__ import annotations

import numpy as np

__all__ = ["planner_figures", "closed_loop_figure", "label_overlaps"]


def _figure(width: float, height: float):
    from drake_coop.report import new_figure

    fig = new_figure(width, height)
    fig.set_layout_engine("constrained")
    return fig


def planner_figures(log, command_mps: float, phys=None) -> dict:
    """Figs. 6.10-6.15 of the planner's own walk (``log``: a WalkLog), with the physics path beside."""
    figs = {}
    fig = _figure(9, 4)
    for i, ph in enumerate(log.phases[:2]):
        ax = fig.add_subplot(1, 2, i + 1)
        c = ph["contact_plan"]
        ax.plot(c[0][:, 0], c[0][:, 1], "b.-", label=f"contact ({ph['contact']}), N1 = {ph['n1']}")
        for p in c[1:]:
            ax.plot(p[:, 0], p[:, 1], "b:", lw=0.8)
        ax.plot(ph["swing"][:, 0], ph["swing"][:, 2], "r.--", label="swing (Bezier)")
        ax.plot([0], [0], "ko", mfc="none", ms=10, label="CoM")
        ax.set_xlabel("x rel. CoM [m]"), ax.set_ylabel("z rel. CoM [m]"), ax.set_title(f"step {ph['step']} (Figs. 6.10/6.12)")
        ax.legend(fontsize=7), ax.grid(alpha=0.3)
    figs["contact_swing_steps"] = fig
    fig = _figure(9, 4)
    for i, ph in enumerate(log.phases[:2]):
        ax = fig.add_subplot(1, 2, i + 1)
        for j, (nm, col) in enumerate(zip("xyz", ("C0", "C1", "C2"))):
            ax.plot(ph["F0"][:, j], "--", color=col, label=f"0F_{nm}")
            ax.plot(ph["F"][:, j], "-", color=col, label=f"optF_{nm}")
        ax.set_xlabel("k"), ax.set_ylabel("F_C in F_B [N]"), ax.set_title(f"step {ph['step']} (Figs. 6.11/6.13)")
        ax.legend(fontsize=7, ncol=2), ax.grid(alpha=0.3)
    figs["contact_forces"] = fig
    fig = _figure(6.4, 4)
    ax = fig.add_subplot(111)
    u = np.array(log.u_B)
    ax.plot(log.t, u[:, 0], label="u_B,x"), ax.plot(log.t, u[:, 2], label="u_B,z"), ax.plot(log.t, u[:, 1], label="u_B,y")
    ax.axhline(command_mps, color="k", ls=":", label="command")
    ax.set_xlabel("t [s]"), ax.set_ylabel("body velocity [m/s]"), ax.set_title("u_B (Fig. 6.14)"), ax.legend(), ax.grid(alpha=0.3)
    figs["u_B"] = fig
    fig = _figure(6.4, 4)
    ax = fig.add_subplot(111)
    r = np.array(log.r_B)
    ax.plot(r[:, 0], r[:, 2], "k-", label="planned r_B")
    for leg, col in (("R", "b"), ("L", "r")):
        f = np.array([rb + R @ fb[leg] for rb, R, fb in zip(log.r_B, log.R_IB, log.feet_B)])
        ax.plot(f[:, 0], f[:, 2], ".", color=col, ms=3, label=f"foot {leg}")
    if phys is not None and len(phys["base_position_I"]):
        ax.plot(phys["base_position_I"][:, 0], phys["base_position_I"][:, 2], "g-", label="physics r_B")
    ax.set_xlabel("x_I [m]"), ax.set_ylabel("z_I [m]"), ax.set_title("r_B in F_I (Fig. 6.15)"), ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    figs["r_B_inertial"] = fig
    return figs


def closed_loop_figure(phys: dict, command_mps: float):
    """The closed loop on the plant: base height, tilt and heading error, normal forces, speed, path."""
    t = np.asarray(phys["t"])
    r = np.asarray(phys["base_position_I"])
    fig = _figure(11, 7.5)
    axs = fig.subplots(3, 2)
    ax = axs[0, 0]
    ax.plot(t, r[:, 1], "k-", lw=0.9)
    ax.set_ylabel("base height [m]"), ax.set_title("physics: base height"), ax.grid(alpha=0.3)
    ax = axs[0, 1]
    ax.plot(t, phys["tilt_deg"], "m-", lw=0.8, label="tilt")
    if "yaw_rad" in phys and len(phys["yaw_rad"]):
        err = np.degrees((np.asarray(phys["yaw_rad"]) - np.asarray(phys["psi_ref_rad"]) + np.pi) % (2 * np.pi) - np.pi)
        ax.plot(t, err, "c-", lw=0.8, label="heading error")
    ax.set_ylabel("angle [deg]"), ax.set_title("physics: tilt and heading error"), ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax = axs[1, 0]
    for leg, col in (("R", "b"), ("L", "r")):
        ax.plot(t, phys["normal_force_N"][leg], color=col, lw=0.7, label=f"foot {leg}")
    ax.set_ylabel("normal force [N]"), ax.set_title("physics: contact forces"), ax.legend(fontsize=8), ax.grid(alpha=0.3)
    ax = axs[1, 1]
    if len(t) > 1:
        k = max(1, int(round(0.25 / max(t[1] - t[0], 1e-9))))            # one step of 0.25 s
        v = (r[k:, 0] - r[:-k, 0]) / (t[k:] - t[:-k])
        ax.plot(t[k:], v, "g-", lw=0.9, label="F_I x, mean over 0.25 s")
    ax.axhline(command_mps, color="k", ls=":", label="command")
    ax.set_ylabel("velocity [m/s]"), ax.set_title("physics: forward velocity"), ax.legend(fontsize=8), ax.grid(alpha=0.3)
    ax = axs[2, 0]
    ax.plot(t, 1e3 * np.asarray(phys.get("cross_track_m", np.zeros_like(t))), "k-", lw=0.9)
    ax.set_xlabel("t [s]"), ax.set_ylabel("cross-track error [mm]"), ax.set_title("physics: distance from the path")
    ax.grid(alpha=0.3)
    ax = axs[2, 1]
    ax.plot(r[:, 0], r[:, 2], "g-", lw=0.9, label="base")
    ax.set_xlabel("x_I [m]"), ax.set_ylabel("z_I [m]"), ax.set_title("physics: path"), ax.axis("equal"), ax.grid(alpha=0.3)
    for a in axs[:2].ravel():
        a.set_xlabel("t [s]")
    return fig


def label_overlaps(fig) -> list:
    """Pairs of overlapping texts (axis labels, titles, tick labels of different axes) on the drawn
    figure: a list of ``(text_a, text_b)``; empty when the figure reads cleanly. Tick labels of one
    axes are not compared with each other."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    boxes = []          # (axes index, is tick, text, extent)
    for i, ax in enumerate(fig.axes):
        for it in (ax.xaxis.label, ax.yaxis.label, ax.title):
            if it.get_visible() and it.get_text():
                boxes.append((i, False, it.get_text(), it.get_window_extent(renderer)))
        boxes += [(i, True, t.get_text(), t.get_window_extent(renderer)) for t in _drawn_ticks(ax)]
    out = []
    for a in range(len(boxes)):
        ia, ta_tick, ta, ba = boxes[a]
        for b in range(a + 1, len(boxes)):
            ib, tb_tick, tb, bb = boxes[b]
            if ia == ib and ta_tick and tb_tick:
                continue
            if ba.width > 0 and bb.width > 0 and ba.overlaps(bb):
                out.append((ta, tb))
    return out


def _drawn_ticks(ax) -> list:
    """Tick labels drawn inside the axis' view interval (matplotlib keeps labels of ticks outside it)."""
    out = []
    for axis, i in ((ax.xaxis, 0), (ax.yaxis, 1)):
        lo, hi = sorted(axis.get_view_interval())
        eps = 1e-9 * max(1.0, abs(hi - lo))
        out += [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text()
                and lo - eps <= t.get_position()[i] <= hi + eps]
    return out
