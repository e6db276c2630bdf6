"""lce_ctrl.plan.motion: from the past alone, a circle and a patrol that has reversed are predicted
exactly, a patrol before its reversal at constant velocity, and the hedge ghosts reverse on time."""

from __future__ import annotations

import math

import numpy as np
import pytest
from lce_ctrl.config.scenario import Trajectory
from lce_ctrl.plan import motion

DT = 0.02


@pytest.fixture(scope="module")
def mm():
    return motion


def _seen(traj: Trajectory, step: int) -> np.ndarray:
    return traj.at_many(np.arange(step + 1) * DT)[:, :2]


def _patrol(a=(300.0, 0.0), b=(300.0, 150.0), speed=100.0, legs=8) -> Trajectory:
    leg = math.dist(a, b) / speed
    rows = tuple((k * leg, *(a, b)[k % 2]) for k in range(legs))
    return Trajectory("waypoints", a, waypoints=rows)


def test_a_circle_is_predicted_exactly_from_three_positions(mm):
    circle = Trajectory("circle", (200.0, 100.0), center=(200.0, 100.0), orbit_radius=50.0, period=1.3, phase=0.7)
    at = mm.one_obstacle(_seen(circle, 2), DT)
    tau = np.array([0.0, 0.37, 2.0, 5.55])
    assert np.allclose(at(tau), circle.at_many(2 * DT + tau)[:, :2], atol=1e-6)


def test_a_patrol_after_its_first_reversal_is_predicted_exactly(mm):
    patrol = _patrol()  # 1.5 s legs: reverses at 1.5 s, between steps 75 and 76 it is exactly there
    odd = _patrol(speed=97.0)  # 1.546 s legs: the reversal falls between two steps
    for traj, step in ((patrol, 90), (odd, 80), (odd, 200)):
        at = mm.one_obstacle(_seen(traj, step), DT)
        tau = np.linspace(0.0, 6.0, 301)
        assert np.max(np.linalg.norm(at(tau) - traj.at_many(step * DT + tau)[:, :2], axis=1)) < 1e-6


def test_a_patrol_before_its_reversal_is_constant_velocity(mm):
    patrol = _patrol()
    at = mm.one_obstacle(_seen(patrol, 50), DT)  # at 1.0 s, 100 mm/s up, the end at 150 mm unseen
    assert np.allclose(at(np.array([0.0, 1.0])), [[300.0, 100.0], [300.0, 200.0]])


def test_a_standing_obstacle_stays_and_an_unseen_one_does_not_exist(mm):
    still = np.tile([[10.0, 20.0]], (5, 1))
    assert np.allclose(mm.one_obstacle(still, DT)(np.array([0.0, 3.0])), [[10.0, 20.0]] * 2)
    assert mm.predict(np.zeros((4, 0, 2)), DT)(np.array([0.0, 1.0])).shape == (2, 0, 2)


def test_the_ghosts_hedge_a_mover_that_may_still_reverse_and_no_other(mm):
    patrol = _patrol()
    circle = Trajectory("circle", (200.0, 100.0), center=(200.0, 100.0), orbit_radius=50.0, period=1.3, phase=0.7)
    seen = np.stack([_seen(patrol, 50), _seen(circle, 50)], axis=1)
    at, owners = mm.ghosts(seen, DT)
    assert owners == [0] * len(mm.GHOST_REVERSALS_S)  # the circle is exact: no ghost
    g = at(np.array([0.2, 0.3, 0.6, 0.61]))
    # the ghost reversing 0.1 s from now is back 0.1 s later where it was 0.1 s ahead: 0.2 s -> 100 + 0
    assert np.allclose(g[0, 1], [300.0, 100.0]) and np.allclose(g[1, 1], [300.0, 90.0])
    assert np.all(g[3] >= mm.FAR_MM)  # past the ghost horizon they are out of the way
    _, none = mm.ghosts(np.stack([_patrol().at_many(np.arange(100) * DT)[:, :2]], axis=1), DT)
    assert none == []  # reversed once: its model is exact, no ghost
