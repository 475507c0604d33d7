"""Drake runs of the Table 2.4 controllers (``drake-coop nested table-2.4``, Figs. 2.10-2.13).

After the syntheses, :func:`simulate_table_rows` simulates K_nom and K_rob of every requested
(row, method) entry of the checkpoint with :func:`drake_coop.systems.nested_flight.simulate_nested_flight`:
N F-16 agents following the scenario's Mach schedule, the single-agent controller inside each,
the cooperative controller(s), the delays (2.56) on the edges and the leader's unit step. Per
entry: one figure (alpha of every vehicle, K_nom dashed and K_rob solid, the reference W_ref r0,
and the elevator command) and step metrics per vehicle.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["simulate_table_rows", "summary_line", "FIGURES"]

#: The dissertation's figure of each simulated (row, method).
FIGURES = {(4, "lumped"): "Fig. 2.10", (4, "distributed"): "Fig. 2.11", (2, "distributed"): "Fig. 2.12",
           (6, "distributed"): "Fig. 2.13"}


def _inner(Ks, machs):
    """The single-agent controller: LTI for one design Mach, else the Mach grid of the points."""
    from drake_coop.linear.lpv import GridLPV, Parameter

    if len(machs) == 1:
        return Ks[0]
    return GridLPV([Parameter("M", tuple(float(m) for m in machs))], {(float(m),): K for m, K in zip(machs, Ks)})


def _metrics(run) -> dict:
    from drake_coop.systems.nested_flight import step_metrics

    r0 = run.info["r0"]
    A = np.asarray(run.info["adjacency"])
    vehicles = []
    for i in range(run.alpha.shape[0]):
        m = step_metrics(run.t, run.alpha[i], final=r0)
        moved = np.flatnonzero(np.abs(run.received[i]) > 0)
        m["receives"] = bool(np.any(A[i] != 0))
        # when the first signal of a neighbour reached vehicle i (None: it receives none)
        m["first_received_s"] = float(run.t[moved[0]]) if moved.size else None
        m["delay_s"] = run.info["delays_s"][i]
        vehicles.append(m)
    return {"vehicles": vehicles, "max_abs_elevator_rad": float(np.abs(run.elevator).max()),
            "max_abs_elevator_deg": float(np.degrees(np.abs(run.elevator).max())),
            "wall_s": run.wall_s, "realtime_factor": run.realtime_factor, "simulated_s": float(run.t[-1]),
            "diverged_at_s": run.info["diverged_at_s"]}


def _figure(runs, title, new_figure):
    fig = new_figure(7.5, 6.5)
    a1, a2 = fig.add_subplot(211), fig.add_subplot(212, sharex=None)
    first = next(iter(runs.values()))
    a1.plot(first.t, first.reference, "k:", lw=2, label=r"$W_{ref}\, r_0$")
    for lab, style in (("K_nom", "--"), ("K_rob", "-")):
        run = runs[lab]
        for i in range(run.alpha.shape[0]):
            a1.plot(run.t, run.alpha[i], style, color=f"C{i}", label=f"vehicle {i + 1}, {lab}")
            a2.plot(run.t, np.degrees(run.elevator[i]), style, color=f"C{i}", label=f"vehicle {i + 1}, {lab}")
    a1.set_ylabel(r"$\alpha$")
    a2.set_ylabel(r"elevator command $\delta_{ec}$ [deg]")
    a2.set_xlabel("t [s]")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    a1.legend(fontsize=6, ncol=2)
    a1.set_title(title, fontsize=8)
    return fig


def simulate_table_rows(scenario, entries: dict, controllers: dict, Ks, new_figure):
    """Simulate the requested rows; returns ``(simulations, figures, notes)``.

    Parameters
    ----------
    scenario : NestedTable24Scenario
    entries : dict
        Checkpoint entries by ``"row/method"``.
    controllers : dict
        Stored controllers by ``"row/method"``: ``{"K_nom": [...], "K_rob": [...]}`` of JSON
        controllers (one per agent for distributed, one for lumped).
    Ks : list
        Single-agent controllers at the scenario's Mach numbers.
    """
    from drake_coop.linear.serialize import system_from_dict
    from drake_coop.studies.nested.reference import table_row
    from drake_coop.systems.nested_flight import paper_delays, simulate_nested_flight

    sims, figures, notes = [], {}, []
    if not scenario.simulate_rows:
        return sims, figures, notes
    if any(K is None for K in Ks):
        notes.append("simulation skipped: no single-agent controller available")
        return sims, figures, notes
    inner = _inner(Ks, list(scenario.mach))
    for row in scenario.simulate_rows:
        spec = table_row(row)
        graph, N = spec.graph, spec.n_agents
        if row not in scenario.rows:
            notes.append(f"simulation of row {row} skipped: the row is not among the computed rows {scenario.rows}")
            continue
        for method in scenario.methods(row):
            tag = f"{row}/{method}"
            if tag not in entries or tag not in controllers:
                notes.append(f"simulation of row {row} ({method}) skipped: no stored controllers (checkpoint from "
                             "before controllers were stored; rerun with resume: false)")
                continue
            entry, stored = entries[tag], controllers[tag]
            A = np.asarray(entry["adjacency"], dtype=float)
            delays = paper_delays(N)
            runs, out = {}, {"row": row, "graph": graph, "n_agents": N, "method": method,
                             "figure": FIGURES.get((row, method)), "delays_s": delays.tolist(),
                             "mach_trajectory": [list(p) for p in scenario.mach_trajectory],
                             "dead_zone": scenario.dead_zone, "t_final": scenario.t_final, "r0": 1.0}
            for lab in ("K_nom", "K_rob"):
                Kc = [system_from_dict(d) for d in stored[lab]]
                per_agent = method in ("distributed", "compositional")   # one controller per agent
                coop = Kc if per_agent else Kc[0]
                run = simulate_nested_flight(A, inner, coop, method="distributed" if per_agent else method,
                                             h_ft=scenario.h_ft,
                                             mach_trajectory=scenario.mach_trajectory, delays=delays,
                                             period=scenario.delay_period, dead_zone=scenario.dead_zone,
                                             t_final=scenario.t_final, samples=scenario.samples, accuracy=1e-8)
                runs[lab] = run
                out[lab] = _metrics(run)
            out["delays_used_s"] = runs["K_rob"].info["delays_s"]
            fig_no = out["figure"] or "no figure in the dissertation"
            title = (f"row {row} {graph} N={N} {method} ({fig_no}): delays {delays.tolist()} s, "
                     f"Mach {[list(p) for p in scenario.mach_trajectory]}, "
                     f"{'dead zone ' + format(scenario.dead_zone, 'g') if scenario.dead_zone is not None else 'linear'}")
            figures[f"sim_row{row}_{method}"] = _figure(runs, title, new_figure)
            sims.append(out)
    return sims, figures, notes


def summary_line(sim) -> str:
    """One line per simulated entry for the HTML summary."""
    parts = []
    for lab in ("K_nom", "K_rob"):
        v = sim[lab]["vehicles"]
        ts = ", ".join("inf" if not math.isfinite(x["settling_time_s"]) else f"{x['settling_time_s']:.2f}" for x in v)
        ess = ", ".join(f"{x['steady_state_error']:.3f}" for x in v)
        parts.append(f"{lab}: settling [{ts}] s, ss error [{ess}], max|elev| {sim[lab]['max_abs_elevator_deg']:.2f} deg")
    return " | ".join(parts)
