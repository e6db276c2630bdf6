"""Every exported operation, C vs the float32 replay, bit for bit, on special values
(a toy function that uses each opcode the law might; the law itself is in test_bitexact)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from lce_ctrl.codegen.ops import BY_NAME
from lce_ctrl.codegen.program import Program
from lce_ctrl.reference.replay32 import Replay32

from toolkit import build_program_core, outputs_three_ways


def toy_function() -> ca.Function:
    u = ca.SX.sym("u", 4)
    x = ca.SX.sym("x", 2)
    a, b, c, d = u[0], u[1], u[2], u[3]
    twice_d = 2.0 * d
    outs = [a + b, a - b, a * b, a / b, -a, a * a, a + a, 1 / a, a < b, a <= b, a == b, a != b,
            ca.logic_not(a), ca.logic_and(a, b), ca.logic_or(a, b), ca.if_else(a > b, c, d),
            ca.if_else(c, a, 0), ca.fabs(a), ca.fmin(a, b), ca.fmax(a, b), ca.sign(a), ca.floor(a),
            ca.sqrt(a), ca.sin(a), ca.cos(b), ca.tanh(a), ca.exp(b), ca.atan2(a, b),
            a + ca.inf, b - ca.inf, c * np.nan, ca.SX(0.1) * d, ca.SX(-0.0) + d, ca.SX(1e-40) * a,
            ca.SX(1e39) * b, ca.sqrt(ca.fabs(c)) * ca.tanh(ca.sin(d)) + ca.atan2(x[0], x[1]),
            ca.fmin(a, 0.5), ca.fmax(b, -2.0),  # fmin / fmax of a constant: fuse.py's _const forms
            ca.floor(ca.fmin(ca.fmax(c * 3.0, 1.0), 5.0)),  # a floor of a clipped value: floor_bounded
            ca.sin(twice_d) - ca.cos(twice_d)]  # sin and cos of one value: one sincos
    y = ca.vertcat(*outs)
    return ca.Function("toy", [u, x], [y, ca.vertcat(x[1] + a, x[0] * b)], ["inputs", "state"],
                       ["outputs", "next_state"])


@pytest.fixture(scope="module")
def toy():
    f = toy_function()
    prog = Program.from_function(f)
    lib, srcs = build_program_core(prog, "toy")
    return f, prog, lib, srcs


def test_toy_uses_every_operation(toy):
    _, prog, _, srcs = toy
    used = set(prog.op_counts())
    assert set(BY_NAME) - {"assign"} <= used, set(BY_NAME) - used
    assert "lce_core_inf_" in srcs["lce_core.c"] and "lce_core_nan_" in srcs["lce_core.c"]


def test_every_operation_is_bit_exact_on_special_values(toy):
    f, prog, lib, _ = toy
    special = np.array([0.0, -0.0, 1.0, -1.0, 0.5, 2.0, -3.5, 1e-40, -1e-45, 1e-30, 1e30, 3.4e38, -3.4e38,
                        np.inf, -np.inf, np.nan, np.pi, -np.pi / 2, 88.7, -104.0, 9.5, 1e4, 1e7], dtype=np.float32)
    rng = np.random.default_rng(5)
    n = 20000
    u = rng.choice(special, size=(n, 4))
    mixed = rng.random((n, 4)) < 0.5
    u[mixed] = (rng.choice([-1, 1], size=mixed.sum()) * 10.0 ** rng.uniform(-8, 8, size=mixed.sum()))
    x = rng.choice(special, size=(n, 2)).astype(np.float32)
    u = u.astype(np.float32)
    n_out = prog.out_sizes[0]
    y = np.empty((n, n_out), np.float32)
    xn = np.empty((n, 2), np.float32)
    lib.lce_core_step_batch(n, u.ctypes.data, x.ctypes.data, y.ctypes.data, xn.ctypes.data)
    rep = Replay32(prog)
    yr, xr = rep.batch(u, x)
    for a, b in ((y, yr), (xn, xr)):
        diff = (a.view(np.uint32) != b.view(np.uint32)) & ~(np.isnan(a) & np.isnan(b))
        assert not diff.any(), np.argwhere(diff)[:5]
    for i in range(0, n, 97):
        ys, xs = rep.step(u[i], x[i])
        diff = (ys.view(np.uint32) != y[i].view(np.uint32)) & ~(np.isnan(ys) & np.isnan(y[i]))
        assert not diff.any(), (i, np.nonzero(diff))
    # and the float32 operations mean what CasADi's double ones do (semantics, not bits)
    uo = rng.uniform(-10, 10, size=(2000, 4)).astype(np.float32)
    xo = rng.uniform(-10, 10, size=(2000, 2)).astype(np.float32)
    yo, _ = rep.batch(uo, xo)
    yd = np.array(f(uo.T.astype(float), xo.T.astype(float))[0]).T
    cols = [k for k in range(n_out) if k != 34]  # 1e39 * b: inf in float32, finite in double
    close = np.isclose(yo[:, cols], yd[:, cols], rtol=1e-5, atol=1e-4) | (np.isnan(yd[:, cols]) & np.isnan(yo[:, cols]))
    assert close.all(), np.argwhere(~close)[:5]


def test_ties_and_signed_zeros_mean_what_c99_says(toy):
    """Equal operands (where random inputs never land): <= and == are true, < and != false,
    if_else(a > b, c, d) takes d, and fmin / fmax return the second operand of a tie
    (so the sign of zero follows b). Checked on the C, the batch replay and the single step
    against hand-written values, so the ops table cannot be wrong in all three the same way."""
    _, prog, lib, _ = toy
    # (a, b): a == b in every row; c = 7, d = 9 pick the branch of if_else(a > b, c, d)
    ab = [(1.5, 1.5), (-2.0, -2.0), (0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0), (3e38, 3e38)]
    u = np.array([[a, b, 7.0, 9.0] for a, b in ab], np.float32)
    x = np.ones((len(ab), 2), np.float32)
    for y in outputs_three_ways(prog, lib, u, x):
        assert np.all(y[:, 8] == 0) and np.all(y[:, 9] == 1)    # a < b, a <= b
        assert np.all(y[:, 10] == 1) and np.all(y[:, 11] == 0)  # a == b, a != b
        assert np.all(y[:, 15] == 9)                            # if_else(a > b, c, d)
        for col in (18, 19):                                    # fmin, fmax: b on a tie
            assert np.array_equal(y[:, col], u[:, 1])
            assert np.array_equal(np.signbit(y[:, col]), np.signbit(u[:, 1])), col


def test_a_state_read_after_the_next_state_is_written_still_sees_the_old_state():
    """next_state = (x1 * u0, x0 - u1): CasADi reads x0 only after writing next_state[0], so
    with state_next == state (in place) only the step's copy of the state keeps x0; and a
    -inf constant (its own literal form). Hand values: u = (3, 0.5), x = (7, -2)."""
    u, x = ca.SX.sym("u", 2), ca.SX.sym("x", 2)
    f = ca.Function("swapish", [u, x], [ca.vertcat(2 * u[0], u[0] * (-ca.inf)),
                                        ca.vertcat(x[1] * u[0], x[0] - u[1])],
                    ["inputs", "state"], ["outputs", "next_state"])
    prog = Program.from_function(f)
    lib, _ = build_program_core(prog, "swapish")
    uu = np.array([3.0, 0.5], np.float32)
    st = np.array([7.0, -2.0], np.float32)
    out = np.empty(2, np.float32)
    lib.lce_core_step(uu.ctypes.data, st.ctypes.data, out.ctypes.data, st.ctypes.data)
    assert out.tolist() == [6.0, -np.inf] and st.tolist() == [-6.0, 6.5]
    y, xn = Replay32(prog).step(uu, np.array([7.0, -2.0], np.float32))
    assert y.tolist() == [6.0, -np.inf] and xn.tolist() == [-6.0, 6.5]
