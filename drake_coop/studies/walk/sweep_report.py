"""Summary and figures of the walk sweep (:mod:`drake_coop.studies.walk.sweep`): the answers to issue 19.

:func:`sweep_summary` reads the runs' records and answers, per question: the speed error per
command, falls and foot slip per friction coefficient, pushes recovered (the grid's and the
ladder's largest impulse per direction), the heading error and lateral drift, the largest turning
rate reached and what stops the next one, and the gains verified. :func:`sweep_figures` draws them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sweep_summary", "sweep_figures", "largest_recovered"]

#: a turning rate counts as reached when its run completes and the measured mean yaw rate is
#: within this fraction of the command
TURN_TOLERANCE = 0.1


def largest_recovered(runs: list, direction: str) -> float | None:
    """The largest ladder impulse of ``direction`` such that it and every smaller one were recovered."""
    lad = sorted((r for r in runs if r["kind"] == "push_ladder" and r["push_direction"] == direction),
                 key=lambda r: r["push_Ns"])
    best = None
    for r in lad:
        if not r["completed"]:
            break
        best = r["push_Ns"]
    return best


def _worst(values):
    vals = [v for v in values if v is not None]
    return float(max(vals, key=abs)) if vals else None


def sweep_summary(sc, runs: list) -> tuple[dict, dict]:
    """``(summary for index.html, answers for results.json)``."""
    grid = [r for r in runs if r["kind"] == "grid"]
    still = [r for r in grid if not r["push_Ns"]]
    ans = {"runs": len(runs), "falls": sum(r["fell"] for r in runs),
           "not_completed": [r["run_id"] for r in runs if not r["completed"]]}
    ans["speed"] = {f"{v:g}": {"worst_velocity_error_pct_unpushed": _worst([r["velocity_error_pct"] for r in still
                                                                             if r["command_mps"] == v]),
                               "worst_velocity_error_pct_all": _worst([r["velocity_error_pct"] for r in grid
                                                                       if r["command_mps"] == v])}
                    for v in sc.commands_mps}
    ans["friction"] = {f"{m:g}": {"runs": sum(r["mu"] == m for r in grid),
                                  "completed": sum(r["completed"] for r in grid if r["mu"] == m),
                                  "max_foot_slip_m": _worst([r["max_foot_slip_m"] for r in grid if r["mu"] == m]),
                                  "max_friction_ratio": _worst([r["max_friction_ratio"] for r in grid if r["mu"] == m])}
                       for m in sc.mu}
    pushed = [r for r in grid if r["push_Ns"]]
    ans["pushes"] = {"grid_pushed_runs": len(pushed), "grid_pushed_completed": sum(r["completed"] for r in pushed),
                     "largest_recovered_N_s": {d: largest_recovered(runs, d) for d in sc.push_ladder.directions},
                     "ladder_N_s": list(sc.push_ladder.impulses_N_s)}
    ans["heading"] = {"worst_heading_error_deg_unpushed": _worst([r["heading_error_deg"] for r in still]),
                      "worst_heading_error_after_start_deg_unpushed": _worst([r["heading_error_after_start_deg"]
                                                                             for r in still]),
                      "worst_lateral_drift_m_per_step_unpushed": _worst([r["lateral_drift_m_per_step"] for r in still]),
                      "worst_heading_error_deg_pushed": _worst([r["heading_error_deg"] for r in pushed]),
                      "worst_lateral_drift_m_per_step_pushed": _worst([r["lateral_drift_m_per_step"] for r in pushed])}
    turns = sorted((r for r in runs if r["kind"] == "turn"), key=lambda r: r["yaw_rate_cmd_radps"])
    reached, why = None, None
    for r in turns:
        ok = r["completed"] and abs(r["yaw_rate_radps"] - r["yaw_rate_cmd_radps"]) <= TURN_TOLERANCE * r["yaw_rate_cmd_radps"]
        if ok:
            reached = r["yaw_rate_cmd_radps"]
            continue
        if r["fell"]:
            why = f"{r['yaw_rate_cmd_radps']:g} rad/s: fell after {r['steps_walked']} steps"
        elif r["planner_stopped"]:
            why = f"{r['yaw_rate_cmd_radps']:g} rad/s: the planner stopped ({r['planner_stopped'][:120]})"
        else:
            why = (f"{r['yaw_rate_cmd_radps']:g} rad/s: reached {r['yaw_rate_radps']:.3f} rad/s, the yaw servo at its "
                   f"limit {100 * r['yaw_servo_saturated_fraction']:.0f} % of the time")
        break
    ans["turning"] = {"largest_rate_reached_radps": reached, "first_rate_not_reached": why,
                      "runs": [{k: r[k] for k in ("yaw_rate_cmd_radps", "yaw_rate_radps", "completed", "heading_error_deg",
                                                  "yaw_servo_saturated_fraction", "max_cross_track_m")} for r in turns]}
    gains = [r for r in runs if r["kind"] == "gain"] + [r for r in grid if r["kp"] != sc.physics.kp]
    ans["gains"] = {"checked": len(gains), "completed": sum(r["completed"] for r in gains),
                    "kp_values": sorted({r["kp"] for r in grid}),
                    "other": [{"gain": r["gain"], "completed": r["completed"], "velocity_error_pct": r["velocity_error_pct"]}
                              for r in runs if r["kind"] == "gain"]}
    summary = {"runs (falls)": f"{ans['runs']} ({ans['falls']})",
               "runs not completed": len(ans["not_completed"]),
               **{f"worst speed error at {v} m/s, unpushed / all [%]": [a["worst_velocity_error_pct_unpushed"],
                                                                       a["worst_velocity_error_pct_all"]]
                  for v, a in ans["speed"].items()},
               **{f"mu = {m}: completed / runs, max foot slip [m]": [a["completed"], a["runs"], a["max_foot_slip_m"]]
                  for m, a in ans["friction"].items()},
               "pushed grid runs completed": f"{ans['pushes']['grid_pushed_completed']} / {ans['pushes']['grid_pushed_runs']}",
               **{f"largest impulse recovered, {d} [N s]": v for d, v in ans["pushes"]["largest_recovered_N_s"].items()},
               "worst heading error, unpushed: whole walk / after the first second [deg]":
                   [ans["heading"]["worst_heading_error_deg_unpushed"],
                    ans["heading"]["worst_heading_error_after_start_deg_unpushed"]],
               "worst lateral drift, unpushed [m/step]": ans["heading"]["worst_lateral_drift_m_per_step_unpushed"],
               "largest turning rate reached [rad/s]": reached, "next turning rate": why or "-",
               "gain runs completed": f"{ans['gains']['completed']} / {ans['gains']['checked']}"}
    return summary, ans


def sweep_figures(runs: list) -> dict:
    """Speed, heading, drift and slip of the grid; the push ladder; the turning sweep."""
    from drake_coop.report import new_figure

    figs = {}
    grid = [r for r in runs if r["kind"] == "grid"]
    if grid:
        fig = new_figure(11, 7)
        fig.set_layout_engine("constrained")
        axs = fig.subplots(2, 2)
        marks = {"none": "o", "forward": "^", "lateral": "s"}
        cmds = sorted({r["command_mps"] for r in grid})
        panels = (("velocity_error_pct", "speed error, 2nd half [%]", 1.0), ("heading_error_deg", "largest heading error [deg]", 1.0),
                  ("lateral_drift_m_per_step", "lateral drift, 2nd half [mm/step]", 1e3),
                  ("max_foot_slip_m", "largest foot slip [mm]", 1e3))
        for ax, (key, label, scale) in zip(axs.ravel(), panels):
            for i, v in enumerate(cmds):
                for d, mk in marks.items():
                    sel = [r for r in grid if r["command_mps"] == v and r["push_direction"] == d]
                    if sel:
                        x = [r["mu"] + 0.012 * (i - 1) for r in sel]
                        y = [scale * (r[key] or 0.0) for r in sel]
                        ax.plot(x, y, mk, color=f"C{i}", ms=5, mfc="none" if d != "none" else f"C{i}",
                                label=f"{v:g} m/s, push {d}")
            ax.set_xlabel("friction coefficient mu"), ax.set_ylabel(label), ax.grid(alpha=0.3)
        axs[0, 0].axhspan(-5, 5, color="g", alpha=0.08)
        axs[0, 0].legend(fontsize=6, ncol=3)
        figs["sweep_grid"] = fig
    lad = [r for r in runs if r["kind"] == "push_ladder"]
    if lad:
        fig = new_figure(7, 4)
        fig.set_layout_engine("constrained")
        ax = fig.add_subplot(111)
        dirs = sorted({r["push_direction"] for r in lad})
        for i, d in enumerate(dirs):
            sel = sorted((r for r in lad if r["push_direction"] == d), key=lambda r: r["push_Ns"])
            ax.plot([r["push_Ns"] for r in sel], [i + (0.0 if r["completed"] else 0.0) for r in sel], "-", color="0.8")
            for r in sel:
                ax.plot(r["push_Ns"], i, "o" if r["completed"] else "x", color="g" if r["completed"] else "r", ms=8)
        ax.set_yticks(range(len(dirs)), dirs)
        ax.set_xlabel("impulse at the base, mid-stance [N s]"), ax.set_title("push ladder: o recovered, x not")
        ax.grid(alpha=0.3)
        figs["sweep_push_ladder"] = fig
    turns = sorted((r for r in runs if r["kind"] == "turn"), key=lambda r: r["yaw_rate_cmd_radps"])
    if turns:
        fig = new_figure(10, 4)
        fig.set_layout_engine("constrained")
        axs = fig.subplots(1, 2)
        w = np.array([r["yaw_rate_cmd_radps"] for r in turns])
        axs[0].plot(w, w, "k:", label="command")
        axs[0].plot(w, [r["yaw_rate_radps"] for r in turns], "o-", label="measured (2nd half)")
        for r in turns:
            if not r["completed"]:
                axs[0].plot(r["yaw_rate_cmd_radps"], r["yaw_rate_radps"], "rx", ms=10)
        axs[0].set_xlabel("commanded yaw rate [rad/s]"), axs[0].set_ylabel("yaw rate [rad/s]"), axs[0].legend(fontsize=8)
        axs[0].grid(alpha=0.3)
        axs[1].plot(w, [r["heading_error_deg"] for r in turns], "o-")
        axs[1].set_xlabel("commanded yaw rate [rad/s]"), axs[1].set_ylabel("largest heading error [deg]")
        axs[1].grid(alpha=0.3)
        figs["sweep_turning"] = fig
    return figs
