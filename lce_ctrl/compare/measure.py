"""One method on one scenario: the run and the comparison's row of numbers.

Beside ``metrics.json``'s values, the row recomputes the peak joint
acceleration and jerk *from rest*: the arm is at rest before the first step
(dTheta/dT = 0 and d2Theta/dT2 = 0 at t < 0), so the jump to the first
commanded speed counts. ``metrics.json``'s ``max_joint_accel_rad_s2`` starts
from the first commanded speed and so does not see the start, which is where
the paper's gentle first step matters.

The EE clearance per obstacle and the path deviation use only the steps whose EE
pose is known (``sim.metrics.pose_known``): a step with a non-finite input reports
the placeholder pose (0, 0, 0), which is no EE position (null if no step is known).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config.scenario import Scenario
from ..core import make_core
from ..law.step import Law
from ..sim.geometry import joint_positions
from ..sim.metrics import pose_known
from ..sim.runner import RunResult, simulate

TABLE_KEYS = ("converged", "t_converge_s", "t_converge_attitude_s", "path_length_mm", "min_clearance_mm",
              "collisions", "max_joint_speed_rad_s", "peak_joint_accel_rad_s2", "peak_joint_jerk_rad_s3")


@dataclass
class MethodRun:
    key: str
    label: str
    result: RunResult
    row: dict[str, Any]


def joint_derivatives_from_rest(result: RunResult, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint speed, acceleration and jerk (steps x s), with the arm at rest before t = 0."""
    rec = result.recorder
    traj = np.vstack([np.asarray(rec.theta), rec.output("theta_cmd")[-1:]])
    qd = np.diff(traj, axis=0) / dt
    zeros = np.zeros((1, traj.shape[1]))
    qdd = np.diff(np.vstack([zeros, qd]), axis=0) / dt
    qddd = np.diff(np.vstack([zeros, qdd]), axis=0) / dt
    return qd, qdd, qddd


def path_deviation_mm(ee: np.ndarray, goal: np.ndarray) -> float:
    """Largest distance of the EE path from the straight segment start -> goal (how large the turn is)."""
    a, b = ee[0, :2], np.asarray(goal[:2], float)
    ab = b - a
    t = np.clip((ee[:, :2] - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return float(np.max(np.linalg.norm(ee[:, :2] - (a + t[:, None] * ab), axis=1)))


def row_for(result: RunResult, scenario: Scenario, law: Law) -> dict[str, Any]:
    m = result.metrics
    dt = law.cfg.dt_s
    _, qdd, qddd = joint_derivatives_from_rest(result, dt)
    rec = result.recorder
    known = pose_known(rec)  # a step with a non-finite input reports a placeholder pose (0, 0, 0)
    ee = rec.output("ee_pose")
    row = {k: m.get(k) for k in ("converged", "t_converge_s", "t_converge_position_s", "t_converge_attitude_s",
                                 "path_length_mm", "min_clearance_mm", "collisions", "max_joint_speed_rad_s",
                                 "max_joint_accel_rad_s2", "max_joint_jerk_rad_s3", "first_step_dx",
                                 "final_position_error_mm", "final_attitude_error_rad", "nonfinite",
                                 "limited_steps", "tracked", "max_position_error_after_stop_mm",
                                 "max_tracking_error_while_moving_mm", "tracking_bound_mm")}
    row["peak_joint_accel_rad_s2"] = float(np.max(np.abs(qdd)))
    row["peak_joint_jerk_rad_s3"] = float(np.max(np.abs(qddd)))
    row["path_deviation_mm"] = path_deviation_mm(ee[known], np.asarray(rec.object_pose)[-1]) if known.any() else None
    if rec.obstacles and rec.obstacles[0]:
        clear = np.array(rec.clearance)
        row["min_clearance_per_obstacle_mm"] = [float(v) for v in clear.min(axis=0)]
        ee_clear = []
        for j in range(len(rec.obstacles[0])):
            pos = np.array([o[j][0] for o in rec.obstacles])[known]
            dist = np.linalg.norm(ee[known, :2] - pos, axis=1)
            ee_clear.append(float(np.min(dist)) - rec.obstacles[0][j][1] if len(dist) else None)
        row["min_ee_clearance_per_obstacle_mm"] = ee_clear
    row["success"] = bool(m.get("converged")) and int(m.get("collisions") or 0) == 0
    return row


def run_method(key: str, label: str, law: Law, scenario: Scenario, core: Any = None,
               rng_key: tuple[int, ...] = (0,)) -> MethodRun:
    from .methods import ALL, rollout_core_for

    core = core or make_core("casadi64", law)
    if key in ALL and ALL[key].supervised:
        result = ALL[key].simulate(law, core, scenario, rng_key, rollout_core_for(law))
    else:
        result = simulate(law, core, scenario, progress=False)
    return MethodRun(key, label, result, row_for(result, scenario, law))


def joint_rms_difference_deg(a: RunResult, b: RunResult) -> tuple[float, float]:
    """(RMS, max) over time and joints of the difference of two runs' joint angles, in degrees."""
    ta, tb = np.degrees(np.asarray(a.recorder.theta)), np.degrees(np.asarray(b.recorder.theta))
    n = min(len(ta), len(tb))
    d = ta[:n] - tb[:n]
    return float(np.sqrt(np.mean(d * d))), float(np.max(np.abs(d)))


def arm_at(result: RunResult, i: int, links: np.ndarray) -> np.ndarray:
    return joint_positions(links, np.asarray(result.recorder.theta[i]))
