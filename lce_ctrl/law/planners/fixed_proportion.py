r"""Fixed-proportion planner (baseline), eq (2) and (4).

    dX(p) = dX_obj(p) + mu (X_obj - X)                              eq (4), mu = K_p dT (defined with eq 4; K_p is eq (2)'s gain)

mu = diag(mu_x, mu_y, mu_phi) is a fixed gain per pose axis (1 / step);
dX_obj = Xdot_obj dT is the object's own motion (feedforward, on when the
config's ``feedforward`` is). No state.

First-step tuning (fig8): for a static object the first step is mu e0, so
mu_j = dX0_j / e0_j matches the paper's common first step exactly on every
axis (``first_step_tuning``).
"""

from __future__ import annotations

from typing import Sequence

import casadi as ca
import numpy as np

from ..context import StepContext
from ..interfaces import NoState


class FixedProportionPlanner(NoState):
    name = "fixed_proportion"

    def __init__(self, mu: Sequence[float], feedforward: bool = True) -> None:
        self.mu = [float(v) for v in mu]
        self.feedforward = feedforward

    def plan(self, ctx: StepContext, error: ca.SX) -> ca.SX:
        dx = ca.DM(self.mu) * error                                   # mu (X_obj - X)
        if self.feedforward:
            dx = dx + ctx.obj_vel * ctx.dt                            # + dX_obj
        return dx


def first_step_tuning(e0: np.ndarray, dx0: np.ndarray, dt: float) -> dict[str, list[float]]:
    """mu_j = dX0_j / e0_j: the first step equals dX0 exactly."""
    return {"mu": [float(d / e) for d, e in zip(dx0, e0)]}
