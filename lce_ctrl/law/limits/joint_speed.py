"""Joint velocity limit that keeps the direction: dTheta *= 1 / max(1, max_i |dTheta_i| / (qdot_max_i dT)).

The reported ``speed_scale`` includes a scaling the clearance limit applied before its
evade (``ClearanceScale.speed_first``), so it stays the total scale of the shaped motion.
"""

from __future__ import annotations

import casadi as ca

from ..context import StepContext
from ..interfaces import NoState


def speed_ratio(ctx: StepContext, dtheta: ca.SX) -> ca.SX:
    """max_i |dTheta_i| / (qdot_max_i dT): above 1, the step is too fast for some joint."""
    ratio = ca.SX(0)
    for i, vmax in enumerate(ctx.cfg.joint_speed_max_rad_s):
        ratio = ca.fmax(ratio, ca.fabs(dtheta[i]) * (1.0 / (vmax * ctx.dt)))
    return ratio


class JointSpeedLimit(NoState):
    name = "joint_speed"

    def apply(self, ctx: StepContext, dtheta: ca.SX) -> ca.SX:
        ratio = speed_ratio(ctx, dtheta)
        over = ratio > 1
        ctx.flag("joint_speed_limited", over)
        # a limit earlier in the chain (ClearanceScale.speed_first) may have scaled already
        ctx.diag("speed_scale", ctx.scratch.get("speed_scale_before_evade", 1) / ca.fmax(ratio, 1))
        return dtheta * (1 / ca.fmax(ratio, 1))
