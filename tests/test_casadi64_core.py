"""The casadi64 core: CasADi's buffer evaluation of the law, the same bits as the Function call."""

from __future__ import annotations

import numpy as np
import pytest

from lce_ctrl.core import make_core


def _call(law, u: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    out, nxt = law.function(u, x)
    return np.asarray(out).ravel(), np.asarray(nxt).ravel()


def _samples(law, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random inputs and states, with zeros, NaN, inf and huge values among them."""
    rng = np.random.default_rng(7)
    out = []
    for k in range(n):
        u = rng.normal(0.0, 200.0, law.inputs.size)
        u[law.inputs.slice("theta_meas")] = rng.uniform(-2.5, 2.5, law.cfg.n_joints)
        u[law.inputs.slice("obstacles")][5::6] = rng.integers(0, 2, law.cfg.max_obstacles)
        x = rng.normal(0.0, 1.0, law.state.size) if k % 2 else np.zeros(law.state.size)
        if k % 7 == 3:
            u[rng.integers(law.inputs.size)] = [np.nan, np.inf, -np.inf, 1e300][k % 4]
        out.append((u, x))
    return out


def test_a_step_is_the_function_call_bit_for_bit(law):
    core = make_core("casadi64", law)
    for u, x in _samples(law, 60):
        got, got_next = core.step(u, x)
        want, want_next = _call(law, u, x)
        np.testing.assert_array_equal(got.view(np.uint64), want.view(np.uint64))
        np.testing.assert_array_equal(got_next.view(np.uint64), want_next.view(np.uint64))


def test_a_closed_loop_is_the_function_calls_loop(law):
    """Steps fed back into the next (state, measured angles) stay equal to the Function's own loop."""
    core = make_core("casadi64", law)
    u = np.zeros(law.inputs.size)
    u[law.inputs.slice("theta_meas")] = np.radians([-10, 10, 10, 10, 0, 20, 20])
    u[law.inputs.slice("object_pose")] = [165.0, 441.0, 1.592]
    u[law.inputs.slice("obstacles")][0:6] = [325.0, 237.0, 0.0, 0.0, 20.0, 1.0]
    u[law.inputs.slice("arm_gains")] = law.cfg.arm_gains
    ua, xa = u.copy(), np.zeros(law.state.size)
    ub, xb = u.copy(), np.zeros(law.state.size)
    first = None
    for _ in range(40):
        oa, xa = core.step(ua, xa)
        first = oa[law.outputs.slice("pose_error")][:2].copy() if first is None else first
        ob, xb = _call(law, ub, xb)
        assert oa.tobytes() == ob.tobytes() and xa.tobytes() == xb.tobytes()
        ua[law.inputs.slice("theta_meas")] = oa[law.outputs.slice("theta_cmd")]
        ub[law.inputs.slice("theta_meas")] = ob[law.outputs.slice("theta_cmd")]
    assert np.linalg.norm(oa[law.outputs.slice("pose_error")][:2]) < np.linalg.norm(first) - 20.0  # it moved


def test_the_returned_arrays_are_the_callers(law):
    """The core evaluates into buffers of its own: a result kept from one step is not changed by the next."""
    core = make_core("casadi64", law)
    (u1, x1), (u2, x2) = _samples(law, 2)
    out1, next1 = core.step(u1, x1)
    kept = out1.copy(), next1.copy()
    core.step(u2, x2)
    assert out1.tobytes() == kept[0].tobytes() and next1.tobytes() == kept[1].tobytes()


def test_inputs_of_the_wrong_size_are_refused_by_name(law):
    core = make_core("casadi64", law)
    with pytest.raises(ValueError, match=r"inputs has 3 values, the law takes \d+"):
        core.step(np.zeros(3), np.zeros(law.state.size))
    with pytest.raises(ValueError, match=r"state has 2 values"):
        core.step(np.zeros(law.inputs.size), np.zeros(2))


def test_a_function_with_structural_zeros_gives_every_entry():
    """CasADi's buffer holds a Function's nonzeros only; an output with a structural zero (a constant 0
    entry) still comes back at its full size, the zero in its place."""
    import casadi as ca

    from lce_ctrl.core.casadi64 import CasadiCore

    u, x = ca.SX.sym("u", 3), ca.SX.sym("x", 2)
    f = ca.Function("sparse_step", [u, x], [ca.vertcat(u[0] * x[1], ca.SX(1, 1), u[2]), x * 2])
    assert not f.sparsity_out(0).is_dense()

    class FakeLaw:
        function = f

    out, nxt = CasadiCore(FakeLaw()).step(np.array([2.0, 5.0, 7.0]), np.array([3.0, 4.0]))
    assert out.tolist() == [8.0, 0.0, 7.0] and nxt.tolist() == [6.0, 8.0]
