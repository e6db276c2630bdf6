"""Each baseline module's definition on hand-computed cases (modules evaluated in isolation)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from lce_ctrl.law.avoiders.apf import APFArmAvoider, APFEndEffectorAvoider
from lce_ctrl.law.avoiders.cosine_curve import CosineCurveArmAvoider, cosine_gain
from lce_ctrl.law.avoiders.lrcm import LRCMEndEffectorAvoider
from lce_ctrl.law.avoiders.none import NoArmAvoider, NoEEAvoider
from lce_ctrl.law.planners.classical_pid import ClassicalPIDPlanner
from lce_ctrl.law.planners.fixed_clamping import FixedClampingPlanner
from lce_ctrl.law.planners.fixed_proportion import FixedProportionPlanner
from lce_ctrl.law.planners.sliding_mode import SlidingModePlanner
from lce_ctrl.law.planners.virtual_controller import VirtualControllerPlanner
from lce_ctrl.law.registry import ARM_AVOIDERS, EE_AVOIDERS, PLANNERS, build_law
from lce_ctrl.law.tuning import PAPER_FIRST_STEP, fig8_initial_error, first_step_tuning
from lce_ctrl.sim.geometry import joint_positions
from lawkit import baseline_state_law, inputs, module_function, state_with

TH0 = np.radians([-10, 10, 10, 10, 0, 20, 20])
E = np.array([-120.0, 35.0, 0.4])
OBJ_VEL = np.array([50.0, -25.0, 0.5])   # mm/s, rad/s: dX_obj = (1, -0.5, 0.01) per 20 ms step


@pytest.fixture(scope="module")
def base(cfg):
    """A law whose state layout holds every baseline planner's fields."""
    return baseline_state_law(cfg)


def plan(law, planner, e=E, state=None, obj_vel=OBJ_VEL, theta=TH0):
    fn = module_function(law, lambda ctx: {"dx": planner.plan(ctx, ca.DM(e))})
    return fn(inputs(law, theta, obj_vel=obj_vel), state if state is not None else np.zeros(law.state.size))


def test_fixed_proportion_eq4(base):
    mu = [0.05, 0.04, 0.06]
    out = plan(base, FixedProportionPlanner(mu))
    assert np.allclose(out["dx"], np.array(mu) * E + OBJ_VEL * 0.02)
    assert np.allclose(plan(base, FixedProportionPlanner(mu, feedforward=False))["dx"], np.array(mu) * E)


def test_fixed_clamping_clamps_and_grows_with_the_target(base):
    p = FixedClampingPlanner(10.0, 0.05, feedforward=False)
    dx = plan(base, p)["dx"]
    assert np.allclose(dx[:2], 10.0 * E[:2] / np.linalg.norm(E[:2])) and math.isclose(dx[2], 0.05)
    small = np.array([3.0, -4.0, -0.01])                                 # |e| = 5 < 10: the error itself
    assert np.allclose(plan(base, p, e=small)["dx"], small)
    ff = FixedClampingPlanner(10.0, 0.05)
    w = E + OBJ_VEL * 0.02
    lim = 10.0 + np.hypot(1.0, -0.5)
    dx = plan(base, ff)["dx"]
    assert np.allclose(dx[:2], lim * w[:2] / np.linalg.norm(w[:2]))
    assert math.isclose(dx[2], 0.05 + 0.01)


def test_virtual_controller_mass_damper(base, cfg):
    kp, kd, c = np.array([100.0, 80.0, 120.0]), np.array([20.0, 15.0, 25.0]), np.array([2.0, 1.0, 3.0])
    p = VirtualControllerPlanner(kp, kd, c, feedforward=False)
    dt = 0.02
    assert np.allclose(plan(base, p)["dx"], kp * dt * dt * E)               # first step: K_p dT^2 e
    pose = np.r_[joint_positions(np.array(cfg.link_lengths_mm), TH0)[-1], TH0.sum()]
    prev_pose = pose - np.array([2.0, -1.0, 0.01])
    e_prev = E + np.array([3.0, -1.0, 0.02])
    st = state_with(base, initialised=1.0, vc_pose_prev=prev_pose, vc_error_prev=e_prev)
    out = plan(base, p, state=st)
    v = np.array([2.0, -1.0, 0.01]) / dt
    v_new = v + dt * (kp * E + kd * (E - e_prev) / dt - c * v)
    assert np.allclose(out["dx"], v_new * dt)
    assert np.allclose(out["state:vc_pose_prev"], pose) and np.allclose(out["state:vc_error_prev"], E)


def test_virtual_controller_critical_damping_tuning():
    from lce_ctrl.law.planners.virtual_controller import first_step_tuning as vc

    g = vc(np.array([100.0, 50.0, 1.0]), np.array([4.0, 2.0, 0.04]), 0.02)
    a = np.array(g["kp"]) * 0.02 ** 2
    b = np.array(g["kd"]) * 0.02
    assert np.allclose(a, 0.04)
    # double root of z^2 - (2 - a - b) z + (1 - b) at 1 - sqrt(a)
    for ai, bi in zip(a, b):
        roots = np.roots([1, -(2 - ai - bi), 1 - bi])
        assert np.allclose(roots, 1 - math.sqrt(ai), atol=1e-6)


def test_classical_pid_positional_form(base):
    kp, ki, kd = np.array([0.05, 0.04, 0.06]), np.array([0.001, 0.002, 0.003]), np.array([0.05, 0.04, 0.06])
    p = ClassicalPIDPlanner(kp, ki, kd, feedforward=False)
    out = plan(base, p)
    assert np.allclose(out["dx"], (kp + ki) * E) and np.allclose(out["state:pid_integral"], E)
    s_prev, e_prev = np.array([-500.0, 100.0, 2.0]), np.array([-125.0, 36.0, 0.45])
    st = state_with(base, initialised=1.0, pid_integral=s_prev, pid_error_prev=e_prev)
    out = plan(base, p, state=st)
    assert np.allclose(out["dx"], kp * E + ki * (s_prev + E) + kd * (E - e_prev))


def test_sliding_mode_with_boundary_layer(base):
    lam, k, phi = np.array([1.0, 2.0, 1.5]), np.array([100.0, 50.0, 0.5]), np.array([200.0, 10.0, 1.0])
    p = SlidingModePlanner(lam, k, phi)
    sat = np.clip(E / phi, -1, 1)                                          # x and phi inside the layer, y outside
    assert np.allclose(plan(base, p)["dx"], (OBJ_VEL + lam * E + k * sat) * 0.02)
    assert sat[0] == -0.6 and sat[1] == 1.0


@pytest.mark.parametrize("name", ["fixed_proportion", "virtual_controller", "classical_pid", "sliding_mode"])
def test_fig8_first_step_tuning_is_exact(cfg, base, name):
    planner = PLANNERS[name](cfg)
    planner.feedforward = False
    law = build_law(cfg, planner=name, ee="none", arm="none")
    fn = module_function(law, lambda ctx: {"dx": planner.plan(ctx, ca.DM(fig8_initial_error(cfg)))})
    out = fn(inputs(law, TH0, obj=(203.0, 296.0, 1.535)), np.zeros(law.state.size))
    assert np.allclose(out["dx"], PAPER_FIRST_STEP, rtol=1e-9)


def test_fig8_first_step_tuning_clamping_is_least_squares(cfg):
    e0 = fig8_initial_error(cfg)
    t = first_step_tuning("fixed_clamping", cfg)
    u = e0[:2] / np.linalg.norm(e0[:2])
    assert math.isclose(t["d_pos_mm"], float(np.dot(PAPER_FIRST_STEP[:2], u)))
    assert math.isclose(t["d_att_rad"], 0.03)
    # the residual is orthogonal to the clamped direction (least squares), and small
    resid = np.array(PAPER_FIRST_STEP[:2]) - t["d_pos_mm"] * u
    assert abs(np.dot(resid, u)) < 1e-9 and np.linalg.norm(resid) < 0.1 * np.linalg.norm(PAPER_FIRST_STEP[:2])


def _ee(cfg):
    return joint_positions(np.array(cfg.link_lengths_mm), TH0)[-1]


def test_apf_repulsion_khatib(base, cfg):
    av = APFEndEffectorAvoider(rho0_mm=100.0, eta_mm4=1.4e5, rho_min_mm=1.0)
    ee = _ee(cfg)
    obs = ee + np.array([0.0, 60.0])                                       # centre 60 mm above, radius 20: rho = 40
    dx = ca.DM([-5.0, 3.0, 0.01])
    fn = module_function(base, lambda ctx: {"e": av.target_error(ctx), "dx": av.shape(ctx, dx)})
    out = fn(inputs(base, TH0, obstacles=[(obs, (0, 0), 20.0)]), state_with(base, initialised=1.0))
    push = 1.4e5 * (1 / 40 - 1 / 100) / 40 ** 2                            # 1.3125 mm, along -y
    assert np.allclose(out["dx"], [-5.0, 3.0 - push, 0.01])
    far = fn(inputs(base, TH0, obstacles=[(ee + [0, 130.0], (0, 0), 20.0)]), state_with(base, initialised=1.0))
    assert np.allclose(far["dx"], [-5.0, 3.0, 0.01])                       # rho = 110 > rho0
    inside = fn(inputs(base, TH0, obstacles=[(ee + [0, 5.0], (0, 0), 20.0)]), state_with(base, initialised=1.0))
    assert np.allclose(inside["dx"], [-5.0, 3.0 - 14.0, 0.01])             # capped at v_max dT = 14 mm


def test_apf_arm_pushes_the_nearest_point_away(base, cfg):
    av = APFArmAvoider(cfg.point_dls_lambda_mm2, 1.0)
    pts = joint_positions(np.array(cfg.link_lengths_mm), TH0)
    mid = 0.5 * (pts[2] + pts[3])
    n = np.array([-(pts[3] - pts[2])[1], (pts[3] - pts[2])[0]])
    n /= np.linalg.norm(n)
    obs = mid + 50.0 * n                                                   # 50 mm off link 3's middle, radius 20
    fn = module_function(base, lambda ctx: {"z": av.null_motion(ctx, ca.DM.zeros(7)),
                                            "jz": ctx.chain.point_velocity(ctx.pts, ca.DM(mid), 2,
                                                                           av.null_motion(ctx, ca.DM.zeros(7)))})
    out = fn(inputs(base, TH0, obstacles=[(obs, (0, 0), 20.0)]), state_with(base, initialised=1.0))
    assert np.all(out["z"][3:] == 0)                                       # joints past link 3 do not move it
    assert np.dot(out["jz"], n) < 0                                        # the point moves away (toward -n)


def test_lrcm_rotates_an_inward_step_onto_the_tangent(base, cfg):
    av = LRCMEndEffectorAvoider(rho0_mm=100.0, rho1_mm=40.0)
    ee = _ee(cfg)
    obs = ee + np.array([-50.0, 0.0])                                      # rho = 30 < rho1: no inward component
    dx = ca.DM([-10.0, 0.0, 0.02])                                         # straight at the obstacle
    obj = (ee[0] - 200.0, ee[1] + 80.0, 1.5)                               # object beyond, above: tangent +y
    fn = module_function(base, lambda ctx: {"e": av.target_error(ctx), "dx": av.shape(ctx, dx)})
    out = fn(inputs(base, TH0, obj=obj, obstacles=[(obs, (0, 0), 20.0)]), state_with(base, initialised=1.0))
    assert np.allclose(out["dx"], [0.0, 10.0, 0.02], atol=1e-9)
    # half way in the ramp (rho = 70): cone half-angle pi/4, the step is rotated to 45 deg
    out = fn(inputs(base, TH0, obj=obj, obstacles=[(ee + [-90.0, 0.0], (0, 0), 20.0)]), state_with(base, initialised=1.0))
    assert np.allclose(out["dx"][:2], 10.0 * np.array([-math.sqrt(0.5), math.sqrt(0.5)]), atol=1e-9)
    # an outward step is left alone
    fn2 = module_function(base, lambda ctx: {"e": av.target_error(ctx), "dx": av.shape(ctx, ca.DM([10.0, 1.0, 0.0]))})
    out = fn2(inputs(base, TH0, obj=obj, obstacles=[(obs, (0, 0), 20.0)]), state_with(base, initialised=1.0))
    assert np.allclose(out["dx"], [10.0, 1.0, 0.0])


def test_cosine_gain_piecewise():
    d = ca.SX.sym("d")
    f = ca.Function("g", [d], [cosine_gain(d, 80.0, 100.0)])
    assert float(f(50.0)) == 1.0 and float(f(80.0)) == 1.0 and float(f(100.0)) == 0.0 and float(f(150.0)) == 0.0
    assert math.isclose(float(f(90.0)), 0.5) and math.isclose(float(f(85.0)), 0.5 * (1 + math.cos(math.pi / 4)))


def test_cosine_arm_push_scales_with_the_gain(base, cfg):
    av = CosineCurveArmAvoider(cfg.point_dls_lambda_mm2, 1.0, 80.0, 100.0, 2.0)
    pts = joint_positions(np.array(cfg.link_lengths_mm), TH0)
    mid = pts[2] + 0.4 * (pts[3] - pts[2])                                 # a critical point of link 3
    n = np.array([-(pts[3] - pts[2])[1], (pts[3] - pts[2])[0]])
    n /= np.linalg.norm(n)

    def z_at(dist):
        fn = module_function(base, lambda ctx: {"z": av.null_motion(ctx, ca.DM.zeros(7))})
        return fn(inputs(base, TH0, obstacles=[(mid + (dist + 20.0) * n, (0, 0), 20.0)]), state_with(base, initialised=1.0))

    assert np.allclose(z_at(120.0)["z"], 0.0)
    z85, z60 = z_at(85.0)["z"], z_at(60.0)["z"]
    assert np.linalg.norm(z60) > 0
    assert np.allclose(z85, 0.5 * (1 + math.cos(math.pi / 4)) * z60, rtol=1e-9)   # same point, same n: z = g(d) z_max
    assert np.allclose(z_at(60.0)["diag:vartheta"][0], 0.0)


def test_no_avoidance_is_a_pass_through(base):
    ee, arm = NoEEAvoider(), NoArmAvoider()
    dx = ca.DM([-5.0, 3.0, 0.01])
    fn = module_function(base, lambda ctx: {"e": ee.target_error(ctx), "dx": ee.shape(ctx, dx),
                                            "z": arm.null_motion(ctx, ca.DM.ones(7))})
    out = fn(inputs(base, TH0, obstacles=[((300.0, 200.0), (0, 0), 20.0)]), state_with(base, initialised=1.0))
    assert np.allclose(out["dx"], [-5.0, 3.0, 0.01]) and np.allclose(out["z"], 0.0)


def _one_sx_graph_without_calls(f: ca.Function) -> bool:
    if not f.is_a("SXFunction") or f.has_free():
        return False
    return all(int(f.instruction_id(k)) != ca.OP_CALL for k in range(f.n_instructions()))


def test_registry_builds_every_combination_branch_free(cfg):
    for p in PLANNERS:
        law = build_law(cfg, planner=p, ee="none", arm="none")
        assert law.function.n_in() == 2
    for e in EE_AVOIDERS:
        for a in ARM_AVOIDERS:
            law = build_law(cfg, ee=e, arm=a)
            # branch-free: no Python-level switch survives; the function is one SX graph with no calls
            # (the old check, "if_else" not in the class name "Function", could not fail)
            assert _one_sx_graph_without_calls(law.function), (e, a)
    with pytest.raises(ValueError, match="unknown planner"):
        build_law(cfg, planner="nope")
