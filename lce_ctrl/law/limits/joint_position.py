"""Joint position limits: the commanded angle is clamped into [theta_min, theta_max].

A measured angle outside its limits (a drive that overshot, a start outside narrower
limits) would be clamped back in one step, whatever the joint speed limit says, since
this limit comes after the speed limit in the chain. So for such a joint the step back
is also cut to its speed limit, qdot_max dT: the joint returns at full speed, and the
others are not slowed. Inside the limits that cut never acts (the step is already within
the speed limit), so the result is the clamp's, bit for bit.
"""

from __future__ import annotations

import casadi as ca

from ..context import StepContext
from ..interfaces import NoState

#: a bound that never cuts (rad per step): the speed cut only applies outside the limits
FAR_RAD = 1.0e30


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
        step = clamped_step(ctx, dtheta)
        back = []
        for i, vmax in enumerate(ctx.cfg.joint_speed_max_rad_s):
            outside = ca.logic_or(ctx.theta[i] < lo[i], ctx.theta[i] > hi[i])
            bound = ca.if_else(outside, vmax * ctx.dt, FAR_RAD)
            back.append(ca.fmin(ca.fmax(step[i], -bound), bound))
        return ca.vertcat(*back)
