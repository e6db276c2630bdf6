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
        assert law.function.n_in() == 2 and law.modules.planner.name == p, p
        assert _one_sx_graph_without_calls(law.function), p
    for e in EE_AVOIDERS:
        for a in ARM_AVOIDERS:
            law = build_law(cfg, ee=e, arm=a)
            # branch-free: no Python-level switch survives; the function is one SX graph with no calls
            # (the old check, "if_else" not in the class name "Function", could not fail)
            assert _one_sx_graph_without_calls(law.function), (e, a)
    with pytest.raises(ValueError, match="unknown planner"):
        build_law(cfg, planner="nope")


# ---------------------------------------------------------------- cases added by the mutation review
# Each expected number is worked out by hand from the module's docstring (shown in the comments).

def test_fixed_clamping_attitude_inside_the_clamp_keeps_the_feedforward(base):
    # e = (3, -4, 0.02), dX_obj = (1, -0.5, 0.01): w_pos = (4, -4.5), |w_pos| = 6.02 < 10 + 1.118,
    # w_phi = 0.03 < 0.05 + 0.01: both inside their clamps, so dX = w = e + dX_obj
    dx = plan(base, FixedClampingPlanner(10.0, 0.05), e=np.array([3.0, -4.0, 0.02]))["dx"]
    assert np.allclose(dx, [4.0, -4.5, 0.03], rtol=1e-12)


def test_fixed_clamping_tuning_of_a_negative_attitude_step():
    from lce_ctrl.law.planners.fixed_clamping import clamp_mag
    from lce_ctrl.law.planners.fixed_clamping import first_step_tuning as fc

    # e0 = (-100, 50, -0.5), dX0 = (-20, 10, -0.03): dX0_pos is parallel to e0_pos, so
    # D_pos = |dX0_pos| = sqrt(400 + 100) = 22.3607; D_phi = |dX0_phi| = 0.03 (a magnitude, never negative)
    t = fc(np.array([-100.0, 50.0, -0.5]), np.array([-20.0, 10.0, -0.03]), 0.02)
    assert math.isclose(t["d_pos_mm"], math.sqrt(500.0), rel_tol=1e-12)
    assert math.isclose(t["d_att_rad"], 0.03, rel_tol=1e-12)
    # and the first attitude step is then ClampMag(-0.5, 0.03) = -0.03, toward the target
    assert math.isclose(float(clamp_mag(ca.DM(-0.5), ca.DM(t["d_att_rad"]))), -0.03, rel_tol=1e-12)


def test_classical_pid_first_step_tuning_gains():
    from lce_ctrl.law.planners.classical_pid import first_step_tuning as pid

    # mu = dX0 / e0 = (0.2, 0.2, 0.06); T_i = 2 s, T_d = dT = 0.02 s:
    # K_p = mu / (1 + 0.02 / 2) = mu / 1.01, K_i = K_p 0.02 / 2 = K_p / 100, K_d = K_p T_d / dT = K_p
    g = pid(np.array([-100.0, 50.0, 0.5]), np.array([-20.0, 10.0, 0.03]), 0.02)
    kp = np.array([0.2, 0.2, 0.06]) / 1.01
    assert np.allclose(g["kp"], kp, rtol=1e-12)
    assert np.allclose(g["ki"], kp / 100, rtol=1e-12)
    assert np.allclose(g["kd"], kp, rtol=1e-12)
    g = pid(np.array([-100.0, 50.0, 0.5]), np.array([-20.0, 10.0, 0.03]), 0.02, t_i=1.0, t_d=0.04)
    kp = np.array([0.2, 0.2, 0.06]) / 1.02                 # 1 + 0.02 / 1
    assert np.allclose(g["ki"], kp * 0.02, rtol=1e-12) and np.allclose(g["kd"], 2 * kp, rtol=1e-12)


def test_classical_pid_state_is_the_sum_and_the_last_error(base):
    p = ClassicalPIDPlanner([0.05] * 3, [0.001] * 3, [0.05] * 3, feedforward=False)
    s_prev, e_prev = np.array([-500.0, 100.0, 2.0]), np.array([-125.0, 36.0, 0.45])
    out = plan(base, p, state=state_with(base, initialised=1.0, pid_integral=s_prev, pid_error_prev=e_prev))
    assert np.allclose(out["state:pid_integral"], [-620.0, 135.0, 2.4], rtol=1e-12)   # S(p-1) + e(p)
    assert np.allclose(out["state:pid_error_prev"], E, rtol=1e-12)                    # e(p) for the next step


def _with_stale_slot(law, u, slot, pos, radius=20.0):
    """An empty slot (valid = 0) that still carries an obstacle's position: it must be ignored."""
    base_i = law.inputs["obstacles"].offset + 6 * slot
    u = u.copy()
    u[base_i:base_i + 6] = [pos[0], pos[1], 0.0, 0.0, radius, 0.0]
    return u


def test_apf_ee_sums_every_obstacle_in_range_and_keeps_the_attitude(base, cfg):
    av = APFEndEffectorAvoider()                            # DEFAULTS: rho0 100, eta 1.4e5, rho_min 1
    ee = _ee(cfg)
    # obstacle 1: centre at ee + (30, 40) (50 mm), radius 20: rho = 30, n = (-0.6, -0.8),
    #   |dx| = 1.4e5 (1/30 - 1/100) / 30^2 = 1.4e5 * 0.0233333 / 900 = 3.62963 mm
    # obstacle 2: centre at ee + (-70, 0), radius 20: rho = 50, n = (1, 0),
    #   |dx| = 1.4e5 (1/50 - 1/100) / 50^2 = 0.56 mm
    obs = [(ee + [30.0, 40.0], (0, 0), 20.0), (ee + [-70.0, 0.0], (0, 0), 20.0)]
    dx = ca.DM([-5.0, 3.0, 0.01])
    obj = (150.0, 350.0, 1.5)
    fn = module_function(base, lambda ctx: {"e": av.target_error(ctx), "dx": av.shape(ctx, dx)})
    u = _with_stale_slot(base, inputs(base, TH0, obj=obj, obstacles=obs), 2, ee + [10.0, 0.0])
    out = fn(u, state_with(base, initialised=1.0))
    p1 = 1.4e5 * (1 / 30 - 1 / 100) / 900
    assert math.isclose(p1, 3.6296296296296, rel_tol=1e-12)
    expected = [-5.0 - 0.6 * p1 + 0.56, 3.0 - 0.8 * p1]
    assert np.allclose(out["dx"][:2], expected, rtol=1e-9)
    assert out["dx"][2] == 0.01                                                   # attitude step untouched
    assert math.isclose(out["diag:d_ee"][0], 30.0, rel_tol=1e-9)                 # the nearest surface
    # plain error (eq 6-7): X_obj - X, attitude 1.5 - 60 deg = 0.452802 rad (sum of Theta0 = 60 deg)
    assert np.allclose(out["e"], [obj[0] - ee[0], obj[1] - ee[1], 1.5 - math.radians(60.0)], rtol=1e-12)


def test_apf_and_cosine_defaults_are_the_documented_tuning(cfg):
    from lce_ctrl.law.avoiders import apf, cosine_curve

    # APF: rho0 = 100, rho_min = 1, eta such that the push at rho = 20 is the EE step limit 14 mm:
    # eta = 14 / ((1/20 - 1/100) / 20^2) = 14 / (0.04 / 400) = 1.4e5
    assert apf.DEFAULTS == {"rho0_mm": 100.0, "eta_mm4": 1.4e5, "rho_min_mm": 1.0}
    assert math.isclose(1.4e5 * (1 / 20 - 1 / 100) / 400, cfg.ee_speed_max_mm_s * cfg.dt_s, rel_tol=1e-12)
    # cosine curve: [80, 100] mm, v_push = 2 mm per step; LCE's theta(d) there is 0.018 and 0.982
    assert cosine_curve.DEFAULTS == {"d_min_mm": 80.0, "d_max_mm": 100.0, "v_push_mm": 2.0}
    theta = [0.5 * (math.tanh(0.2 * (d - 90.0)) + 1) for d in (80.0, 100.0)]   # 0.5 (1 -+ tanh 2)
    assert round(theta[0], 3) == 0.018 and round(theta[1], 3) == 0.982
    built = ARM_AVOIDERS["cosine"](cfg)
    assert (built.d_min, built.d_max, built.v_push) == (80.0, 100.0, 2.0)
    built = EE_AVOIDERS["apf"](cfg)
    assert (built.rho0, built.eta, built.rho_min) == (100.0, 1.4e5, 1.0)


def test_lrcm_cone_widens_by_beta_out(base, cfg):
    av = LRCMEndEffectorAvoider(rho0_mm=100.0, rho1_mm=40.0, beta_out_rad=0.2)
    ee = _ee(cfg)
    obs = ee + np.array([-50.0, 0.0])                       # rho = 30 < rho1: g = 1, n = (1, 0)
    obj = (ee[0] - 200.0, ee[1] + 80.0, 1.5)                # tangent t = +y
    fn = module_function(base, lambda ctx: {"e": av.target_error(ctx), "dx": av.shape(ctx, ca.DM([-10.0, 0.0, 0.02]))})
    out = fn(inputs(base, TH0, obj=obj, obstacles=[(obs, (0, 0), 20.0)]), state_with(base, initialised=1.0))
    # psi_min = pi/2 + 0.2; w' = 10 (cos(psi_min) (-n) + sin(psi_min) t) = 10 (sin 0.2, cos 0.2)
    assert np.allclose(out["dx"], [10 * math.sin(0.2), 10 * math.cos(0.2), 0.02], rtol=1e-12)


def test_lrcm_a_tangential_step_is_on_the_cone_not_inside_it(base, cfg):
    av = LRCMEndEffectorAvoider(rho0_mm=100.0, rho1_mm=40.0)
    ee = _ee(cfg)
    obs = ee + np.array([-50.0, 0.0])                       # g = 1: psi_min = pi/2
    obj = (ee[0] - 200.0, ee[1] + 80.0, 1.5)                # the object's side is +y
    # a step along -t (tangential, away from the object's side): psi = atan2(10, 0) = pi/2 = psi_min,
    # not inside the cone ("psi < psi_min"), so it is left alone rather than flipped to +t
    fn = module_function(base, lambda ctx: {"e": av.target_error(ctx), "dx": av.shape(ctx, ca.DM([0.0, -10.0, 0.0]))})
    out = fn(inputs(base, TH0, obj=obj, obstacles=[(obs, (0, 0), 20.0)]), state_with(base, initialised=1.0))
    assert np.allclose(out["dx"], [0.0, -10.0, 0.0], atol=1e-12)


def test_avoider_ranges_must_not_be_empty(cfg):
    with pytest.raises(ValueError, match="d_max"):
        CosineCurveArmAvoider(cfg.point_dls_lambda_mm2, 1.0, 80.0, 80.0)
    with pytest.raises(ValueError, match="rho0"):
        LRCMEndEffectorAvoider(rho0_mm=40.0, rho1_mm=40.0)


def test_select_min_keeps_the_first_of_equal_keys():
    from lce_ctrl.law.avoiders.select import select_min

    k, p = select_min([ca.DM(3.0), ca.DM(1.0), ca.DM(1.0), ca.DM(2.0)],
                      [ca.DM(10.0), ca.DM(20.0), ca.DM(30.0), ca.DM(40.0)])
    assert float(k) == 1.0 and float(p) == 20.0             # the earlier of the two 1's


def test_no_avoidance_reports_plain_error_and_surface_distances(base, cfg):
    ee, arm = NoEEAvoider(), NoArmAvoider()
    pts = joint_positions(np.array(cfg.link_lengths_mm), TH0)
    cp = pts[2] + 0.6 * (pts[3] - pts[2])                   # link 3's critical point t = 0.6
    side = np.array([-(pts[3] - pts[2])[1], (pts[3] - pts[2])[0]])
    side /= np.linalg.norm(side)
    obs = cp - 45.0 * side                                  # 45 mm off that point, radius 15: 30 mm surface
    obj = (150.0, 350.0, -3.0)
    fn = module_function(base, lambda ctx: {"e": ee.target_error(ctx), "z": arm.null_motion(ctx, ca.DM.ones(7))})
    out = fn(inputs(base, TH0, obj=obj, obstacles=[(obs, (0, 0), 15.0)]), state_with(base, initialised=1.0))
    # attitude error wrap(-3 - 60 deg) = -4.04720 + 2 pi = 2.23599 rad (eq 6-7, wrapped)
    assert np.allclose(out["e"], [obj[0] - pts[-1][0], obj[1] - pts[-1][1], -3.0 - math.radians(60) + 2 * math.pi],
                       rtol=1e-12)
    assert math.isclose(out["diag:d_arm"][0], 30.0, rel_tol=1e-9) and np.all(out["diag:d_arm"][1:] == 1e6)
    assert math.isclose(out["diag:d_ee"][0], np.linalg.norm(pts[-1] - obs) - 15.0, rel_tol=1e-12)


def test_sliding_mode_without_feedforward(base):
    """dX = (lambda e + k sat(e / Phi)) dT when ``feedforward`` is off (no Xdot_obj term): the
    case above has it on, and a planner that ignored the flag passed every test."""
    lam, k, phi = np.array([1.0, 2.0, 1.5]), np.array([100.0, 50.0, 0.5]), np.array([200.0, 10.0, 1.0])
    out = plan(base, SlidingModePlanner(lam, k, phi, feedforward=False))["dx"]
    # x: 1 * -120 + 100 * -0.6 = -180; y: 2 * 35 + 50 * 1 = 120; phi: 1.5 * 0.4 + 0.5 * 0.4 = 0.8
    assert np.allclose(out, np.array([-180.0, 120.0, 0.8]) * 0.02, rtol=1e-12)


def test_sliding_mode_first_step_tuning_of_an_unequal_share():
    """lambda dT = share dX0 / e0, k dT = (1 - share) |dX0|, Phi = layer k dT (docstring): the
    fig8 tuning uses share = 0.5, where swapping share and 1 - share changes nothing, and that
    mutant passed. With share 0.25, e0 = (-100, 50, 0.5), dX0 = (-4, 2, 0.02), dT = 0.02:
    lambda = 0.25 * 0.04 / 0.02 = 0.5 on every axis, k = 0.75 (4, 2, 0.02) / 0.02 = (150, 75, 0.75),
    Phi = 4 k dT = (12, 6, 0.06); the first step, lambda e0 dT + k dT sgn(e0), is dX0."""
    from lce_ctrl.law.planners.sliding_mode import first_step_tuning as sm_tuning

    e0, dx0 = np.array([-100.0, 50.0, 0.5]), np.array([-4.0, 2.0, 0.02])
    t = sm_tuning(e0, dx0, 0.02, share=0.25)
    assert np.allclose(t["lam"], [0.5, 0.5, 0.5], rtol=1e-12)
    assert np.allclose(t["k"], [150.0, 75.0, 0.75], rtol=1e-12)
    assert np.allclose(t["phi"], [12.0, 6.0, 0.06], rtol=1e-12)
    first = np.array(t["lam"]) * e0 * 0.02 + np.array(t["k"]) * 0.02 * np.sign(e0)
    assert np.allclose(first, dx0, rtol=1e-12)


def test_sliding_mode_tuning_on_the_boundary_layers_edge_is_taken_and_matches():
    """|e0| = Phi exactly: sat(e0 / Phi) = sat(+-1) = +-1, as outside the layer, so the first step
    still equals dX0; the tuning refused it ("inside the boundary layer"). e0 = (8, -8, 8),
    dX0 = (4, -4, 4), dT = 0.02, share 0.5: k dT = 2, Phi = 4 * 2 = 8 = |e0|, lambda dT = 0.25; the
    step 0.25 * 8 + 2 * 1 = 4. An error inside the layer (7 < 8, the same dX0) is still refused."""
    from lce_ctrl.law.planners.sliding_mode import first_step_tuning as sm_tuning

    e0, dx0 = np.array([8.0, -8.0, 8.0]), np.array([4.0, -4.0, 4.0])
    t = sm_tuning(e0, dx0, 0.02)
    assert t["phi"] == [8.0, 8.0, 8.0]
    sat = np.clip(e0 / np.array(t["phi"]), -1.0, 1.0)
    first = np.array(t["lam"]) * e0 * 0.02 + np.array(t["k"]) * 0.02 * sat
    assert np.array_equal(first, dx0)
    with pytest.raises(ValueError, match="inside the boundary layer"):
        sm_tuning(np.array([7.0, -8.0, 8.0]), dx0, 0.02)


def test_lrcm_tangent_points_to_the_objects_side_below(base, cfg):
    """t = s perp(n), s = +1 if perp(n) . (x_obj - x_EE) >= 0 else -1: the mirror of the first LRCM
    case, with the object below the EE (perp(n) = (0, 1), x_obj - x_EE = (-200, -80): s = -1), so
    the inward step is rotated onto -y. Every other case has the object on the +1 side, so taking
    s from the obstacle (perp(n) . (x_obs - x_EE) = 0, always +1) passed every test."""
    av = LRCMEndEffectorAvoider(rho0_mm=100.0, rho1_mm=40.0)
    ee = _ee(cfg)
    obs = ee + np.array([-50.0, 0.0])                                      # rho = 30 < rho1: g = 1
    obj = (ee[0] - 200.0, ee[1] - 80.0, 1.5)
    fn = module_function(base, lambda ctx: {"e": av.target_error(ctx), "dx": av.shape(ctx, ca.DM([-10.0, 0.0, 0.02]))})
    out = fn(inputs(base, TH0, obj=obj, obstacles=[(obs, (0, 0), 20.0)]), state_with(base, initialised=1.0))
    assert np.allclose(out["dx"], [0.0, -10.0, 0.02], atol=1e-9)
    assert math.isclose(out["diag:d_ee"][0], 30.0, rel_tol=1e-9)        # the surface distance d it reports


def test_lrcm_object_straight_behind_the_obstacle_takes_the_positive_side(base, cfg):
    """The tie of the side rule, perp(n) . (x_obj - x_EE) = 0 (the object straight behind the
    obstacle), is s = +1 (">= 0" in the docstring). Stretched arm (x_EE on the x axis, exactly),
    obstacle 60 mm ahead (radius 20: rho = 40 = rho1, g = 1), object further along the axis:
    n = (-1, 0), t = perp(n) = (0, -1), and a step straight at the obstacle, (10, 0), becomes
    (0, -10). With "> 0" (s = -1 there) it became (0, 10), and that mutant passed."""
    av = LRCMEndEffectorAvoider(rho0_mm=100.0, rho1_mm=40.0)
    th = np.zeros(7)
    ee = joint_positions(np.array(cfg.link_lengths_mm), th)[-1]
    assert ee[1] == 0.0
    obs = ee + np.array([60.0, 0.0])
    obj = (ee[0] + 200.0, 0.0, 0.0)
    fn = module_function(base, lambda ctx: {"e": av.target_error(ctx), "dx": av.shape(ctx, ca.DM([10.0, 0.0, 0.0]))})
    out = fn(inputs(base, th, obj=obj, obstacles=[(obs, (0, 0), 20.0)]), state_with(base, initialised=1.0))
    assert np.allclose(out["dx"], [0.0, -10.0, 0.0], atol=1e-9)


def test_lrcm_defaults_are_the_documented_tuning(cfg):
    """DEFAULTS: rho0 = 100 mm, rho1 = d0 = 40 mm, beta_out = 0 (module docstring), also as the
    registry builds it (a changed rho1 passed every test, the cases above pass their own)."""
    from lce_ctrl.law.avoiders import lrcm

    assert lrcm.DEFAULTS == {"rho0_mm": 100.0, "rho1_mm": 40.0, "beta_out_rad": 0.0}
    built = EE_AVOIDERS["lrcm"](cfg)
    assert (built.rho0, built.rho1, built.beta_out) == (100.0, 40.0, 0.0)


def test_cosine_arm_reports_the_surface_distance(base, cfg):
    """d_arm is d = centre distance - radius of the nearest critical point (the distance the
    gain g(d) is taken at), 1e6 for an empty slot: reporting the centre distance passed."""
    av = CosineCurveArmAvoider(cfg.point_dls_lambda_mm2, 1.0, 80.0, 100.0, 2.0)
    pts = joint_positions(np.array(cfg.link_lengths_mm), TH0)
    cp = pts[2] + 0.4 * (pts[3] - pts[2])                                  # a critical point of link 3
    n = np.array([-(pts[3] - pts[2])[1], (pts[3] - pts[2])[0]])
    n /= np.linalg.norm(n)
    fn = module_function(base, lambda ctx: {"z": av.null_motion(ctx, ca.DM.zeros(7))})
    out = fn(inputs(base, TH0, obstacles=[(cp + 105.0 * n, (0, 0), 20.0)]), state_with(base, initialised=1.0))
    assert math.isclose(out["diag:d_arm"][0], 85.0, rel_tol=1e-9) and np.all(out["diag:d_arm"][1:] == 1e6)
    assert math.isclose(out["diag:vartheta"][0], 1 - 0.5 * (1 + math.cos(math.pi / 4)), rel_tol=1e-9)
