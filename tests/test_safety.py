"""Safety layer: speed limit keeps direction, position limits, singular configurations, NaN / inf in -> never NaN out."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lce_ctrl.core.casadi64 import CasadiCore
from lce_ctrl.law.context import FAULT_BITS
from lce_ctrl.law.default import build_paper_law
from lawkit import inputs, state_with

TH0 = np.radians([-10, 10, 10, 10, 0, 20, 20])


def _step(law, u, x):
    out, nxt = CasadiCore(law).step(u, x)
    return out, nxt


def _bits(out, law) -> set[str]:
    v = int(out[law.outputs.slice("fault_flags")][0])
    return {k for k, b in FAULT_BITS.items() if v & (1 << b)}


def test_singular_stretched_configuration_stays_finite_and_limited(law):
    cfg = law.cfg
    x = np.zeros(law.state.size)
    theta = np.zeros(7)  # fully stretched, object far outside the reach
    for _ in range(60):
        out, x = _step(law, inputs(law, theta, obj=(900.0, 300.0, 2.0)), x)
        assert np.all(np.isfinite(out)) and np.all(np.isfinite(x))
        new = out[law.outputs.slice("theta_cmd")]
        assert np.all(np.abs(new - theta) <= np.array(cfg.joint_speed_max_rad_s) * cfg.dt_s * (1 + 1e-9))
        theta = new


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("field", ["theta_meas", "object_pose", "obstacles", "object_velocity"])
def test_nonfinite_inputs_hold_last_command(law, bad, field):
    x = np.zeros(law.state.size)
    out, x = _step(law, inputs(law, TH0, obstacles=[((300.0, 100.0), (0, 0), 20.0)]), x)
    last = out[law.outputs.slice("theta_cmd")].copy()
    u = inputs(law, TH0 + 0.01, obstacles=[((300.0, 100.0), (0, 0), 20.0)])
    u[law.inputs[field].offset] = bad
    out2, x2 = _step(law, u, x)
    assert np.all(np.isfinite(out2)) and np.all(np.isfinite(x2))
    assert np.array_equal(out2[law.outputs.slice("theta_cmd")], last)
    assert np.all(out2[law.outputs.slice("theta_dot_cmd")] == 0)
    assert np.array_equal(x2, x)  # state untouched on a fault
    assert "nonfinite_input" in _bits(out2, law)
    # the pose and its error are a placeholder (zeros) on such a step, even when they are finite
    # (a bad obstacle or object velocity): sim.metrics.pose_known() relies on that
    assert np.all(out2[law.outputs.slice("ee_pose")] == 0) and np.all(out2[law.outputs.slice("pose_error")] == 0)
    out3, _ = _step(law, inputs(law, TH0 + 0.01), x2)  # recovers with good data
    assert "nonfinite_input" not in _bits(out3, law)


def test_nan_state_and_hold_request(law):
    x = state_with(law, initialised=1.0, last_command=TH0)
    x[law.state["neuron_w"].offset] = np.nan
    out, nxt = _step(law, inputs(law, TH0), x)
    assert np.all(np.isfinite(out)) and "nonfinite_input" in _bits(out, law)
    out, nxt = _step(law, inputs(law, TH0), state_with(law, initialised=1.0, last_command=TH0 + 0.1))
    held, x1 = _step(law, inputs(law, TH0, hold=True), nxt)
    assert "hold_requested" in _bits(held, law)
    assert np.array_equal(held[law.outputs.slice("theta_cmd")], out[law.outputs.slice("theta_cmd")])
    assert np.array_equal(x1, nxt)


@pytest.mark.parametrize("word, bad", [("last_command", np.nan), ("neuron_w", np.nan), ("initialised", np.inf),
                                       ("ee_rng", -np.inf)])
def test_a_corrupted_state_word_is_held_once_then_the_law_restarts(law, word, bad):
    """A state that is not finite (corrupted memory; finite inputs never make one) must not latch:
    one held step (the last command, or the measured joints where the last command is the bad word),
    a zeroed next state, and the step after it runs the law from its inputs again."""
    x = state_with(law, initialised=1.0, last_command=TH0 + 0.1)
    x[law.state[word].offset] = bad
    u = inputs(law, TH0, obstacles=[((300.0, 100.0), (0, 0), 20.0)])
    out, nxt = _step(law, u, x)
    assert np.all(np.isfinite(out)) and "nonfinite_input" in _bits(out, law)
    expected = TH0 if word == "last_command" else TH0 + 0.1
    assert np.array_equal(out[law.outputs.slice("theta_cmd")], expected)
    assert np.array_equal(nxt, np.zeros(law.state.size))
    again, after = _step(law, u, nxt)
    fresh, fresh_next = _step(law, u, np.zeros(law.state.size))
    assert "nonfinite_input" not in _bits(again, law)
    assert np.array_equal(again, fresh) and np.array_equal(after, fresh_next)
    assert after[law.state["initialised"].offset] == 1.0


@pytest.mark.parametrize("fault", ["hold", "nan_obstacle"])
def test_a_held_first_step_keeps_the_measured_angles(law, fault):
    """Not initialised yet (a zero state), nothing commanded before: a held step commands the measured
    angles (not the state's zero last_command), flagged not_initialised."""
    u = inputs(law, TH0, obstacles=[((300.0, 100.0), (0, 0), 20.0)], hold=fault == "hold")
    if fault == "nan_obstacle":
        u[law.inputs["obstacles"].offset] = np.nan
    out, nxt = _step(law, u, np.zeros(law.state.size))
    assert np.array_equal(out[law.outputs.slice("theta_cmd")], TH0)
    assert np.all(out[law.outputs.slice("theta_dot_cmd")] == 0)
    assert _bits(out, law) == ({"hold_requested"} if fault == "hold" else {"nonfinite_input"}) | {"not_initialised"}
    assert np.array_equal(nxt, np.zeros(law.state.size))
    good, _ = _step(law, inputs(law, TH0, obstacles=[((300.0, 100.0), (0, 0), 20.0)]), np.zeros(law.state.size))
    assert "not_initialised" not in _bits(good, law)                 # a first step that runs is no fault


def test_a_held_step_reports_no_limit_acting(law):
    """The far object of the speed-limit case below drives joint_speed_limited; held, that step's
    limits did not act (the command is the last one): only hold_requested is reported."""
    x = state_with(law, initialised=1.0, last_command=TH0, neuron_w=np.array([0, 0, 0, 1.0, 1.0, 1.0, 0, 0, 0]))
    out, _ = _step(law, inputs(law, TH0, obj=(100.0, 450.0, 2.5)), x)
    assert "joint_speed_limited" in _bits(out, law)
    held, _ = _step(law, inputs(law, TH0, obj=(100.0, 450.0, 2.5), hold=True), x)
    assert _bits(held, law) == {"hold_requested"}
    assert np.array_equal(held[law.outputs.slice("theta_cmd")], TH0)

_WEIGHTS = np.array([0, 0, 0, 1.0, 1.0, 1.0, 0, 0, 0])


def test_joint_speed_limit_scales_the_whole_step_keeping_its_direction(law, cfg):
    # far object: the same law with 1000x faster joints gives the unlimited step; the limited
    # step is that step scaled by one factor (clipping each joint alone would bend it)
    fast = dataclasses.replace(cfg, joint_speed_max_rad_s=tuple(1000 * v for v in cfg.joint_speed_max_rad_s))
    free_law = build_paper_law(fast)
    x = state_with(law, initialised=1.0, neuron_w=_WEIGHTS)
    out, _ = _step(law, inputs(law, TH0, obj=(100.0, 450.0, 2.5)), x)
    free, _ = _step(free_law, inputs(free_law, TH0, obj=(100.0, 450.0, 2.5)), x)
    d = out[law.outputs.slice("theta_cmd")] - TH0
    d_free = free[free_law.outputs.slice("theta_cmd")] - TH0
    per_step = np.array(cfg.joint_speed_max_rad_s) * cfg.dt_s
    assert np.sum(np.abs(d_free) > per_step) >= 2  # several joints too fast: per-joint clipping would differ
    assert "joint_speed_limited" in _bits(out, law) and "joint_speed_limited" not in _bits(free, free_law)
    ratio = np.abs(d) / per_step
    assert np.isclose(np.max(ratio), 1.0) and np.max(ratio) <= 1 + 1e-9  # the fastest joint at its limit
    scale = np.max(np.abs(d_free) / per_step)
    assert np.allclose(d, d_free / scale, rtol=1e-9, atol=1e-12)  # parallel, shortened by one factor
    assert not np.allclose(d, np.clip(d_free, -per_step, per_step), rtol=1e-3)


def test_a_joint_pushed_outward_at_its_limit_stops_at_the_limit(law, cfg):
    # joint 7 just inside its upper limit, an object the arm reaches by turning it further:
    # with the limits out of the way (+-3.1 rad) the step would carry it 0.063 rad past
    th = TH0.copy()
    th[6] = cfg.joint_max_rad[6] - 1e-5
    wide = dataclasses.replace(cfg, joint_min_rad=(-3.1,) * 7, joint_max_rad=(3.1,) * 7)
    wide_law = build_paper_law(wide)
    x = state_with(law, initialised=1.0, last_command=th, neuron_w=_WEIGHTS)
    free, _ = _step(wide_law, inputs(wide_law, th, obj=(300.0, -200.0, -1.0)), x)
    assert free[wide_law.outputs.slice("theta_cmd")][6] > cfg.joint_max_rad[6] + 0.01
    out, _ = _step(law, inputs(law, th, obj=(300.0, -200.0, -1.0)), x)
    cmd = out[law.outputs.slice("theta_cmd")]
    assert np.all(cmd <= np.array(cfg.joint_max_rad)) and np.all(cmd >= np.array(cfg.joint_min_rad))
    assert th[6] <= cmd[6] <= cfg.joint_max_rad[6]  # it still moves outward, up to the limit


def test_random_inputs_never_produce_nan(law):
    rng = np.random.default_rng(7)
    core = CasadiCore(law)
    for _ in range(300):
        u = rng.normal(0, 1, law.inputs.size) * rng.choice([1e-6, 1.0, 300.0, 1e6, 1e20])
        x = rng.normal(0, 1, law.state.size) * rng.choice([0.0, 1.0, 1e3])
        x[law.state.slice("initialised")] = rng.integers(0, 2)
        out, nxt = core.step(u, x)
        assert np.all(np.isfinite(out)) and np.all(np.isfinite(nxt))


@pytest.mark.parametrize("over_deg", [5.0, 30.0])
def test_a_joint_measured_outside_its_limit_returns_at_its_speed_limit(law, cfg, over_deg):
    # joint 1 measured past its upper limit (a drive overshoot): the clamp alone would jump back
    # in one step at up to 1500 deg/s; the return is cut to the joint's speed limit instead
    th = TH0.copy()
    th[0] = cfg.joint_max_rad[0] + np.radians(over_deg)
    x = state_with(law, initialised=1.0, last_command=th)
    out, _ = _step(law, inputs(law, th), x)
    rate = out[law.outputs.slice("theta_dot_cmd")]
    vmax = np.array(cfg.joint_speed_max_rad_s)
    assert np.all(np.abs(rate) <= vmax * (1 + 1e-9))
    assert np.isclose(rate[0], -vmax[0])  # back toward the limit at full speed
    assert "joint_position_limited" in _bits(out, law)
    assert np.all(np.isfinite(out))


@pytest.mark.parametrize("huge", [1e37, -3e38])
def test_huge_finite_angles_never_give_an_infinite_rate(law, huge):
    from lce_ctrl.core import make_core

    th = TH0.copy()
    th[0] = huge
    core = make_core("ref32", law)
    out, nxt = core.step(inputs(law, th).astype(np.float32), np.zeros(law.state.size, dtype=np.float32))
    assert np.all(np.isfinite(out)) and np.all(np.isfinite(nxt))


def test_an_infinite_rate_from_a_finite_step_is_caught_by_the_guard(cfg):
    # a joint limit that jumps back in one step (the plain clamp, without the speed cut of
    # JointPositionLimit) turns 1e37 rad into a finite step whose rate overflows float32;
    # the non-finite guard checks the rate too, so the command is held and flagged
    from lce_ctrl.core import make_core
    from lce_ctrl.law.default import paper_modules
    from lce_ctrl.law.interfaces import NoState
    from lce_ctrl.law.limits.joint_position import clamped_step
    from lce_ctrl.law.step import build_step

    class PlainClamp(NoState):
        name = "plain_clamp"

        def apply(self, ctx, dtheta):
            return clamped_step(ctx, dtheta)

    mods = paper_modules(cfg)
    mods.joint_limits = [*mods.joint_limits[:-1], PlainClamp()]
    law = build_step(cfg, mods)
    th = TH0.copy()
    th[0] = 1e37
    out, nxt = make_core("ref32", law).step(inputs(law, th).astype(np.float32), np.zeros(law.state.size, np.float32))
    assert np.all(np.isfinite(out)) and np.all(np.isfinite(nxt))
    assert "nonfinite_output" in _bits(out, law)
    assert np.all(out[law.outputs.slice("theta_dot_cmd")] == 0)
