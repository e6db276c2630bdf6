"""Hand-computed cases for the law modules, with moving obstacles and objects.

Every expected value is computed here in numpy from the equation in the module's
docstring (own forward kinematics and point Jacobians, no helper of the module
under test), so a sign or a term dropped in the module's CasADi expression shows.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from lce_ctrl.law.avoiders.arm_lce import LCEArmAvoider
from lce_ctrl.law.avoiders.cosine_curve import CosineCurveArmAvoider
from lce_ctrl.law.avoiders.ee_lce import LCEEndEffectorAvoider
from lce_ctrl.law.avoiders.lrcm import LRCMEndEffectorAvoider
from lce_ctrl.law.planners.classical_pid import ClassicalPIDPlanner
from lce_ctrl.law.planners.neuron_pid import NeuronPIDPlanner
from lce_ctrl.law.planners.virtual_controller import VirtualControllerPlanner
from lawkit import baseline_state_law, inputs, module_function, state_with

TH0 = np.radians([-10, 10, 10, 10, 0, 20, 20])
DT = 0.02


# ---------------------------------------------------------------- numpy kinematics (independent of lce_ctrl.model)

def fk(links, th):
    """Joint positions p_0..p_7 (8 x 2): link i from p_{i-1} along the absolute angle theta_1 + ... + theta_i."""
    phi = np.cumsum(th)
    steps = np.asarray(links)[:, None] * np.c_[np.cos(phi), np.sin(phi)]
    return np.vstack([np.zeros(2), np.cumsum(steps, axis=0)])


def perp(a):
    return np.array([-a[1], a[0]])


def point_jac(pts, point, link):
    """J_o (2 x 7) of a point carried by link ``link`` (0-based): perp(point - p_i) for i <= link, 0 past it."""
    return np.column_stack([perp(point - pts[i]) if i <= link else np.zeros(2) for i in range(7)])


def dls(j, lam):
    """J* = J^T (J J^T + lambda I)^-1 (eq 1, 27)."""
    return j.T @ np.linalg.inv(j @ j.T + lam * np.eye(j.shape[0]))


def critical_points(pts, per=5):
    """(position, link, k) of the points at t = k / per, k = 1..per, on every link (eq 35)."""
    return [(pts[m] + k / per * (pts[m + 1] - pts[m]), m, k) for m in range(7) for k in range(1, per + 1)]


def angle(u_from, u_to):
    """Signed angle rotating unit vector u_from onto u_to (planar eq 6-7)."""
    return math.atan2(u_from[0] * u_to[1] - u_from[1] * u_to[0], float(np.dot(u_from, u_to)))


@pytest.fixture(scope="module")
def links(cfg):
    return np.array(cfg.link_lengths_mm)


@pytest.fixture(scope="module")
def base(cfg):
    """A law whose state layout holds the virtual-controller and classical-PID planners' fields."""
    return baseline_state_law(cfg)


# ---------------------------------------------------------------- LCE arm avoider, eq (25)-(35)

def test_lce_arm_push_size_for_a_moving_obstacle(law, links):
    """Eq (27), (30)-(34) (our reading in arm_lce's docstring), obstacle moving in on link 3:
    z = k J_o^T (J_o J_o^T + lambda_o I)^-1 (1 - sqrt(theta) + sqrt(1 - theta)) |a| n,
    |a| = max(-(v_task - v_obs dT) . n, 0), theta = 0.5 (tanh(theta2 (d_alpha - d_beta)) + 1),
    k = K_1 gain_scale, lambda_o = point_dls_lambda_mm2."""
    cfg = law.cfg
    av = LCEArmAvoider(cfg.theta2, cfg.d_beta_mm, cfg.point_dls_lambda_mm2, cfg.arm_gain_scale)
    pts = fk(links, TH0)
    link = 2                                                     # link 3
    point = pts[link] + 0.6 * (pts[link + 1] - pts[link])        # its critical point t = 0.6
    dtheta = np.radians([0.5, 0.2, 0, 0, 0, 0, 0])
    jo = point_jac(pts, point, link)
    v_task = jo @ dtheta                                         # mm per step
    # the obstacle sits on the side the task moves the point to, 95 mm off the link (radius 10: d_alpha = 85)
    side = perp(pts[link + 1] - pts[link])
    side /= np.linalg.norm(side)
    side = side if np.dot(v_task, side) > 0 else -side
    obs = point + 95.0 * side
    n = (point - obs) / np.linalg.norm(point - obs)              # from the obstacle to the point
    vel = 200.0 * n                                              # coming in at 200 mm/s (4 mm per step)
    nearest = min(critical_points(pts), key=lambda c: np.sum((c[0] - obs) ** 2))
    assert nearest[1:] == (link, 3)                              # eq (35): the point is link 3's t = 0.6
    fn = module_function(law, lambda ctx: {"z": av.null_motion(ctx, ca.DM(dtheta))})
    out = fn(inputs(law, TH0, obstacles=[(obs, vel, 10.0)]), state_with(law, initialised=1.0))

    d_alpha = 85.0
    theta = 0.5 * (math.tanh(cfg.theta2 * (d_alpha - cfg.d_beta_mm)) + 1)                        # eq (34)
    v_rel = v_task - vel * DT                                                                     # eq (30)
    a = max(-float(np.dot(v_rel, n)), 0.0)
    assert a > 4.0 and abs(np.dot(v_task, n)) > 0.5            # both the task and the obstacle approach
    gain = 1 - math.sqrt(theta) + math.sqrt(1 - theta)                                            # eq (31)-(33)
    k = cfg.arm_gains[0] * cfg.arm_gain_scale
    z = k * dls(jo, cfg.point_dls_lambda_mm2) @ (gain * a * n)                                    # eq (27)
    assert np.isclose(out["diag:vartheta"][0], theta, rtol=1e-12)
    assert np.isclose(out["diag:d_arm"][0], d_alpha, rtol=1e-12)
    assert np.allclose(out["z"], z, rtol=1e-9, atol=1e-15)
    assert np.dot(jo @ out["z"], n) > 0                          # pushed away from the obstacle
    assert np.all(out["z"][link + 1:] == 0)                      # joints past link 3 do not move it


# ---------------------------------------------------------------- LCE end-effector avoider, eq (17)-(24)

def test_lce_ee_step_and_attitude_next_to_a_moving_obstacle(law, links):
    """Eq (19), (22)-(24) with Remark 2 and the moving-obstacle term (ee_lce's docstring):
    dx = m (sqrt(f) u_k + sqrt(1 - f) u_c) + (1 - f) max(v_obs . away, 0) dT away,
    m = sqrt(f) |dX| + (1 - sqrt(f)) max(|x_EE(p) - x_EE(p-1)|, |dX|),
    e_att = f e(u_obj) + (1 - f) e(u_c) (= wrap(e(u_obj) + (1 - f) e(u_obj -> u_c)) here: the case keeps
    every angle away from +-pi, so no wrap is involved)."""
    cfg = law.cfg
    av = LCEEndEffectorAvoider(cfg.theta1, cfg.d0_mm, cfg.degenerate_tolerance, cfg.seed)
    pts = fk(links, TH0)
    ee = pts[-1]
    phi_ee = TH0.sum()
    obs = ee + np.array([-61.0, 0.0])                            # radius 20: d = 41 mm, f = 0.77
    vel = np.array([100.0, -30.0])                               # moving toward the EE (+x)
    obj = np.array([ee[0] - 300.0, ee[1] + 100.0, -0.5])        # beyond the obstacle, slightly up
    step = np.array([-6.0, 2.0, 0.01])
    prev = ee - np.array([8.0, -3.0])                            # measured 8.5 mm/step > |dX| = 6.3
    fn = module_function(law, lambda ctx: {"e": av.target_error(ctx), "dx": av.shape(ctx, ca.DM(step))})
    out = fn(inputs(law, TH0, obj=obj, obstacles=[(obs, vel, 20.0)]),
             state_with(law, initialised=1.0, ee_pos_prev=prev))

    d = np.linalg.norm(ee - obs) - 20.0
    f = 0.5 * (math.tanh(cfg.theta1 * (d - cfg.d0_mm)) + 1)                                      # eq (19)
    assert 0.7 < f < 0.85
    t_obs, t_obj = obs - ee, obj[:2] - ee
    c = t_obs[0] * t_obj[1] - t_obs[1] * t_obj[0]                                                # eq (23-b)
    u_obs = t_obs / np.linalg.norm(t_obs)
    u_c = np.sign(c) * perp(u_obs)                                                                # eq (23)
    m_plan = np.linalg.norm(step[:2])
    m_meas = np.linalg.norm(ee - prev)
    sf = math.sqrt(f)
    m = sf * m_plan + (1 - sf) * max(m_meas, m_plan)                                             # Remark 2
    assert m < cfg.ee_speed_max_mm_s * DT
    away = -u_obs
    approach = max(float(np.dot(vel, away)), 0.0) * DT
    assert approach > 1.0
    dx = m * (sf * step[:2] / m_plan + math.sqrt(1 - f) * u_c) + (1 - f) * approach * away       # eq (22)
    u_ee = np.array([math.cos(phi_ee), math.sin(phi_ee)])
    e_obj = angle(u_ee, np.array([math.cos(obj[2]), math.sin(obj[2])]))
    e_c = angle(u_ee, u_c)
    assert abs(e_obj) < 2.0 and abs(e_c) < 2.0 and abs(e_obj - e_c) > 1.5   # no wrap, far apart
    e_att = f * e_obj + (1 - f) * e_c                                                             # eq (24), blended

    assert np.isclose(out["diag:f_ee"][0], f, rtol=1e-12)
    assert out["state:ee_cross_prev"][0] == np.sign(c)
    assert np.allclose(out["dx"][:2], dx, rtol=1e-9, atol=1e-12)
    assert out["dx"][2] == step[2]
    assert np.allclose(out["e"][:2], t_obj)
    assert np.isclose(out["e"][2], e_att, rtol=1e-12, atol=1e-14)
    assert np.allclose(out["state:ee_pos_prev"], ee)


# ---------------------------------------------------------------- cosine-curve arm avoider (baseline, SPEC 4)

def test_cosine_arm_pushes_the_point_away_by_the_cosine_gain(law, links):
    """Cosine-curve model ([20], cosine_curve's docstring): z = k J_o* g(d) v_push n with
    n = (c_j - x_obs) / |c_j - x_obs| (away from the obstacle), g = 0.5 (1 + cos(pi (d - d_min) / (d_max - d_min))),
    J_o* the DLS inverse of eq (27)."""
    cfg = law.cfg
    av = CosineCurveArmAvoider(cfg.point_dls_lambda_mm2, cfg.arm_gain_scale, 80.0, 100.0, 2.0)
    pts = fk(links, TH0)
    point = pts[3] + 0.4 * (pts[4] - pts[3])                     # link 4, t = 0.4
    side = perp(pts[4] - pts[3])
    side /= -np.linalg.norm(side)                                # the outside of the (CCW-curled) arm
    obs = point + 105.0 * side                                   # radius 20: d = 85 mm
    nearest = min(critical_points(pts), key=lambda cp: np.sum((cp[0] - obs) ** 2))
    assert nearest[1:] == (3, 2)
    fn = module_function(law, lambda ctx: {"z": av.null_motion(ctx, ca.DM.zeros(7))})
    out = fn(inputs(law, TH0, obstacles=[(obs, (0.0, 0.0), 20.0)]), state_with(law, initialised=1.0))

    g = 0.5 * (1 + math.cos(math.pi * (85.0 - 80.0) / (100.0 - 80.0)))
    n = (point - obs) / np.linalg.norm(point - obs)
    jo = point_jac(pts, point, 3)
    z = cfg.arm_gains[0] * cfg.arm_gain_scale * dls(jo, cfg.point_dls_lambda_mm2) @ (g * 2.0 * n)
    assert np.allclose(out["z"], z, rtol=1e-9, atol=1e-15)
    moved = jo @ out["z"]
    assert np.dot(moved, n) > 0                                  # pushed away from the obstacle
    assert np.isclose(out["diag:vartheta"][0], 1 - g)


# ---------------------------------------------------------------- LRCM end-effector avoider (baseline, SPEC 4)

def test_lrcm_rotates_the_step_relative_to_a_moving_obstacle(base, links):
    """LRCM (lrcm's docstring): w = dX_pos - v_obs dT, rotated onto the cone psi_min = g(d) pi/2
    about -n when inside it, dX_pos = w' + v_obs dT; and a step outside the cone is unchanged."""
    av = LRCMEndEffectorAvoider(rho0_mm=100.0, rho1_mm=40.0)
    ee = fk(links, TH0)[-1]
    obs = ee + np.array([-70.0, 0.0])                            # radius 20: d = 50, g = 5/6
    vel = np.array([100.0, -30.0])
    obj = (ee[0] - 200.0, ee[1] + 80.0, 1.5)                     # above: t = +y
    n, t = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    g = (100.0 - 50.0) / (100.0 - 40.0)
    psi_min = g * math.pi / 2

    def run(step):
        fn = module_function(base, lambda ctx: {"e": av.target_error(ctx), "dx": av.shape(ctx, ca.DM(step))})
        return fn(inputs(base, TH0, obj=obj, obstacles=[(obs, vel, 20.0)]), state_with(base, initialised=1.0))["dx"]

    step = np.array([-10.0, 2.0, 0.02])                          # toward the obstacle: inside the cone
    w = step[:2] - vel * DT
    psi = math.atan2(abs(w[0] * n[1] - w[1] * n[0]), -np.dot(w, n))
    assert psi < psi_min
    expected = np.linalg.norm(w) * (math.cos(psi_min) * -n + math.sin(psi_min) * t) + vel * DT
    assert np.allclose(run(step), np.r_[expected, 0.02], rtol=1e-9, atol=1e-12)

    out_step = np.array([3.0, 5.0, -0.01])                       # away from it: outside the cone, unchanged
    w = out_step[:2] - vel * DT
    assert math.atan2(abs(w[0] * n[1] - w[1] * n[0]), -np.dot(w, n)) > psi_min
    assert np.allclose(run(out_step), out_step, rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------- planners with the feedforward (eq 4's dX_obj)

OBJ_VEL = np.array([50.0, -25.0, 0.5])                           # dX_obj = (1, -0.5, 0.01) per step
E = np.array([-120.0, 35.0, 0.4])


def _plan(law, planner, e, state):
    fn = module_function(law, lambda ctx: {"dx": planner.plan(ctx, ca.DM(e))})
    return fn(inputs(law, TH0, obj_vel=OBJ_VEL), state)


def test_virtual_controller_feedforward_with_a_moving_object(base, links):
    """Virtual controller (virtual_controller's docstring) with the feedforward:
    v(p-1) = (X(p) - X(p-1)) / dT - Xdot_obj, v(p) = v(p-1) + dT (K_p e + K_d (e - e(p-1)) / dT - c v(p-1)),
    dX = v(p) dT + dX_obj."""
    kp, kd, c = np.array([100.0, 80.0, 120.0]), np.array([20.0, 15.0, 25.0]), np.array([2.0, 1.0, 3.0])
    p = VirtualControllerPlanner(kp, kd, c, feedforward=True)
    pose = np.r_[fk(links, TH0)[-1], TH0.sum()]
    moved = np.array([2.0, -1.0, 0.01])
    e_prev = E + np.array([3.0, -1.0, 0.02])
    st = state_with(base, initialised=1.0, vc_pose_prev=pose - moved, vc_error_prev=e_prev)
    out = _plan(base, p, E, st)
    v_prev = moved / DT - OBJ_VEL
    v = v_prev + DT * (kp * E + kd * (E - e_prev) / DT - c * v_prev)
    assert np.allclose(out["dx"], v * DT + OBJ_VEL * DT, rtol=1e-12)
    # first step (zero state): v(p-1) = 0 and e(p-1) = e
    out0 = _plan(base, p, E, np.zeros(base.state.size))
    assert np.allclose(out0["dx"], kp * DT * DT * E + OBJ_VEL * DT, rtol=1e-12)


def test_classical_pid_feedforward_with_a_moving_object(base):
    """Classical PID (classical_pid's docstring): S(p) = S(p-1) + e(p),
    dX = K_p e + K_i S + K_d (e - e(p-1)) + dX_obj (eq 4's dX_obj = Xdot_obj dT)."""
    kp, ki, kd = np.array([0.05, 0.04, 0.06]), np.array([0.001, 0.002, 0.003]), np.array([0.05, 0.04, 0.06])
    p = ClassicalPIDPlanner(kp, ki, kd, feedforward=True)
    s_prev, e_prev = np.array([-500.0, 100.0, 2.0]), np.array([-125.0, 36.0, 0.45])
    out = _plan(base, p, E, state_with(base, initialised=1.0, pid_integral=s_prev, pid_error_prev=e_prev))
    assert np.allclose(out["dx"], kp * E + ki * (s_prev + E) + kd * (E - e_prev) + OBJ_VEL * DT, rtol=1e-12)
    out0 = _plan(base, p, E, np.zeros(base.state.size))
    assert np.allclose(out0["dx"], (kp + ki) * E + OBJ_VEL * DT, rtol=1e-12)


def _neuron_step(p, e, w, v_prev, x_prev, e1, e2):
    """Eq (8)-(12) with normalisation = "norm" (neuron_pid's docstring), in numpy.
    Returns (dX without dX_obj, w(p), v(p), x(p), s)."""
    eps = np.array([e - e1, e, e - 2 * e1 + e2])                                      # eq (8)
    s = np.maximum(np.sqrt(np.sum(eps ** 2, axis=0)), np.array(p.input_scale))       # s_j, floored at n_j
    x = eps / s
    eta = np.array([p.eta_p, p.eta_i, p.eta_d])
    wm = w.reshape(3, 3)
    w_new = wm + eta * v_prev * (x_prev.reshape(3, 3) - v_prev * wm)                # eq (9)
    v = np.sum(w_new * x, axis=0)                                                     # eq (10)
    a, b, d = map(np.array, (p.alpha, p.beta, p.delta))
    kappa = (1 - ((a - np.minimum(np.abs(e), a)) / a) ** 2) * b + d                  # eq (12)
    return kappa * v * s, w_new.ravel(), v, x.ravel(), s                              # eq (11), de-normalised


def test_neuron_pid_norm_normalisation_and_feedforward(law):
    """Eq (8)-(12) with the shipped normalisation = "norm": x_hj = e_hj / s_j,
    s_j = max(|(e1j, e2j, e3j)|, n_j), dX_j = kappa_j v_j s_j + dX_obj,j (eq 11 de-normalised, eq 4),
    over two steps (the second uses the first's w, v, x: eq 9)."""
    p = law.cfg.neuron
    assert p.normalisation == "norm" and law.cfg.feedforward
    planner = NeuronPIDPlanner(p, feedforward=True)
    rng = np.random.default_rng(7)
    w = rng.uniform(0.0, 0.1, 9)
    v_prev = rng.uniform(-0.5, 0.5, 3)
    x_prev = rng.uniform(-0.6, 0.6, 9)
    # attitude errors below its n_3 = 0.01: the floor is active there, the norm on x and y
    e, e1, e2 = np.array([-120.0, 35.0, 0.004]), np.array([-125.0, 36.0, 0.0045]), np.array([-131.0, 37.5, 0.005])
    st = state_with(law, initialised=1.0, neuron_w=w, neuron_v=v_prev, neuron_x=x_prev,
                    error_prev=e1, error_prev2=e2)
    out = _plan(law, planner, e, st)
    dx, w1, v1, x1, s = _neuron_step(p, e, w, v_prev, x_prev, e1, e2)
    assert s[0] > p.input_scale[0] and s[2] == p.input_scale[2]     # both sides of the floor
    assert np.allclose(out["state:neuron_x"], x1, rtol=1e-12)
    assert np.allclose(out["state:neuron_v"], v1, rtol=1e-12)
    assert np.allclose(out["state:neuron_w"], w1, rtol=1e-12)
    assert np.allclose(out["dx"], dx + OBJ_VEL * DT, rtol=1e-12, atol=1e-15)

    # second step from the module's own next state
    st2 = st.copy()
    for k in ("neuron_w", "neuron_v", "neuron_x", "error_prev", "error_prev2"):
        st2[law.state.slice(k)] = out[f"state:{k}"]
    e_next = np.array([-112.0, 33.0, 0.0035])
    out2 = _plan(law, planner, e_next, st2)
    dx2, *_ = _neuron_step(p, e_next, w1, v1, x1, e, e1)
    assert np.allclose(out2["dx"], dx2 + OBJ_VEL * DT, rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------- cases added by the mutation review

def _stale_slot(law, u, slot, pos, radius=20.0):
    """An empty slot (valid = 0) that still carries a position next to the arm: it must be ignored."""
    i = law.inputs["obstacles"].offset + 6 * slot
    u = u.copy()
    u[i:i + 6] = [pos[0], pos[1], 0.0, 0.0, radius, 0.0]
    return u


def _off_link(pts, link, t, dist, sign=1.0):
    """(critical point at fraction t of ``link``, obstacle centre ``dist`` mm off it, unit n from centre to point)."""
    point = pts[link] + t * (pts[link + 1] - pts[link])
    side = perp(pts[link + 1] - pts[link])
    side = sign * side / np.linalg.norm(side)
    obs = point + dist * side
    return point, obs, (point - obs) / dist


def test_apf_arm_push_size_on_the_nearest_critical_point(law, links):
    """APF arm module (apf's docstring): z = k J_o* dx_rep, dx_rep = min(eta (1/rho - 1/rho0) / rho^2, s_max) n,
    rho = centre distance - radius, k = K_1 gain_scale; an empty slot contributes nothing."""
    from lce_ctrl.law.avoiders.apf import APFArmAvoider

    cfg = law.cfg
    av = APFArmAvoider(cfg.point_dls_lambda_mm2, cfg.arm_gain_scale)       # DEFAULTS: rho0 100, eta 1.4e5
    pts = fk(links, TH0)
    point, obs, n = _off_link(pts, 2, 0.6, 50.0)                          # link 3, t = 0.6; radius 20: rho = 30
    nearest = min(critical_points(pts), key=lambda c: np.sum((c[0] - obs) ** 2))
    assert nearest[1:] == (2, 3)
    u = inputs(law, TH0, obstacles=[(obs, (0.0, 0.0), 20.0)])
    u = _stale_slot(law, u, 1, _off_link(pts, 4, 0.4, 30.0)[1])          # next to link 5, but empty
    fn = module_function(law, lambda ctx: {"z": av.null_motion(ctx, ca.DM.zeros(7))})
    out = fn(u, state_with(law, initialised=1.0))
    push = 1.4e5 * (1 / 30 - 1 / 100) / 30 ** 2                          # 3.62963 mm < 14 mm
    z = cfg.arm_gains[0] * cfg.arm_gain_scale * dls(point_jac(pts, point, 2), cfg.point_dls_lambda_mm2) @ (push * n)
    assert np.allclose(out["z"], z, rtol=1e-9, atol=1e-15)
    assert np.isclose(out["diag:d_arm"][0], 30.0, rtol=1e-9) and np.all(out["diag:d_arm"][1:] == 1e6)


def test_cosine_arm_ignores_an_empty_slot(law, links):
    """Cosine curve: k_j = K_j gain_scale valid_j, so an empty slot next to the arm adds nothing
    (same obstacle as the hand case above: d = 85 mm, g = 0.5 (1 + cos(pi/4)))."""
    cfg = law.cfg
    av = CosineCurveArmAvoider(cfg.point_dls_lambda_mm2, cfg.arm_gain_scale, 80.0, 100.0, 2.0)
    pts = fk(links, TH0)
    point, obs, n = _off_link(pts, 3, 0.4, 105.0, sign=-1.0)
    u = _stale_slot(law, inputs(law, TH0, obstacles=[(obs, (0.0, 0.0), 20.0)]), 2, _off_link(pts, 1, 0.6, 30.0)[1])
    fn = module_function(law, lambda ctx: {"z": av.null_motion(ctx, ca.DM.zeros(7))})
    out = fn(u, state_with(law, initialised=1.0))
    g = 0.5 * (1 + math.cos(math.pi / 4))
    z = cfg.arm_gains[0] * cfg.arm_gain_scale * dls(point_jac(pts, point, 3), cfg.point_dls_lambda_mm2) @ (g * 2.0 * n)
    assert np.allclose(out["z"], z, rtol=1e-9, atol=1e-15)
    assert np.all(out["diag:vartheta"][1:] == 1.0) and np.all(out["diag:d_arm"][1:] == 1e6)


def test_lce_ee_magnitude_is_capped_at_the_ee_step_limit(law, links):
    """Remark 2 (ee_lce's docstring): m = sqrt(f) |dX| + (1 - sqrt(f)) max(|dx_meas|, |dX|), capped at
    v_max dT = 14 mm; close to the obstacle a fast measured motion (30 mm/step) would exceed it."""
    cfg = law.cfg
    av = LCEEndEffectorAvoider(cfg.theta1, cfg.d0_mm, cfg.degenerate_tolerance, cfg.seed)
    ee = fk(links, TH0)[-1]
    obs = ee + np.array([-50.0, 0.0])                            # radius 20: d = 30, f = 0.5 (tanh(-6) + 1)
    obj = np.array([ee[0] - 300.0, ee[1] + 100.0, 1.0])
    step = np.array([-6.0, 2.0, 0.01])
    prev = ee - np.array([30.0, 0.0])
    fn = module_function(law, lambda ctx: {"e": av.target_error(ctx), "dx": av.shape(ctx, ca.DM(step))})
    out = fn(inputs(law, TH0, obj=obj, obstacles=[(obs, (0.0, 0.0), 20.0)]),
             state_with(law, initialised=1.0, ee_pos_prev=prev))
    f = 0.5 * (math.tanh(cfg.theta1 * (30.0 - cfg.d0_mm)) + 1)
    sf = math.sqrt(f)
    m_plan = float(np.linalg.norm(step[:2]))
    assert sf * m_plan + (1 - sf) * 30.0 > 14.0                 # uncapped it would be about 29.9 mm
    # T_obs = (-50, 0), T_obj = (-300, 100): c = -50 * 100 = -5000 < 0, u_c = -perp((-1, 0)) = (0, 1)
    u_c = np.array([0.0, 1.0])
    dx = 14.0 * (sf * step[:2] / m_plan + math.sqrt(1 - f) * u_c)
    assert np.allclose(out["dx"][:2], dx, rtol=1e-9)


def test_neuron_pid_learning_rates_are_per_input(law):
    """Eq (9): w_hj is updated with its own eta_hj (P, I and D rows differ here; the shipped
    config has equal rows, which would hide a mix-up), checked against the numpy step above."""
    import dataclasses

    p = dataclasses.replace(law.cfg.neuron, eta_p=(0.3, 0.2, 0.05), eta_i=(0.01, 0.02, 0.03), eta_d=(0.6, 0.5, 0.4))
    planner = NeuronPIDPlanner(p, feedforward=False)
    w = np.array([0.05, 0.04, 0.03, 0.02, 0.01, 0.06, 0.07, 0.08, 0.09])
    v_prev = np.array([0.4, -0.3, 0.2])
    x_prev = np.array([0.5, -0.4, 0.3, -0.2, 0.1, 0.6, -0.5, 0.4, -0.3])
    e, e1, e2 = np.array([-120.0, 35.0, 0.3]), np.array([-125.0, 36.0, 0.32]), np.array([-131.0, 37.5, 0.35])
    st = state_with(law, initialised=1.0, neuron_w=w, neuron_v=v_prev, neuron_x=x_prev, error_prev=e1, error_prev2=e2)
    out = _plan(law, planner, e, st)
    dx, w1, *_ = _neuron_step(p, e, w, v_prev, x_prev, e1, e2)
    assert np.allclose(out["state:neuron_w"], w1, rtol=1e-12)
    assert np.allclose(out["dx"], dx, rtol=1e-12, atol=1e-15)


def test_classical_pid_first_step_ignores_a_stale_state(base):
    """initialised = 0 (a reset): S(-1) = 0 and e(p-1) = e(p) whatever the state holds,
    so the first step is (K_p + K_i) e0 (classical_pid's docstring)."""
    kp, ki, kd = np.array([0.05, 0.04, 0.06]), np.array([0.001, 0.002, 0.003]), np.array([0.05, 0.04, 0.06])
    p = ClassicalPIDPlanner(kp, ki, kd, feedforward=False)
    stale = state_with(base, initialised=0.0, pid_integral=[900.0, -50.0, 3.0], pid_error_prev=[10.0, 10.0, 1.0])
    out = _plan(base, p, E, stale)
    # (0.051, 0.042, 0.063) * (-120, 35, 0.4) = (-6.12, 1.47, 0.0252)
    assert np.allclose(out["dx"], [-6.12, 1.47, 0.0252], rtol=1e-12)
    assert np.allclose(out["state:pid_integral"], E, rtol=1e-12)


def test_apf_arm_push_is_capped_at_the_ee_step_limit(law, links):
    """dx_rep = min(eta (1/r - 1/rho0) / r^2, s_max) n: at rho = 5 mm the uncapped push is
    1.4e5 (1/5 - 1/100) / 25 = 1064 mm; it is capped at s_max = v_max dT = 14 mm."""
    from lce_ctrl.law.avoiders.apf import APFArmAvoider

    cfg = law.cfg
    av = APFArmAvoider(cfg.point_dls_lambda_mm2, cfg.arm_gain_scale)
    pts = fk(links, TH0)
    point, obs, n = _off_link(pts, 2, 0.6, 25.0)                          # radius 20: rho = 5
    fn = module_function(law, lambda ctx: {"z": av.null_motion(ctx, ca.DM.zeros(7))})
    out = fn(inputs(law, TH0, obstacles=[(obs, (0.0, 0.0), 20.0)]), state_with(law, initialised=1.0))
    z = cfg.arm_gains[0] * cfg.arm_gain_scale * dls(point_jac(pts, point, 2), cfg.point_dls_lambda_mm2) @ (14.0 * n)
    assert np.allclose(out["z"], z, rtol=1e-9, atol=1e-15)
