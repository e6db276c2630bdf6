"""Compose planner, avoiders and limits into one control step (Fig 5).

    e        = avoider.target_error()                 (eq 6-7, 24)
    dX       = planner.plan(e)                        (eq 4, 8-12)
    dX       = task limits(avoider.shape(dX))         (eq 17-23, 0.7 m/s)
    dT_task  = J* dX                                  (eq 1, 3)
    z        = arm_avoider.null_motion(dT_task)       (eq 26-35)
               + joint_limit_margin()                 (ours: joints near a limit drift back)
    dTheta   = dT_task + z - J* (J z)                 (eq 25)
    dTheta   = joint limits(dTheta)
    Theta_d  = Theta + dTheta                         (eq 5)

then the non-finite guard: a NaN / inf in the inputs or the results, or the
``hold`` input, holds the last command with zero velocity, raises a fault bit,
and leaves the state unchanged; a NaN / inf in the state itself (a corrupted
word: finite inputs never make one) holds once on the measured joints and
zeroes the next state, so the following step restarts the law. The result is one CasADi SX function ``lce_step(inputs, state) ->
(outputs, next_state)`` on flat vectors whose layouts are in ``Law``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import casadi as ca
import numpy as np

from ..config.controller import ControllerConfig
from ..model.chain import PlanarChain
from .context import FAULT_BITS, StepContext, declare_base_state
from .interfaces import ArmAvoider, EEAvoider, JointLimit, Planner, TaskLimit
from .layout import Layout, Vector
from .limits.joint_limit_margin import joint_limit_margin
from .limits.nonfinite_guard import all_finite, hold_if

#: Options of the step's ``ca.Function``. ``cse``: CasADi's common-subexpression
#: elimination merges structurally identical SX nodes (same op, same operands), so
#: every value, in double and in float32, is unchanged, while the instruction list
#: that the C exporter and the float32 replay walk gets shorter (8264 -> 7713 for
#: the paper law): fewer statements in ``lce_core.c``, fewer estimated C28x cycles.
FUNCTION_OPTS: dict[str, object] = {"cse": True}


def input_layout(cfg: ControllerConfig) -> Layout:
    s, w = cfg.n_joints, cfg.max_obstacles
    lay = Layout("inputs")
    lay.add("theta_meas", s, "rad", "measured joint angles (CAN feedback)")
    lay.add("object_pose", 3, "mm,mm,rad", "object pose X_obj (vision)")
    lay.add("object_velocity", 3, "mm/s,mm/s,rad/s", "object velocity, from position differences (Remark 2)")
    lay.add("obstacles", 6 * w, "mm,mm,mm/s,mm/s,mm,0/1",
            "per slot: x, y, vx, vy, radius, valid (unused slots: zeros)")
    lay.add("arm_gains", w, "1", "null-space gain k_j per obstacle slot (eq 26)")
    lay.add("hold", 1, "0/1", "1 = hold the last command (watchdog), state unchanged")
    return lay


def output_layout(cfg: ControllerConfig) -> Layout:
    s, w = cfg.n_joints, cfg.max_obstacles
    lay = Layout("outputs")
    lay.add("theta_cmd", s, "rad", "commanded joint angles Theta_d")
    lay.add("theta_dot_cmd", s, "rad/s", "commanded joint velocities dTheta / dT")
    lay.add("fault_flags", 1, "bits", "sum of 2**bit, bits in FAULT_BITS")
    lay.add("ee_pose", 3, "mm,mm,rad", "EE pose at the measured angles")
    lay.add("pose_error", 3, "mm,mm,rad", "X_obj - X (attitude wrapped)")
    lay.add("dx", 3, "mm,mm,rad", "EE step: planner and EE avoider, after the task-space limits (before the joint-space ones)")
    lay.add("f_ee", 1, "1", "f(d) of the nearest obstacle (eq 19); 1 without obstacles")
    lay.add("d_ee", 1, "mm", "EE distance to the surface the EE avoider avoids (eq 19's d): the nearest "
            "obstacle's, or its shadow's while the arm-aware routing is active")
    lay.add("vartheta", w, "1", "theta(d_alpha) per obstacle slot (eq 34)")
    lay.add("d_arm", w, "mm", "nearest critical point distance to each obstacle surface")
    lay.add("speed_scale", 1, "1", "joint speed limit scale (1 = not limited)")
    return lay


@dataclass
class LawModules:
    """The composable parts of a law."""

    planner: Planner
    ee_avoider: EEAvoider
    arm_avoider: ArmAvoider
    task_limits: Sequence[TaskLimit] = field(default_factory=list)
    joint_limits: Sequence[JointLimit] = field(default_factory=list)

    def all(self) -> list[object]:
        return [self.planner, self.ee_avoider, self.arm_avoider, *self.task_limits, *self.joint_limits]


@dataclass
class Law:
    """A built control step: the CasADi function and its layouts."""

    cfg: ControllerConfig
    function: ca.Function
    inputs: Layout
    state: Layout
    outputs: Layout
    modules: LawModules

    def initial_state(self) -> np.ndarray:
        """A zeroed state: the first step initialises it from its inputs."""
        return np.zeros(self.state.size)

    def describe(self) -> str:
        return " -> ".join(getattr(m, "name", type(m).__name__) for m in self.modules.all())


def build_step(cfg: ControllerConfig, modules: LawModules, name: str = "lce_step",
               parameters: ca.SX | None = None) -> Law:
    """Compose ``modules`` into the step function for ``cfg``.

    ``parameters``: free symbols the modules use (e.g. neuron parameters during
    calibration); they become a third function input. Exported laws have none.
    """
    chain = PlanarChain(cfg.link_lengths_mm, cfg.critical_points_per_link)
    lin, lout = input_layout(cfg), output_layout(cfg)
    lstate = Layout("state")
    declare_base_state(lstate, cfg)
    for m in modules.all():
        m.declare_state(lstate)  # type: ignore[attr-defined]
    u = ca.SX.sym("u", lin.size)
    x = ca.SX.sym("x", lstate.size)
    ctx = StepContext(cfg, chain, Vector(lin, u), Vector(lstate, x))

    raw_error = ca.vertcat(ctx.obj_pos - ctx.x_ee,
                           _planar_error(ctx))
    error = modules.ee_avoider.target_error(ctx)
    dx = modules.planner.plan(ctx, error)
    dx = modules.ee_avoider.shape(ctx, dx)
    for lim in modules.task_limits:
        dx = lim.apply(ctx, dx)
    dtheta_task = ctx.jac_pinv @ dx
    z = modules.arm_avoider.null_motion(ctx, dtheta_task)
    if cfg.joint_limit_margin:
        z = z + joint_limit_margin(ctx)
    null = z - ctx.jac_pinv @ (ctx.jac @ z)
    dtheta = dtheta_task + null
    for jl in modules.joint_limits:
        split = getattr(jl, "apply_split", None)  # a limit may treat the task and null-space parts apart
        dtheta = split(ctx, dtheta_task, null) if split is not None else jl.apply(ctx, dtheta)
    theta_cmd = ctx.theta + dtheta

    # Non-finite guard and hold (the last word on every output and state).
    inputs_ok = all_finite(u)
    in_ok = all_finite(x) * inputs_ok
    candidate_state = [ctx.next_state.get(f.name, ctx.state[f.name]) for f in lstate]
    rate = dtheta / cfg.dt_s  # checked too: a finite step can still overflow to an infinite rate
    out_ok = all_finite(ca.vertcat(theta_cmd, dtheta, rate, dx, *candidate_state))
    hold = ctx.inp["hold"][0] > 0.5
    ok = ca.if_else(hold, 0, in_ok * out_ok)
    ctx.flag("nonfinite_input", 1 - in_ok)
    ctx.flag("nonfinite_output", in_ok * (1 - out_ok))
    ctx.flag("hold_requested", hold)
    # held: the last command; the measured joints before the first step or where the last command
    # is not finite (a corrupted state word); zeros only when the joints are not finite either
    measured = hold_if(all_finite(ctx.theta), ctx.theta, ca.DM.zeros(cfg.n_joints))
    held = ca.if_else(ctx.initialised, ctx.prev("last_command"), measured)
    held = hold_if(all_finite(held), held, measured)
    ctx.flag("not_initialised", (1 - ctx.initialised) * (1 - ok))
    cmd = hold_if(ok, theta_cmd, held)
    cmd_dot = hold_if(ok, rate, ca.DM.zeros(cfg.n_joints))
    ctx.set_state("initialised", ca.SX(1))
    ctx.set_state("last_command", theta_cmd)

    flags = ca.SX(0)
    for fname, bit in FAULT_BITS.items():
        if fname in ctx.flags:
            cond = ctx.flags[fname]
            if fname not in ("nonfinite_input", "nonfinite_output", "hold_requested", "not_initialised"):
                cond = cond * ok
            flags = flags + ca.if_else(cond > 0.5, float(2 ** bit), 0)

    # A held step keeps the state; a state that is not finite itself (corrupted memory: finite
    # inputs never make one) is zeroed instead, so the next step restarts the law from its inputs
    # rather than holding for ever.
    state_ok = all_finite(x)
    next_parts = []
    for fld in lstate:
        new = ctx.next_state.get(fld.name, ctx.state[fld.name])
        kept = hold_if(state_ok, ctx.state[fld.name], ca.DM.zeros(fld.size))
        next_parts.append(hold_if(ok, new, kept))
    del candidate_state
    x_next = ca.vertcat(*next_parts)

    diag = ctx.diagnostics
    w = cfg.max_obstacles

    # Diagnostics are reported even while the command is held, when they are finite
    # themselves (huge finite inputs can still overflow them in float32).
    pose_ok = inputs_ok * all_finite(ca.vertcat(ctx.pose, raw_error))
    diag_names = ("f_ee", "d_ee", "vartheta", "d_arm")
    present = [diag[n] for n in diag_names if diag.get(n) is not None]
    diag_ok = in_ok * (all_finite(ca.vertcat(*present)) if present else 1)

    def clean(v: ca.SX, size: int, default: float) -> ca.SX:
        v = v if v is not None else ca.DM.ones(size) * default
        return hold_if(diag_ok, v, ca.DM.ones(size) * default)

    out_parts = {
        "theta_cmd": cmd,
        "theta_dot_cmd": cmd_dot,
        "fault_flags": flags,
        "ee_pose": hold_if(pose_ok, ctx.pose, ca.DM.zeros(3)),
        "pose_error": hold_if(pose_ok, raw_error, ca.DM.zeros(3)),
        "dx": hold_if(ok, dx, ca.DM.zeros(3)),
        "f_ee": clean(diag.get("f_ee"), 1, 1),
        "d_ee": clean(diag.get("d_ee"), 1, 1e6),
        "vartheta": clean(diag.get("vartheta"), w, 1),
        "d_arm": clean(diag.get("d_arm"), w, 1e6),
        "speed_scale": hold_if(ok, diag.get("speed_scale", ca.SX(1)), 0),
    }
    y = ca.vertcat(*[out_parts[f.name] for f in lout])
    assert y.numel() == lout.size and x_next.numel() == lstate.size
    if parameters is None:
        fun = ca.Function(name, [u, x], [y, x_next], ["inputs", "state"], ["outputs", "next_state"], FUNCTION_OPTS)
    else:
        fun = ca.Function(name, [u, x, parameters], [y, x_next],
                          ["inputs", "state", "parameters"], ["outputs", "next_state"], FUNCTION_OPTS)
    return Law(cfg, fun, lin, lstate, lout, modules)


def _planar_error(ctx: StepContext) -> ca.SX:
    from ..model.attitude import planar_attitude_error

    return planar_attitude_error(ctx.u_ee, ctx.u_obj)
