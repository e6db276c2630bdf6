"""compare/measure.py on hand-built records: derivatives from rest, the path deviation from the
straight segment (clamped at both ends), per-obstacle clearances, success, joint RMS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lce_ctrl.compare.measure import (joint_derivatives_from_rest, joint_rms_difference_deg,
                                      path_deviation_mm, row_for)
from lce_ctrl.sim.record import Recorder
from lce_ctrl.sim.runner import RunResult


def _result(law, thetas, cmd_last=None, ee=None, obstacles=None, clear=None, metrics=None):
    lay = law.outputs
    rec = Recorder(law)
    for k, th in enumerate(thetas):
        out = np.zeros(lay.size)
        out[lay.slice("theta_cmd")] = cmd_last if (cmd_last is not None and k == len(thetas) - 1) else th
        if ee is not None:
            out[lay.slice("ee_pose")] = ee[k]
        rec.t.append(k * law.cfg.dt_s)
        rec.theta.append(np.asarray(th, float))
        rec.outputs.append(out)
        rec.object_pose.append(np.array([10.0, 0.0, 0.0]))
        rec.obstacles.append(obstacles[k] if obstacles else [])
        rec.clearance.append(np.asarray(clear[k] if clear else [], float))
    return RunResult(rec, metrics or {}, 0.0)


def _th(j1, j2=0.0):
    th = np.zeros(7)
    th[0], th[1] = j1, j2
    return th


def test_joint_derivatives_start_from_rest_and_end_at_the_last_command(law):
    assert law.cfg.dt_s == pytest.approx(0.02)
    # joint 1: 0, .02, .04, .05 then the last command .07; joint 2 still
    r = _result(law, [_th(0), _th(0.02), _th(0.04), _th(0.05)], cmd_last=_th(0.07, 0.0))
    qd, qdd, qddd = joint_derivatives_from_rest(r, 0.02)
    assert qd.shape == qdd.shape == qddd.shape == (4, 7)
    np.testing.assert_allclose(qd[:, 0], [1.0, 1.0, 0.5, 1.0], atol=1e-9)
    np.testing.assert_allclose(qdd[:, 0], [50.0, 0.0, -25.0, 25.0], atol=1e-6)  # 50: the start from rest
    np.testing.assert_allclose(qddd[:, 0], [2500.0, -2500.0, -1250.0, 2500.0], atol=1e-4)
    assert not qd[:, 1:].any() and not qdd[:, 1:].any() and not qddd[:, 1:].any()


def test_path_deviation_is_from_the_segment_not_the_line():
    goal = np.array([10.0, 0.0, 0.3])
    ee = np.array([[0, 0, 0], [5, 3, 0], [10, -4, 0], [-3, 0.5, 0]], float)
    assert path_deviation_mm(ee, goal) == pytest.approx(4.0)
    ee = np.vstack([ee, [15.0, 1.0, 0.0]])  # past the goal: 5.1 mm from it, 1 mm from the line
    assert path_deviation_mm(ee, goal) == pytest.approx(math.hypot(5, 1))
    ee = np.array([[0, 0, 0], [-6.0, 2.0, 0]])  # behind the start
    assert path_deviation_mm(ee, goal) == pytest.approx(math.hypot(6, 2))


def test_row_clearances_per_obstacle_and_success(law):
    ee = [(0, 0, 0), (5, 3, 0), (10, -4, 0)]
    # obstacle 0 (r 10) at y = 20 moving along x, obstacle 1 (r 20) coming in
    obstacles = [[(np.array([0.0, 20.0]), 10.0), (np.array([30.0, 0.0]), 20.0)],
                 [(np.array([5.0, 20.0]), 10.0), (np.array([20.0, 3.0]), 20.0)],
                 [(np.array([10.0, 20.0]), 10.0), (np.array([10.0, 10.0]), 20.0)]]
    clear = [[5.0, 30.0], [2.0, 25.0], [8.0, -1.0]]
    metrics = {"converged": True, "collisions": 0, "t_converge_s": 0.04}
    r = _result(law, [_th(0)] * 3, ee=ee, obstacles=obstacles, clear=clear, metrics=metrics)
    row = row_for(r, None, law)
    assert row["min_clearance_per_obstacle_mm"] == [2.0, -1.0]
    # EE to obstacle 0: 20, 17, 24 -> 17 - 10; to obstacle 1: 30, 15, 14 -> 14 - 20
    np.testing.assert_allclose(row["min_ee_clearance_per_obstacle_mm"], [7.0, -6.0], atol=1e-12)
    assert row["success"] is True and row["t_converge_s"] == 0.04
    assert row["path_deviation_mm"] == pytest.approx(4.0)
    for m, ok in (({"converged": True, "collisions": 1}, False), ({"converged": False, "collisions": 0}, False),
                  ({"converged": True, "collisions": None}, True)):
        r = _result(law, [_th(0)] * 3, ee=ee, metrics=m)
        row = row_for(r, None, law)
        assert row["success"] is ok, m
        assert "min_clearance_per_obstacle_mm" not in row


def test_joint_rms_difference_over_the_common_steps(law):
    a = _result(law, [_th(0)] * 3)
    b = _result(law, [_th(0), _th(math.radians(2)), _th(0, math.radians(-4)), _th(9.0), _th(-9.0)])
    rms, mx = joint_rms_difference_deg(a, b)
    assert rms == pytest.approx(math.sqrt(20 / 21)) and mx == pytest.approx(4.0)


def test_row_peaks_are_magnitudes_from_rest(law):
    # joint 1 speeds -1, -1.5, -2, -2.5 rad/s: from rest accel -50, -25, -25, -25, jerk -2500, 1250, 0, 0
    r = _result(law, [_th(0), _th(-0.02), _th(-0.05), _th(-0.09)], cmd_last=_th(-0.14))
    row = row_for(r, None, law)
    assert row["peak_joint_accel_rad_s2"] == pytest.approx(50.0)
    assert row["peak_joint_jerk_rad_s3"] == pytest.approx(2500.0)
    assert row["success"] is False  # no metrics: not converged


def test_path_deviation_is_measured_to_where_the_object_ends(law):
    # the object moves from (10, 0) to (0, 10): the segment is (0, 0) -> (0, 10), its last pose;
    # EE at (0, 0), (3, 4), (0, 10): 3 mm off that segment (it would be 4 mm off (0, 0) -> (10, 0))
    r = _result(law, [_th(0)] * 3, ee=[(0, 0, 0), (3, 4, 0), (0, 10, 0)])
    r.recorder.object_pose[:] = [np.array([10.0, 0.0, 0.0]), np.array([5.0, 5.0, 0.0]), np.array([0.0, 10.0, 0.0])]
    assert row_for(r, None, law)["path_deviation_mm"] == pytest.approx(3.0)


def test_row_ee_clearance_and_deviation_skip_the_placeholder_pose_of_a_non_finite_input(law):
    """On a step with a non-finite input the law reports the EE pose as (0, 0, 0), a placeholder:
    it is no EE position. EE (20, 0), placeholder, (20, 6); obstacle (r 5) at (0, 0), object (20, 10):
    EE clearance min(20, 20.9) - 5 = 15 mm (not 0 - 5 at the placeholder); deviation from the segment
    (20, 0) -> (20, 10): 0 (not 20)."""
    from lce_ctrl.law.context import FAULT_BITS

    ee = [(20, 0, 0), (0, 0, 0), (20, 6, 0)]
    obstacles = [[(np.array([0.0, 0.0]), 5.0)]] * 3
    r = _result(law, [_th(0)] * 3, ee=ee, obstacles=obstacles, clear=[[30.0]] * 3)
    r.recorder.outputs[1][law.outputs.slice("fault_flags")] = 1 << FAULT_BITS["nonfinite_input"]
    r.recorder.object_pose[:] = [np.array([20.0, 10.0, 0.0])] * 3
    row = row_for(r, None, law)
    assert row["min_ee_clearance_per_obstacle_mm"] == pytest.approx([15.0])
    assert row["path_deviation_mm"] == pytest.approx(0.0)
