"""The symbolic context one control step is built in.

Modules (planner, avoiders, limits) read inputs, kinematics and their own
state from a :class:`StepContext`, write their next state with
``set_state`` and publish diagnostics with ``diag``; fault bits are raised
with ``flag``. Nothing here branches on data: every selection is a CasADi
``if_else`` so the exported C has a fixed cost.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from ..config.controller import ControllerConfig
from ..model.chain import PlanarChain
from ..model.dls import weighted_dls
from .layout import Layout, Vector

#: Fault bits of the ``fault_flags`` output (the value is the sum of 2**bit).
FAULT_BITS: dict[str, int] = {
    "nonfinite_input": 0,
    "nonfinite_output": 1,
    "hold_requested": 2,
    "joint_speed_limited": 3,
    "joint_position_limited": 4,
    "ee_speed_limited": 5,
    "not_initialised": 6,
    "clearance_limited": 7,
}

#: Distance used for an empty obstacle slot (mm): far enough that every S-function is 1.
FAR_MM = 1.0e6


def norm2(v: ca.SX) -> ca.SX:
    """Euclidean norm of a short vector, written as sqrt of a sum of squares."""
    return ca.sqrt(ca.sumsqr(v))


def safe_unit(v: ca.SX, tiny: float = 1e-9) -> ca.SX:
    """v / max(|v|, tiny): the unit vector, or a vector shorter than 1 when |v| < tiny (zero only for v = 0)."""
    n = norm2(v)
    return v / ca.fmax(n, tiny)


@dataclass
class Obstacle:
    """One obstacle slot: position and velocity (mm, mm/s), radius (mm), valid (0/1), gain k_j."""

    index: int
    pos: ca.SX
    vel: ca.SX
    radius: ca.SX
    valid: ca.SX
    gain: ca.SX


@dataclass
class StepContext:
    """Symbols of one step: inputs, state, kinematics, obstacles, and what modules produce."""

    cfg: ControllerConfig
    chain: PlanarChain
    inp: Vector
    state: Vector
    next_state: dict[str, ca.SX] = field(default_factory=dict)
    diagnostics: dict[str, ca.SX] = field(default_factory=dict)
    flags: dict[str, ca.SX] = field(default_factory=dict)
    scratch: dict[str, ca.SX] = field(default_factory=dict)

    def __post_init__(self) -> None:
        cfg = self.cfg
        self.dt = cfg.dt_s
        self.theta = self.inp["theta_meas"]
        self.pts, self.cos_phi, self.sin_phi = self.chain.joint_frames(self.theta)
        self.x_ee = self.pts[-1]
        self.phi_ee = ca.sum1(self.theta)
        self.u_ee = ca.vertcat(self.cos_phi[-1], self.sin_phi[-1])
        self.pose = ca.vertcat(self.x_ee, self.phi_ee)
        self.jac = self.chain.ee_jacobian_from_frames(self.pts)
        self.jac_pinv = weighted_dls(self.jac, cfg.dls_lambda_mm2, cfg.attitude_weight_mm_per_rad)
        obj = self.inp["object_pose"]
        self.obj_pos = obj[0:2]
        self.obj_phi = obj[2]
        self.obj_vel = self.inp["object_velocity"]
        self.u_obj = ca.vertcat(ca.cos(self.obj_phi), ca.sin(self.obj_phi))
        self.initialised = self.state["initialised"][0]
        obs = self.inp["obstacles"]
        gains = self.inp["arm_gains"]
        self.obstacles = [
            Obstacle(j, obs[6 * j: 6 * j + 2], obs[6 * j + 2: 6 * j + 4], obs[6 * j + 4],
                     obs[6 * j + 5], gains[j])
            for j in range(cfg.max_obstacles)
        ]

    def prev(self, name: str) -> ca.SX:
        """A state field's value from the previous step."""
        return self.state[name]

    def set_state(self, name: str, value: ca.SX) -> None:
        if name in self.next_state:
            raise ValueError(f"state '{name}' set twice in one step")
        self.state.layout[name]  # raises if undeclared
        self.next_state[name] = value

    def diag(self, name: str, value: ca.SX) -> None:
        self.diagnostics[name] = value

    def flag(self, name: str, condition: ca.SX) -> None:
        """Raise fault bit ``name`` when ``condition`` (0/1) holds; several raises are OR-ed."""
        prev = self.flags.get(name)
        self.flags[name] = condition if prev is None else ca.fmax(prev, condition)


def declare_base_state(layout: Layout, cfg: ControllerConfig) -> None:
    """State owned by the step itself (not by a module)."""
    layout.add("initialised", 1, "0/1", "0 in a zeroed state: the first step initialises the others")
    layout.add("last_command", cfg.n_joints, "rad", "last commanded joint angles (held on a fault)")
