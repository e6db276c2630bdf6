"""sim/geometry.py on hand-worked figures (an L-shaped arm, segments seen from inside,
before, beyond and from a degenerate segment)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lce_ctrl.sim.geometry import (arm_clearance, joint_positions, point_segment_distance,
                                   points_segments_distance)


def test_joint_positions_use_relative_angles():
    # link 1 straight up, link 2 turned back by -90 deg relative to it: along +x
    j = joint_positions(np.array([100.0, 50.0, 20.0]), np.array([math.pi / 2, -math.pi / 2, math.pi]))
    assert j.shape == (4, 2)
    np.testing.assert_allclose(j, [[0, 0], [0, 100], [50, 100], [30, 100]], atol=1e-9)


A = np.array([[0.0, 0.0], [10.0, 0.0], [3.0, 3.0]])
B = np.array([[10.0, 0.0], [20.0, 0.0], [3.0, 3.0]])  # the last one is a point


def test_point_segment_distance_inside_beyond_and_degenerate():
    d = point_segment_distance(np.array([5.0, 3.0]), A, B)
    np.testing.assert_allclose(d, [3.0, math.hypot(5, 3), 2.0], rtol=1e-12)
    d = point_segment_distance(np.array([25.0, -4.0]), A, B)
    np.testing.assert_allclose(d, [math.hypot(15, 4), math.hypot(5, 4), math.hypot(22, 7)], rtol=1e-12)


def test_points_segments_distance_is_segments_by_points():
    pts = np.array([[5.0, 3.0], [25.0, -4.0]])
    d = points_segments_distance(pts, A, B)
    assert d.shape == (3, 2)
    np.testing.assert_allclose(d, [[3.0, math.hypot(15, 4)], [math.hypot(5, 3), math.hypot(5, 4)],
                                   [2.0, math.hypot(22, 7)]], rtol=1e-12)


def test_arm_clearance_is_the_nearest_link_minus_the_radius():
    joints = np.array([[0.0, 0.0], [0.0, 100.0], [50.0, 100.0]])
    # 10 mm below the middle of the last link, 40 mm from the first: 10 - 4
    assert arm_clearance(joints, np.array([25.0, 90.0]), 4.0) == pytest.approx(6.0)
    # beyond the EE: the distance to the tip, here inside the obstacle
    assert arm_clearance(joints, np.array([53.0, 104.0]), 7.0) == pytest.approx(-2.0)
    # next to the base link only
    assert arm_clearance(joints, np.array([-8.0, 30.0]), 3.0) == pytest.approx(5.0)
