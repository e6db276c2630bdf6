"""Each law module's equations on hand-computed cases."""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from lce_ctrl.law.avoiders.arm_lce import LCEArmAvoider
from lce_ctrl.law.avoiders.ee_lce import LCEEndEffectorAvoider, RNG_A, RNG_M
from lce_ctrl.law.planners.neuron_pid import NeuronPIDPlanner
from lce_ctrl.law.step import build_step
from lce_ctrl.law.default import paper_modules
from lce_ctrl.sim.geometry import joint_positions
from lawkit import inputs, module_function, state_with

TH0 = np.radians([-10, 10, 10, 10, 0, 20, 20])


@pytest.fixture(scope="module")
def literal_law(cfg):
    neuron = dataclasses.replace(cfg.neuron, normalisation="scale", input_scale=(1.0, 1.0, 1.0))
    c = dataclasses.replace(cfg, neuron=neuron, feedforward=False)
    return build_step(c, paper_modules(c))


def test_neuron_pid_equations_8_to_12(literal_law):
    law = literal_law
    p = law.cfg.neuron
    planner = NeuronPIDPlanner(p, feedforward=False)
    e = np.array([-120.0, 35.0, 0.4])
    fn = module_function(law, lambda ctx: {"dx": planner.plan(ctx, ca.DM(e))})
    rng = np.random.default_rng(5)
    w = rng.uniform(0.0, 0.1, 9)
    v_prev = rng.uniform(-1, 1, 3)
    x_prev = rng.uniform(-1, 1, 9)
    e1, e2 = np.array([-125.0, 36.0, 0.45]), np.array([-131.0, 37.5, 0.5])
    st = state_with(law, initialised=1.0, neuron_w=w, neuron_v=v_prev, neuron_x=x_prev,
                    error_prev=e1, error_prev2=e2)
    out = fn(inputs(law, TH0), st)
    eps = np.array([e - e1, e, e - 2 * e1 + e2])                                       # eq (8)
    eta = np.array([p.eta_p, p.eta_i, p.eta_d])
    wm = w.reshape(3, 3)
    w_new = wm + eta * v_prev * (x_prev.reshape(3, 3) - v_prev * wm)                 # eq (9)
    v = np.sum(w_new * eps, axis=0)                                                   # eq (10)
    a, b, d = map(np.array, (p.alpha, p.beta, p.delta))
    kappa = (1 - ((a - np.minimum(np.abs(e), a)) / a) ** 2) * b + d                  # eq (12)
    assert np.allclose(out["dx"], kappa * v, rtol=1e-12)                              # eq (11)
    assert np.allclose(out["state:neuron_w"], w_new.ravel())
    assert np.allclose(out["state:error_prev"], e) and np.allclose(out["state:error_prev2"], e1)


def test_neuron_initial_weights_and_kappa_clamp(literal_law):
    law = literal_law
    p = law.cfg.neuron
    planner = NeuronPIDPlanner(p, feedforward=False)
    e = np.array([-900.0, 700.0, 5.0])  # |e| > 2 alpha: eq (12) unclamped would be negative
    fn = module_function(law, lambda ctx: {"dx": planner.plan(ctx, ca.DM(e)), "k": ctx.diagnostics.get("neuron_kappa", 0)})
    out = fn(inputs(law, TH0), np.zeros(law.state.size))
    assert np.allclose(out["diag:neuron_kappa"], np.array(p.beta) + np.array(p.delta))
    # zero state: w = (k_p, k_I, k_d) (eq 10, typo fixed), e(p-1) = e(p-2) = e so only the I input is non-zero
    assert np.allclose(out["dx"], out["diag:neuron_kappa"] * np.array(p.k_i) * e)
    assert np.allclose(out["state:neuron_w"], np.concatenate([p.k_p, p.k_i, p.k_d]))


def test_ee_avoider_far_obstacle_leaves_step_unchanged(law):
    av = LCEEndEffectorAvoider(0.6, 40.0, 1e-4, 12345)
    dx = ca.DM([-5.0, 3.0, 0.01])
    fn = module_function(law, lambda ctx: {"e": av.target_error(ctx), "dx": av.shape(ctx, dx)})
    out = fn(inputs(law, TH0, obstacles=[((0.0, 500.0), (0, 0), 20.0)]), state_with(law, initialised=1.0))
    assert out["diag:f_ee"][0] == 1.0
    assert np.allclose(out["dx"], [-5.0, 3.0, 0.01])


def test_ee_avoider_near_obstacle_circles_toward_object_conserving_energy(law):
    av = LCEEndEffectorAvoider(0.6, 40.0, 1e-4, 12345)
    ee = joint_positions(np.array(law.cfg.link_lengths_mm), TH0)[-1]
    obs = ee + np.array([-60.0, 0.0])            # centre 60 mm to the left: surface distance 40 = d0
    obj = (ee[0] - 300.0, ee[1] + 100.0, 1.5)     # object beyond, slightly up: circle upward
    step = ca.DM([-6.0, 2.0, 0.0])
    fn = module_function(law, lambda ctx: {"e": av.target_error(ctx), "dx": av.shape(ctx, step)})
    out = fn(inputs(law, TH0, obj=obj, obstacles=[(obs, (0, 0), 20.0)]), state_with(law, initialised=1.0, ee_pos_prev=ee))
    f = out["diag:f_ee"][0]
    assert np.isclose(f, 0.5)                                                          # eq (19) at d = d0
    m = np.hypot(6.0, 2.0)
    u_k = np.array([-6.0, 2.0]) / m
    u_c = np.array([0.0, 1.0])                     # perpendicular to T_obs = (-1, 0), toward the object
    expected = m * (np.sqrt(f) * u_k + np.sqrt(1 - f) * u_c)                           # eq (22)
    assert np.allclose(out["dx"][:2], expected, atol=1e-9)
    assert out["state:ee_cross_prev"][0] == -1.0  # c = (T_obs x T_obj)_z = -6000 mm^2


def test_ee_avoider_degenerate_case_uses_previous_then_base_side_then_seeded_rho(law):
    av = LCEEndEffectorAvoider(0.6, 40.0, 1e-4, 12345)
    ee = joint_positions(np.array(law.cfg.link_lengths_mm), TH0)[-1]
    obs = ee + np.array([-50.0, 0.0])
    obj = (ee[0] - 200.0, ee[1], 1.5)              # object exactly behind the obstacle: T_obs x T_obj = 0
    fn = module_function(law, lambda ctx: {"e": av.target_error(ctx), "u_c": ctx.scratch["ee_uc"]})
    u = inputs(law, TH0, obj=obj, obstacles=[(obs, (0, 0), 20.0)])
    out = fn(u, state_with(law, initialised=1.0, ee_cross_prev=-1.0, ee_rng=100.0))   # (23-d): previous side
    assert out["state:ee_cross_prev"][0] == -1.0
    assert np.allclose(np.ravel(out["u_c"])[:2], [0.0, 1.0], atol=1e-12)  # side -1: perp((-1, 0)) = (0, 1)
    # no previous side: pass between the obstacle and the base (base is below the EE here: side +1)
    out = fn(u, state_with(law, initialised=1.0, ee_cross_prev=0.0, ee_rng=100.0))
    assert obs[1] > 0  # the obstacle is above the base: the base's side of it is -y
    assert out["state:ee_cross_prev"][0] == 1.0
    assert np.allclose(np.ravel(out["u_c"])[:2], [0.0, -1.0], atol=1e-12)  # the module's own direction
    # EE, obstacle, object and base all on the x axis: only rho (23-e) can decide
    th = np.zeros(7)
    ee0 = np.array([sum(law.cfg.link_lengths_mm), 0.0])
    u0 = inputs(law, th, obj=(ee0[0] - 300.0, 0.0, 0.0), obstacles=[(ee0 - [50.0, 0.0], (0, 0), 20.0)])
    # only rho's sign is used, and it changes at r = RNG_M / 2: r = 17100, 171, 9063, 21204
    # give rho = +0.013, -0.099, -0.040, +0.040
    for r_prev, side in ((100.0, 1.0), (1.0, -1.0), (53.0, -1.0), (124.0, 1.0)):
        out = fn(u0, state_with(law, initialised=1.0, ee_cross_prev=0.0, ee_rng=r_prev))
        r = (RNG_A * r_prev) % RNG_M
        rho = 0.2 * r / RNG_M - 0.1
        assert np.sign(rho) == side
        assert out["state:ee_rng"][0] == r and out["state:ee_cross_prev"][0] == side
    out0 = fn(u0, np.zeros(law.state.size))                                            # first step: seeded
    assert out0["state:ee_rng"][0] == (RNG_A * 12345.0) % RNG_M


def test_ee_avoider_without_a_valid_obstacle_keeps_no_side(law):
    """An empty obstacle list leaves 0 as the previous side, whatever side was kept before: the
    placeholder of an empty slot (zeros, at the base) is no obstacle whose side could decide the
    first degenerate step of one that appears later (that step takes the base-side rule)."""
    av = LCEEndEffectorAvoider(0.6, 40.0, 1e-4, 12345)
    ee = joint_positions(np.array(law.cfg.link_lengths_mm), TH0)[-1]
    obj = (ee[0] - 200.0, ee[1] + 30.0, 1.5)
    fn = module_function(law, lambda ctx: {"e": av.target_error(ctx)})
    for kept in (-1.0, 1.0, 0.0):
        out = fn(inputs(law, TH0, obj=obj), state_with(law, initialised=1.0, ee_cross_prev=kept, ee_rng=100.0))
        assert out["state:ee_cross_prev"][0] == 0.0 and out["diag:f_ee"][0] == 1.0


@pytest.mark.parametrize("core_name", ["casadi64", "ref32"])
def test_an_obstacle_that_appears_on_the_way_is_circled_as_if_seen_from_the_start(law, core_name):
    """The object straight behind an obstacle (the degenerate case) that the camera reports only
    from the second step: the side the EE takes is the base-side rule's, the one it takes when the
    obstacle is there from the first step (before, the empty step's placeholder at the base decided
    it: the other side in float32, and a signed-zero atan2 of the unwind test in double)."""
    from lce_ctrl.core import make_core

    core = make_core(core_name, law)
    links = np.array(law.cfg.link_lengths_mm)
    th0 = np.radians([-10.0, 10.0, 10.0, 10.0, 0.0, 20.0, 20.0])
    ee = joint_positions(links, th0)[-1]
    obj, obs = (ee[0] - 250.0, ee[1], 1.5), (ee[0] - 100.0, ee[1])
    side = law.state.slice("ee_cross_prev")
    sides = {}
    for hidden in (0, 1):
        th, x = th0, np.zeros(law.state.size, core.dtype)
        for k in range(hidden + 3):
            seen = [] if k < hidden else [(obs, (0.0, 0.0), 20.0)]
            y, x = core.step(inputs(law, th, obj=obj, obstacles=seen).astype(core.dtype), x)
            th = np.asarray(y[law.outputs.slice("theta_cmd")], float)
        sides[hidden] = float(x[side][0])
    assert sides[0] == sides[1] == 1.0     # +1: between the obstacle and the base (below the EE here)


def test_arm_avoider_far_is_zero_and_near_pushes_point_away(law):
    cfg = law.cfg
    av = LCEArmAvoider(cfg.theta2, cfg.d_beta_mm, cfg.point_dls_lambda_mm2, 1.0)
    joints = joint_positions(np.array(cfg.link_lengths_mm), TH0)
    dtheta = np.radians([1.0, 0, 0, 0, 0, 0, 0])   # the task swings the arm about the base
    fn = module_function(law, lambda ctx: {"z": av.null_motion(ctx, ca.DM(dtheta))})
    far = fn(inputs(law, TH0, obstacles=[((-400.0, -400.0), (0, 0), 20.0)]), state_with(law, initialised=1.0))
    assert np.allclose(far["z"], 0.0, atol=1e-12)
    # obstacle just ahead of joint 3 in the direction the rotation moves it (counter-clockwise)
    p = joints[3]
    ahead = p + 45.0 * np.array([-p[1], p[0]]) / np.linalg.norm(p)
    near = fn(inputs(law, TH0, obstacles=[(ahead, (0, 0), 20.0)]), state_with(law, initialised=1.0))
    assert near["diag:d_arm"][0] < 30.0 and near["diag:vartheta"][0] < 0.01
    # the correction moves the nearest point away from the obstacle (J_o z . n > 0)
    eps = 1e-6
    j1 = joint_positions(np.array(cfg.link_lengths_mm), TH0 + eps * near["z"])
    moved = (j1 - joints) / eps
    pts = [(joints[m] + k / 5 * (joints[m + 1] - joints[m]), m, k) for m in range(7) for k in range(1, 6)]
    _, m, k = min(pts, key=lambda t: np.linalg.norm(t[0] - ahead))
    vel = moved[m] + k / 5 * (moved[m + 1] - moved[m])
    n = (joints[m] + k / 5 * (joints[m + 1] - joints[m])) - ahead
    assert np.dot(vel, n) > 0


def test_clearance_scale_slows_only_the_approaching_task(law):
    from lce_ctrl.law.limits.clearance_scale import ClearanceScale

    lim = ClearanceScale(guard_mm=25.0, margin_mm=5.0, null_first=False)  # the scaling alone
    th = np.zeros(7)                               # stretched along +x
    task = np.zeros(7)
    task[0] = 0.01                                 # swings the arm counter-clockwise (+y at the tip)
    fn = module_function(law, lambda ctx: {"out": lim.apply_split(ctx, ca.DM(task), ca.DM.zeros(7))})
    # obstacle 5 mm (the margin) above link 4's middle: the swing would drive it in -> stopped
    p = np.array([118 + 88 * 3.5, 25.0])
    out = fn(inputs(law, th, obstacles=[(p, (0, 0), 20.0)]), state_with(law, initialised=1.0))["out"]
    assert np.allclose(out, 0.0, atol=1e-12)
    # obstacle below the arm: the swing moves away from it -> unchanged
    out = fn(inputs(law, th, obstacles=[(p * [1, -1], (0, 0), 20.0)]), state_with(law, initialised=1.0))["out"]
    assert np.allclose(out, task)
    # far obstacle -> unchanged
    out = fn(inputs(law, th, obstacles=[((100.0, 400.0), (0, 0), 20.0)]), state_with(law, initialised=1.0))["out"]
    assert np.allclose(out, task)
    # 15 mm above (between margin and guard), a fast swing (~21 mm/step at the obstacle): slowed, not stopped
    fast = task * 5
    fn_fast = module_function(law, lambda ctx: {"out": lim.apply_split(ctx, ca.DM(fast), ca.DM.zeros(7))})
    out = fn_fast(inputs(law, th, obstacles=[(p + [0, 10.0], (0, 0), 20.0)]), state_with(law, initialised=1.0))["out"]
    assert 0.0 < out[0] < fast[0]
    reach = 118 + 88 * 3.5                          # the point of link 4 under the obstacle
    centre = 35.0                                   # surface distance 15 mm
    q, q_m, q_g = centre**2, 25.0**2, 45.0**2
    allowed_speed = 14.0 * 45.0 * (q - q_m) / (q_g - q_m) / centre   # mm/step along n
    assert np.isclose(out[0] * reach, allowed_speed, rtol=1e-6)


def test_clearance_null_pass_moves_a_blocked_link_off_the_obstacle(law):
    """At the margin the task is stopped this step, but the null-space pass moves the link
    away by what the task would have driven it in, with the EE nearly still: the next step
    has room, so the link slides along the obstacle instead of stalling against it."""
    from lce_ctrl.law.limits.clearance_scale import ClearanceScale

    th = np.radians([30.0, -40.0, 30.0, 20.0, -30.0, 20.0, 10.0])  # a bent arm (task null space of rank 4)
    task = np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    links = np.array(law.cfg.link_lengths_mm)
    joints = joint_positions(links, th)
    ab = joints[4] - joints[3]
    normal = np.array([-ab[1], ab[0]]) / np.linalg.norm(ab)         # the side the swing moves link 4 to
    p = joints[3] + 0.5 * ab + normal * 25.0                         # 5 mm (the margin) off link 4's middle
    eps = 1e-6

    def run(null_first):
        lim = ClearanceScale(guard_mm=25.0, margin_mm=5.0, null_first=null_first)
        fn = module_function(law, lambda ctx: {"out": lim.apply_split(ctx, ca.DM(task), ca.DM.zeros(7))})
        out = np.array(fn(inputs(law, th, obstacles=[(p, (0, 0), 20.0)]),
                          state_with(law, initialised=1.0))["out"]).ravel()
        moved = (joint_positions(links, th + eps * out) - joints) / eps
        return out, np.dot(0.5 * (moved[3] + moved[4]), normal), np.linalg.norm(moved[-1])

    task_moved = (joint_positions(links, th + eps * task) - joints) / eps
    task_approach = np.dot(0.5 * (task_moved[3] + task_moved[4]), normal)
    assert task_approach > 1.0                                       # the task drives the link in
    out, approach, ee = run(False)
    assert np.allclose(out, 0.0, atol=1e-12)                         # scaling alone: stopped
    out, approach, ee = run(True)
    assert approach < -0.5 * task_approach                           # moved away from the obstacle
    assert ee < 0.05 * np.linalg.norm(task_moved[-1])                # with the EE (nearly) still


def _link_approach(links, th, step, p, m):
    """mm the closest point of link ``m`` moves toward ``p`` for the joint step ``step`` (exact, not linearised)."""
    from lce_ctrl.sim.geometry import point_segment_distance

    before = joint_positions(links, th)
    after = joint_positions(links, th + step)
    return float(point_segment_distance(p, before[m:m + 1], before[m + 1:m + 2])[0]
                 - point_segment_distance(p, after[m:m + 1], after[m + 1:m + 2])[0])


def _safety_chain(law, lim, th, task, avoid, obstacle):
    """ClearanceScale, then the joint speed limit and the position clamp (the law's order)."""
    from lce_ctrl.law.limits.joint_position import JointPositionLimit
    from lce_ctrl.law.limits.joint_speed import JointSpeedLimit

    def build(ctx):
        d = lim.apply_split(ctx, ca.DM(task), ca.DM(avoid))
        d = JointSpeedLimit().apply(ctx, d)
        return {"out": JointPositionLimit().apply(ctx, d)}

    fn = module_function(law, build)
    return np.array(fn(inputs(law, th, obstacles=[obstacle]), state_with(law, initialised=1.0))["out"]).ravel()


def test_clearance_evade_is_not_scaled_down_by_the_joint_speed_limit(law):
    """An obstacle moving into link 5 at the margin while the rest of the motion saturates a
    joint's speed: the speed limit applies before the evade is added, so the link still moves
    away as fast as the obstacle comes (with speed_first=False the evade is scaled down)."""
    from lce_ctrl.law.limits.clearance_scale import ClearanceScale

    links = np.array(law.cfg.link_lengths_mm)
    th = np.zeros(7)
    p = np.array([118 + 88 * 3.5, 25.0])               # 5 mm (the margin) above link 5's middle
    vel = (0.0, -300.0)                                 # coming down at 300 mm/s: 6 mm per step
    task = np.zeros(7)
    task[6] = 0.2                                       # 10 rad/s on the last joint: far over its limit
    outs = {}
    for first in (True, False):
        lim = ClearanceScale(null_first=False, speed_first=first)
        outs[first] = _safety_chain(law, lim, th, task, np.zeros(7), (p, vel, 20.0))
    moved_obstacle = 300.0 * law.cfg.dt_s
    assert _link_approach(links, th, outs[True], p, 4) < -0.9 * moved_obstacle      # keeps ahead of it
    assert _link_approach(links, th, outs[False], p, 4) > -0.5 * moved_obstacle     # scaled: it is hit


def test_clearance_evade_does_not_rely_on_a_joint_at_its_position_limit(law):
    """Joint 2 at its +150 deg limit: an evade that needs it positive would be clamped away, so
    the evade uses the other joints (limit_eps_rad < 0 disables that and the clamp undoes it)."""
    from lce_ctrl.law.limits.clearance_scale import ClearanceScale

    links = np.array(law.cfg.link_lengths_mm)
    th = np.radians([0.0, 150.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    joints = joint_positions(links, th)
    ab = joints[3] - joints[2]
    normal = np.array([-ab[1], ab[0]]) / np.linalg.norm(ab)   # +theta_2 swings link 3 this way
    p = joints[2] + 0.5 * ab - normal * 25.0                  # 5 mm off link 3 on that side's opposite
    vel = tuple(150.0 * normal)                                # ... moving in: the link must go +normal
    outs = {}
    for eps in (1e-4, -1e9):
        lim = ClearanceScale(null_first=False, limit_eps_rad=eps)
        outs[eps] = _safety_chain(law, lim, th, np.zeros(7), np.zeros(7), (p, vel, 20.0))
    moved_obstacle = 150.0 * law.cfg.dt_s
    assert outs[1e-4][1] == 0.0                                             # joint 2 left alone
    assert _link_approach(links, th, outs[1e-4], p, 2) < -0.9 * moved_obstacle
    assert _link_approach(links, th, outs[-1e9], p, 2) > -0.9 * moved_obstacle


def test_nearest_critical_point_matches_brute_force_argmin(law):
    cfg = law.cfg
    av = LCEArmAvoider(cfg.theta2, cfg.d_beta_mm, cfg.point_dls_lambda_mm2, 1.0)
    obs = ca.SX.sym("o", 2)

    def build(ctx):
        d2, point, link = av.nearest_point(ctx, obs)
        return {"d2": d2, "p": point, "link": link}

    u = ca.SX.sym("u", law.inputs.size)
    x = ca.SX.sym("x", law.state.size)
    from lce_ctrl.law.context import StepContext
    from lce_ctrl.law.layout import Vector
    from lce_ctrl.model.chain import PlanarChain

    ctx = StepContext(cfg, PlanarChain(cfg.link_lengths_mm, 5), Vector(law.inputs, u), Vector(law.state, x))
    res = build(ctx)
    f = ca.Function("near", [u, obs], [res["d2"], res["p"], res["link"]])
    rng = np.random.default_rng(11)
    links = np.array(cfg.link_lengths_mm)
    for _ in range(300):
        th = rng.uniform(-2.5, 2.5, 7)
        o = rng.uniform(-500, 600, 2)
        j = joint_positions(links, th)
        pts = [(j[m] + k / 5 * (j[m + 1] - j[m]), m) for m in range(7) for k in range(1, 6)]
        best = min(pts, key=lambda pm: np.sum((pm[0] - o) ** 2))
        d2, p, link = f(inputs(law, th), o)
        assert np.isclose(float(d2), np.sum((best[0] - o) ** 2), rtol=1e-9, atol=1e-6)
        assert int(float(link)) == best[1] and np.allclose(np.array(p).ravel(), best[0])


def test_loop_winding_is_two_pi_inside_the_arm_and_zero_outside(law):
    th = np.radians([90.0, -60.0, -60.0, -60.0, -60.0, -30.0, 0.0])   # curled clockwise around a point
    joints = joint_positions(np.array(law.cfg.link_lengths_mm), th)
    inside = joints[:-1].mean(axis=0)                                   # within the arm + chord polygon
    from matplotlib.path import Path as Polygon
    assert Polygon(np.vstack([joints, joints[:1]])).contains_point(inside)
    for point, expected in ((inside, -2 * np.pi), (np.array([-400.0, -400.0]), 0.0)):
        fn = module_function(law, lambda ctx, p=point: {"w": LCEEndEffectorAvoider.loop_winding(ctx, ca.DM(p))})
        w = fn(inputs(law, th), state_with(law, initialised=1.0))["w"][0]
        assert np.isclose(w, expected, atol=1e-9)


def test_ee_avoider_unwinds_an_obstacle_inside_the_arm(law):
    """Arm curled clockwise around an obstacle (winding -2 pi): eq (23) would circle on toward the
    object; with ``unwind`` the side is the unwrapping one, sign(winding) = -1."""
    th = np.radians([90.0, -60.0, -60.0, -60.0, -60.0, -30.0, 0.0])
    links = np.array(law.cfg.link_lengths_mm)
    joints = joint_positions(links, th)
    ee = joints[-1]
    obs = joints[:-1].mean(axis=0)
    t_obs = obs - ee
    ccw_of_obs = np.array([-t_obs[1], t_obs[0]])
    obj = obs + 1.2 * np.linalg.norm(t_obs) * ccw_of_obs / np.linalg.norm(ccw_of_obs)   # object on side +1
    u = inputs(law, th, obj=(obj[0], obj[1], 0.0), obstacles=[(obs, (0, 0), 15.0)])
    x = state_with(law, initialised=1.0, ee_cross_prev=0.0, ee_rng=100.0)
    sides = {}
    for unwind in (False, True):
        c = dataclasses.replace(law.cfg, ee_unwind=unwind)
        lw = build_step(c, paper_modules(c))
        av = LCEEndEffectorAvoider(0.6, 40.0, 0.1, 12345)
        fn = module_function(lw, lambda ctx: {"e": av.target_error(ctx)})
        sides[unwind] = fn(u, x)["state:ee_cross_prev"][0]
    assert sides[False] == 1.0 and sides[True] == -1.0


def test_clearance_margin_grows_with_the_obstacle_speed(law):
    """20 mm above link 5, the task swinging the arm toward it: a static obstacle lets the link
    come closer (slowed, margin 5 mm); one passing at 300 mm/s (along the link, so it does not
    approach by itself) has a 5 + 0.1 * 300 = 35 mm margin, so the link is kept from it."""
    from lce_ctrl.law.limits.clearance_scale import ClearanceScale

    links = np.array(law.cfg.link_lengths_mm)
    th = np.zeros(7)
    task = np.zeros(7)
    task[0] = 0.002                                   # ~0.9 mm per step at link 5, toward +y
    p = np.array([118 + 88 * 3.5, 40.0])              # surface 20 mm above link 5 (radius 20)
    lim = ClearanceScale(null_first=False)
    static = _safety_chain(law, lim, th, task, np.zeros(7), (p, (0.0, 0.0), 20.0))
    passing = _safety_chain(law, lim, th, task, np.zeros(7), (p, (300.0, 0.0), 20.0))
    assert 0.0 < _link_approach(links, th, static, p, 4)
    assert _link_approach(links, th, passing, p, 4) <= 1e-9


def test_clearance_evade_clears_both_links_of_an_elbow_corner(law):
    """An obstacle moving into the inner corner of an elbow (links 3 and 4 at 90 deg) at
    300 mm/s, inside both links' margins: after the step (obstacle moved too) neither link
    is closer to it (this symmetric case holds in either evade order; the order's effect is
    measured on the randomized suite)."""
    from lce_ctrl.law.limits.clearance_scale import ClearanceScale
    from lce_ctrl.sim.geometry import point_segment_distance

    links = np.array(law.cfg.link_lengths_mm)
    th = np.radians([0.0, 0.0, 0.0, 90.0, 0.0, 0.0, 0.0])
    joints = joint_positions(links, th)
    for heading in (-30.0, -45.0, -60.0):                    # into the corner, (+x, -y)
        p = joints[3] + np.array([-32.0, 32.0])              # 17 mm from both links
        vel = 300.0 * np.array([np.cos(np.radians(heading)), np.sin(np.radians(heading))])
        out = _safety_chain(law, ClearanceScale(null_first=False), th, np.zeros(7), np.zeros(7), (p, vel, 15.0))
        after = joint_positions(links, th + out)
        p2 = p + vel * law.cfg.dt_s
        before_d = point_segment_distance(p, joints[2:4], joints[3:5])
        after_d = point_segment_distance(p2, after[2:4], after[3:5])
        assert np.all(after_d >= before_d - 0.05), (heading, before_d, after_d)


def test_joint_limit_margin_pulls_back_inside_the_band_only(law):
    from lce_ctrl.law.limits.joint_limit_margin import BAND_RAD, GAIN_PER_STEP, joint_limit_margin

    hi, lo = law.cfg.joint_max_rad, law.cfg.joint_min_rad
    th = np.radians([0.0, 140.0, -145.0, 10.0, 129.9, 0.0, 0.0])    # j2, j3 inside the band, j5 just outside
    fn = module_function(law, lambda ctx: {"z": joint_limit_margin(ctx),
                                           "nz": joint_limit_margin(ctx) - ctx.jac_pinv @ (ctx.jac @ joint_limit_margin(ctx)),
                                           "j": ctx.jac})
    out = fn(inputs(law, th), state_with(law, initialised=1.0))
    expected = np.zeros(7)
    expected[1] = -GAIN_PER_STEP * (th[1] - (hi[1] - BAND_RAD))
    expected[2] = GAIN_PER_STEP * ((lo[2] + BAND_RAD) - th[2])
    assert np.allclose(out["z"], expected, atol=1e-12) and expected[1] < 0 < expected[2]
    jac = out["j"].reshape(3, 7)
    assert np.linalg.norm(jac @ out["nz"]) < 0.05 * np.linalg.norm(jac @ out["z"])   # projected: the EE hardly moves


def test_clearance_limit_checks_the_motion_after_the_position_clamp(law):
    """A task that pushes joint 2 past its +150 deg limit: with ``position_first`` the clearance
    limit cuts that share before it checks the links (the later clamp then changes nothing), so
    what it approved is what the arm does. ``clamp_before_evade`` clamps the shaped motion again
    before the evade (the avoidance part can push through a limit too), so only with both off
    does the push reach the output."""
    from lce_ctrl.law.limits.clearance_scale import ClearanceScale

    th = np.radians([0.0, 150.0, -60.0, 0.0, 0.0, 0.0, 0.0])
    task = np.array([0.01, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    far = ((600.0, 600.0), (0.0, 0.0), 15.0)
    for first, clamp, expected_j2 in ((True, False, 0.0), (False, False, 0.05), (False, True, 0.0)):
        lim = ClearanceScale(position_first=first, clamp_before_evade=clamp)
        fn = module_function(law, lambda ctx, lim=lim: {"out": lim.apply_split(ctx, ca.DM(task), ca.DM.zeros(7))})
        out = fn(inputs(law, th, obstacles=[far]), state_with(law, initialised=1.0))["out"]
        assert np.isclose(out[1], expected_j2, atol=1e-12) and np.isclose(out[0], 0.01)


@pytest.mark.parametrize("sin_angle, side", [(0.12, 1.0), (0.08, -1.0)])
def test_ee_avoider_degenerate_tolerance_is_on_the_sine_of_the_angle(law, sin_angle, side):
    """(23-b) is used when |T_obs x T_obj| > tol |T_obs| |T_obj| (tol = 0.1, |sin| of the angle):
    T_obs = (-50, 0), T_obj = 300 (-cos a, -sin a) gives c = (-50)(-300 sin a) = 15000 sin a > 0, side +1;
    at |sin a| = 0.08 < 0.1 the case is degenerate and the previous side (-1) is kept (23-d)."""
    cfg = law.cfg
    av = LCEEndEffectorAvoider(cfg.theta1, cfg.d0_mm, cfg.degenerate_tolerance, cfg.seed)
    assert cfg.degenerate_tolerance == 0.1
    ee = joint_positions(np.array(cfg.link_lengths_mm), TH0)[-1]
    obs = ee + np.array([-50.0, 0.0])
    cos_angle = math.sqrt(1 - sin_angle ** 2)
    obj = (ee[0] - 300.0 * cos_angle, ee[1] - 300.0 * sin_angle, 1.5)
    # the arm-aware shadow (the ray from the obstacle away from the base) is inactive, the object being
    # nearer the base than the obstacle (|obj| = 283 < |obs| = 528 mm), and the arm does not enclose the
    # obstacle, so eq (23) alone picks the side
    assert np.linalg.norm(obj[:2]) < np.linalg.norm(obs)
    fn = module_function(law, lambda ctx: {"e": av.target_error(ctx)})
    out = fn(inputs(law, TH0, obj=obj, obstacles=[(obs, (0, 0), 20.0)]),
             state_with(law, initialised=1.0, ee_cross_prev=-1.0, ee_rng=100.0))
    assert out["state:ee_cross_prev"][0] == side


def _restart_scenes(law):
    """Inputs of a generic step, of the degenerate case (the object straight behind an obstacle:
    the previous side decides), and of a step without obstacles."""
    ee = joint_positions(np.array(law.cfg.link_lengths_mm), TH0)[-1]
    return [inputs(law, TH0, obstacles=[((150.0, 180.0), (30.0, -10.0), 20.0), ((250.0, 100.0), (0, 0), 15.0)]),
            inputs(law, TH0, obj=(ee[0] - 200.0, ee[1], 1.5), obstacles=[(ee + [-50.0, 0.0], (0, 0), 20.0)]),
            inputs(law, TH0)]


@pytest.mark.parametrize("planner,ee,arm", [
    *[(p, "lce", "lce") for p in ("neuron_pid", "fixed_proportion", "fixed_clamping", "virtual_controller",
                                   "classical_pid", "sliding_mode")],
    *[("neuron_pid", e, a) for e in ("apf", "lrcm", "none") for a in ("apf", "cosine", "none")]])
def test_initialised_zero_alone_restarts_the_law(cfg, planner, ee, arm):
    """`initialised = 0` is the law's restart: the step then gives the outputs and next state of
    a zeroed state whatever finite values the other state words hold (a firmware that recovers from a fault
    clears one word, not the whole state). The neuron planner used to read v(p-1) and x(p-1) in
    eq (9) on its first step, and the EE avoider its previous side in the degenerate case."""
    from lce_ctrl.law.registry import build_law

    law = build_law(cfg, planner, ee, arm)
    rng = np.random.default_rng(7)
    init = law.state.slice("initialised")
    state_matters = False
    for u in _restart_scenes(law):
        y0, x0 = (np.array(v).ravel() for v in law.function(u, law.initial_state()))
        for scale in (1.0, 50.0, 1e6):
            stale = rng.normal(0.0, scale, law.state.size)
            stale[init] = 0.0
            y1, x1 = (np.array(v).ravel() for v in law.function(u, stale))
            assert np.array_equal(y0, y1) and np.array_equal(x0, x1), (planner, ee, arm, scale)
            stale[init] = 1.0  # the same words do change the step once initialised
            y1, _ = (np.array(v).ravel() for v in law.function(u, stale))
            state_matters = state_matters or not np.array_equal(y0, y1)
    assert state_matters


def test_a_state_with_a_non_finite_word_is_held_once_then_restarts(cfg):
    """The restart above holds for finite state words; a NaN or inf word (a corrupted memory word:
    finite inputs never make one) is caught by the non-finite guard, which holds one step (fault bit
    nonfinite_input) and zeroes the state, so the next step is the restart itself. Until the twentieth
    session the guard kept the state as it was, and held step after step for ever."""
    from lce_ctrl.law.context import FAULT_BITS
    from lce_ctrl.law.registry import build_law

    law = build_law(cfg, "neuron_pid", "lce", "lce")
    u = _restart_scenes(law)[0]
    flags = law.outputs.slice("fault_flags")
    y0, x0 = (np.array(v).ravel() for v in law.function(u, law.initial_state()))
    for bad in (np.nan, np.inf):
        x = np.array(law.initial_state(), dtype=float).ravel()
        x[law.state.slice("initialised")] = 1.0
        x[law.state.slice("neuron_w")] = bad
        y, x = (np.array(v).ravel() for v in law.function(u, x))
        assert int(y[flags][0]) & (1 << FAULT_BITS["nonfinite_input"]) and not x.any()
        y, x = (np.array(v).ravel() for v in law.function(u, x))
        assert np.array_equal(y, y0) and np.array_equal(x, x0)
