"""lce_ctrl.plan.kernels: the route planner's C loops give the numpy definitions' bits, degenerate cases too."""

from __future__ import annotations

import os

import numpy as np
import pytest

from lce_ctrl.plan import kernels, route


@pytest.fixture(scope="module")
def lib():
    from lce_ctrl.core.cbuild import CoreBuildError, find_compiler

    try:
        find_compiler()
    except CoreBuildError as exc:
        pytest.skip(f"no C compiler for the route kernels: {exc}")
    if os.environ.get("LCE_ROUTE_KERNELS", "").strip().lower() == "numpy":
        pytest.skip("LCE_ROUTE_KERNELS=numpy: the kernels are switched off")
    built = kernels.library()
    assert built is not None, f"a C compiler is here, but the route kernels did not build: {kernels.build_error}"
    return built


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal values, the same signs of zero, NaN where NaN (a NaN's sign bit is not a value)."""
    num = ~np.isnan(a)
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True)
                                       and np.array_equal(np.signbit(a[num]), np.signbit(b[num])))


def _chains(rng: np.random.Generator, k: int, links: np.ndarray) -> np.ndarray:
    q = rng.uniform(-2.6, 2.6, (k, len(links)))
    return route.points_numpy(links, np.cumsum(q, axis=1))


LINKS = np.array([118.0, 88.0, 88.0, 88.0, 88.0, 88.0, 57.85])


@pytest.mark.parametrize("n", [1, 2, 4])
def test_clearance_of_random_chains_is_numpys_to_the_bit(lib, n):
    rng = np.random.default_rng(n)
    pts = _chains(rng, 3000, LINKS)
    centres = rng.uniform(-650, 650, (3000, n, 2))
    radii = rng.uniform(10, 60, n)
    assert _same_bits(kernels.chain_clearance(lib, pts, centres, radii),
                      route.chain_clearance_numpy(pts, centres, radii))


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning", "ignore:overflow:RuntimeWarning")
def test_degenerate_chains_and_obstacles_are_numpys_to_the_bit(lib):
    rng = np.random.default_rng(7)
    pts = _chains(rng, 12, LINKS)
    pts[0, 3] = pts[0, 2]                      # a link of zero length (the 1e-12 floor)
    pts[1] = 0.0                               # every joint at the base
    centres = rng.uniform(-300, 300, (12, 2, 2))
    centres[2, 0] = pts[2, 4]                  # a centre exactly on a joint
    centres[3, 0] = 0.5 * (pts[3, 2] + pts[3, 3])  # ... on a link's middle
    centres[4, 1] = np.nan                     # a NaN centre: NaN, as numpy's min gives
    centres[5, 0] = np.inf                     # an infinite one
    pts[6, 5] = np.nan                         # a NaN joint
    centres[7] = 1e200                         # squares that overflow
    centres[8, 0] = -0.0
    radii = np.array([20.0, 35.0])
    got, want = kernels.chain_clearance(lib, pts, centres, radii), route.chain_clearance_numpy(pts, centres, radii)
    assert _same_bits(got, want), (got, want)
    assert np.isnan(got[4]) and np.isnan(got[6]) and got[2] == -20.0


def test_a_table_of_centres_indexed_per_chain_is_the_gathered_table(lib):
    rng = np.random.default_rng(3)
    pts = _chains(rng, 500, LINKS)
    table = rng.uniform(-500, 500, (40, 3, 2))
    index = rng.integers(0, 40, 500)
    radii = np.array([20.0, 25.0, 30.0])
    assert _same_bits(kernels.chain_clearance(lib, pts, table, radii, index),
                      route.chain_clearance_numpy(pts, table[index], radii))
    with pytest.raises(IndexError):
        kernels.chain_clearance(lib, pts, table, radii, np.full(500, 40))
    with pytest.raises(ValueError):
        kernels.chain_clearance(lib, pts, table[:0, :0], radii[:0])


def test_joint_positions_are_numpys_to_the_bit(lib):
    rng = np.random.default_rng(11)
    q = rng.uniform(-3.0, 3.0, (2000, 7))
    q[0] = 0.0
    q[1, 3] = np.nan
    phi = np.cumsum(q, axis=1)
    assert _same_bits(kernels.points(lib, LINKS, np.cos(phi), np.sin(phi)), route.points_numpy(LINKS, phi))
    arm = route.Arm(LINKS, np.full(7, -3.0), np.full(7, 3.0), np.full(7, 0.05), 0.02)
    assert _same_bits(arm.points(q), route.points_numpy(LINKS, phi))


def test_a_supervised_run_is_the_same_with_the_kernels_or_without(lib, cfg, monkeypatch):
    """The whole lce_route run of a scene whose law hits a patrol (routes searched, followed, handed back)."""
    from lce_ctrl.compare.methods import LCE_ROUTE, rollout_core_for
    from lce_ctrl.compare.random_suite import random_scene
    from lce_ctrl.core import make_core

    law = LCE_ROUTE.build(cfg)
    core, ahead = make_core("casadi64", law), rollout_core_for(law)
    scene = random_scene(0, 4, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad)
    fast = LCE_ROUTE.simulate(law, core, scene, (0, 4), ahead)
    monkeypatch.setenv("LCE_ROUTE_KERNELS", "numpy")
    assert kernels.library() is None
    slow = LCE_ROUTE.simulate(law, core, scene, (0, 4), ahead)
    assert fast.metrics["supervisor"]["routes"] >= 1
    assert np.array_equal(np.asarray(fast.recorder.theta), np.asarray(slow.recorder.theta))
    assert {k: v for k, v in fast.metrics["supervisor"].items() if k != "search_s"} == \
        {k: v for k, v in slow.metrics["supervisor"].items() if k != "search_s"}


@pytest.mark.parametrize("value,numpy", [("numpy", True), (" NumPy ", True), ("c", False), ("", False)])
def test_the_switch_takes_its_two_choices(monkeypatch, value, numpy):
    monkeypatch.setenv("LCE_ROUTE_KERNELS", value)
    assert kernels.numpy_requested() is numpy


def test_a_misspelt_switch_is_refused_before_the_work(monkeypatch, capsys):
    """LCE_ROUTE_KERNELS=nupmy ran the compiled kernels without a word: now one line, exit 2, nothing run."""
    from lce_ctrl.cli.bench import main as bench_main
    from lce_ctrl.core.cbuild import CoreBuildError

    monkeypatch.setenv("LCE_ROUTE_KERNELS", "nupmy")
    with pytest.raises(CoreBuildError, match="LCE_ROUTE_KERNELS='nupmy'"):
        kernels.library()
    assert bench_main(["list"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "expected 'numpy'" in err and "'c'" in err
