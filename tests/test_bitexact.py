"""Bit accuracy of the exported step (SPEC section 6, issue 3): the generated C
(``c`` core) and the numpy float32 replay (``ref32``) agree to 0 ULP on every
output, over a large random batch, over edge cases, and in closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from lce_ctrl.config import load_scenario
from lce_ctrl.core import make_core
from lce_ctrl.reference.cases import edge_cases, random_batch
from lce_ctrl.sim.runner import simulate

N_RANDOM = 100_000


@pytest.fixture(scope="module")
def ccore(law):
    from lce_ctrl.core.cbuild import CoreBuildError

    try:
        return make_core("c", law)
    except CoreBuildError as exc:
        pytest.skip(f"C core unavailable: {exc}")


@pytest.fixture(scope="module")
def ref32(law):
    return make_core("ref32", law)


def assert_same_bits(a: np.ndarray, b: np.ndarray, what: str, labels=None) -> None:
    """0 ULP: identical bit patterns; any NaN equals any NaN."""
    assert a.shape == b.shape and a.dtype == b.dtype == np.float32
    diff = (a.view(np.uint32) != b.view(np.uint32)) & ~(np.isnan(a) & np.isnan(b))
    if diff.any():
        rows, cols = np.nonzero(diff)
        where = [f"row {r}{' (' + labels[r] + ')' if labels else ''} col {c}: {a[r, c]!r} vs {b[r, c]!r}"
                 for r, c in zip(rows[:5], cols[:5])]
        pytest.fail(f"{what}: {diff.sum()} elements differ in {len(set(rows))} samples; " + "; ".join(where))


def test_random_batch_is_bit_exact_and_nan_free(law, ccore, ref32):
    u, x = random_batch(law, N_RANDOM, seed=2026)
    yc, xc = ccore.step_batch(u, x)
    yr, xr = ref32.step_batch(u, x)
    assert_same_bits(yc, yr, "outputs")
    assert_same_bits(xc, xr, "next state")
    assert not np.isnan(yc).any(), "the step emitted NaN outputs"
    assert not np.isnan(xc).any(), "the step produced a NaN state from a NaN-free one"
    # the batch exercises the paths that matter: held and regular steps, limits, faults
    flags = yc[:, law.outputs.slice("fault_flags")].ravel().astype(np.int64)
    from lce_ctrl.law.context import FAULT_BITS

    for name in ("hold_requested", "joint_speed_limited", "joint_position_limited", "not_initialised"):
        assert (flags & (1 << FAULT_BITS[name])).any(), name
    assert (flags == 0).any()


@pytest.fixture(scope="module")
def edges(law, ccore):
    ee = law.outputs.slice("ee_pose")

    def ee_of(theta):
        u = np.zeros(law.inputs.size, dtype=np.float32)
        u[law.inputs.slice("theta_meas")] = theta
        y, _ = ccore.step(u, np.zeros(law.state.size, dtype=np.float32))
        return y[ee][:2]

    return edge_cases(law, ee_of)


def test_edge_cases_are_bit_exact_and_nan_free(law, ccore, ref32, edges):
    u, x, labels = edges
    assert len(labels) > 1000
    yc, xc = ccore.step_batch(u, x)
    yr, xr = ref32.step_batch(u, x)
    assert_same_bits(yc, yr, "outputs", labels)
    assert_same_bits(xc, xr, "next state", labels)
    nan_rows = [labels[r] for r in np.nonzero(np.isnan(yc).any(axis=1))[0]]
    assert not nan_rows, f"NaN outputs for {nan_rows[:5]}"
    clean = ~np.isnan(x).any(axis=1)
    assert not np.isnan(xc[clean]).any()
    # a non-finite input raises the fault bit and holds the state
    flags = yc[:, law.outputs.slice("fault_flags")].ravel().astype(np.int64)
    bad_in = ~np.isfinite(u).all(axis=1)
    assert (flags[bad_in] & 1).all()
    assert_same_bits(xc[bad_in], x[bad_in], "state held on a non-finite input")


def test_obstacle_exactly_at_the_ee_is_seen_at_zero_distance(law, edges, ccore):
    u, x, labels = edges
    rows = [i for i, lab in enumerate(labels) if "obstacle exactly at the EE" in lab and "[initialised]" in lab]
    y, _ = ccore.step_batch(u[rows], x[rows])
    radius = u[rows, law.inputs["obstacles"].offset + 4]
    assert np.array_equal(y[:, law.outputs.slice("d_ee")].ravel(), -radius)


def test_single_step_replay_matches_the_batch_replay(law, ref32, edges):
    """The closed loop uses ref32's scalar program; it must equal the vectorised one."""
    u, x, labels = edges
    ur, xr = random_batch(law, 300, seed=7)
    u = np.r_[u[::4], ur]
    x = np.r_[x[::4], xr]
    yb, xb = ref32.step_batch(u, x)
    ys, xs = zip(*(ref32.step(u[i], x[i]) for i in range(len(u))))
    assert_same_bits(np.array(ys), yb, "outputs (step vs batch)")
    assert_same_bits(np.array(xs), xb, "next state (step vs batch)")


def test_c_single_step_matches_its_batch_and_may_update_in_place(law, ccore):
    u, x = random_batch(law, 50, seed=11)
    yb, xb = ccore.step_batch(u, x)
    for i in range(len(u)):
        y, xn = ccore.step(u[i], x[i])
        assert_same_bits(y[None], yb[i:i + 1], "step vs batch")
        assert_same_bits(xn[None], xb[i:i + 1], "state step vs batch")
    # state_next == state (in place) gives the same result
    st = x[0].copy()
    out = np.empty(law.outputs.size, dtype=np.float32)
    ccore.lib.lce_core_step(u[0].ctypes.data, st.ctypes.data, out.ctypes.data, st.ctypes.data)
    assert_same_bits(st[None], xb[:1], "in-place state update")
    assert_same_bits(ccore.init_state()[None], np.zeros((1, law.state.size), np.float32), "lce_core_init")


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["fig8", "fig12"])
def test_closed_loop_states_csv_identical(law, ccore, ref32, scenario, tmp_path):
    sc = load_scenario(scenario)
    texts = []
    for core in (ccore, ref32):
        res = simulate(law, core, sc, progress=False)
        path = tmp_path / f"{core.name}.csv"
        res.recorder.write_csv(path)
        texts.append(path.read_bytes())
    assert texts[0] == texts[1], f"{scenario}: states.csv differs between --core c and --core ref32"
    assert len(texts[0].splitlines()) == int(round(sc.duration_s / law.cfg.dt_s)) + 1
