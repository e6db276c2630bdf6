"""Test inputs for the bit-accuracy checks: a random batch and the edge cases.

Used by ``tests/test_bitexact*.py`` and ``tools/accuracy_report.py``. Fields
are filled by name (the input fields of ``law.step.input_layout``); the random
batch fills the state by unit, so a changed state layout still gets sensible
values there.
"""

from __future__ import annotations

import numpy as np

from ..law.step import Law
from . import fmath32 as fm

F32 = np.float32


def _mixed(rng: np.random.Generator, shape, lo: float, hi: float) -> np.ndarray:
    """Random sign times 10**U(lo, hi): mixed magnitudes."""
    return rng.choice([-1.0, 1.0], size=shape) * 10.0 ** rng.uniform(lo, hi, size=shape)


def _by_unit(rng: np.random.Generator, unit: str, n: int, size: int) -> np.ndarray:
    shape = (n, size)
    if unit == "0/1":
        return rng.integers(0, 2, size=shape).astype(float)
    if unit == "sign":
        return rng.choice([-1.0, 0.0, 1.0], size=shape)
    if unit == "rad":
        return rng.uniform(-np.pi, np.pi, size=shape)
    if unit.startswith("mm"):
        return rng.uniform(-700.0, 700.0, size=shape)
    return rng.normal(size=shape) * 10.0 ** rng.uniform(-2, 1, size=shape)


def random_batch(law: Law, n: int, seed: int = 2026, wild_fraction: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """(inputs (n, n_in), states (n, n_state)) float32.

    Plausible values (angles, positions within the arm's reach and beyond,
    valid and empty obstacle slots, hold requests, initialised and zeroed
    states), with ``wild_fraction`` of the rows given mixed magnitudes
    (1e-30 .. 1e30, both signs) in random elements.
    """
    rng = np.random.default_rng(seed)
    lin, lst = law.inputs, law.state
    u = np.zeros((n, lin.size))
    for f in lin:
        s = lin.slice(f.name)
        if f.name == "theta_meas":
            v = rng.uniform(-np.pi, np.pi, size=(n, f.size))
            wide = rng.random(n) < 0.2
            v[wide] = rng.uniform(-20, 20, size=(wide.sum(), f.size))
            special = rng.random((n, f.size)) < 0.05
            v[special] = rng.choice([0.0, np.pi, -np.pi, np.pi / 2, -np.pi / 2], size=special.sum())
        elif f.name == "object_pose":
            v = np.c_[rng.uniform(-700, 700, size=(n, f.size - 1)), rng.uniform(-4, 4, size=n)]
        elif f.name == "object_velocity":
            v = rng.normal(size=(n, f.size)) * 10.0 ** rng.uniform(-3, 3, size=(n, 1))
        elif f.name == "obstacles":
            k = f.size // 6
            v = np.zeros((n, k, 6))
            v[:, :, 0:2] = rng.uniform(-700, 700, size=(n, k, 2))
            v[:, :, 2:4] = rng.normal(size=(n, k, 2)) * 200.0
            v[:, :, 4] = rng.uniform(0, 120, size=(n, k))
            v[:, :, 5] = (rng.random((n, k)) < 0.7).astype(float)
            v = v.reshape(n, f.size)
        elif f.name == "arm_gains":
            v = rng.uniform(0, 100, size=(n, f.size))
        elif f.name == "hold":
            v = (rng.random((n, 1)) < 0.05).astype(float)
        else:
            v = _by_unit(rng, f.unit.split(",")[0], n, f.size)
        u[:, s] = v
    x = np.zeros((n, lst.size))
    for f in lst:
        x[:, lst.slice(f.name)] = _by_unit(rng, f.unit.split(",")[0], n, f.size)
    zeroed = rng.random(n) < 0.1  # a fresh state (all zeros), as after lce_core_init
    x[zeroed] = 0.0
    for arr in (u, x):
        wild = rng.random(n) < wild_fraction
        mask = (rng.random(arr.shape) < 0.3) & wild[:, None]
        arr[mask] = _mixed(rng, mask.sum(), -30, 30)
    return u.astype(F32), x.astype(F32)


def _joint_points32(law: Law, theta: np.ndarray) -> np.ndarray:
    """Joint positions in float32 with the law's operation order (phi += theta_i, p += L (cos, sin))."""
    theta = theta.astype(F32)
    pts = [np.zeros(2, dtype=F32)]
    phi = theta[0]
    for i, length in enumerate(law.cfg.link_lengths_mm):
        if i:
            phi = F32(phi + theta[i])
        step = np.array([F32(length) * fm.cos(phi), F32(length) * fm.sin(phi)], dtype=F32)
        pts.append((pts[-1] + step).astype(F32))
    return np.array(pts, dtype=F32)


def edge_cases(law: Law, ee_of=None) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(inputs, states, labels): zeros, singular / stretched / folded arms, obstacles
    at the EE and on critical points, object and obstacle in the same direction,
    huge / tiny / denormal values, NaN and inf in every input and state element.

    ``ee_of(theta) -> (x, y)``: the EE position the core itself computes (float32),
    used to put an obstacle exactly on it; default: float32 forward kinematics.
    """
    lin, lst = law.inputs, law.state
    s = law.cfg.n_joints
    rows_u, rows_x, labels = [], [], []
    base_u = np.zeros(lin.size, dtype=F32)
    init_x = np.zeros(lst.size, dtype=F32)
    if "initialised" in [f.name for f in lst]:  # the law has seen a step: its memory is in use
        init_x[lst.slice("initialised")] = 1.0
    slots = lin["obstacles"].size // 6
    ob0 = lin["obstacles"].offset

    def add(label: str, u: np.ndarray, x: np.ndarray | None = None) -> None:
        for tag, st in (("zeroed", np.zeros(lst.size, dtype=F32)), ("initialised", init_x)) if x is None else (("", x),):
            rows_u.append(u.astype(F32))
            rows_x.append(st.astype(F32))
            labels.append(f"{label} [{tag}]" if tag else label)

    def with_obstacle(u: np.ndarray, j: int, pos, vel=(0.0, 0.0), radius: float = 20.0) -> np.ndarray:
        u = u.copy()
        u[ob0 + 6 * j: ob0 + 6 * j + 6] = [pos[0], pos[1], vel[0], vel[1], radius, 1.0]
        return u

    def arm(theta, obj=(203.0, 296.0, 1.535)) -> np.ndarray:
        u = base_u.copy()
        u[lin.slice("theta_meas")] = theta
        u[lin.slice("object_pose")] = obj
        u[lin.slice("arm_gains")] = 38.0
        return u

    add("all zeros", base_u)
    configs = {
        "stretched (all 0)": np.zeros(s),
        "folded (pi, -pi, ...)": np.array([np.pi * (-1) ** i for i in range(s)]),
        "folded back (pi at joint 2)": np.r_[0.0, np.pi, np.zeros(s - 2)],
        "right angles": np.full(s, np.pi / 2),
        "fig8 start": np.deg2rad([-10, 10, 10, 10, 0, 20, 20][:s] + [0] * max(0, s - 7)),
        "wrapped angles (+-2pi)": np.array([2 * np.pi * (-1) ** i for i in range(s)]),
    }
    for name, th in configs.items():
        th = np.asarray(th, dtype=F32)
        pts = _joint_points32(law, th)
        ee = np.array(ee_of(th), dtype=F32) if ee_of is not None else pts[-1]
        add(f"{name}: no obstacle", arm(th))
        add(f"{name}: object at the EE", arm(th, (ee[0], ee[1], float(np.sum(th, dtype=F32)))))
        add(f"{name}: obstacle exactly at the EE", with_obstacle(arm(th), 0, ee))
        add(f"{name}: obstacle at the EE, radius 0", with_obstacle(arm(th), 0, ee, radius=0.0))
        add(f"{name}: obstacle at the EE, moving", with_obstacle(arm(th), 0, ee, vel=(300.0, -200.0)))
        for k in (1, s // 2, s - 1):
            add(f"{name}: obstacle on joint {k}", with_obstacle(arm(th), min(1, slots - 1), pts[k]))
        mid = ((pts[1] + pts[2]) * F32(0.5)).astype(F32)
        add(f"{name}: obstacle on link 2 midpoint", with_obstacle(arm(th), 0, mid, radius=5.0))
        obj = np.array([203.0, 296.0], dtype=F32)
        d = (obj - ee).astype(F32)
        for t in (0.25, 0.5, 1.0, 2.0):
            pos = (ee + F32(t) * d).astype(F32)
            add(f"{name}: obstacle in the object's direction t={t}", with_obstacle(arm(th), 0, pos, radius=10.0))
        every = arm(th)
        for j in range(slots):
            every = with_obstacle(every, j, ee, radius=float(j))
        add(f"{name}: every slot at the EE", every)
        add(f"{name}: hold requested", np.where(np.arange(lin.size) == lin["hold"].offset, 1.0, arm(th)))
    specials = {"huge 3.4e38": 3.4e38, "-huge": -3.4e38, "1e30": 1e30, "tiny 1e-30": 1e-30,
                "denormal 1e-40": 1e-40, "-0": -0.0, "1e-45": 1e-45, "+inf": np.inf, "-inf": -np.inf,
                "NaN": np.nan}
    ref = arm(configs["fig8 start"].astype(F32))
    ref = with_obstacle(ref, 0, (325.0, 237.0))
    for name, val in specials.items():
        for i in range(lin.size):
            u = ref.copy()
            u[i] = val
            add(f"input[{i}] = {name}", u, init_x)
        for i in range(lst.size):
            x = init_x.copy()
            x[i] = val
            add(f"state[{i}] = {name}", ref, x)
        add(f"every input = {name}", np.full(lin.size, val, dtype=F32), init_x)
        add(f"every state = {name}", ref, np.full(lst.size, val, dtype=F32))
    return np.array(rows_u, dtype=F32), np.array(rows_x, dtype=F32), labels
