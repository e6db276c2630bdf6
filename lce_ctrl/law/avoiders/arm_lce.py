r"""LCE arm avoidance in the null space, eq (25)-(35).

For each obstacle j, the nearest critical point (argmin over the 5 points per
link of section III-C, by the distance d_alpha of eq 35; a branch-free
selection) is pushed away from it. Our reading of the loose eq (29)-(33):

- the critical point's velocity "without considering obstacle avoidance" is
  the motion the primary task gives it this step, v_task = J_oj J* dX;
- the relative velocity is v_rel = v_task - v_obs dT (eq 30, 32), split into
  a radial part along n = (x_point - x_obs) / |x_point - x_obs| and the rest;
- only the approaching radial part a = min(v_rel . n, 0) carries the "relative
  kinetic energy" E = 0.5 a^2 that must be converted as the distance shrinks.
  With theta(d_alpha) = 0.5 (tanh(theta2 (d_alpha - d_beta)) + 1) (eq 34),
  the fraction theta keeps approaching (eq 31: |a'| = sqrt(2 theta E)) and the
  fraction 1 - theta becomes the energy memory that moves the point away
  along n with speed sqrt(2 (1 - theta) E) (eq 33). The correction the null
  space must add to the point's task motion is therefore

      dx_oj = (1 - sqrt(theta) + sqrt(1 - theta)) |a| n

  which is 0 far away (theta = 1) and 2 |a| n at contact: the approach is
  cancelled and reversed at the same speed;
- dTheta = J* dX + (I - J* J) sum_j k_j J_oj* dx_oj (eq 25-27), with
  J_oj* = J_oj^T (J_oj J_oj^T + lambda_o I)^-1 and J_oj the point Jacobian
  (zero columns past its link).

d_alpha is the distance to the obstacle's surface (centre distance minus
radius). Gains k_j are a run-time input per obstacle slot (config default
K = (38, 74, 38, 38), times ``gain_scale``).

Why ``gain_scale`` (0.06, so k_j = 2.28 for K = 38 and 4.44 for K = 74): the
paper's K multiplies a point velocity of unstated units and scale, while our
dx_oj is already the whole per-step conversion of eq (31)-(33) in mm per
step; K unscaled would ask the null space for 38-74 times that conversion in
one step. The value is measured, not derived: docs/arm-avoidance.md sweeps
0.03-0.5 on fig9-fig12 (higher gains give more collisions) and 0.02 / 0.15 on
the randomized suite (within noise). The ratios between the K_j are the paper's.

Push floor (``floor_mm``, default 0: none). A floor on |a| keeps pushing a
point that no longer approaches. Next to an obstacle at rest, in a corner of two
links, that push drives the neighbouring link in, and the clearance limit then
stops the task for good (fig11 stalled 4-5 mm short with a 1 mm floor). The
clearance limit's null-space pass now moves blocked links, so no floor is needed.

What this module cannot do alone (measured). With this avoider alone,
fig9, fig9_onpath and fig11 collided; the clearance limit
(``law/limits/clearance_scale.py``) now slows the task where a point cannot
escape, and all three run with 0 collisions. The collisions were not a gain
problem: raising ``gain_scale``, the push floor or lowering
``point_dls_lambda_mm2`` made them worse. Two causes:

1. What the point actually does along n, n^T J_o (I - J* J) J_o* n, is often
   close to 0 and can even be negative. This happens for points on the links
   next to the EE (link 4 in fig9) and for points on link 2 in fig12. The
   null-space projection removes almost all of the push, so the requested joint
   motion is large but the point hardly moves. That motion saturates the joint
   speed limit (speed_scale 0.36-0.43 in fig9 at 1.1-1.3 s) while the point
   keeps approaching at about 10 mm/step, since the task moves the EE at
   700 mm/s. Using the null-space-restricted inverse (J_o N)* (Maciejewski-Klein)
   in place of N J_o* did not help: along n the point's null-space mobility is
   itself near zero there. Only slowing the task step when the nearest point
   cannot escape avoids the collision: the clearance limit does that.
2. The ~300 rad/s^2 chatter (period-2 and period-3 sign flips, e.g. fig12 at
   9.2 s and 19.1 s) happens when the nearest critical point jumps between
   adjacent links (L2 t=0.6/0.8 <-> L3 t=0.2). The Jacobian mask then changes,
   so the null-space joint motion flips sign from one step to the next.
"""

from __future__ import annotations

import casadi as ca

from ...model.dls import dls_pinv
from ..context import StepContext
from ..interfaces import NoState
from .ee_lce import s_function
from .select import select_min


class LCEArmAvoider(NoState):
    """Eq (25)-(35) as an arm-avoider module."""

    name = "lce_arm"

    def __init__(self, theta2: float, d_beta_mm: float, lambda_o: float, gain_scale: float,
                 floor_mm: float = 0.0) -> None:
        self.theta2, self.d_beta, self.lam, self.gain_scale = theta2, d_beta_mm, lambda_o, gain_scale
        self.floor = floor_mm

    def nearest_point(self, ctx: StepContext, obs_pos: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """(squared centre distance, point position, link index) of the nearest critical point.

        Two levels. On a link from a to b the squared distance to the point at
        fraction t is convex in t, minimal at t* = clip((c - a) . (b - a) / l^2, 0, 1),
        so the nearest of the critical points t = k/P (k = 1..P) is the one
        nearest to t*: k = clip(floor(P t* + 1/2), 1, P), computed as floor(clip(P t* + 1/2, 1, P))
        (the same for every input, NaN included; the exporter's ``floor_bounded`` then needs no
        call). Then the nearest link (carrying x, y and the index). Same choice as an argmin over all 35
        points (up to exact ties), at a fraction of the selects in the exported C.
        """
        per = ctx.cfg.critical_points_per_link
        link_keys, link_payloads = [], []
        for m, length in enumerate(ctx.cfg.link_lengths_mm):
            a, b = ctx.pts[m], ctx.pts[m + 1]
            ab = b - a
            t_star = ca.dot(obs_pos - a, ab) * (1.0 / length**2)
            k = ca.floor(ca.fmin(ca.fmax(per * t_star + 0.5, 1), per))  # = clip(floor(.), 1, P); exports cheaper
            point = a + (k * (1.0 / per)) * ab
            link_keys.append(ca.sumsqr(point - obs_pos))
            link_payloads.append(ca.vertcat(point, m))
        d2, best = select_min(link_keys, link_payloads)
        return d2, best[0:2], best[2]

    def null_motion(self, ctx: StepContext, dtheta_task: ca.SX) -> ca.SX:
        z = ca.SX.zeros(ctx.cfg.n_joints, 1)
        varthetas, dists = [], []
        for ob in ctx.obstacles:
            d2, point, link = self.nearest_point(ctx, ob.pos)
            centre = ca.sqrt(d2)
            d_alpha = centre - ob.radius
            vartheta = s_function(d_alpha, self.theta2, self.d_beta)  # eq (34)
            n = (point - ob.pos) / ca.fmax(centre, 1e-9)
            v_task = ctx.chain.point_velocity(ctx.pts, point, link, dtheta_task)
            v_rel = v_task - ob.vel * ctx.dt  # eq (30)
            approach = ca.fmax(-ca.dot(v_rel, n), 0)  # |a|
            if self.floor > 0:  # a constant of the build, not a symbolic branch
                approach = ca.fmax(approach, self.floor)
            gain = 1 - ca.sqrt(vartheta) + ca.sqrt(1 - vartheta)
            dx_o = gain * approach * n  # eq (31)-(33), our reading
            j_o = ctx.chain.point_jacobian(ctx.pts, point, link)
            k = ob.gain * self.gain_scale * ob.valid
            z = z + k * (dls_pinv(j_o, self.lam) @ dx_o)  # eq (27)
            varthetas.append(ca.if_else(ob.valid > 0.5, vartheta, 1))
            dists.append(ca.if_else(ob.valid > 0.5, d_alpha, 1e6))
        ctx.diag("vartheta", ca.vertcat(*varthetas))
        ctx.diag("d_arm", ca.vertcat(*dists))
        return z
