r"""Sliding-mode planner (baseline) with a boundary layer.

With the sliding variable s = e = X_obj - X (a first-order task: the surface
is the error itself), per pose axis:

    Xdot = Xdot_obj + lambda e + k sat(e / Phi),     sat(y) = min(max(y, -1), 1)
    dX   = Xdot dT

lambda is the linear (equivalent-control) gain, k the switching gain, Phi the
boundary layer that replaces sgn by a ramp (no chatter). Outside the layer
the step is lambda e dT + k dT sgn(e); inside it the gain is lambda + k / Phi.
No state.

First-step tuning (fig8): the first step, lambda e0 dT + k dT sgn(e0) (e0
outside the layer), has two gains per axis for one equation; we split it in
halves, lambda_j dT = 0.5 dX0_j / e0_j and k_j dT = 0.5 |dX0_j|, and put the
layer at Phi_j = 4 k_j dT (in-layer switching gain k dT / Phi = 0.25 per step,
well inside the stable range) (``first_step_tuning``). The first step then
equals the paper's exactly when sgn(dX0_j) = sgn(e0_j) on every axis (true
for fig8); otherwise no k >= 0 can, and ``lce_ctrl.law.tuning`` refuses it.
"""

from __future__ import annotations

from typing import Sequence

import casadi as ca
import numpy as np

from ..context import StepContext
from ..interfaces import NoState


def sat(y: ca.SX) -> ca.SX:
    return ca.fmin(ca.fmax(y, -1), 1)


class SlidingModePlanner(NoState):
    name = "sliding_mode"

    def __init__(self, lam: Sequence[float], k: Sequence[float], phi: Sequence[float], feedforward: bool = True) -> None:
        self.lam, self.k, self.phi = ca.DM(list(lam)), ca.DM(list(k)), ca.DM(list(phi))
        self.feedforward = feedforward

    def plan(self, ctx: StepContext, error: ca.SX) -> ca.SX:
        rate = self.lam * error + self.k * sat(error / self.phi)       # lambda e + k sat(e / Phi)
        if self.feedforward:
            rate = rate + ctx.obj_vel                                  # + Xdot_obj
        return rate * ctx.dt


def first_step_tuning(e0: np.ndarray, dx0: np.ndarray, dt: float, share: float = 0.5,
                      layer: float = 4.0) -> dict[str, list[float]]:
    """lambda dT = share dX0 / e0, k dT = (1 - share) |dX0|, Phi = layer k dT."""
    e0, dx0 = np.asarray(e0, float), np.asarray(dx0, float)
    lam = share * dx0 / e0 / dt
    k = (1 - share) * np.abs(dx0) / dt
    phi = layer * k * dt
    if np.any(np.abs(e0) < phi):  # on the layer's edge sat(e0 / Phi) = +-1 still: the step matches
        raise ValueError("the initial error lies inside the boundary layer: the first step would not match")
    return {"lam": list(map(float, lam)), "k": list(map(float, k)), "phi": list(map(float, phi))}
