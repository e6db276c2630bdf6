"""Joint position limits: the commanded angle is clamped into [theta_min, theta_max]."""

from __future__ import annotations

import casadi as ca

from ..context import StepContext
from ..interfaces import NoState


def clamped_step(ctx: StepContext, dtheta: ca.SX) -> ca.SX:
    """The step that remains of ``dtheta`` once Theta + dTheta is clamped into the limits."""
    lo = ca.DM(list(ctx.cfg.joint_min_rad))
    hi = ca.DM(list(ctx.cfg.joint_max_rad))
    return ca.fmin(ca.fmax(ctx.theta + dtheta, lo), hi) - ctx.theta


class JointPositionLimit(NoState):
    name = "joint_position"

    def apply(self, ctx: StepContext, dtheta: ca.SX) -> ca.SX:
        target = ctx.theta + dtheta
        lo = ca.DM(list(ctx.cfg.joint_min_rad))
        hi = ca.DM(list(ctx.cfg.joint_max_rad))
        hit = ca.SX(0)
        for i in range(ctx.cfg.n_joints):
            hit = ca.fmax(hit, (target[i] < lo[i]) + (target[i] > hi[i]))
        ctx.flag("joint_position_limited", hit)
        return clamped_step(ctx, dtheta)
