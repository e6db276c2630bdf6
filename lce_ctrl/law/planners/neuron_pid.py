r"""Single-neuron adaptive PID planner with Hebbian/Oja learning, eq (8)-(12).

Inputs (eq 8), per pose axis j:

    e1(p) = e(p) - e(p-1),   e2(p) = e(p),   e3(p) = e(p) - 2 e(p-1) + e(p-2)

normalised (our addition, see below) to x_hj = e_hj / s_j with

    s_j = n_j                                       normalisation = "scale" (the schema's default:
                                                    with n = 1, the paper read literally)
    s_j = max(sqrt(e1j^2 + e2j^2 + e3j^2), n_j)     normalisation = "norm" (the shipped planar7.toml)

Weights (eq 9, Oja's rule, using the previous step's inputs and output):

    w_hj(p) = w_hj(p-1) + eta_hj v_j(p-1) [x_hj(p-1) - v_j(p-1) w_hj(p-1)]

initialised (eq 10, with the paper's typo fixed) to w1 = k_p, w2 = k_I, w3 = k_d.

First step (the paper gives no history; ``initialised`` = 0, a zeroed state as
after ``lce_core_init``): e(p-1) = e(p-2) = e(p), so e1 = e3 = 0 and only the
I input is non-zero; v(p-1) and x(p-1) are the state's zeros, so eq (9) leaves
w = k and the first step is dX = kappa k_I e (the normalisation cancels:
kappa k_I (e / s) s), plus the feedforward. The first step reads nothing else of the
state, so setting ``initialised`` to 0 alone restarts the planner (a zeroed state is not
needed). The state
then keeps e(p-1), e(p-2), v(p-1) and x(p-1) for the next step's (8) and (9).

Neuron output (eq 10) and step (eq 11-12):

    v_j(p) = sum_h w_hj(p) x_hj(p)
    kappa_j = [1 - ((alpha_j - |e_j|) / alpha_j)^2] beta_j + delta_j,  |e_j| clamped at alpha_j
    dX_j = kappa_j v_j s_j  (+ dX_obj,j, the object's own motion, eq 4, when feedforward is on)

The feedforward term is not part of eq (11): the neuron's output alone is a
feedback step on the error, which trails a moving object; we add eq (4)'s
dX_obj = Xdot_obj dT (``[control] feedforward``, on in both shipped files, as
for every baseline planner) so that the learned part only has to remove the
error. For a static object (fig8-fig11, and the first 9 s of fig12) it is 0.

Why the normalisation: Oja's rule is stable only for eta |x|^2 well below 1.
Read literally (s = 1, errors in mm) Table II gives eta |x|^2 of order
0.05 * 200^2 = 2000 and the weights diverge within a few steps; with errors in
metres it barely learns. A fixed scale (s = alpha) makes it stable, but then
an axis with a small error learns slowly (the growth rate is eta |x|^2). The
shipped config ("norm") divides each axis's input vector by its own norm (floored at n_j, so
the output stays continuous as the error vanishes): |x| <= 1 always, eta < 1
is stable by construction, every axis learns at rate eta, and the
de-normalised output keeps dX in mm / rad. With normalisation = "scale",
n = 1 and feedforward off (or a static object) this module is eq (8)-(12)
exactly.

The clamp of |e| at alpha: eq (12) turns kappa negative for |e| > 2 alpha.

Which e in eq (12): |e_j(p)| is the j-th component of the raw pose error
e(p) = X_obj - X = (e_1, ..., e_N) (the text under eq 8), not eq (8)'s input
vectors e_1, e_2, e_3 that share the name: kappa has N entries, one per pose
axis, and it takes the error in mm / rad, before the normalisation. (On fig8
with Table II this gives the first step (-1.0e-5 mm, 1.6e-4 mm, 0.027 rad),
the paper's (-4.1e-5 mm, 2.4e-4 mm, 0.028 rad) in order; docs/neuron.md.)
"""

from __future__ import annotations

import casadi as ca

from ...config.controller import NeuronParams
from ..context import StepContext
from ..layout import Layout

N_POSE = 3


class NeuronPIDPlanner:
    """Eq (8)-(12) as a planner module; parameters may be floats or CasADi symbols."""

    name = "neuron_pid"

    def __init__(self, params: NeuronParams, feedforward: bool = True,
                 symbolic: dict[str, ca.SX] | None = None) -> None:
        if params.normalisation not in ("scale", "norm"):
            raise ValueError(f"unknown neuron normalisation '{params.normalisation}'")
        self.p = params
        self.feedforward = feedforward
        self.symbolic = symbolic or {}

    def _param(self, name: str) -> ca.SX:
        if name in self.symbolic:
            return self.symbolic[name]
        return ca.DM(list(getattr(self.p, name)))

    def declare_state(self, layout: Layout) -> None:
        layout.add("neuron_w", 3 * N_POSE, "1", "synapse weights w_hj, row h = P, I, D (eq 9-10)")
        layout.add("neuron_v", N_POSE, "1", "neuron outputs v_j(p-1) (eq 10)")
        layout.add("neuron_x", 3 * N_POSE, "1", "normalised inputs x_hj(p-1) (eq 8)")
        layout.add("error_prev", N_POSE, "mm,mm,rad", "e(p-1)")
        layout.add("error_prev2", N_POSE, "mm,mm,rad", "e(p-2)")

    def plan(self, ctx: StepContext, error: ca.SX) -> ca.SX:
        init = ctx.initialised
        e = error
        e1p = ca.if_else(init, ctx.prev("error_prev"), e)
        e2p = ca.if_else(init, ctx.prev("error_prev2"), e)
        scale = self._param("input_scale")
        eps = [e - e1p, e, e - 2 * e1p + e2p]  # eq (8)
        if self.p.normalisation == "norm":
            scale = ca.fmax(ca.sqrt(eps[0] * eps[0] + eps[1] * eps[1] + eps[2] * eps[2]), scale)
        inv = 1 / scale
        x = [eps[h] * inv for h in range(3)]
        k0 = [self._param("k_p"), self._param("k_i"), self._param("k_d")]
        eta = [self._param("eta_p"), self._param("eta_i"), self._param("eta_d")]
        w_state = ctx.prev("neuron_w")
        v_prev = ctx.prev("neuron_v")
        x_prev = ctx.prev("neuron_x")
        w_new = []
        for h in range(3):
            w_old = w_state[h * N_POSE:(h + 1) * N_POSE]
            xp = x_prev[h * N_POSE:(h + 1) * N_POSE]
            learned = w_old + eta[h] * v_prev * (xp - v_prev * w_old)  # eq (9)
            # the first step's weights are eq (10)'s k whatever the rest of the state holds, so
            # `initialised = 0` alone restarts the planner (v(p-1), x(p-1) are not read then)
            w_new.append(ca.if_else(init, learned, k0[h]))
        v = w_new[0] * x[0] + w_new[1] * x[1] + w_new[2] * x[2]  # eq (10)
        alpha, beta, delta = self._param("alpha"), self._param("beta"), self._param("delta")
        mag = ca.fmin(ca.fabs(e), alpha)
        ratio = (alpha - mag) / alpha
        kappa = (1 - ratio * ratio) * beta + delta  # eq (12), |e| clamped at alpha
        dx = kappa * v * scale  # eq (11), de-normalised
        if self.feedforward:
            dx = dx + ctx.obj_vel * ctx.dt  # eq (4)'s dX_obj
        ctx.set_state("neuron_w", ca.vertcat(*w_new))
        ctx.set_state("neuron_v", v)
        ctx.set_state("neuron_x", ca.vertcat(*x))
        ctx.set_state("error_prev", e)
        ctx.set_state("error_prev2", e1p)
        ctx.diag("neuron_kappa", kappa)
        return dx
