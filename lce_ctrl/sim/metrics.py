"""Run metrics (metrics.json), computed from the recorded steps.

Convergence (section IV-B): |position error| < 4 mm and |attitude error| <
0.02 rad; ``t_converge_s`` is the first time from which that holds to the end
of the run (null if it never does).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..law.context import FAULT_BITS
from .record import Recorder

POS_TOL_MM = 4.0
ATT_TOL_RAD = 0.02
#: fault_flags bits that report a safety limit acting (``limited_steps``); every other
#: bit is a fault (``fault_steps``: non-finite values, hold, not initialised)
LIMIT_BITS = ("joint_speed_limited", "joint_position_limited", "ee_speed_limited", "clearance_limited")
LIMIT_MASK = sum(1 << FAULT_BITS[name] for name in LIMIT_BITS)


def format_seconds(t: float | None) -> str:
    """A time such as ``t_converge_s`` for a report: '1.40 s', or 'never' (None, or inf as sorting uses).

    Two decimals: the steps are 20 ms, and the raw float would print 1.4000000000000001.
    """
    return "never" if t is None or math.isinf(t) else f"{t:.2f} s"


def _held_from(ok: np.ndarray) -> int | None:
    """First index from which ``ok`` is true to the end, or None."""
    if len(ok) == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return 0 if len(bad) == 0 else int(bad[-1] + 1)


def pose_known(rec: Recorder) -> np.ndarray:
    """Per step: True where the law's reported pose and pose error are real values.

    A step with a non-finite input (``nonfinite_input``) reports both as zeros, a
    placeholder: the EE at (0, 0, 0), the base. Counted as a position, it added a jump to
    the base and back to the path length and a clearance measured at the base.
    """
    flags = rec.output("fault_flags")[:, 0].astype(int)
    return (flags & (1 << FAULT_BITS["nonfinite_input"])) == 0


def pose_errors(rec: Recorder) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per step: the pose error (steps x 3), |position error| and |attitude error|, NaN where unknown.

    A step with a non-finite input (``nonfinite_input``: e.g. a scenario value beyond
    float32, which the guard counts as infinite) reports a zero pose error, a
    placeholder: counted as an error of 0, a run the guard held at every step was
    "converged" in 0 s with a final error of 0.000 mm. Such steps are NaN here, so
    they are never within a tolerance and a final error there is null.
    """
    err = rec.output("pose_error").astype(float)
    err[~pose_known(rec)] = np.nan
    return err, np.hypot(err[:, 0], err[:, 1]), np.abs(err[:, 2])


def compute_metrics(rec: Recorder, scenario_name: str, dt: float) -> dict[str, Any]:
    err, pos, att = pose_errors(rec)
    t = np.asarray(rec.t)
    i_both = _held_from((pos < POS_TOL_MM) & (att < ATT_TOL_RAD))
    i_pos = _held_from(pos < POS_TOL_MM)
    i_att = _held_from(att < ATT_TOL_RAD)
    reach = np.flatnonzero((pos < POS_TOL_MM) & (att < ATT_TOL_RAD))
    i_reach = int(reach[0]) if len(reach) else None  # first step within both tolerances (not held)
    ee = rec.output("ee_pose")
    ee_known = ee[pose_known(rec)]  # the path joins the known poses (a placeholder is no position)
    theta = np.asarray(rec.theta)
    cmd = rec.output("theta_cmd")
    traj = np.vstack([theta, cmd[-1:]])  # angles reached step by step (ideal plant: the commands)
    qd = np.diff(traj, axis=0) / dt
    qdd = np.diff(qd, axis=0) / dt
    qddd = np.diff(qdd, axis=0) / dt
    clear = [c for c in rec.clearance if len(c)]
    min_clear = float(min(np.min(c) for c in clear)) if clear else None
    collisions = int(sum(1 for c in clear if np.min(c) < 0.0))
    outs = np.asarray(rec.outputs)
    flags = rec.output("fault_flags")[:, 0].astype(int)

    def tm(i: int | None) -> float | None:
        return None if i is None else float(t[i])

    def fin(v: float) -> float | None:
        return None if v is None or not math.isfinite(v) else float(v)

    return {
        "scenario": scenario_name,
        "steps": int(len(t)),
        "duration_s": float(len(t) * dt),
        "converged": i_both is not None,
        "t_converge_s": tm(i_both),
        "t_converge_position_s": tm(i_pos),
        "t_converge_attitude_s": tm(i_att),
        "t_first_reach_s": tm(i_reach),
        "final_position_error_mm": fin(float(pos[-1])),
        "final_attitude_error_rad": fin(float(att[-1])),
        "max_position_error_after_stop_mm": None,
        "min_clearance_mm": fin(min_clear) if min_clear is not None else None,
        "collisions": collisions,
        "path_length_mm": fin(float(np.sum(np.linalg.norm(np.diff(ee_known[:, :2], axis=0), axis=1)))),
        "max_joint_speed_rad_s": fin(float(np.max(np.abs(qd)))) if len(qd) else 0.0,
        "max_joint_accel_rad_s2": fin(float(np.max(np.abs(qdd)))) if len(qdd) else 0.0,
        "max_joint_jerk_rad_s3": fin(float(np.max(np.abs(qddd)))) if len(qddd) else 0.0,
        "first_step_dx": [float(v) for v in rec.output("dx")[0]],
        "nonfinite": int(np.sum(~np.isfinite(outs))),
        "fault_steps": int(np.sum((flags & ~LIMIT_MASK) != 0)),
        "limited_steps": int(np.sum((flags & LIMIT_MASK) != 0)),
    }
