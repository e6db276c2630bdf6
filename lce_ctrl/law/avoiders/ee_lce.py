r"""LCE end-effector avoidance with the attitude adjustment, eq (17)-(24).

Per step, with d the distance from the EE to the nearest obstacle's surface
(the paper's d of eq (20) minus the obstacle radius; equal to it for radius 0;
eq (20) as printed sums the coordinate differences without squaring them, a
typo: we take the Euclidean norm it equates them with, as in eq (35)):

    f(d) = 0.5 (tanh(theta1 (d - d0)) + 1)                         eq (19)

The EE "energy" 0.5 m^2 is conserved and split between the toward-object
velocity (fraction f) and the around-obstacle velocity (fraction 1 - f):

    dx = m (sqrt(f) u_k + sqrt(1 - f) u_c)                         eq (17), (22)

u_k is the direction of the planner's step; u_c is the around-obstacle
direction of eq (23): perpendicular to T_obs and in the plane of T_obs and
T_obj, i.e. along T_obs x (T_obs x T_obj), signed toward the object. In the
plane, u_c = sgn(c) perp(T_obs / |T_obs|) with c = (T_obs x T_obj)_z.

Degenerate case (Remark 3, eq 23a-e): when |c| <= tol |T_obs| |T_obj| (object
and obstacle in nearly the same or opposite directions from the EE,
|sin angle(T_obs, T_obj)| <= tol; tol = ``degenerate_tolerance``,
default 0.1, i.e. within about 6 degrees, where the object gives no clear side)
c is replaced by the previous step's effective side (23-d). If there is none
(first step, or no obstacle was seen on the previous step), we take the side that passes between the obstacle and the arm's
base, so the arm does not wrap around the obstacle (our choice: the paper's
random rho picks either side, and the wrong one traps the arm, as measured in
fig9_onpath). Only if that is undefined too (EE, obstacle and base collinear)
does rho in [-0.1, 0.1] decide (23-e), from a deterministic generator kept in
the state (Wichmann-Hill component r <- 171 r mod 30269, exact in float32 and
float64), so C and Python agree. We keep the *effective* previous side, so a
side once chosen persists through a run of degenerate steps.

Magnitude m (Remark 2): the measured EE speed |x_EE(p) - x_EE(p-1)| near the
obstacle (energy conserved while circling), the planner's step far from it,
never below the planner's step, so the EE cannot stall from rest:

    m = sqrt(f) |dX_plan| + (1 - sqrt(f)) max(|dx_meas|, |dX_plan|),  capped at v_max dT

Several obstacles: the nearest (by surface distance) drives f, u_c and the
attitude target; the others are handled by the arm avoider, which includes the
EE as the last critical point. Moving obstacles: when the obstacle approaches
the EE, the EE also moves away along the line of centres with the approach
speed times (1 - f) (the around-motion of eq 23 is defined in the obstacle's
frame).

Arm-aware routing (our addition, ``arm_aware``): an obstacle whose "shadow"
(the ray from the obstacle pointing away from the base) separates the EE from
the object would have to end up between the base and the EE, and the arm would
wrap it. When, in addition, the shortest wrapped arm |obs| + R + |obj - obs - R u_r|
is longer than the arm (plus ``wrap_slack_mm``), the EE avoids the nearest point
of that shadow instead of the obstacle's centre, with the same split of eq
(17)-(22), on the side that goes around the shadow's base end toward the object:
the whole arm then passes between the obstacle and the base. This is what lets
fig9 (the paper's numbers under our FK) reach the object; elsewhere (fig10,
fig11, fig12) the wrap test keeps it off.

Unwinding (our addition, ``unwind``): with the arm closed into a loop by the
chord from the EE back to the base, an obstacle inside that loop (winding
angle +-2 pi, the sum over the loop's segments of the angle each subtends at
the obstacle's centre) is one the arm has wrapped, most often by circling a
moving obstacle. Circling on would wrap it further, and the obstacle, moving,
pushes against the inside of the arm; so the EE then circles the other way,
the way that unwraps the arm (8 atan2 per step, nearest obstacle only). On the
randomized suite this turned most "obstacle inside the arm" collisions into
successes (docs/results.md); fig8-fig12 are unchanged by it.

Attitude during avoidance (eq 24): the target frame's x axis is u_c (the EE
faces its direction of motion). Only that axis is used in the plane: the
frame {e_xc, e_-Tobs, e_Tobs x Tobj} has z = side z_base, so for side = -1
it is the planar frame of u_c turned over about its x axis, which a planar
arm (z always up) cannot take; matching the x axis, the direction the paper
says the EE should face, is the planar reading (a spatial chain would use the
whole frame through ``rotation_attitude_error``). To avoid chatter at the switch the target is
a blend by f: the direction that turns from u_obj toward u_c by (1 - f) of
the short arc between them,

    e_att = wrap(e(u_obj) + (1 - f) e(u_obj -> u_c)),   wrap to [-pi, pi],

which equals eq (24)'s "no avoiding" case for f = 1 and its "avoiding" case
for f = 0. (Blending the two wrapped errors, f e(u_obj) + (1 - f) e(u_c),
jumped by up to 2 pi (1 - f) when e(u_obj) or e(u_c) alone crossed +-pi,
even with the blended target next to the EE's attitude.) The blend still
jumps where no blend of two directions can be continuous: when u_obj and u_c
are opposite (the short arc between them changes side), and, as every
attitude error does, when the target passes opposite the EE. It costs what
the old blend did: one atan2 for e(u_obj -> u_c) instead of one for e(u_c).
"""

from __future__ import annotations

import math

import casadi as ca

from ...model.attitude import planar_attitude_error, wrap_pi
from ...model.chain import perp
from ..context import FAR_MM, StepContext, norm2, safe_unit
from ..layout import Layout
from .select import select_min

RNG_A = 171.0
RNG_M = 30269.0


def rng_next(r: ca.SX) -> ca.SX:
    """One step of r <- 171 r mod 30269 (all intermediates exact integers below 2^24)."""
    t = RNG_A * r
    return t - RNG_M * ca.floor(t / RNG_M)


def rho_from(r: ca.SX) -> ca.SX:
    """Map the generator state to rho in [-0.1, 0.1] (eq 23-e)."""
    return 0.2 * (r / RNG_M) - 0.1


def s_function(d: ca.SX, gain: float | ca.SX, d_limit: float | ca.SX) -> ca.SX:
    """0.5 (tanh(gain (d - d_limit)) + 1): eq (19) and (34)."""
    return 0.5 * (ca.tanh(gain * (d - d_limit)) + 1)


class LCEEndEffectorAvoider:
    """Eq (17)-(24) as an EE-avoider module."""

    name = "lce_ee"

    def __init__(self, theta1: float, d0_mm: float, tolerance: float, seed: int) -> None:
        self.theta1, self.d0, self.tol, self.seed = theta1, d0_mm, tolerance, float(seed)

    def declare_state(self, layout: Layout) -> None:
        layout.add("ee_cross_prev", 1, "sign", "effective sgn(T_obs x T_obj) of the previous step (23-c)")
        layout.add("ee_rng", 1, "1", "state of the rho generator (23-e)")
        layout.add("ee_pos_prev", 2, "mm", "EE position of the previous step (Remark 2)")

    def nearest(self, ctx: StepContext) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
        """Nearest valid obstacle or obstacle shadow: (surface distance, point the EE avoids,
        obstacle velocity, forced side (0 = choose by eq 23), obstacle centre)."""
        keys, payloads = [], []
        arm_aware = ctx.cfg.ee_arm_aware
        reach = float(sum(ctx.cfg.link_lengths_mm))
        obj_sq = ca.sumsqr(ctx.obj_pos)
        for ob in ctx.obstacles:
            avoid, forced = ob.pos, ca.SX(0)
            if arm_aware:
                # The obstacle's shadow: the ray from the obstacle away from the base. If the
                # EE crosses it, the obstacle lies between base and EE and the arm wraps it.
                r_sq = ca.sumsqr(ob.pos)
                r_obs = ca.sqrt(r_sq)
                u_r = ob.pos * (1 / ca.fmax(r_obs, 1e-9))
                # sides of the ray's line (signs only: ob.pos instead of u_r)
                side_obj = ob.pos[0] * (ctx.obj_pos[1] - ob.pos[1]) - ob.pos[1] * (ctx.obj_pos[0] - ob.pos[0])
                side_ee = ob.pos[0] * (ctx.x_ee[1] - ob.pos[1]) - ob.pos[1] * (ctx.x_ee[0] - ob.pos[0])
                # shortest arm that reaches the object with the obstacle wrapped (it crosses the
                # ray at s >= radius): r_obs + radius + |obj - (pos + radius u_r)|
                rest = reach + ctx.cfg.ee_wrap_slack_mm - r_obs - ob.radius
                wrapped = ca.if_else(rest < 0, 1, ca.sumsqr(ctx.obj_pos - ob.pos - ob.radius * u_r) > rest * rest)
                active = (side_obj * side_ee < 0) * wrapped * (obj_sq > r_sq)
                s_ray = active * ca.fmax(ca.dot(ctx.x_ee - ob.pos, u_r), 0)
                avoid = ob.pos + s_ray * u_r  # nearest point of the shadow (the centre if inactive)
                # pass around the shadow's base end, toward the object's side of the ray
                forced = active * ca.sign(side_obj)
            surface = norm2(ctx.x_ee - avoid) - ob.radius
            keys.append(ca.if_else(ob.valid > 0.5, surface, FAR_MM))
            payloads.append(ca.vertcat(avoid, ob.vel, forced, ob.pos))
        d, best = select_min(keys, payloads)
        return d, best[0:2], best[2:4], best[4], best[5:7]

    @staticmethod
    def loop_winding(ctx: StepContext, centre: ca.SX) -> ca.SX:
        """Angle (rad) the closed loop base -> joints -> EE -> base turns around ``centre``:
        +-2 pi when the arm and its base-EE chord enclose the point, 0 otherwise."""
        pts = list(ctx.pts) + [ctx.pts[0]]
        total = ca.SX(0)
        for a, b in zip(pts[:-1], pts[1:]):
            ra, rb = a - centre, b - centre
            total = total + ca.atan2(ra[0] * rb[1] - ra[1] * rb[0], ca.dot(ra, rb))
        return total

    def target_error(self, ctx: StepContext) -> ca.SX:
        d, obs_pos, obs_vel, forced, centre = self.nearest(ctx)
        f = s_function(d, self.theta1, self.d0)  # eq (19)
        t_obs = obs_pos - ctx.x_ee
        t_obj = ctx.obj_pos - ctx.x_ee
        c = t_obs[0] * t_obj[1] - t_obs[1] * t_obj[0]  # eq (23-b), z component
        scale = norm2(t_obs) * norm2(t_obj)
        phi1 = ca.if_else(ca.fabs(c) > self.tol * scale, c, 0)
        phi2 = ca.if_else(ctx.initialised, ctx.prev("ee_cross_prev"), 0)  # no previous side on a restart
        r_prev = ca.if_else(ctx.initialised, ctx.prev("ee_rng"), self.seed)
        r = rng_next(r_prev)
        not1 = 1 - ca.sign(ca.fabs(phi1))
        not2 = 1 - ca.sign(ca.fabs(phi2))
        # the side that passes between the obstacle and the arm's base (the arm does not wrap)
        u_obs0 = safe_unit(t_obs)
        base_side = ca.dot(perp(u_obs0), -obs_pos)
        b_side = ca.sign(base_side) * ca.if_else(ca.fabs(base_side) > 1e-6, 1, 0)
        not3 = 1 - ca.fabs(b_side)
        c_eff = phi1 + not1 * phi2 + not1 * not2 * (b_side + not3 * rho_from(r))  # eq (23-a, d, e)
        side = ca.if_else(ca.fabs(forced) > 0.5, forced, ca.sign(c_eff))
        if ctx.cfg.ee_unwind:
            # the arm and its base-EE chord enclose the obstacle (winding +-2 pi): circle it
            # clockwise for +2 pi (u_c = +perp(u_obs) turns the EE clockwise about it), i.e.
            # the way that unwraps the arm, whatever side eq (23) or the shadow would pick
            wind = self.loop_winding(ctx, centre)
            side = ca.if_else(ca.fabs(wind) > math.pi, ca.sign(wind), side)
        u_obs = safe_unit(t_obs)
        u_c = side * perp(u_obs)  # eq (23): perpendicular to T_obs, toward the object
        e_obj = planar_attitude_error(ctx.u_ee, ctx.u_obj)
        e_turn = planar_attitude_error(ctx.u_obj, u_c)    # the short arc from u_obj to u_c
        e_att = wrap_pi(e_obj + (1 - f) * e_turn)         # eq (24), blended by f on the circle
        # with no valid obstacle there is no side to keep: the nearest "obstacle" is then the
        # placeholder of an empty slot (zeros, at the base), whose side would decide the first
        # degenerate step of an obstacle that appears later; 0 leaves that step to the
        # first-step rule (the side between the obstacle and the base), as if it had been seen
        # from the start
        any_valid = sum(ca.if_else(ob.valid > 0.5, 1, 0) for ob in ctx.obstacles) > 0.5
        ctx.set_state("ee_cross_prev", ca.if_else(any_valid, side, 0))
        ctx.set_state("ee_rng", r)
        ctx.scratch.update(ee_f=f, ee_uc=u_c, ee_uobs=u_obs, ee_obs_vel=obs_vel)
        ctx.diag("f_ee", f)
        ctx.diag("d_ee", d)
        return ca.vertcat(t_obj, e_att)

    def shape(self, ctx: StepContext, dx: ca.SX) -> ca.SX:
        f = ctx.scratch["ee_f"]
        u_c = ctx.scratch["ee_uc"]
        u_obs = ctx.scratch["ee_uobs"]
        obs_vel = ctx.scratch["ee_obs_vel"]
        step = dx[0:2]
        m_plan = norm2(step)
        m_meas = ca.if_else(ctx.initialised, norm2(ctx.x_ee - ctx.prev("ee_pos_prev")), 0)
        sf = ca.sqrt(f)
        m = sf * m_plan + (1 - sf) * ca.fmax(m_meas, m_plan)
        m = ca.fmin(m, ctx.cfg.ee_speed_max_mm_s * ctx.dt)
        u_k = step / ca.fmax(m_plan, 1e-9)
        moved = m * (sf * u_k + ca.sqrt(1 - f) * u_c)  # eq (22)
        away = -u_obs
        approach = ca.fmax(ca.dot(obs_vel, away), 0) * ctx.dt
        moved = moved + (1 - f) * approach * away
        ctx.set_state("ee_pos_prev", ctx.x_ee)
        return ca.vertcat(moved, dx[2])
