"""tools/posture_probe.py: its goal posture reaches the goal, gain 0 is the shipped law, the pull acts only when stuck."""

from __future__ import annotations

import numpy as np
import pytest
from toolkit import assert_pool_worker_signals, load_tool

from lce_ctrl.compare.random_suite import random_scene
from lce_ctrl.sim.geometry import joint_positions


@pytest.fixture(scope="module")
def probe():
    mod = load_tool("posture_probe")
    mod._init(0.05, "near", 1.0)
    return mod


def test_the_goal_posture_reaches_the_final_object_pose(probe, cfg):
    sc = random_scene(0, 15, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad)
    q, clear = probe.goal_posture(sc, cfg, "near")
    goal = np.asarray(sc.object.at(sc.duration_s)[:3], float)
    ee = joint_positions(np.asarray(cfg.link_lengths_mm), q)[-1]
    assert np.allclose(ee, goal[:2], atol=1e-6)
    assert (np.sum(q) - goal[2] + np.pi) % (2 * np.pi) - np.pi == pytest.approx(0.0, abs=1e-9)
    assert np.all(q >= np.asarray(cfg.joint_min_rad)) and np.all(q <= np.asarray(cfg.joint_max_rad))
    assert clear > 10.0  # the suite only keeps scenes whose goal can be held 10 mm clear


def test_gain_zero_is_the_shipped_law(probe, law):
    rng = np.random.default_rng(3)
    core = probe.ParamCore(probe._W["law"], rng.uniform(-1, 1, law.cfg.n_joints), 0.0)
    for _ in range(3):
        u = np.zeros(law.inputs.size)
        u[law.inputs.slice("theta_meas")] = rng.uniform(-0.5, 0.5, law.cfg.n_joints)
        u[law.inputs.slice("object_pose")] = (300.0, 200.0, 0.5)
        x = np.zeros(law.state.size)
        y_ref, x_ref = law.function(u, x)
        y, xn = core.step(u, x)
        assert np.array_equal(y, np.asarray(y_ref).ravel()) and np.array_equal(xn, np.asarray(x_ref).ravel())


def test_the_pull_moves_the_arm_toward_the_goal_posture_without_moving_the_ee(probe, law):
    theta = np.radians([10.0, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0])
    u = np.zeros(law.inputs.size)
    u[law.inputs.slice("theta_meas")] = theta
    ee = joint_positions(np.asarray(law.cfg.link_lengths_mm), theta)[-1]
    u[law.inputs.slice("object_pose")] = (*ee, np.sum(theta))  # at the object: the task step is zero
    x = np.asarray(law.function(u, np.zeros(law.state.size))[1]).ravel()  # initialised state
    q_goal = theta + np.radians([5.0, -5.0, 5.0, -5.0, 5.0, -5.0, 0.0])
    y, _ = probe.ParamCore(probe._W["law"], q_goal, 0.05).step(u, x)
    step = y[law.outputs.slice("theta_cmd")] - theta
    assert float(step @ (q_goal - theta)) > 0  # toward the goal posture
    links = np.asarray(law.cfg.link_lengths_mm)
    moved = joint_positions(links, theta + step)[-1]
    unprojected = joint_positions(links, theta + 0.05 * (q_goal - theta))[-1]
    # eq (25)'s projection: the EE moves less than a tenth of what the raw pull would move it
    assert np.linalg.norm(moved - ee) < 0.1 * np.linalg.norm(unprojected - ee)


def _gain_recording_core(probe, law):
    """A stuck-gated core (window 0.1 s) and the list of the pull gains it passes the law, step by step."""
    core = probe.ParamCore(probe._W["law"], np.zeros(law.cfg.n_joints), 0.05, stuck_s=0.1, dt_s=0.02)
    gains: list[float] = []
    inner = core.law.function

    def record(u, x, p):
        gains.append(float(p[-1]))
        return inner(u, x, p)

    core.law = type("L", (), {"function": staticmethod(record), "outputs": law.outputs})()
    return core, gains


def test_the_stuck_gate_turns_the_pull_on_only_without_progress(probe, law):
    core, gains = _gain_recording_core(probe, law)
    u = np.zeros(law.inputs.size)
    u[law.inputs.slice("theta_meas")] = np.radians([10.0, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0])
    u[law.inputs.slice("object_pose")] = (100.0, -300.0, 0.0)  # far: the error stays above 4 mm
    x = np.zeros(law.state.size)
    for _ in range(12):
        core.step(u, x)  # the same measured angles every step: no progress
    assert gains[:6] == [0.0] * 6  # the first window is still filling
    assert gains[6:] and all(g == 0.05 for g in gains[6:])


def test_a_pool_worker_takes_the_pools_sigterm_as_the_end_not_a_traceback(probe, monkeypatch):
    """run_tool's block gives SIGTERM a handler that raises KeyboardInterrupt, and fork hands it to the pool's
    workers: the pool's terminate() at the end of every run printed a traceback per worker."""
    monkeypatch.setattr(probe, "_init", lambda *args: None)  # the handlers only (no law is built)
    assert_pool_worker_signals(lambda: probe._worker_init(0.05, "near", 1.0))


def test_the_stuck_gate_leaves_the_pull_off_while_the_ee_comes_nearer(probe, law):
    """The gate's other half: an error that falls by more than 5 mm per window never turns the pull on
    (the test above holds the error still, so a gate that ignored progress passed it too)."""
    core, gains = _gain_recording_core(probe, law)
    theta = np.radians([10.0, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0])
    ee = joint_positions(np.asarray(law.cfg.link_lengths_mm), theta)[-1]
    far = np.array([100.0, -300.0])
    x = np.zeros(law.state.size)
    for k in range(12):  # the object comes 3 mm nearer the EE every step: 15 mm per window of 5
        u = np.zeros(law.inputs.size)
        u[law.inputs.slice("theta_meas")] = theta
        obj = far + (ee - far) * (3.0 * k / np.linalg.norm(ee - far))
        u[law.inputs.slice("object_pose")] = (*obj, 0.0)
        core.step(u, x)
    assert np.all(np.diff(core.errors) < -2.0)  # the error does fall
    assert gains == [0.0] * 12
