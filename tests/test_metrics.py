"""metrics.json from a hand-built record: every number below is worked out by hand from the
rows (convergence held to the end, tolerance boundaries, |.| of negative values, the last
command as the final angle, collisions only below zero clearance, limit vs fault bits)."""

from __future__ import annotations

import numpy as np
import pytest

from lce_ctrl.law.context import FAULT_BITS
from lce_ctrl.sim.metrics import compute_metrics
from lce_ctrl.sim.record import Recorder

DT = 0.02


def _bit(*names):
    return float(sum(1 << FAULT_BITS[n] for n in names))


def _record(law, rows):
    """rows: dicts with err, theta, ee, clear, flags and optional cmd / dx / extra fields."""
    lay = law.outputs
    rec = Recorder(law)
    for k, r in enumerate(rows):
        out = np.zeros(lay.size)
        out[lay.slice("pose_error")] = r["err"]
        out[lay.slice("ee_pose")] = r["ee"]
        out[lay.slice("fault_flags")] = r["flags"]
        out[lay.slice("theta_cmd")] = r.get("cmd", r["theta"])
        out[lay.slice("dx")] = r.get("dx", (0.0, 0.0, 0.0))
        for name, v in r.get("extra", {}).items():
            out[lay.slice(name)] = v
        rec.t.append(k * DT)
        rec.theta.append(np.asarray(r["theta"], float))
        rec.outputs.append(out)
        rec.clearance.append(np.asarray(r["clear"], float))
    return rec


def _theta(j1, j2):
    th = np.zeros(7)
    th[0], th[1] = j1, j2
    return th


# pos |e| per step: 10, 3 (ok), 5 (3-4-5: bad, though e_x alone is 3), 4.0 (boundary: bad),
# 3.9, 1, sqrt 2, 2 -> position held from step 4.  att: -0.05, 0, 0, 0, 0.02 (boundary: bad),
# 0, -0.03 (bad only as |.|), -0.019 -> attitude held from step 7, both from step 7, first
# reach at step 1.
ERR = [(10, 0, -0.05), (3, 0, 0.0), (3, 4, 0.0), (4, 0, 0.0), (0, 3.9, 0.02), (0, 1, 0.0),
       (1, 1, -0.03), (0, 2, -0.019)]
J1 = [0.0, 0.0, 0.001, 0.003, 0.006, 0.006, 0.006, 0.006]
J2 = [0.0, -0.01, -0.01, -0.01, -0.01, -0.01, -0.01, -0.01]
EE = [(0, 0, 0), (3, 4, 1), (3, 4, 2), (6, 8, 3), (6, 8, 3), (6, 8, 3), (6, 8, 3), (6, 8, 3)]
CLEAR = [[50, 20], [10], [], [0.0, 5], [-1.5, 3], [-0.5], [2], [7]]
FLAGS = [_bit("joint_speed_limited"), _bit("nonfinite_output"), _bit("clearance_limited", "hold_requested"),
         _bit("not_initialised"), _bit("ee_speed_limited"), _bit("joint_position_limited"), 0.0, 0.0]


@pytest.fixture()
def rows():
    rs = [{"err": e, "theta": _theta(a, b), "ee": p, "clear": c, "flags": f}
          for e, a, b, p, c, f in zip(ERR, J1, J2, EE, CLEAR, FLAGS)]
    rs[0]["dx"] = (1.5, -2.0, 0.25)
    rs[-1]["cmd"] = _theta(-0.014, -0.01)  # the last command: joint 1 steps back by 0.02 rad
    rs[5]["extra"] = {"vartheta": (np.inf, 1.0, 1.0, 1.0)}
    rs[6]["extra"] = {"d_ee": np.nan}
    return rs


def test_metrics_from_hand_built_rows(law, rows):
    m = compute_metrics(_record(law, rows), "hand", DT)
    assert m["scenario"] == "hand" and m["steps"] == 8
    assert m["duration_s"] == pytest.approx(0.16)
    assert m["converged"] is True
    assert m["t_converge_s"] == pytest.approx(7 * DT)
    assert m["t_converge_position_s"] == pytest.approx(4 * DT)
    assert m["t_converge_attitude_s"] == pytest.approx(7 * DT)
    assert m["t_first_reach_s"] == pytest.approx(1 * DT)
    assert m["final_position_error_mm"] == pytest.approx(2.0)
    assert m["final_attitude_error_rad"] == pytest.approx(0.019)
    assert m["min_clearance_mm"] == pytest.approx(-1.5)
    assert m["collisions"] == 2  # steps 4 and 5; a clearance of exactly 0 touches, no collision
    assert m["path_length_mm"] == pytest.approx(10.0)  # x, y only: 5 + 0 + 5
    # joint 1: 0, 0, .001, .003, .006 x4, then the last command -.014:
    #   speed 0 .05 .1 .15 0 0 0 -1.0; accel 2.5 2.5 2.5 -7.5 0 0 -50; jerk 0 0 -500 375 0 -2500
    # joint 2: one step of -0.01 rad: speed -0.5, accel 25, jerk -1250
    assert m["max_joint_speed_rad_s"] == pytest.approx(1.0)
    assert m["max_joint_accel_rad_s2"] == pytest.approx(50.0)
    assert m["max_joint_jerk_rad_s3"] == pytest.approx(2500.0)
    assert m["first_step_dx"] == [1.5, -2.0, 0.25]
    assert m["nonfinite"] == 2
    assert m["fault_steps"] == 3    # nonfinite_output, hold_requested (with a limit), not_initialised
    assert m["limited_steps"] == 4  # joint speed, clearance (with hold), EE speed, joint position


def test_metrics_not_held_to_the_end(law, rows):
    rows[-1]["err"] = (0, 4.5, 0.0)  # the last step leaves the position tolerance
    for r in rows:
        r["clear"] = []
    m = compute_metrics(_record(law, rows), "hand", DT)
    assert m["converged"] is False
    assert m["t_converge_s"] is None and m["t_converge_position_s"] is None
    assert m["t_converge_attitude_s"] == pytest.approx(7 * DT)
    assert m["t_first_reach_s"] == pytest.approx(1 * DT)
    assert m["final_position_error_mm"] == pytest.approx(4.5)
    assert m["min_clearance_mm"] is None and m["collisions"] == 0


def test_metrics_held_from_the_first_step(law, rows):
    for r in rows:
        r["err"] = (1.0, 0.0, 0.0)
    m = compute_metrics(_record(law, rows), "hand", DT)
    assert m["t_converge_s"] == 0.0 and m["t_first_reach_s"] == 0.0


def test_metrics_errors_exactly_at_the_tolerances_are_outside(law, rows):
    for r in rows:
        r["err"] = (1.0, 0.0, 0.0)
    rows[0]["err"] = (4.0, 0.0, 0.02)  # both exactly at the tolerance: not reached
    rows[5]["err"] = (0.0, 0.0, 0.02)
    rows[6]["err"] = (4.0, 0.0, 0.0)
    m = compute_metrics(_record(law, rows), "hand", DT)
    assert m["t_converge_position_s"] == pytest.approx(7 * DT)
    assert m["t_converge_attitude_s"] == pytest.approx(6 * DT)
    assert m["t_converge_s"] == pytest.approx(7 * DT)
    assert m["t_first_reach_s"] == pytest.approx(1 * DT)


def test_metrics_non_finite_values_are_null_not_nan(law, rows):
    rows[-1]["err"] = (np.nan, 0.0, np.inf)
    rows[-1]["ee"] = (np.nan, 0.0, 0.0)
    m = compute_metrics(_record(law, rows), "hand", DT)
    assert m["final_position_error_mm"] is None and m["final_attitude_error_rad"] is None
    assert m["path_length_mm"] is None and m["converged"] is False
    assert m["nonfinite"] == 2 + 3


def test_metrics_a_step_with_a_non_finite_input_has_an_unknown_error(law, rows):
    """The law reports a zero pose error when its input is non-finite: a placeholder, never a reach."""
    rows[1]["flags"] = _bit("nonfinite_input")  # step 1 is within both tolerances
    m = compute_metrics(_record(law, rows), "hand", DT)
    assert m["t_first_reach_s"] == pytest.approx(5 * DT)  # step 4's attitude error 0.02 is on the boundary
    rows[-1]["flags"] = _bit("nonfinite_input")
    m = compute_metrics(_record(law, rows), "hand", DT)
    assert m["converged"] is False and m["final_position_error_mm"] is None


def test_metrics_accel_and_jerk_start_from_the_first_commanded_speed(law, rows):
    """Unlike compare/measure.py's peaks "from rest", metrics.json differences the speeds it has:
    joint 1 at a constant 2 rad/s (0.04 rad per step) has accel 0 and jerk 0, not 100 and 5000."""
    for k, r in enumerate(rows):
        r["theta"] = _theta(0.04 * k, 0.0)
    rows[-1]["cmd"] = _theta(0.04 * len(rows), 0.0)
    m = compute_metrics(_record(law, rows), "hand", DT)
    assert m["max_joint_speed_rad_s"] == pytest.approx(2.0)
    assert m["max_joint_accel_rad_s2"] == pytest.approx(0.0, abs=1e-9)
    assert m["max_joint_jerk_rad_s3"] == pytest.approx(0.0, abs=1e-6)


def test_metrics_path_length_skips_the_placeholder_pose_of_a_non_finite_input(law, rows):
    """On a step with a non-finite input the law reports the EE pose as (0, 0, 0), a placeholder
    (the pose error there is unknown too): the path runs from the last known pose to the next one.
    EE: (0,0) (3,4) (3,4) (6,8) [step 4: placeholder (0,0)] (6,8) (6,8) (6,8): 5 + 0 + 5 + 0 + 0 = 10 mm
    (counted as a position, the placeholder added 10 + 10 = 20 mm: a jump to the base and back)."""
    rows[4]["flags"] = _bit("nonfinite_input")
    rows[4]["ee"] = (0.0, 0.0, 0.0)
    m = compute_metrics(_record(law, rows), "hand", DT)
    assert m["path_length_mm"] == pytest.approx(10.0)


def test_tracking_metrics_from_hand_built_rows(law):
    """Steps of 0.5 s; the object moves from t = 1 s and stops at 5 s; the EE first reaches it at 2 s.
    While moving: the errors from 2 s (reached) to before 5 s, max 3.5 (the approach's 50 before
    2 s is not tracking). After the stop: from 8 s (3 s after it, boundary included), max 3.0 (the
    6.0 of the settling 5-7.5 s is not counted)."""
    from types import SimpleNamespace

    from lce_ctrl.sim.runner import tracking_metrics

    pos = [50.0] * 4 + [2.0, 2.0, 3.5, 2.0, 2.0, 2.0] + [6.0] * 6 + [3.0, 1.0, 1.0, 1.0, 1.0]
    att = [0.5] * 4 + [0.0] * 17
    rows = [{"err": (p, 0.0, a), "theta": np.zeros(7), "ee": (0.0, 0.0, 0.0), "clear": [], "flags": 0.0}
            for p, a in zip(pos, att)]
    rec = _record(law, rows)
    rec.t = [0.5 * k for k in range(len(rows))]
    rec.object_pose = [np.array([300.0 + 10.0 * min(max(k - 1, 0), 9), 0.0, 0.0]) for k in range(len(rows))]
    sc = SimpleNamespace(object_stops_at_s=5.0, tracking_bound_mm=None)
    m = tracking_metrics(rec, sc)
    assert m == {"object_stops_at_s": 5.0, "tracking_bound_mm": 4.0, "max_position_error_after_stop_mm": 3.0,
                 "tracked": True, "max_tracking_error_while_moving_mm": 3.5}
    assert not tracking_metrics(rec, SimpleNamespace(object_stops_at_s=5.0, tracking_bound_mm=3.0))["tracked"]
    assert tracking_metrics(rec, SimpleNamespace(object_stops_at_s=None, tracking_bound_mm=None)) == {}


def test_metrics_position_error_is_the_euclidean_norm_of_x_and_y(law, rows):
    """|position error| is hypot(e_x, e_y), not |e_x| + |e_y| nor max(|e_x|, |e_y|).

    Both e_x and e_y nonzero in the decisive steps (the fixture's only such in-tolerance
    step, (1, 1), is within 4 mm under every norm): (2.4, 3.0) has hypot 3.84 < 4 mm, so it is
    a reach (|.|_1 = 5.4 is not); the final (-3, 4) is 5.0 mm (7 under |.|_1, 4 under max)."""
    for r in rows:
        r["err"] = (10.0, 0.0, 0.0)
    rows[2]["err"] = (2.4, 3.0, 0.0)
    rows[-1]["err"] = (-3.0, 4.0, 0.0)
    m = compute_metrics(_record(law, rows), "hand", DT)
    assert m["t_first_reach_s"] == pytest.approx(2 * DT)
    assert m["final_position_error_mm"] == pytest.approx(5.0)
    assert m["converged"] is False


def test_metrics_collisions_count_steps_and_min_clearance_looks_at_every_obstacle(law, rows):
    """``collisions`` is the number of steps with some clearance below 0, not of overlapping obstacles:
    step 4 with clearances (3, -1.5) and step 5 with (-0.5, -2.0) are 2 collisions (3 contacts). The
    minimum clearance is over every obstacle of every step: -2.0 mm, the second obstacle of step 5."""
    rows[4]["clear"] = [3.0, -1.5]
    rows[5]["clear"] = [-0.5, -2.0]
    m = compute_metrics(_record(law, rows), "hand", DT)
    assert m["collisions"] == 2
    assert m["min_clearance_mm"] == pytest.approx(-2.0)
