"""Eq (24)'s attitude blend is taken on the circle, so it does not jump where a wrapped error does."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from lce_ctrl.law.avoiders.ee_lce import LCEEndEffectorAvoider
from lce_ctrl.model.attitude import wrap_pi
from lce_ctrl.sim.geometry import joint_positions
from lawkit import inputs, module_function, state_with

TH0 = np.radians([-10, 10, 10, 10, 0, 20, 20])


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


@pytest.mark.parametrize("a", [0.0, 1.0, -1.0, 3.0, -3.0, 3.5, -3.5, 6.0, -6.0, 2 * math.pi])
def test_wrap_pi_is_one_two_pi_step(a: float) -> None:
    got = float(ca.evalf(wrap_pi(ca.DM(a))))
    assert -math.pi <= got <= math.pi and math.isclose(math.cos(got), math.cos(a), abs_tol=1e-12)
    assert math.isclose(math.sin(got), math.sin(a), abs_tol=1e-12)


def blend_at(law, ee_attitude: float) -> tuple[float, float, np.ndarray]:
    """(e_att, f, u_c) with the EE at ``ee_attitude``, an obstacle 60 mm to its left (f = 0.5, u_c = (0, 1))
    and the object 2.9 rad further round (far from the wrap: e(u_obj) = 2.9)."""
    th = TH0.copy()
    th[-1] = ee_attitude - th[:-1].sum()
    ee = joint_positions(np.array(law.cfg.link_lengths_mm), th)[-1]
    av = LCEEndEffectorAvoider(0.6, 40.0, 1e-4, 12345)

    def build(ctx):
        e = av.target_error(ctx)
        return {"e": e, "uc": ctx.scratch["ee_uc"]}

    fn = module_function(law, build)
    obj = (ee[0] - 300.0, ee[1] + 100.0, ee_attitude + 2.9)
    out = fn(inputs(law, th, obj=obj, obstacles=[(ee + [-60.0, 0.0], (0, 0), 20.0)]),
             state_with(law, initialised=1.0, ee_pos_prev=ee))
    return float(out["e"][2]), float(out["diag:f_ee"][0]), out["uc"]


def test_blend_does_not_jump_when_u_c_crosses_the_wrap(law) -> None:
    """u_c opposite the EE: e(u_c) flips from +3.10 to -3.10 rad between the two poses. The old blend
    f e(u_obj) + (1 - f) e(u_c) gave 3.00 then -0.10 rad (a target next to the EE's own attitude);
    on the circle it is 3.00 then 3.04 (the blended target moved by the EE's 0.08 rad)."""
    results = [blend_at(law, -math.pi / 2 + d) for d in (0.04, -0.04)]
    for (e_att, f, u_c), d in zip(results, (0.04, -0.04)):
        assert np.allclose(u_c, [0.0, 1.0]) and math.isclose(f, 0.5)
        phi_ee, phi_obj = -math.pi / 2 + d, -math.pi / 2 + d + 2.9
        expected = wrap(wrap(phi_obj - phi_ee) + (1 - f) * wrap(math.pi / 2 - phi_obj))
        assert math.isclose(e_att, expected, abs_tol=1e-9)
    assert abs(results[0][0] - results[1][0]) < 0.1
