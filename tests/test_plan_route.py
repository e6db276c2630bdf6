"""plan/route.py's vectorised geometry: the simulator's own kinematics and clearances, bit for bit."""

from __future__ import annotations

import numpy as np

from lce_ctrl.plan.route import Arm, chain_clearance
from lce_ctrl.sim.geometry import arm_clearance, joint_positions


def test_arm_points_are_joint_positions_of_each_row(cfg):
    arm = Arm.from_config(cfg)
    q = np.random.default_rng(4).uniform(-2.5, 2.5, (300, cfg.n_joints))
    q[0] = 0.0
    pts = arm.points(q)
    assert pts.shape == (300, cfg.n_joints + 1, 2)
    for row, qi in zip(pts, q):
        assert row.tobytes() == joint_positions(arm.links, qi).tobytes()
    assert arm.points(q[3]).tobytes() == pts[3:4].tobytes()  # one configuration is a batch of one


def _per_link_clearance(pts, centres, radii):
    """chain_clearance as first written: every link's distance to every obstacle, then the smallest."""
    ax, ay = pts[:, :-1, 0, None], pts[:, :-1, 1, None]
    bx, by = pts[:, 1:, 0, None] - ax, pts[:, 1:, 1, None] - ay
    rx, ry = centres[:, None, :, 0] - ax, centres[:, None, :, 1] - ay
    t = np.clip((rx * bx + ry * by) / np.maximum(bx * bx + by * by, 1e-12), 0.0, 1.0)
    dx, dy = rx - t * bx, ry - t * by
    return (np.sqrt(dx * dx + dy * dy) - radii).min(axis=(1, 2))


def test_chain_clearance_is_the_nearest_obstacles_arm_clearance(cfg):
    """Per row, the smallest arm_clearance over the obstacles (negative inside one); the root taken
    after the nearest link gives the values of a root per link exactly."""
    arm = Arm.from_config(cfg)
    rng = np.random.default_rng(9)
    q = rng.uniform(-2.5, 2.5, (400, cfg.n_joints))
    pts = arm.points(q)
    centres = rng.uniform(-500.0, 500.0, (400, 3, 2))
    centres[::7, 0] = pts[::7, 4]  # on a joint: inside the obstacle
    centres[3, 1] = np.nan  # a NaN stays a NaN
    radii = np.array([15.0, 20.0, 25.0])
    got = chain_clearance(pts, centres, radii)
    assert got.tobytes() == _per_link_clearance(pts, centres, radii).tobytes()
    want = np.array([np.min([arm_clearance(p, c, r) for c, r in zip(cs, radii)]) for p, cs in zip(pts, centres)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)  # NaN where the other has NaN
    assert np.isnan(got[3]) and np.all(got[::7] < 0.0)
