"""sim/geometry.py on hand-worked figures (an L-shaped arm, segments seen from inside,
before, beyond and from a degenerate segment)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lce_ctrl.sim.geometry import (arm_clearance, arm_clearances, joint_positions, point_segment_distance,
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
    # 10 mm below the middle of the last link, 25 mm from the first: 10 - 4
    assert arm_clearance(joints, np.array([25.0, 90.0]), 4.0) == pytest.approx(6.0)
    # beyond the EE: the distance to the tip, here inside the obstacle
    assert arm_clearance(joints, np.array([53.0, 104.0]), 7.0) == pytest.approx(-2.0)
    # next to the base link only
    assert arm_clearance(joints, np.array([-8.0, 30.0]), 3.0) == pytest.approx(5.0)


def _random_arms(n: int, seed: int = 11):
    """Random 7-link arms, each with 0-4 obstacles, some on a joint or a link's midpoint."""
    rng = np.random.default_rng(seed)
    links = np.array([118.0, 88.0, 88.0, 88.0, 88.0, 88.0, 57.85])
    for k in range(n):
        joints = joint_positions(links, rng.uniform(-3.0, 3.0, 7) if k % 9 else np.zeros(7))
        count = int(rng.integers(0, 5))
        centres, radii = rng.uniform(-600.0, 600.0, (count, 2)), rng.uniform(10.0, 30.0, count)
        if count and k % 5 == 1:
            centres[0] = joints[3]
        if count and k % 5 == 2:
            centres[0] = (joints[2] + joints[3]) / 2
        yield joints, centres, radii


def test_arm_clearances_are_each_obstacles_arm_clearance_bit_for_bit():
    """The recorder's batched measure gives the values of arm_clearance, one obstacle at a time."""
    for joints, centres, radii in _random_arms(3000):
        got = arm_clearances(joints, centres, radii)
        want = np.array([arm_clearance(joints, c, r) for c, r in zip(centres, radii)])
        assert got.shape == (len(radii),) and got.tobytes() == want.tobytes()


def test_arm_clearances_over_a_batch_of_steps_are_each_steps_own():
    arms = [a for a in _random_arms(400, seed=5) if len(a[2]) == 3]
    joints = np.stack([j for j, _, _ in arms])
    centres, radii = np.stack([c for _, c, _ in arms]), np.stack([r for _, _, r in arms])
    got = arm_clearances(joints, centres, radii)
    assert got.shape == (len(arms), 3)
    for k, (j, c, r) in enumerate(arms):
        assert got[k].tobytes() == arm_clearances(j, c, r).tobytes()
    assert arm_clearances(joints[:2], np.zeros((2, 0, 2)), np.zeros((2, 0))).shape == (2, 0)


def test_points_segments_distance_is_point_segment_distance_bit_for_bit():
    rng = np.random.default_rng(3)
    for k in range(200):
        a = rng.uniform(-500.0, 500.0, (int(rng.integers(1, 40)), 2))
        b = a + rng.uniform(-100.0, 100.0, a.shape)
        b[: k % 3] = a[: k % 3]  # degenerate segments
        points = rng.uniform(-500.0, 500.0, (int(rng.integers(1, 20)), 2))
        points[0] = a[0] if k % 4 == 0 else points[0]
        got = points_segments_distance(points, a, b)
        want = np.stack([point_segment_distance(p, a, b) for p in points], axis=1)
        assert got.tobytes() == want.tobytes()
