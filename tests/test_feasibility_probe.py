"""tools/feasibility_probe.py: an easy hand-made scene is proven feasible, an impossible one is certified,
and the independent re-check rejects what breaks the suite's rules."""

from __future__ import annotations

import math

import numpy as np
import pytest
from toolkit import PROBE_THETA0, probe_scene, assert_pool_worker_signals, load_tool

from lce_ctrl.config.scenario import ObstacleSpec, Scenario, Trajectory
from lce_ctrl.sim.geometry import joint_positions

THETA0 = PROBE_THETA0


@pytest.fixture(scope="module")
def probe():
    mod = load_tool("feasibility_probe")
    mod._init(mod.Settings(seed=0, time_cap=5.0, margin=1.0, substeps=4, goals=16))
    return mod


def _scene(cfg, obstacles: tuple[ObstacleSpec, ...], duration: float = 3.0) -> Scenario:
    return probe_scene(cfg, obstacles, duration)


def test_an_easy_scene_is_proven_feasible(probe, cfg):
    # one obstacle patrolling well away from the arm's ways: a trajectory exists and passes the re-check
    far = ObstacleSpec(Trajectory("waypoints", (-300.0, -300.0), waypoints=((0.0, -300.0, -300.0),
                                                                              (3.0, -200.0, -350.0))), 20.0)
    sc = _scene(cfg, (far,))
    row = probe.probe_scene(sc, np.random.default_rng(1))
    assert row["verdict"] == "feasible", row
    check = row["check"]
    assert check["ok"] and check["converged"] and check["collisions"] == 0
    assert check["t_converge_s"] >= 1.0 - 1e-9  # the object stops at 1 s
    assert check["max_joint_speed_ratio"] <= 1.0
    assert probe.certify_early_collision(probe.Problem.from_scene(probe._W["arm"], sc, 4, 1.0)) is None


def test_an_impossible_scene_is_certified(probe, cfg):
    # a huge obstacle moves onto the base in one step: every configuration reachable by then collides
    huge = ObstacleSpec(Trajectory("waypoints", (2000.0, 0.0), waypoints=((0.0, 2000.0, 0.0), (0.02, 0.0, 0.0),
                                                                           (3.0, 0.0, 0.0))), 1000.0)
    sc = _scene(cfg, (huge,))
    row = probe.probe_scene(sc, np.random.default_rng(1))
    assert row["verdict"] == "certified infeasible", row
    assert row["certificate"]["step"] == 1
    # the reachability certificate (joints 1-3) proves it too, and finds nothing in the easy scene
    prob = probe.Problem.from_scene(probe._W["arm"], sc, 1, 0.0)
    assert probe.certify_trapped(prob, max_step=5)["step"] == 1
    far = ObstacleSpec(Trajectory("waypoints", (-300.0, -300.0), waypoints=((0.0, -300.0, -300.0),
                                                                              (3.0, -200.0, -350.0))), 20.0)
    easy = probe.Problem.from_scene(probe._W["arm"], _scene(cfg, (far,)), 1, 0.0)
    assert probe.certify_trapped(easy, max_step=5) is None


def test_a_link_that_jumps_an_obstacle_between_steps_is_not_proven_continuous(probe, cfg):
    # the straight arm turns 2.9 deg per step; a 5 mm obstacle sits between two of its grid positions
    # near the EE: clear at every step (the suite's definition), crossed half-way between them
    a = math.radians(1.45)
    dot = ObstacleSpec(Trajectory("static", (600.0 * math.cos(a), 600.0 * math.sin(a))), 5.0)
    sc = _scene(cfg, (dot,), duration=0.2)
    traj = np.zeros((10, 7))
    traj[1:, 0] = math.radians(2.9)
    check = probe.verify(cfg, sc, traj)
    assert check["collisions"] == 0 and check["min_clearance_mm"] > 5.0
    assert not check["continuous"] and check["continuous_unproven_steps"] == [0]
    assert check["min_clearance_between_steps_mm"] < 0


def test_the_recheck_rejects_speed_collisions_and_no_convergence(probe, cfg):
    sc = _scene(cfg, ())
    steps = int(round(sc.duration_s / cfg.dt_s))
    still = np.tile(np.asarray(THETA0), (steps, 1))
    check = probe.verify(cfg, sc, still)
    assert not check["ok"] and "not converged" in check["problems"]
    jump = still.copy()
    jump[1:, 0] += math.radians(10.0)  # 10 deg in one 20 ms step: joint 1 may do 3
    assert any("joint speed" in p for p in probe.verify(cfg, sc, jump)["problems"])
    block = ObstacleSpec(Trajectory("static", tuple(joint_positions(np.asarray(cfg.link_lengths_mm),
                                                                    np.asarray(THETA0))[3])), 20.0)
    check = probe.verify(cfg, _scene(cfg, (block,)), still)
    assert check["collisions"] == steps and not check["ok"]


def test_pool_worker_signals(probe):
    assert_pool_worker_signals(lambda: probe._worker_init(probe.Settings(0, 1.0, 1.0, 4, 4)))
