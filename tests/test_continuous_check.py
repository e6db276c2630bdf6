"""tools/continuous_check.py: a link that sweeps through a small obstacle between two clear steps is
found (a between-step contact, a suite success lost), and a slow motion beside it is proven clear."""

from __future__ import annotations

import math

import numpy as np
import pytest
from toolkit import load_tool

from lce_ctrl.config.scenario import ObstacleSpec, Scenario, Trajectory
from lce_ctrl.sim.geometry import arm_clearance, joint_positions


@pytest.fixture(scope="module")
def check():
    return load_tool("continuous_check")


def _scene(obstacle: ObstacleSpec, duration: float) -> Scenario:
    obj = Trajectory("static", (300.0, 0.0, 0.0))
    return Scenario(name="hand-made", source="test", paper="", description="", variant_of="", duration_s=duration,
                    theta0_rad=(0.0,) * 7, object=obj, obstacles=(obstacle,), arm_gains=None,
                    object_stops_at_s=None, tracking_bound_mm=None)


def _obstacle(cfg, angle: float, radius: float = 5.0) -> ObstacleSpec:
    r = 0.6 * sum(cfg.link_lengths_mm)   # on a middle link of the straight arm
    return ObstacleSpec(Trajectory("static", (r * math.cos(angle), r * math.sin(angle))), radius)


def _metrics(cfg, sc: Scenario, traj: np.ndarray) -> dict:
    """What the suite's grid sees: a collision only where a step sample is inside the obstacle."""
    links = np.asarray(cfg.link_lengths_mm, float)
    o = sc.obstacles[0]
    clear = [arm_clearance(joint_positions(links, q), np.asarray(o.trajectory.start[:2]), o.radius_mm) for q in traj]
    return {"converged": True, "collisions": sum(c < 0 for c in clear), "min_clearance_mm": min(clear)}


def test_a_sweep_through_an_obstacle_between_clear_steps_is_found(check, cfg):
    # the straight arm turns 1 rad about the base in one step; the obstacle sits at 0.5 rad
    sc = _scene(_obstacle(cfg, 0.5), 0.04)
    traj = np.zeros((2, 7))
    traj[1, 0] = 1.0
    m = _metrics(cfg, sc, traj)
    assert m["collisions"] == 0 and m["min_clearance_mm"] > 100.0   # the grid sees nothing
    r = check.check_run(cfg, sc, traj, m, 256)
    assert r["unproven"] == 1 and r["hidden"] == 1 and r["hidden_steps"] == [0]
    assert r["deepest_hidden_mm"] > 4.0     # the link passes (almost) through the 5 mm obstacle's centre
    assert r["success"] and r["success_lost"]


def test_a_slow_motion_beside_the_obstacle_is_proven_clear(check, cfg):
    # 0.01 rad per step from 0 to 0.2 rad, the obstacle at 0.3 rad (tens of mm away): the bound closes everywhere
    sc = _scene(_obstacle(cfg, 0.3), 0.42)
    traj = np.zeros((21, 7))
    traj[:, 0] = np.linspace(0.0, 0.2, 21)
    r = check.check_run(cfg, sc, traj, _metrics(cfg, sc, traj), 256)
    assert r["unproven"] == 0 and r["hidden"] == 0 and not r["success_lost"]


def test_the_vectorised_clearance_is_arm_clearance(check, cfg):
    links = np.asarray(cfg.link_lengths_mm, float)
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, (16, 7))
    centres = rng.uniform(-400, 400, (16, 2))
    got = check.clearance_many(check.arm_points(links, q), centres, 20.0)
    want = [arm_clearance(joint_positions(links, qi), c, 20.0) for qi, c in zip(q, centres)]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
