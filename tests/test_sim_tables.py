"""The simulator's tables: World.at_step and the recorder's batched clearances give the per-step values."""

from __future__ import annotations

import numpy as np
import pytest

from lce_ctrl.compare.random_suite import random_scene
from lce_ctrl.config import load_scenario
from lce_ctrl.sim import world as world_module
from lce_ctrl.sim.geometry import arm_clearance, joint_positions
from lce_ctrl.sim.record import Recorder
from lce_ctrl.sim.world import World


def _scenes(cfg):
    """Every shipped scenario and random scenes: static, linear, waypoint and circling motions."""
    out = [load_scenario(n) for n in ("fig8", "fig9", "fig10", "fig11", "fig12")]
    out += [random_scene(0, i, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad) for i in range(8)]
    motions = {o.trajectory.motion for sc in out for o in sc.obstacles} | {sc.object.motion for sc in out}
    assert {"static", "waypoints", "circle"} <= motions
    return out


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def test_at_step_is_what_the_per_time_samples_give(cfg, monkeypatch):
    monkeypatch.setattr(world_module, "STEP_TABLE", 37)  # several tables, and a step on each edge
    dt = cfg.dt_s
    for sc in _scenes(cfg):
        w = World(sc, dt)
        for p in list(range(0, 120)) + [36, 37, 38, 499, 0]:  # in order, then back to earlier tables
            t = p * dt
            obj, vel, obs = w.at_step(p)
            assert _same(obj, w.object_pose(t)) and _same(vel, w.object_velocity(t)), (sc.name, p)
            want = w.obstacles(t)
            assert len(obs) == len(want)
            for o, o_want in zip(obs, want):
                assert _same(o.pos, o_want.pos) and _same(o.vel, o_want.vel) and o.radius == o_want.radius


def test_the_first_step_reports_zero_velocities(cfg):
    sc = load_scenario("fig12")
    _, vel, obs = World(sc, cfg.dt_s).at_step(0)
    assert not vel.any() and all(not o.vel.any() for o in obs)
    _, vel, obs = World(sc, cfg.dt_s).at_step(1)
    assert any(o.vel.any() for o in obs)  # fig12's obstacles move from the start


def test_recorded_clearances_are_each_steps_arm_clearance(law, monkeypatch):
    """Measured on first reading, in batches of steps with the same obstacle count; steps recorded
    after a reading are measured at the next one."""
    monkeypatch.setattr("lce_ctrl.sim.record.CLEARANCE_BATCH", 3)
    rng = np.random.default_rng(2)
    rec = Recorder(law)
    links = np.asarray(law.cfg.link_lengths_mm)
    kept = []
    for k in range(23):
        theta = rng.uniform(-2.0, 2.0, law.cfg.n_joints)
        count = [2, 2, 0, 4, 4, 4, 4, 1][k % 8]
        obstacles = [(rng.uniform(-400.0, 400.0, 2), float(rng.uniform(10.0, 30.0))) for _ in range(count)]
        rec.add(0.02 * k, theta, np.zeros(law.outputs.size), np.zeros(3), obstacles)
        kept.append((theta, obstacles))
        if k == 10:
            assert len(rec.clearance) == 11
    assert len(rec.clearance) == 23
    for (theta, obstacles), got in zip(kept, rec.clearance):
        joints = joint_positions(links, theta)
        assert _same(got, [arm_clearance(joints, p, r) for p, r in obstacles])


def test_a_recorder_filled_by_hand_keeps_what_was_appended(law):
    """Tests and tools build records without ``add``: the clearance list is theirs to append to."""
    rec = Recorder(law)
    rec.clearance.append(np.array([3.0, -1.0]))
    rec.clearance.append(np.array([]))
    assert [c.tolist() for c in rec.clearance] == [[3.0, -1.0], []]


@pytest.mark.parametrize("name", ["fig9", "fig12"])
def test_a_run_records_each_steps_clearance(law, name):
    from lce_ctrl.core import make_core
    from lce_ctrl.sim.runner import simulate

    sc = load_scenario(name)
    rec = simulate(law, make_core("casadi64", law), sc, progress=False).recorder
    links = np.asarray(law.cfg.link_lengths_mm)
    for k in range(0, len(rec.t), 25):
        joints = joint_positions(links, rec.theta[k])
        assert _same(rec.clearance[k], [arm_clearance(joints, p, r) for p, r in rec.obstacles[k]])
