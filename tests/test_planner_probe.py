"""tools/planner_probe.py: a slow obstacle crossing the arm's way is avoided with only a constant-velocity
prediction from the observed past, and the executed trajectory keeps the joint speed limits."""

from __future__ import annotations

import numpy as np
import pytest
from toolkit import PROBE_THETA0, probe_scene, load_tool

from lce_ctrl.config.scenario import ObstacleSpec, Scenario, Trajectory

THETA0 = PROBE_THETA0


@pytest.fixture(scope="module")
def probe():
    mod = load_tool("planner_probe")
    mod._init(mod.Settings(seed=0, plan_cap=1.0, goals=16))
    return mod


def _scene(cfg, obstacles: tuple[ObstacleSpec, ...], duration: float = 5.0) -> Scenario:
    return probe_scene(cfg, obstacles, duration)


def _crossing() -> ObstacleSpec:
    # 30 mm, 60 mm/s straight down through the start posture's distal links (x = 450 mm)
    return ObstacleSpec(Trajectory("linear", (450.0, 520.0), velocity=(0.0, -60.0)), 30.0)


def test_the_cv_prediction_uses_only_the_past(probe, cfg):
    turn = ObstacleSpec(Trajectory("waypoints", (0.0, 500.0), waypoints=((0.0, 0.0, 500.0), (1.0, 100.0, 500.0),
                                                                         (2.0, 100.0, 600.0))), 20.0)
    sc = _scene(cfg, (turn,))
    at = probe.predictor(sc, cfg.dt_s, 25, "cv")  # at 0.5 s, moving +x at 100 mm/s: the turn is unseen
    got = at(np.array([0.5, 1.5]))
    assert np.allclose(got[:, 0], [[50.0, 500.0], [150.0, 500.0]])
    assert np.allclose(probe.predictor(sc, cfg.dt_s, 0, "cv")(np.array([3.0]))[0, 0], [0.0, 500.0])  # static at 0
    assert np.allclose(probe.predictor(sc, cfg.dt_s, 25, "cv", cv_horizon=0.25)(np.array([1.5]))[0, 0], [75.0, 500.0])
    assert np.allclose(probe.predictor(sc, cfg.dt_s, 25, "oracle")(np.array([1.5]))[0, 0], [100.0, 550.0])


@pytest.mark.parametrize("predict", ["cv", "oracle"])
def test_a_slow_crossing_obstacle_is_avoided_within_the_speed_limits(probe, cfg, predict):
    sc = _scene(cfg, (_crossing(),))
    fp = probe.fp
    steps = int(round(sc.duration_s / cfg.dt_s))
    still = fp.verify(cfg, sc, np.tile(np.asarray(THETA0), (steps, 1)))
    assert still["collisions"] > 0  # holding the start posture is hit: the obstacle does cross the way
    s = probe.Settings(seed=0, predict=predict, plan_cap=1.0, goals=16)
    row = probe.run_scene(cfg, probe._W["arm"], probe._W["retreats"], sc, s, np.random.default_rng(1))
    assert row["outcome"] == "success", row
    assert row["collisions"] == 0 and row["converged"] and not row["problems"]
    traj = row["trajectory"]
    assert traj.shape == (steps, 7) and np.array_equal(traj[0], np.asarray(THETA0))
    vmax = np.asarray(cfg.joint_speed_max_rad_s) * cfg.dt_s
    assert np.all(np.abs(np.diff(traj, axis=0)) <= vmax)
    assert np.all(traj >= np.asarray(cfg.joint_min_rad)) and np.all(traj <= np.asarray(cfg.joint_max_rad))
    assert row["replans"] == len(range(0, steps - 1, 10))


def test_the_model_prediction_learns_a_circle_and_the_hedge_adds_ghosts(probe, cfg):
    circle = ObstacleSpec(Trajectory("circle", (300.0, 300.0), center=(300.0, 300.0), orbit_radius=40.0, period=2.0,
                                     phase=0.3), 20.0)
    sc = _scene(cfg, (circle, _crossing()))
    ts = np.array([0.6, 1.7, 3.0])
    model = probe.predictor(sc, cfg.dt_s, 25, "model")(ts)
    truth = probe.predictor(sc, cfg.dt_s, 25, "oracle")(ts)
    assert np.allclose(model, truth, atol=1e-6)  # a circle, and a straight mover, both exact
    assert not np.allclose(probe.predictor(sc, cfg.dt_s, 25, "cv")(ts)[:, 0], truth[:, 0], atol=1.0)
    prob = probe.route.Problem.from_scene(probe._W["arm"], sc, 2, 1.0, start_step=25, q0=np.array(THETA0),
                                          centres_at=probe.predictor(sc, cfg.dt_s, 25, "model"))
    probe.hedge(prob, probe.observed(sc, cfg.dt_s, 25))
    assert prob.centres.shape[1] == 2 + 5 and len(prob.radii) == 7  # five ghosts of the straight mover
    assert np.allclose(prob.radii[2:], 30.0)
