r"""Null-space joint-limit margin: joints near a position limit drift back, the EE does not move.

The DLS step of eq (1)-(3) does not know the joint limits; the clamp
(``JointPositionLimit``) stops a joint at its limit and its share of the EE
step is lost, so while tracking a moving object the arm can end up pressed
against a limit with the EE stalled next to the object (measured on the
randomized suite). A redundant arm has the null space to stay clear of that:
inside a band b of a limit, each joint gets the null-space velocity

    z_i = -g (theta_i - (theta_max,i - b))   if theta_i > theta_max,i - b
    z_i = +g ((theta_min,i + b) - theta_i)   if theta_i < theta_min,i + b
    z_i = 0                                  otherwise

added to the arm avoider's z before the projection N = I - J* J of eq (25), so
it does not move the EE (to first order) and is zero away from the limits
(b = 20 deg, g = 0.2 per step: a fifth of the intrusion per step). fig8-fig12
never come within 20 deg of a limit, so they are unchanged by it.
"""

from __future__ import annotations

import math

import casadi as ca

from ..context import StepContext

BAND_RAD = math.radians(20.0)
GAIN_PER_STEP = 0.2


def joint_limit_margin(ctx: StepContext, band_rad: float = BAND_RAD, gain: float = GAIN_PER_STEP) -> ca.SX:
    """The null-space joint velocity z (rad per step) that moves joints out of the limit band."""
    parts = []
    for i, (lo, hi) in enumerate(zip(ctx.cfg.joint_min_rad, ctx.cfg.joint_max_rad)):
        th = ctx.theta[i]
        parts.append(-gain * ca.fmax(th - (hi - band_rad), 0) + gain * ca.fmax((lo + band_rad) - th, 0))
    return ca.vertcat(*parts)
