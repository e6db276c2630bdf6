r"""Artificial potential field (baseline; Khatib 1986), on the EE and on the critical points.

Attractive part: U_att = 0.5 k_att |X - X_obj|^2, whose descent step
k_att (X_obj - X) is what the planner already returns, so the EE module adds
only the repulsion. Repulsive potential of obstacle j at a point x with
surface distance rho (centre distance minus radius) and influence distance rho0:

    U_rep = 0.5 eta (1/rho - 1/rho0)^2          rho < rho0,   0 otherwise
    -grad U_rep = eta (1/rho - 1/rho0) (1/rho^2) n,   n = (x - x_obs) / |x - x_obs|

As a step (mm per step, eta in mm^4), branch-free, rho floored at rho_min
and the magnitude capped at the EE step limit s_max = v_max dT (without the
cap, a point at rho_min would be asked to move 1e5 mm in one step):

    r         = max(rho, rho_min)
    dx_rep(x) = min(eta max(1/r - 1/rho0, 0) / r^2, s_max) n

EE module (``APFEndEffectorAvoider``):
    e  = plain pose error (no attitude adjustment)
    dX = dX_plan + sum_j dx_rep,j(x_EE)                      (every obstacle in range)

Arm module (``APFArmAvoider``), on the nearest critical point c_j of each obstacle
(section III-C's 5 points per link, nearest by eq 35's d_alpha; the EE is the
last one), through the null space:
    z = sum_j k_j J_oj* dx_rep,j(c_j),   k_j = K_j * gain_scale * valid_j   (as the LCE arm module)

Default tuning (``DEFAULTS``): rho0 = 100 mm; eta such that the repulsive step
equals the EE step limit (0.7 m/s * dT = 14 mm) at rho = 20 mm (half of
LCE's d0), i.e. eta = 14 / ((1/20 - 1/100) / 20^2) = 1.4e5 mm^4; rho_min = 1 mm.
"""

from __future__ import annotations

import casadi as ca

from ...model.dls import dls_pinv
from ..context import StepContext, safe_unit
from ..interfaces import NoState
from .common import nearest_critical_point, plain_error, surface_distance

DEFAULTS = {"rho0_mm": 100.0, "eta_mm4": 1.4e5, "rho_min_mm": 1.0}


def repulsive_step(rho: ca.SX, n: ca.SX, eta: float, rho0: float, rho_min: float, s_max: float) -> ca.SX:
    """min(eta max(1/r - 1/rho0, 0) / r^2, s_max) n with r = max(rho, rho_min)."""
    r = ca.fmax(rho, rho_min)
    return ca.fmin(eta * ca.fmax(1 / r - 1 / rho0, 0) / (r * r), s_max) * n


class APFEndEffectorAvoider(NoState):
    name = "apf_ee"

    def __init__(self, rho0_mm: float = DEFAULTS["rho0_mm"], eta_mm4: float = DEFAULTS["eta_mm4"],
                 rho_min_mm: float = DEFAULTS["rho_min_mm"]) -> None:
        self.rho0, self.eta, self.rho_min = rho0_mm, eta_mm4, rho_min_mm

    def target_error(self, ctx: StepContext) -> ca.SX:
        return plain_error(ctx)

    def shape(self, ctx: StepContext, dx: ca.SX) -> ca.SX:
        push = ca.SX.zeros(2, 1)
        dmin = ca.SX(1e6)
        for ob in ctx.obstacles:
            rho = surface_distance(ctx.x_ee, ob)
            n = safe_unit(ctx.x_ee - ob.pos)
            push = push + ob.valid * repulsive_step(rho, n, self.eta, self.rho0, self.rho_min,
                                                   ctx.cfg.ee_speed_max_mm_s * ctx.dt)
            dmin = ca.fmin(dmin, rho)
        ctx.diag("d_ee", dmin)
        return ca.vertcat(dx[0:2] + push, dx[2])


class APFArmAvoider(NoState):
    name = "apf_arm"

    def __init__(self, lambda_o: float, gain_scale: float, rho0_mm: float = DEFAULTS["rho0_mm"],
                 eta_mm4: float = DEFAULTS["eta_mm4"], rho_min_mm: float = DEFAULTS["rho_min_mm"]) -> None:
        self.lam, self.gain_scale = lambda_o, gain_scale
        self.rho0, self.eta, self.rho_min = rho0_mm, eta_mm4, rho_min_mm

    def null_motion(self, ctx: StepContext, dtheta_task: ca.SX) -> ca.SX:
        z = ca.SX.zeros(ctx.cfg.n_joints, 1)
        dists = []
        for ob in ctx.obstacles:
            centre, point, link = nearest_critical_point(ctx, ob.pos)
            rho = centre - ob.radius
            n = (point - ob.pos) / ca.fmax(centre, 1e-9)
            dx_o = repulsive_step(rho, n, self.eta, self.rho0, self.rho_min, ctx.cfg.ee_speed_max_mm_s * ctx.dt)
            j_o = ctx.chain.point_jacobian(ctx.pts, point, link)
            k = ob.gain * self.gain_scale * ob.valid
            z = z + k * (dls_pinv(j_o, self.lam) @ dx_o)
            dists.append(ca.if_else(ob.valid > 0.5, rho, 1e6))
        ctx.diag("d_arm", ca.vertcat(*dists))
        return z
