"""The safety layer's limits on hand-computed cases (modules evaluated in isolation).

Every expected number is worked out by hand from the limit's docstring (shown in the
comments), with the shipped config: dT = 0.02 s, v_max = 0.7 m/s (14 mm per step),
joint speed limits 150 deg/s (joint 1) and 180 deg/s, joint limits +-170 deg (joint 1)
and +-150 deg.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from lce_ctrl.law.limits.clearance_scale import ClearanceScale
from lce_ctrl.law.limits.ee_speed import EESpeedLimit
from lce_ctrl.law.limits.joint_limit_margin import joint_limit_margin
from lce_ctrl.law.limits.joint_position import JointPositionLimit
from lce_ctrl.law.limits.joint_speed import JointSpeedLimit
from lce_ctrl.sim.geometry import joint_positions
from lce_ctrl.law.limits.nonfinite_guard import all_finite
from lawkit import inputs, module_function, state_with

TH0 = np.radians([-10, 10, 10, 10, 0, 20, 20])


def _limit(law, lim, value, theta=TH0, obstacles=(), scratch=None):
    """Apply ``lim`` to the constant ``value``; the result, its flags and diagnostics."""
    def build(ctx):
        if scratch:
            ctx.scratch.update(scratch)
        out = {"out": lim.apply(ctx, ca.DM(value))}
        out.update({f"flag:{k}": v for k, v in ctx.flags.items()})
        return out
    return module_function(law, build)(inputs(law, theta, obstacles=obstacles), state_with(law, initialised=1.0))


def test_config_is_the_one_the_numbers_below_assume(cfg):
    assert cfg.dt_s == 0.02 and cfg.ee_speed_max_mm_s == 700.0
    assert np.allclose(np.degrees(cfg.joint_speed_max_rad_s), [150] + [180] * 6)
    assert np.allclose(np.degrees(cfg.joint_max_rad), [170] + [150] * 6)
    assert np.allclose(np.degrees(cfg.joint_min_rad), [-170] + [-150] * 6)


def test_ee_speed_limit_scales_the_position_part_only(law):
    # |(30, -40)| = 50 mm > 14 mm: scaled by 14 / 50 = 0.28 -> (8.4, -11.2); the attitude step is kept
    r = _limit(law, EESpeedLimit(), [30.0, -40.0, 0.5])
    assert np.allclose(r["out"], [8.4, -11.2, 0.5], rtol=1e-12) and r["flag:ee_speed_limited"][0] == 1
    # exactly at the limit (14, 0): "at most v_max dT", so unchanged and not flagged
    r = _limit(law, EESpeedLimit(), [14.0, 0.0, -0.3])
    assert np.array_equal(r["out"], [14.0, 0.0, -0.3]) and r["flag:ee_speed_limited"][0] == 0
    # 15 mm (0.75 m/s): scaled to 14
    r = _limit(law, EESpeedLimit(), [0.0, 15.0, 2.0])
    assert np.allclose(r["out"], [0.0, 14.0, 2.0], rtol=1e-12) and r["flag:ee_speed_limited"][0] == 1


def test_joint_speed_limit_keeps_the_direction(law):
    lim = JointSpeedLimit()
    # joint limits per step: 150 deg/s * 0.02 = 3 deg (joint 1), 180 deg/s * 0.02 = 3.6 deg
    small = np.radians([1.0, -2.0, 0.5, 0, 0, 0, 3.0])        # ratio max(1/3, 2/3.6, ..., 3/3.6) = 0.833 < 1
    r = _limit(law, lim, small)
    assert np.allclose(r["out"], small, rtol=1e-12)             # not scaled up toward the limit
    assert r["diag:speed_scale"][0] == 1 and r["flag:joint_speed_limited"][0] == 0
    fast = np.radians([1.5, -7.2, 0, 0, 0, 0, 1.0])            # joint 2 at 7.2 / 3.6 = 2x its limit
    r = _limit(law, lim, fast)
    assert np.allclose(r["out"], fast / 2, rtol=1e-12)
    assert math.isclose(r["diag:speed_scale"][0], 0.5, rel_tol=1e-12) and r["flag:joint_speed_limited"][0] == 1
    at = np.radians([3.0, 0, 0, 0, 0, 0, 0])                   # joint 1 exactly at 3 deg per step: not limited
    r = _limit(law, lim, at)
    assert np.allclose(r["out"], at, rtol=1e-12) and r["flag:joint_speed_limited"][0] == 0
    # a scaling the clearance limit applied earlier (0.8) is part of the reported total: 0.8 * 0.5
    r = _limit(law, lim, fast, scratch={"speed_scale_before_evade": 0.8})
    assert math.isclose(r["diag:speed_scale"][0], 0.4, rel_tol=1e-12)


def test_joint_position_limit_at_the_lower_limit(law, cfg):
    lim = JointPositionLimit()
    th = TH0.copy()
    th[2] = math.radians(-149.9)                               # 0.1 deg above joint 3's -150 deg
    step = np.radians([0.5, 0, -1.0, 0, 0, 0, 0])
    r = _limit(law, lim, step, theta=th)
    expected = step.copy()
    expected[2] = math.radians(-150.0) - th[2]                 # clamped: only -0.1 deg remains
    assert np.allclose(r["out"], expected, rtol=1e-9, atol=1e-15)
    assert r["flag:joint_position_limited"][0] == 1
    # measured 5 deg below the limit: back toward it, at most its speed limit, 3.6 deg per step
    th[2] = math.radians(-155.0)
    r = _limit(law, lim, np.zeros(7), theta=th)
    assert math.isclose(r["out"][2], math.radians(3.6), rel_tol=1e-12)
    assert np.all(np.delete(r["out"], 2) == 0) and r["flag:joint_position_limited"][0] == 1
    # inside the limits, a step that stays inside: unchanged, not flagged
    r = _limit(law, lim, step, theta=TH0)
    assert np.allclose(r["out"], step, rtol=1e-12) and r["flag:joint_position_limited"][0] == 0


def test_joint_position_limit_exactly_at_the_limit(law, cfg):
    """The limits are the closed interval [theta_min, theta_max] (module docstring): a joint
    sitting exactly at its limit with no step is not cut (not flagged: a clamp that cuts
    nothing), and a step back inward from exactly the limit is the clamp's, bit for bit,
    with no speed cut ("inside the limits that cut never acts"). Mutants `<=` in the flag or
    in the outside test (a joint parked at a limit after a clamp, the common case) passed."""
    lim = JointPositionLimit()
    th = TH0.copy()
    th[2] = cfg.joint_min_rad[2]                                # joint 3 exactly at -150 deg
    r = _limit(law, lim, np.zeros(7), theta=th)
    assert np.all(r["out"] == 0) and r["flag:joint_position_limited"][0] == 0
    # 5 deg back inward in one step (above the 3.6 deg speed limit, which is not this limit's job)
    step = np.zeros(7)
    step[2] = math.radians(5.0)
    r = _limit(law, lim, step, theta=th)
    assert math.isclose(r["out"][2], math.radians(5.0), rel_tol=1e-12)
    assert r["flag:joint_position_limited"][0] == 0


def test_joint_limit_margin_band_and_gain_are_20_deg_and_a_fifth(law):
    # b = 20 deg, g = 0.2 per step (the module's docstring):
    # joint 2 at 140 deg, 10 deg into the band below +150: z = -0.2 * 10 deg = -2 deg
    # joint 3 at -145 deg, 15 deg into the band above -150: z = +0.2 * 15 deg = +3 deg
    # joint 4 at 129 deg (1 deg outside the band, which starts at 130): 0
    th = np.radians([0.0, 140.0, -145.0, 129.0, 0.0, 0.0, 0.0])
    fn = module_function(law, lambda ctx: {"z": joint_limit_margin(ctx)})
    z = fn(inputs(law, th), state_with(law, initialised=1.0))["z"]
    assert np.allclose(z, np.radians([0.0, -2.0, 3.0, 0.0, 0.0, 0.0, 0.0]), rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("j1_deg, j7_deg, z1_deg, z7_deg", [
    (160.0, -140.0, -2.0, 2.0),     # joint 1 10 deg into its band below +170; joint 7 10 deg above -150
    (-165.0, 140.0, 3.0, -2.0),     # joint 1 15 deg into its band above -170; joint 7 10 deg below +150
])
def test_joint_limit_margin_uses_each_joints_own_limits(law, j1_deg, j7_deg, z1_deg, z7_deg):
    """z_i = -g (theta_i - (theta_max,i - b)) / +g ((theta_min,i + b) - theta_i) per joint i, with
    joint 1's own +-170 deg (the other joints have +-150): the test above keeps joint 1 at 0, so
    pairing the angles with the wrong joint's limits (the min or max list reversed) passed."""
    th = np.radians([j1_deg, 0.0, 0.0, 0.0, 0.0, 0.0, j7_deg])
    fn = module_function(law, lambda ctx: {"z": joint_limit_margin(ctx)})
    z = fn(inputs(law, th), state_with(law, initialised=1.0))["z"]
    assert np.allclose(z, np.radians([z1_deg, 0, 0, 0, 0, 0, z7_deg]), rtol=1e-9, atol=1e-15)


def test_all_finite_in_double():
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [all_finite(x)])
    flt_max = 3.4028234663852886e38
    # sum of 1e-30 x_i against FLT_MAX: in double "finite" reaches |x| <= FLT_MAX / 1e-30 = 3.4e68
    assert float(f([flt_max, -flt_max])) == 1.0
    assert float(f([3.0e68, 0.0])) == 1.0
    assert float(f([1.0e69, 0.0])) == 0.0                      # 1e39 > FLT_MAX: held, as documented
    assert float(f([np.nan, 0.0])) == 0.0 and float(f([np.inf, 1.0])) == 0.0 and float(f([-np.inf, 1.0])) == 0.0


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_all_finite_checks_every_element(bad):
    """The scaled sum runs over every element of the block (nonfinite_guard docstring): a NaN or
    inf in any position, the first or the last included, gives 0. The test above puts the bad
    value first only, so a sum that skipped the last element passed."""
    x = ca.SX.sym("x", 5)
    f = ca.Function("f", [x], [all_finite(x)])
    assert float(f([1.0, -2.0, 3.0e30, 0.0, 5.0])) == 1.0
    for i in range(5):
        v = np.array([1.0, -2.0, 3.0, 0.0, 5.0])
        v[i] = bad
        assert float(f(v)) == 0.0, i


# ---------------------------------------------------------------- clearance limit

# Stretched arm (Theta = 0, along +x); obstacle centre c = (60, 30), radius 10: link 1's closest point
# p = (60, 0), rel = p - c = (0, -30), q = 900. q_m = (10 + 5)^2 = 225, q_g = (10 + 25)^2 = 1225,
# ramp = 14 * 35 / (1225 - 225) = 0.49, a_max = (900 - 225) * 0.49 = 330.75. Joint 1's
# w = (c - p_0) x rel = (60, 30) x (0, -30) = -1800, so a rate of joint 1 of x rad per step approaches
# at -(w x) = 1800 x. Link 2 (from (118, 0)): q = 58^2 + 30^2 = 4264 > q_g, not limited.
CENTRE, RADIUS = (60.0, 30.0), 10.0
SCALING_ONLY = dict(evade=False, null_first=False, speed_first=False, position_first=False)


def _split(law, lim, task, avoid, obstacles, theta=np.zeros(7)):
    def build(ctx):
        out = {"out": lim.apply_split(ctx, ca.DM(task), ca.DM(avoid))}
        out.update({f"flag:{k}": v for k, v in ctx.flags.items()})
        return out
    return module_function(law, build)(inputs(law, theta, obstacles=obstacles), state_with(law, initialised=1.0))


def _j1(x):
    v = np.zeros(7)
    v[0] = x
    return v


@pytest.mark.parametrize("task, avoid, expected", [
    (0.25, 0.0, 0.735 * 0.25),            # a_t = 450 > a_max: s_t = 330.75 / 450 = 0.735
    (0.0, 0.25, 0.735 * 0.25),            # a_v = 450 > a_max: s_v = 330.75 / 450 = 0.735
    (0.25, 0.1, 0.335 * 0.25 + 0.1),      # a_v = 180 <= a_max: s_v = 1, s_t = (330.75 - 180) / 450 = 0.335
    (0.1, 0.25, 0.735 * 0.25),            # a_v = 450 > a_max: s_v = 0.735, s_t = clip((330.75 - 450) / 180, 0, 1) = 0
    (-0.25, 0.0, -0.25),                  # moving away (a_t < 0): unchanged
    (0.1, 0.0, 0.1),                      # a_t = 180 <= a_max: unchanged
])
def test_clearance_scaling_of_the_task_and_the_avoidance_parts(law, task, avoid, expected):
    r = _split(law, ClearanceScale(**SCALING_ONLY), _j1(task), _j1(avoid), [(CENTRE, (0.0, 0.0), RADIUS)])
    assert np.allclose(r["out"], _j1(expected), rtol=1e-9, atol=1e-15)
    assert r["flag:clearance_limited"][0] == (1 if not math.isclose(expected, task + avoid) else 0)


def test_clearance_limit_ignores_an_empty_slot(law):
    # the moving obstacle of the evade case below, approached by the task and the avoidance part
    # (0.02 rad each, 2.3 deg in all: within joint 1's 3 deg per step): in an empty slot, nothing acts
    i = law.inputs["obstacles"].offset
    fn = module_function(law, lambda ctx: {"out": ClearanceScale().apply_split(ctx, ca.DM(_j1(0.02)), ca.DM(_j1(0.02)))})
    u = inputs(law, np.zeros(7))
    u[i:i + 6] = [CENTRE[0], CENTRE[1], 0.0, -500.0, RADIUS, 0.0]       # stale data, valid = 0
    out = fn(u, state_with(law, initialised=1.0))["out"]
    assert np.allclose(out, _j1(0.04), rtol=1e-12, atol=1e-15)
    u[i + 5] = 1.0                                                       # the same slot valid: it acts
    assert not np.allclose(fn(u, state_with(law, initialised=1.0))["out"], _j1(0.04))


def test_clearance_null_pass_gain_by_hand(law):
    # SCALING_ONLY with the null-space pass. Task 0.25 rad on joint 1 at the obstacle above:
    # a_t = 450, a_max = 330.75 on link 1 (no other link within the guard), so e = 119.25 and
    # g = e w = -1800 * 119.25 on joint 1; with N = I - J* J (the law's own J and J*) the pass adds
    # v = N g e^2 / (g . N g + 1e-2 |g|^2), then s_t and s_v scale as in the case above.
    ctx_fn = module_function(law, lambda ctx: {"J": ctx.jac, "P": ctx.jac_pinv})
    mats = ctx_fn(inputs(law, np.zeros(7)), state_with(law, initialised=1.0))
    n_proj = np.eye(7) - mats["P"].reshape(7, 3) @ mats["J"].reshape(3, 7)
    task = _j1(0.25)
    e = 450.0 - 330.75
    g = _j1(-1800.0 * e)
    ng = n_proj @ g
    gain = e * e / (g @ ng + 1e-2 * (g @ g))
    assert 1e-2 * (g @ g) > 0.01 * (g @ ng)                  # the rho term is ~2 % of the denominator
    avoid = ng * gain
    links = np.array(law.cfg.link_lengths_mm)
    pts = joint_positions(links, np.zeros(7))
    c = np.array(CENTRE)
    s_t = s_v = 1.0
    for m in range(7):
        a, ab = pts[m], pts[m + 1] - pts[m]
        rel = a + min(max(np.dot(c - a, ab) / links[m] ** 2, 0.0), 1.0) * ab - c
        q = rel @ rel
        w = np.array([(c - pts[i])[0] * rel[1] - (c - pts[i])[1] * rel[0] for i in range(m + 1)])
        allowed = max(q - 225.0, 0.0) * 0.49 if q < 1225.0 else 1e9
        a_t, a_v = -w @ task[:m + 1], -w @ avoid[:m + 1]
        if a_t > 1e-9:
            s_t = min(s_t, max(allowed - max(a_v, 0.0), 0.0) / a_t)
        if a_v > allowed:
            s_v = min(s_v, allowed / a_v)
    r = _split(law, ClearanceScale(**dict(SCALING_ONLY, null_first=True)), task, np.zeros(7),
               [(CENTRE, (0.0, 0.0), RADIUS)])
    assert np.allclose(r["out"], s_t * task + s_v * avoid, rtol=1e-9, atol=1e-12)
    assert np.abs(avoid).max() > 1e-3                                    # the pass did move the arm


def test_clearance_evade_moves_the_link_away_from_a_moving_obstacle(law):
    # the obstacle comes down at 500 mm/s (10 mm per step): a_o = (0, -10) . (0, -30) = 300; the margins
    # grow by 0.1 s * 500 mm/s = 50 mm: q_m = 65^2 = 4225 > q = 900, so a_max = 0 on link 1. Nothing
    # to scale (the arm is still); the evade moves link 1 by w e / |w|^2 = -1800 * 300 / 1800^2 = -1/6 rad
    # (link 2 is corrected first, -284.5 / 3540 rad, which link 1's correction then completes to -1/6).
    lim = ClearanceScale(null_first=False, speed_first=False, position_first=False)
    r = _split(law, lim, np.zeros(7), np.zeros(7), [(CENTRE, (0.0, -500.0), RADIUS)])
    assert np.allclose(r["out"], _j1(-1 / 6), rtol=1e-9, atol=1e-15)


def _first_order_excess(law, th, dtheta, centre, vel, radius):
    """Per link, how far the step's approach rate exceeds the allowed one, from the module docstring:
    a = -(w . dTheta) + (c_dot dT) . (p - c) against a_max (margins grown by 0.1 s of the speed)."""
    cfg = law.cfg
    links = np.array(cfg.link_lengths_mm)
    pts = joint_positions(links, th)
    c, v = np.asarray(centre), np.asarray(vel)
    extra = 0.1 * np.hypot(*v)
    q_m, q_g = (radius + 5 + extra) ** 2, (radius + 25 + extra) ** 2
    ramp = cfg.ee_speed_max_mm_s * cfg.dt_s * (radius + 25 + extra) / (q_g - q_m)
    out = []
    for m in range(len(links)):
        a, ab = pts[m], pts[m + 1] - pts[m]
        rel = a + min(max(np.dot(c - a, ab) / links[m] ** 2, 0.0), 1.0) * ab - c
        q = rel @ rel
        w = np.array([(c - pts[i])[0] * rel[1] - (c - pts[i])[1] * rel[0] for i in range(m + 1)])
        allowed = max(q - q_m, 0.0) * ramp if q < q_g else 1e9
        out.append(max(-w @ dtheta[:m + 1] + np.dot(v * cfg.dt_s, rel) - allowed, 0.0))
    return np.array(out)


@pytest.mark.parametrize("heading_deg", [0.0, 15.0])
def test_clearance_evade_passes_meet_the_elbow_links_together(law, heading_deg):
    """Joint 5 at 90 deg, an obstacle (radius 15) 35 mm from the elbow along the corner's bisector,
    coming in at 300 mm/s: one pass corrects link 5, then link 4's correction (joints 1-4) swings
    link 5 back in, further than it was before the evade; each further pass (cyclic projections)
    halves what is left (first order)."""
    links = np.array(law.cfg.link_lengths_mm)
    th = np.radians([0.0, 0.0, 0.0, 0.0, 90.0, 0.0, 0.0])
    bis = np.array([-1.0, 1.0]) / np.sqrt(2.0)                 # into the inner corner at joint 5
    centre = joint_positions(links, th)[4] + 35.0 * bis
    ang = np.arctan2(-bis[1], -bis[0]) + np.radians(heading_deg)
    vel = 300.0 * np.array([np.cos(ang), np.sin(ang)])
    before = _first_order_excess(law, th, np.zeros(7), centre, vel, 15.0).max()
    left = {}
    for passes in (1, 3):
        lim = ClearanceScale(null_first=False, speed_first=False, position_first=False, evade_passes=passes)
        r = _split(law, lim, np.zeros(7), np.zeros(7), [(tuple(centre), tuple(vel), 15.0)], theta=th)
        left[passes] = _first_order_excess(law, th, np.array(r["out"]).ravel(), centre, vel, 15.0).max()
    assert left[1] > before > 0                                 # one pass: worse than no evade
    assert left[3] < 0.35 * left[1]


@pytest.mark.parametrize("passes", [0, 11, -1])
def test_clearance_evade_passes_out_of_range_is_refused(passes):
    with pytest.raises(ValueError, match="evade_passes must be 1 .. 10"):
        ClearanceScale(evade_passes=passes)


def _joint2_pushed_out_obstacle_at_link3(law, joint2_deg: float):
    """Joint 2 at ``joint2_deg`` (its limit is -150), the avoidance part driving it out by -0.05 rad,
    and an obstacle 30 mm beside link 3's middle coming straight in at 300 mm/s: (theta, centre,
    velocity, avoidance part)."""
    links = np.array(law.cfg.link_lengths_mm)
    th = np.radians([0.0, joint2_deg, 0.0, 0.0, 0.0, 0.0, 0.0])
    pts = joint_positions(links, th)
    ab = pts[3] - pts[2]
    normal = np.array([-ab[1], ab[0]]) / np.linalg.norm(ab)
    centre, vel = 0.5 * (pts[2] + pts[3]) + 30.0 * normal, -300.0 * normal
    avoid = np.zeros(7)
    avoid[1] = -0.05
    return th, centre, vel, avoid


def test_clearance_evade_counts_on_the_clamped_motion_only(law):
    """Joint 2 at its lower limit (-150 deg) and the avoidance part driving it further out
    (-0.05 rad): the later position clamp cuts that, so the evade must not count on it. An
    obstacle (radius 15) 30 mm beside link 3's middle comes in at 300 mm/s. Checked on the
    clamped step with the docstring's first-order rates: without the clamp before the evade,
    the evade trusts joint 2's push, does nothing, and link 3 approaches 180 mm^2 per step
    over its allowed rate; with it, the other joints move link 3 away."""
    th, centre, vel, avoid = _joint2_pushed_out_obstacle_at_link3(law, -150.0)
    excess = {}
    for clamp_first in (False, True):
        lim = ClearanceScale(null_first=False, speed_first=False, position_first=False, clamp_before_evade=clamp_first)
        out = np.array(_split(law, lim, np.zeros(7), avoid, [(tuple(centre), tuple(vel), 15.0)], theta=th)["out"]).ravel()
        step = np.clip(th + out, law.cfg.joint_min_rad, law.cfg.joint_max_rad) - th
        assert step[1] == 0.0                                    # the clamp holds joint 2 at its limit
        excess[clamp_first] = _first_order_excess(law, th, step, centre, vel, 15.0)
    assert excess[False][2] > 150.0
    assert excess[True].max() < 0.05 * excess[False][2]


def test_clearance_ramp_grows_with_the_obstacle_speed(law):
    """a_max = v_max dT (r + d_g) max(q - (r + d_m)^2, 0) / ((r + d_g)^2 - (r + d_m)^2) with both
    d_m and d_g grown by 0.1 s of the obstacle's speed (docstring), the (r + d_g) factor included.
    The obstacle above link 1 moves along x at 50 mm/s, across rel = (0, -30): a_o = 0, extra = 5 mm,
    q_m = 20^2 = 400, q_g = 40^2 = 1600, a_max = 14 * 40 * (900 - 400) / 1200 = 233.33; the task's
    0.25 rad on joint 1 approaches at 450: s_t = 233.33 / 450 = 0.5185 (with 35 in place of 40,
    the ramp of a static obstacle, 0.4537: that mutant passed every test)."""
    r = _split(law, ClearanceScale(**SCALING_ONLY), _j1(0.25), np.zeros(7), [(CENTRE, (50.0, 0.0), RADIUS)])
    a_max = 14.0 * 40.0 * (900.0 - 400.0) / (1600.0 - 400.0)
    assert np.allclose(r["out"], _j1(0.25 * a_max / 450.0), rtol=1e-9, atol=1e-15)


def test_clearance_no_limit_beyond_the_guard_distance(law):
    """"inside the guard distance the allowed rate ramps ... (no limit beyond it)": an obstacle
    (radius 10) at (60, 40) is q = 1600 > q_g = 35^2 = 1225 from link 1. The task's 0.3 rad on
    joint 1 approaches fast, w = (60, 40) x (0, -40) = -2400, a_t = 720, more than the ramp would
    allow if it went on past the guard ((1600 - 225) * 0.49 = 673.75): the step is unchanged."""
    r = _split(law, ClearanceScale(**SCALING_ONLY), _j1(0.3), np.zeros(7), [((60.0, 40.0), (0.0, 0.0), RADIUS)])
    assert np.array_equal(r["out"], _j1(0.3)) and r["flag:clearance_limited"][0] == 0


def test_clearance_null_pass_counts_the_obstacles_own_approach(law):
    """The null-space pass's excess is e_m = max(a_t + a_v - a_max, 0) with a_v's obstacle term
    (c_dot dT) . (p - c) (docstring). The obstacle above link 1 comes down at 100 mm/s: a_o =
    (0, -2) . (0, -30) = 60, extra = 10 mm: q_m = 25^2, q_g = 45^2, a_max = 14 * 45 * 275 / 1400 =
    123.75. The task's 0.1 rad on joint 1 approaches at 180, so e = 180 + 60 - 123.75 = 116.25
    (without a_o, 56.25: v is proportional to e, so the pass would move the arm less than half as
    far, and that mutant passed)."""
    ctx_fn = module_function(law, lambda ctx: {"J": ctx.jac, "P": ctx.jac_pinv})
    mats = ctx_fn(inputs(law, np.zeros(7)), state_with(law, initialised=1.0))
    n_proj = np.eye(7) - mats["P"].reshape(7, 3) @ mats["J"].reshape(3, 7)
    task = _j1(0.1)
    e = 180.0 + 60.0 - 123.75
    g = _j1(-1800.0 * e)
    ng = n_proj @ g
    avoid = ng * (e * e / (g @ ng + 1e-2 * (g @ g)))
    # the scaling, on link 1 only (link 2: q = 58^2 + 30^2 = 4264 > q_g): a_v = -(w . v) + a_o
    a_v = 1800.0 * avoid[0] + 60.0
    assert a_v < 0                                      # the pass more than cancels the obstacle's approach
    s_t = min((123.75 - max(a_v, 0.0)) / 180.0, 1.0)    # no credit for a_v < 0: 123.75 / 180
    s_v = 1.0 if a_v <= 123.75 else 123.75 / a_v
    r = _split(law, ClearanceScale(**dict(SCALING_ONLY, null_first=True)), task, np.zeros(7),
               [(CENTRE, (0.0, -100.0), RADIUS)])
    assert np.allclose(r["out"], s_t * task + s_v * avoid, rtol=1e-9, atol=1e-12)
    assert np.abs(avoid).max() > 1e-3


def test_clearance_position_first_cuts_the_clamped_share_of_the_sum(law):
    """``position_first``: "the share of (t + v) that the joint position clamp would cut is cut
    from t". Joint 2 at 149 deg, 1 deg below its limit: t = 0.5 deg and v = 1 deg on joint 2 are
    each within the limit, their sum is not; 0.5 deg is cut from t, so the step is t + v = 1 deg and
    the arm reaches exactly 150 deg. (Cutting what the clamp would take from t alone, nothing,
    passed every test.) No obstacle: nothing else acts."""
    th = np.radians([0.0, 149.0, 0, 0, 0, 0, 0])
    task, avoid = np.zeros(7), np.zeros(7)
    task[1], avoid[1] = math.radians(0.5), math.radians(1.0)
    r = _split(law, ClearanceScale(**dict(SCALING_ONLY, position_first=True)), task, avoid, [], theta=th)
    expected = np.zeros(7)
    expected[1] = law.cfg.joint_max_rad[1] - th[1]
    assert math.isclose(expected[1], math.radians(1.0), rel_tol=1e-9)
    assert np.allclose(r["out"], expected, rtol=1e-12, atol=1e-15)


def test_clearance_speed_first_scale_is_part_of_the_reported_speed_scale(law):
    """``speed_first`` applies the joint speed limit before the evade, and the reported
    ``speed_scale`` stays the total scale of the shaped motion (joint_speed docstring): joint 2
    at 7.2 deg per step, twice its 3.6 deg, is halved by the clearance limit; the joint speed
    limit after it then has nothing to do, and speed_scale is 0.5, not 1."""
    step = np.zeros(7)
    step[1] = math.radians(7.2)

    def build(ctx):
        lim = ClearanceScale(evade=False, null_first=False, position_first=False, speed_first=True)
        out = JointSpeedLimit().apply(ctx, lim.apply_split(ctx, ca.DM(step), ca.DM.zeros(7)))
        return {"out": out, "flag": ctx.flags["joint_speed_limited"]}
    r = module_function(law, build)(inputs(law, TH0), state_with(law, initialised=1.0))
    assert np.allclose(r["out"], step / 2, rtol=1e-12)
    assert math.isclose(r["diag:speed_scale"][0], 0.5, rel_tol=1e-12) and r["flag"][0] == 1


def test_clearance_a_slow_approach_at_the_margin_is_stopped(law):
    """At the margin a_max = 0 ("from 0 at the margin"), so s_t = clip((0 - 0) / a_t, 0, 1) = 0 for
    any a_t > 0, however slow. Obstacle (radius 10) at (60, 15): q = 15^2 = q_m = 225 from link 1,
    w = (60, 15) x (0, -15) = -900; the task's 0.0005 rad on joint 1 approaches at 0.45 mm^2 per step
    and is stopped (a threshold of 1 in place of 1e-9 on a_t let it creep in, and passed)."""
    r = _split(law, ClearanceScale(**SCALING_ONLY), _j1(0.0005), np.zeros(7), [((60.0, 15.0), (0.0, 0.0), RADIUS)])
    assert np.allclose(r["out"], 0.0, atol=1e-18) and r["flag:clearance_limited"][0] == 1


def test_clearance_evade_leaves_out_a_joint_the_step_takes_to_its_limit(law):
    """A joint is left out of w_f when it is at its position limit after the shaped step
    (Theta + dTheta within limit_eps_rad of the limit; docstring), not only when it starts
    there. Joint 2 at -149.9 deg, 0.1 deg above its limit, and the avoidance part driving it out
    by -0.05 rad: the clamp before the evade parks it at -150 deg, so the evade must use the other
    joints. The obstacle (radius 15) 30 mm beside link 3's middle comes in at 300 mm/s (180 mm^2
    per step over link 3's allowed rate with the arm still). Testing Theta alone (inside the
    limits) counted on joint 2, which the later clamp cut: link 3 was left ~147 over, and passed."""
    th, centre, vel, avoid = _joint2_pushed_out_obstacle_at_link3(law, -149.9)
    assert math.isclose(_first_order_excess(law, th, np.zeros(7), centre, vel, 15.0)[2], 180.0, rel_tol=1e-6)
    lim = ClearanceScale(null_first=False, speed_first=False, position_first=False)
    out = np.array(_split(law, lim, np.zeros(7), avoid, [(tuple(centre), tuple(vel), 15.0)], theta=th)["out"]).ravel()
    step = np.clip(th + out, law.cfg.joint_min_rad, law.cfg.joint_max_rad) - th
    assert math.isclose(th[1] + step[1], law.cfg.joint_min_rad[1], rel_tol=1e-12)   # parked at its limit
    assert _first_order_excess(law, th, step, centre, vel, 15.0).max() < 0.05 * 180.0
