"""Helpers for testing law modules in isolation on hand-made inputs and states."""

from __future__ import annotations

from typing import Callable

import casadi as ca
import numpy as np

from lce_ctrl.law.context import StepContext
from lce_ctrl.law.layout import Vector
from lce_ctrl.law.step import Law
from lce_ctrl.model.chain import PlanarChain
from lce_ctrl.sim.inputs import ObstacleSample, pack_inputs


def module_function(law: Law, build: Callable[[StepContext], dict[str, ca.SX]]) -> Callable[..., dict[str, np.ndarray]]:
    """Evaluate the expressions ``build(ctx)`` returns, for numeric (inputs, state)."""
    cfg = law.cfg
    u = ca.SX.sym("u", law.inputs.size)
    x = ca.SX.sym("x", law.state.size)
    ctx = StepContext(cfg, PlanarChain(cfg.link_lengths_mm, cfg.critical_points_per_link),
                      Vector(law.inputs, u), Vector(law.state, x))
    exprs = build(ctx)
    exprs.update({f"state:{k}": v for k, v in ctx.next_state.items()})
    exprs.update({f"diag:{k}": v for k, v in ctx.diagnostics.items()})
    names = list(exprs)
    f = ca.Function("m", [u, x], [exprs[n] for n in names])

    def call(inputs: np.ndarray, state: np.ndarray) -> dict[str, np.ndarray]:
        res = f(inputs, state)
        res = res if isinstance(res, (list, tuple)) else [res]
        return {n: np.array(r).ravel() for n, r in zip(names, res)}

    return call


def inputs(law: Law, theta, obj=(200.0, 300.0, 1.5), obj_vel=(0.0, 0.0, 0.0), obstacles=(), hold=False):
    obs = [ObstacleSample(np.array(p, float), np.array(v, float), r) for p, v, r in obstacles]
    return pack_inputs(law.inputs, np.asarray(theta, float), np.asarray(obj, float), np.asarray(obj_vel, float),
                       obs, np.array(law.cfg.arm_gains), hold=hold)


def state_with(law: Law, **fields) -> np.ndarray:
    x = np.zeros(law.state.size)
    for k, v in fields.items():
        x[law.state.slice(k)] = v
    return x


def baseline_state_law(cfg) -> Law:
    """A law whose planner passes the error through and whose state layout holds the
    virtual-controller and classical-PID planners' fields (for testing those planners alone)."""
    from lce_ctrl.law.avoiders.none import NoArmAvoider, NoEEAvoider
    from lce_ctrl.law.planners.classical_pid import ClassicalPIDPlanner
    from lce_ctrl.law.planners.virtual_controller import VirtualControllerPlanner
    from lce_ctrl.law.step import LawModules, build_step

    class All:
        name = "all"

        def declare_state(self, layout):
            VirtualControllerPlanner([1] * 3, [1] * 3).declare_state(layout)
            ClassicalPIDPlanner([1] * 3, [1] * 3, [1] * 3).declare_state(layout)

        def plan(self, ctx, error):
            return error

    return build_step(cfg, LawModules(All(), NoEEAvoider(), NoArmAvoider()))
