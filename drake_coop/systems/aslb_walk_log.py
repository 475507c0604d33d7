"""Samples and diagnostics of a closed-loop ASLB walk on the plant (:mod:`drake_coop.systems.aslb_walk`).

:class:`WalkRecorder` logs, every ``sample_dt``: base pose, tilt, yaw and its reference, the
cross-track error from the reference path, CoM, contact forces and feet, loop-closure error and
joint tracking error; it detects a fall (base below half its initial height or the body y axis
more than 45 deg from vertical). :meth:`WalkRecorder.diagnostics` turns the log into the numbers
the walk study reports (:func:`drake_coop.biped.gait_metrics.gait_metrics` and more).
"""

from __future__ import annotations

import numpy as np

from drake_coop.biped.rotations import matrix_to_rotvec
from drake_coop.plants.aslb import LEGS
from drake_coop.systems.aslb import R_WI, contact_forces, joint_index, level_frame, loop_closure_errors, measure_state

__all__ = ["WalkRecorder"]

_OTHER = {"R": "L", "L": "R"}


class WalkRecorder:
    """Logged samples of a walk on the plant (see the module docstring).

    Parameters
    ----------
    plant, context
        The ASLB plant and its context.
    contact_port
        The plant's contact-results output port.
    tracker : HeadingTracker
        The walk's reference (heading and path).
    sample_dt : float
        Period of the samples [s].
    index : dict, optional
        The plant's :func:`~drake_coop.systems.aslb.joint_index`.
    """

    KEYS = ("t", "r", "com", "tilt", "roll", "pitch", "yaw", "psi_ref", "cross", "F", "foot", "loop", "qerr", "stance")

    def __init__(self, plant, context, contact_port, tracker, sample_dt: float = 0.01, index=None):
        self.plant, self.pc, self.cr_port, self.tracker, self.dt = plant, context, contact_port, tracker, sample_dt
        self.index = joint_index(plant) if index is None else index
        self.log = {k: [] for k in self.KEYS}
        self.next_t = sample_dt
        self.fall_time = None

    def sample(self, t: float, stance: str, th_des: dict, h0: float) -> bool:
        """Log a sample if one is due at time ``t``; True when the robot has fallen."""
        if t < self.next_t - 1e-9:
            return False
        self.next_t += self.dt
        plant, pc, log = self.plant, self.pc, self.log
        m = measure_state(plant, pc, self.index)
        R_IB, r_I = m["R_IB"], m["r_B"]
        up = R_IB[:, 1]
        yaw, R_tilt = level_frame(R_IB)
        tilt_rv = matrix_to_rotvec(R_tilt)
        psi_ref = self.tracker.commanded_heading(t)
        log["t"].append(t), log["r"].append(r_I), log["tilt"].append(np.degrees(np.arccos(np.clip(up[1], -1, 1))))
        log["com"].append(R_WI.T @ plant.CalcCenterOfMassPositionInWorld(pc))
        log["roll"].append(np.degrees(tilt_rv[0])), log["pitch"].append(np.degrees(tilt_rv[2]))
        log["yaw"].append(yaw), log["psi_ref"].append(psi_ref), log["cross"].append(self.tracker.cross_track(t, r_I[[0, 2]]))
        log["F"].append(contact_forces(plant, self.cr_port.Eval(pc)))
        log["foot"].append({leg: R_WI.T @ plant.CalcPointsPositions(pc, plant.GetFrameByName(f"foot_{leg}"), np.zeros(3),
                                                                    plant.world_frame()).ravel() for leg in LEGS})
        log["loop"].append(max(loop_closure_errors(plant, pc).values()))
        log["qerr"].append(max(float(np.max(np.abs(m["th"][leg] - th_des[leg]))) for leg in LEGS))
        log["stance"].append(stance)
        if r_I[1] < 0.5 * h0 or up[1] < np.cos(np.radians(45)):
            self.fall_time = t
            return True
        return False

    def diagnostics(self, stats: dict, settings, params, steps_walked: int) -> dict:
        """Velocity, heading, drift, attitude, contact and tracking numbers of the log."""
        from dataclasses import asdict

        from drake_coop.biped.gait_metrics import gait_metrics

        log = self.log
        t = np.array(log["t"])
        r = np.array(log["r"]) if log["r"] else np.zeros((0, 3))
        fn = {leg: np.array([f[leg][1] for f in log["F"]]) for leg in LEGS}
        feet = {leg: np.array([f[leg] for f in log["foot"]]).reshape(-1, 3) for leg in LEGS}
        w = params.total_mass * 9.81
        met = gait_metrics(t, r, log["yaw"], log["psi_ref"], log["cross"], steps_walked, fn, feet, w)
        out = {"t": t, "base_position_I": r, "com_I": np.array(log["com"]).reshape(-1, 3),
               "tilt_deg": np.array(log["tilt"]), "yaw_rad": np.array(log["yaw"]),
               "psi_ref_rad": np.array(log["psi_ref"]), "cross_track_m": np.array(log["cross"]),
               "normal_force_N": fn, "feet_I": feet, "loop_closure_error_m": np.array(log["loop"]),
               "tangential_force_N": {leg: np.array([np.hypot(f[leg][0], f[leg][2]) for f in log["F"]]) for leg in LEGS},
               "metrics": met, **{k: v for k, v in asdict(met).items() if k != "steps_walked"}}
        T = met.time_walked_s
        out["mean_forward_velocity_mps"] = met.mean_velocity_mps
        out["forward_velocity_second_half_mps"] = met.velocity_second_half_mps
        out["mean_lateral_velocity_mps"] = float((r[-1, 2] - r[0, 2]) / T) if T > 0 else 0.0
        out["max_loop_closure_error_m"] = float(max(log["loop"])) if log["loop"] else 0.0
        out["base_height_range_m"] = [float(r[:, 1].min()), float(r[:, 1].max())] if len(r) else None
        out["roll_range_deg"] = [float(min(log["roll"])), float(max(log["roll"]))] if log["roll"] else None
        out["pitch_range_deg"] = [float(min(log["pitch"])), float(max(log["pitch"]))] if log["pitch"] else None
        out["max_tilt_deg"] = float(max(log["tilt"])) if log["tilt"] else None
        q = np.array(log["qerr"])
        out["joint_tracking_error_rad"] = {"max": float(q.max()), "rms": float(np.sqrt(np.mean(q ** 2)))} if q.size else None
        # contact timing: the planned stance foot carries < 10 % of the weight / the planned swing foot > 10 %
        st = log["stance"]
        if st:
            out["stance_unloaded_fraction"] = float(np.mean([fn[c][i] < 0.1 * w for i, c in enumerate(st)]))
            out["swing_loaded_fraction"] = float(np.mean([fn[_OTHER[c]][i] > 0.1 * w for i, c in enumerate(st)]))
            # friction use: largest tangential / normal force ratio of a loaded foot
            ratios = [np.hypot(f[c][0], f[c][2]) / f[c][1] for f, c in zip(log["F"], st) if f[c][1] > 0.1 * w]
            out["max_friction_ratio"] = float(max(ratios)) if ratios else None
        out["force_qp"] = {"replans": stats["force_replans"], "failures": stats["force_failures"],
                           "median_ms": float(np.median(stats["force_ms"])) if stats["force_ms"] else None,
                           "p95_ms": float(np.percentile(stats["force_ms"], 95)) if stats["force_ms"] else None}
        out["foothold_qp"] = {"replans": len(stats.get("foothold_ms", [])), "failures": stats.get("foothold_failures", 0),
                              "median_ms": float(np.median(stats["foothold_ms"])) if stats.get("foothold_ms") else None}
        out["yaw_servo_saturated_fraction"] = (stats["yaw_servo_saturated"] / stats["yaw_servo_steps"]
                                               if stats.get("yaw_servo_steps") else 0.0)
        out["phase_plan_ms_median"] = float(np.median(stats["plan_ms"])) if stats["plan_ms"] else None
        out["n1_per_step"] = [ph["n1"] for ph in stats["phases"]]
        out["phase_log"] = stats["phases"]
        return out
