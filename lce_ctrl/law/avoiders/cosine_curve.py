r"""Cosine-curve null-space arm avoidance (baseline; the model of the paper's [20]).

For each obstacle j, the nearest critical point c_j (5 per link, section
III-C, by the distance of eq 35; the EE is the last one) at surface distance
d (centre distance minus radius) is
pushed straight away from the obstacle with a speed shaped by the piecewise
cosine gain

    g(d) = 1                                                 d <= d_min
         = 0.5 (1 + cos(pi (d - d_min) / (d_max - d_min)))    d_min < d < d_max
         = 0                                                 d >= d_max

(branch-free: g = 0.5 (1 + cos(pi r)), r = clamp((d - d_min)/(d_max - d_min), 0, 1)):

    dx_oj = g(d) v_push n,   n = (c_j - x_obs) / |c_j - x_obs|
    z     = sum_j k_j J_oj* dx_oj,   k_j = K_j * gain_scale * valid_j

and the step projects z into the null space (eq 25). d_max is where the
avoidance starts, d_min where it reaches its maximum.

Default tuning (``DEFAULTS``), chosen to match the LCE arm module's
parameters so fig10 compares like with like: [d_min, d_max] = [80, 100] mm is
where LCE's theta(d) (theta2 = 0.2, d_beta = 90) goes from 0.018 to 0.982;
v_push = 2 mm per step is a fixed push speed (LCE's push at contact is 2 |a|,
i.e. 2 mm for an approach of 1 mm per step; LCE has no push floor by default).
"""

from __future__ import annotations

import math

import casadi as ca

from ...model.dls import dls_pinv
from ..context import StepContext
from ..interfaces import NoState
from .common import nearest_critical_point

DEFAULTS = {"d_min_mm": 80.0, "d_max_mm": 100.0, "v_push_mm": 2.0}


def cosine_gain(d: ca.SX, d_min: float, d_max: float) -> ca.SX:
    """1 below d_min, 0 above d_max, 0.5 (1 + cos(pi (d - d_min) / (d_max - d_min))) between."""
    r = ca.fmin(ca.fmax((d - d_min) / (d_max - d_min), 0), 1)
    return 0.5 * (1 + ca.cos(math.pi * r))


class CosineCurveArmAvoider(NoState):
    name = "cosine_arm"

    def __init__(self, lambda_o: float, gain_scale: float, d_min_mm: float = DEFAULTS["d_min_mm"],
                 d_max_mm: float = DEFAULTS["d_max_mm"], v_push_mm: float = DEFAULTS["v_push_mm"]) -> None:
        if not d_max_mm > d_min_mm:
            raise ValueError(f"cosine curve: d_max ({d_max_mm}) must exceed d_min ({d_min_mm})")
        self.lam, self.gain_scale = lambda_o, gain_scale
        self.d_min, self.d_max, self.v_push = d_min_mm, d_max_mm, v_push_mm

    def null_motion(self, ctx: StepContext, dtheta_task: ca.SX) -> ca.SX:
        z = ca.SX.zeros(ctx.cfg.n_joints, 1)
        gains, dists = [], []
        for ob in ctx.obstacles:
            centre, point, link = nearest_critical_point(ctx, ob.pos)
            d = centre - ob.radius
            g = cosine_gain(d, self.d_min, self.d_max)
            n = (point - ob.pos) / ca.fmax(centre, 1e-9)
            dx_o = g * self.v_push * n
            j_o = ctx.chain.point_jacobian(ctx.pts, point, link)
            k = ob.gain * self.gain_scale * ob.valid
            z = z + k * (dls_pinv(j_o, self.lam) @ dx_o)
            gains.append(ca.if_else(ob.valid > 0.5, 1 - g, 1))
            dists.append(ca.if_else(ob.valid > 0.5, d, 1e6))
        ctx.diag("vartheta", ca.vertcat(*gains))   # 1 - g: same sense as LCE's theta (1 = no avoidance)
        ctx.diag("d_arm", ca.vertcat(*dists))
        return z
