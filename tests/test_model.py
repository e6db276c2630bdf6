"""FK, Jacobians (vs casadi.jacobian and finite differences), DLS (vs numpy), attitude error."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from lce_ctrl.model.attitude import planar_attitude_error, rotation_attitude_error
from lce_ctrl.model.chain import PlanarChain
from lce_ctrl.model.dls import dls_pinv, inv_sym, weighted_dls
from lce_ctrl.sim.geometry import joint_positions

L = (118.0, 88.0, 88.0, 88.0, 88.0, 88.0, 57.85)
CHAIN = PlanarChain(L, 5)
TH = ca.SX.sym("th", 7)
PTS, _, _ = CHAIN.joint_frames(TH)
POSE = ca.Function("pose", [TH], [CHAIN.ee_pose(TH)])
JAC = ca.Function("ee_jac", [TH], [CHAIN.ee_jacobian(TH)])
CPS = ca.Function("cps", [TH], [ca.horzcat(*CHAIN.critical_point_positions(PTS))])


def test_fk_matches_numpy_and_known_pose():
    rng = np.random.default_rng(1)
    for _ in range(20):
        th = rng.uniform(-np.pi, np.pi, 7)
        p = np.array(POSE(th)).ravel()
        ref = joint_positions(np.array(L), th)[-1]
        assert np.allclose(p[:2], ref, atol=1e-9) and np.isclose(p[2], th.sum())
    assert np.allclose(np.array(POSE(np.zeros(7))).ravel(), [sum(L), 0, 0])


def test_ee_jacobian_vs_autodiff_and_finite_differences():
    auto = ca.Function("auto", [TH], [ca.jacobian(CHAIN.ee_pose(TH), TH)])
    rng = np.random.default_rng(2)
    for _ in range(20):
        th = rng.uniform(-np.pi, np.pi, 7)
        j = np.array(JAC(th))
        assert np.allclose(j, np.array(auto(th)), atol=1e-9)
        h = 1e-6
        fd = np.column_stack([(np.array(POSE(th + h * e)) - np.array(POSE(th - h * e))).ravel() / (2 * h)
                              for e in np.eye(7)])
        assert np.allclose(j, fd, atol=1e-5)


def test_critical_points_and_their_jacobians():
    cps = CHAIN.critical_points()
    assert len(cps) == 35 and cps[4].t == 1.0 and cps[0].t == 0.2
    rng = np.random.default_rng(3)
    th = rng.uniform(-2, 2, 7)
    pos = np.array(CPS(th))
    joints = joint_positions(np.array(L), th)
    assert np.allclose(pos[:, 4], joints[1]) and np.allclose(pos[:, 34], joints[7])
    assert np.allclose(pos[:, 2], joints[0] + 0.6 * (joints[1] - joints[0]))
    for k in (0, 7, 13, 22, 34):
        cp = cps[k]
        p_expr = CHAIN.critical_point_positions(PTS)[k]
        jn = ca.Function("jn", [TH], [CHAIN.point_jacobian(PTS, p_expr, cp.link)])
        link_sym = ca.SX.sym("l")
        js = ca.Function("js", [TH, link_sym], [CHAIN.point_jacobian(PTS, p_expr, link_sym)])
        auto = ca.Function("a", [TH], [ca.jacobian(p_expr, TH)])
        assert np.allclose(np.array(jn(th)), np.array(auto(th)), atol=1e-9)
        assert np.allclose(np.array(js(th, cp.link)), np.array(auto(th)), atol=1e-9)
        assert np.all(np.array(jn(th))[:, cp.link + 1:] == 0)
        dth = rng.normal(size=7)
        pv = ca.Function("pv", [TH, link_sym], [CHAIN.point_velocity(PTS, p_expr, link_sym, ca.DM(dth))])
        assert np.allclose(np.array(pv(th, cp.link)).ravel(), np.array(auto(th)) @ dth, atol=1e-9)


def _num(fn, m: np.ndarray, *args) -> np.ndarray:
    """Evaluate a symbolic matrix function on a numeric matrix."""
    x = ca.SX.sym("m", *m.shape)
    return np.array(ca.Function("f", [x], [fn(x, *args)])(m))


def test_dls_against_numpy():
    rng = np.random.default_rng(4)
    for n in (2, 3):
        a = rng.normal(size=(n, n))
        spd = a @ a.T + n * np.eye(n)
        assert np.allclose(_num(inv_sym, spd), np.linalg.inv(spd), atol=1e-12)
    for _ in range(10):
        j = rng.normal(size=(3, 7)) * 100
        lam = 25.0
        ref = j.T @ np.linalg.inv(j @ j.T + lam * np.eye(3))
        assert np.allclose(_num(dls_pinv, j, lam), ref, atol=1e-12)
        w = np.diag([1, 1, 100.0])
        refw = (w @ j).T @ np.linalg.inv((w @ j) @ (w @ j).T + lam * np.eye(3)) @ w
        assert np.allclose(_num(weighted_dls, j, lam, 100.0), refw, atol=1e-12)


def test_dls_bounded_at_singular_stretched_configuration():
    j = np.array(JAC(np.zeros(7)))
    assert np.linalg.matrix_rank(j[:2], tol=1e-6) == 1  # stretched out: position rows singular
    jp = _num(weighted_dls, j, 400.0, 100.0)
    assert np.all(np.isfinite(jp)) and np.max(np.abs(jp @ np.array([0.0, 14.0, 0.0]))) < 1.0


def test_attitude_error_planar_and_rotation_forms_agree():
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    u = lambda x: ca.vertcat(ca.cos(x), ca.sin(x))  # noqa: E731
    rz = lambda x: ca.vertcat(ca.horzcat(ca.cos(x), -ca.sin(x), 0), ca.horzcat(ca.sin(x), ca.cos(x), 0),  # noqa: E731
                              ca.horzcat(0, 0, 1))
    fp = ca.Function("fp", [a, b], [planar_attitude_error(u(a), u(b))])
    fr = ca.Function("fr", [a, b], [rotation_attitude_error(rz(a), rz(b))])
    for phi_e, phi_t, want in [(0.0, 0.5, 0.5), (3.0, -3.0, 2 * np.pi - 6.0), (1.0, 1.0, 0.0), (-0.2, 0.3, 0.5)]:
        assert np.isclose(float(fp(phi_e, phi_t)), want)
        if abs(want) > 1e-9:
            assert np.allclose(np.array(fr(phi_e, phi_t)).ravel(), [0, 0, want], atol=1e-9)


def _rot(axis: int, x: float) -> np.ndarray:
    """Rotation by x about base axis 0 (x), 1 (y) or 2 (z)."""
    c, s = np.cos(x), np.sin(x)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def test_rotation_attitude_error_about_every_axis_in_the_base_frame():
    """eq (6)-(7) off the plane: the error is R_E (f psi), so a target turned by psi about the
    EE's own y axis, with the EE turned 0.2 about z, gives psi (-sin 0.2, cos 0.2, 0)."""
    re, rt = ca.SX.sym("re", 3, 3), ca.SX.sym("rt", 3, 3)
    fr = ca.Function("fr", [re, rt], [rotation_attitude_error(re, rt)])
    ev = lambda a, b: np.array(fr(a, b)).ravel()  # noqa: E731
    np.testing.assert_allclose(ev(np.eye(3), _rot(0, 0.3)), [0.3, 0, 0], atol=1e-12)
    np.testing.assert_allclose(ev(np.eye(3), _rot(1, -0.7)), [0, -0.7, 0], atol=1e-12)
    r_e = _rot(2, 0.2)
    np.testing.assert_allclose(ev(r_e, r_e @ _rot(1, 0.4)), [-0.4 * np.sin(0.2), 0.4 * np.cos(0.2), 0],
                               atol=1e-12)
    r_e = _rot(0, 1.1)  # EE tilted about x: a turn about its own z is about base (0, -sin, cos)
    np.testing.assert_allclose(ev(r_e, r_e @ _rot(2, 0.5)), [0, -0.5 * np.sin(1.1), 0.5 * np.cos(1.1)],
                               atol=1e-12)
    np.testing.assert_allclose(ev(np.eye(3), _rot(2, 1e-4)), [0, 0, 1e-4], rtol=1e-9, atol=1e-16)
    np.testing.assert_allclose(ev(r_e, r_e), [0, 0, 0], atol=1e-12)


def test_wrap_pi_one_step_each_way():
    from lce_ctrl.model.attitude import wrap_pi
    a = ca.SX.sym("a")
    f = ca.Function("w", [a], [wrap_pi(a)])
    for x, want in [(4.0, 4.0 - 2 * np.pi), (-4.0, 2 * np.pi - 4.0), (1.0, 1.0), (-3.0, -3.0),
                    (2 * np.pi - 0.1, -0.1), (-2 * np.pi + 0.1, 0.1), (np.pi, np.pi), (-np.pi, -np.pi)]:
        assert float(f(x)) == pytest.approx(want, abs=1e-12), x
