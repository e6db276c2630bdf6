"""lce_ctrl.plan.supervisor and route: the supervisor leaves the law alone where its predicted future
is safe, routes the arm where it is not (and gives it back), and a run is reproducible from its seed."""

from __future__ import annotations

import numpy as np
import pytest

from lce_ctrl.compare.methods import ALL, LCE, LCE_ROUTE, retreats_for, rollout_core_for
from lce_ctrl.compare.random_suite import random_scene
from lce_ctrl.core import make_core
from lce_ctrl.plan import route
from lce_ctrl.plan.supervisor import SupervisorLog, SupervisorSettings, routed_mask, simulate_supervised
from lce_ctrl.sim.runner import simulate


@pytest.fixture(scope="module")
def lce(cfg):
    law = LCE.build(cfg)
    return law, make_core("casadi64", law), rollout_core_for(law)


def _scene(cfg, index: int):
    return random_scene(0, index, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad)


def _ok(metrics) -> bool:
    return bool(metrics["converged"]) and int(metrics["collisions"]) == 0


def test_where_the_law_is_safe_the_supervisor_only_watches(cfg, lce):
    law, core, ahead = lce
    sc = _scene(cfg, 0)  # the law succeeds with 61 mm to spare
    plain = simulate(law, core, sc, progress=False)
    run, log = simulate_supervised(law, core, sc, SupervisorSettings(), np.random.default_rng(0), retreats_for(cfg),
                                   ahead)
    assert log.decisions == 50 and log.searches == 0 and log.routed_steps == 0
    assert np.array_equal(np.asarray(run.recorder.theta), np.asarray(plain.recorder.theta))


def test_a_scene_the_law_fails_is_routed_and_handed_back(cfg, lce):
    law, core, ahead = lce
    sc = _scene(cfg, 4)  # the law alone hits a patrol crossing its way
    assert int(simulate(law, core, sc, progress=False).metrics["collisions"]) > 0
    run, log = simulate_supervised(law, core, sc, SupervisorSettings(), np.random.default_rng([0, 4]),
                                   retreats_for(cfg), ahead)
    assert _ok(run.metrics), run.metrics
    assert log.first_route_s is not None and log.routed_steps > 0
    kinds = [k for _, k in log.events]
    assert kinds[0] == "route" and "law" in kinds  # the law takes over again once the way is clear
    theta = np.asarray(run.recorder.theta)
    step = np.abs(np.diff(theta, axis=0)) / (np.asarray(cfg.joint_speed_max_rad_s) * cfg.dt_s)
    assert step.max() <= 1.0 + 1e-9  # the route keeps the joint speed limits
    cmd = np.asarray(run.recorder.output("theta_cmd"))
    assert np.allclose(cmd[:-1], theta[1:])  # the recorded command is the one that was sent
    assert routed_mask(log, len(theta), cfg.dt_s).sum() == log.routed_steps  # errors.png's shading


def test_a_stalled_law_is_routed_once_the_object_stands_still(cfg, lce):
    law, core, ahead = lce
    sc = _scene(cfg, 15)  # the law stalls short of the object
    plain = simulate(law, core, sc, progress=False)
    assert not plain.metrics["converged"] and int(plain.metrics["collisions"]) == 0
    run, log = simulate_supervised(law, core, sc, SupervisorSettings(), np.random.default_rng([0, 15]),
                                   retreats_for(cfg), ahead)
    assert _ok(run.metrics) and log.routes >= 1
    never = SupervisorSettings(stall_after_s=float("inf"), safe_mm=-1e9)  # no trigger at all: the law's own stall
    run2, log2 = simulate_supervised(law, core, sc, never, np.random.default_rng(0), retreats_for(cfg), ahead)
    assert log2.searches == 0 and not run2.metrics["converged"]


def test_the_suite_method_is_reproducible_from_the_scene_seed(cfg, lce):
    law, core, ahead = lce
    sc = _scene(cfg, 4)
    a = LCE_ROUTE.simulate(law, core, sc, (0, 4), ahead)
    b = LCE_ROUTE.simulate(law, core, sc, (0, 4), ahead)
    assert np.array_equal(np.asarray(a.recorder.theta), np.asarray(b.recorder.theta))
    assert a.metrics["supervisor"]["routes"] >= 1
    assert ALL["lce_route"].supervised and not ALL["lce"].supervised


def test_a_search_needs_a_budget_and_an_iteration_budget_repeats(cfg):
    arm = route.Arm.from_config(cfg)
    sc = _scene(cfg, 4)
    prob = route.Problem.from_scene(arm, sc, 4, 1.0)
    with pytest.raises(ValueError, match="time cap or an iteration budget"):
        route.search(prob, np.zeros((0, 7)), np.zeros(0, int), np.zeros((0, 7)), np.random.default_rng(0))
    runs = []
    for _ in range(2):
        rng = np.random.default_rng(3)
        goals, free, n = route.goal_configurations(prob, rng, 16)
        runs.append(route.search(prob, goals, free, retreats_for(cfg), rng, holdable_candidates=n, max_iters=50))
    assert runs[0].trajectory is not None
    assert np.array_equal(runs[0].trajectory, runs[1].trajectory) and runs[0].iterations == runs[1].iterations


def test_the_suite_gives_the_supervised_method_the_same_results_on_any_worker_count():
    from lce_ctrl.compare.random_suite import run_random

    one = run_random(5, seed=0, methods=("lce_route",), workers=1, progress=False)
    two = run_random(5, seed=0, methods=("lce_route",), workers=2, progress=False)
    assert [s["methods"] for s in one["scenes"]] == [s["methods"] for s in two["scenes"]]
    routed = [s["index"] for s in one["scenes"] if s["methods"]["lce_route"]["routed"]]
    assert 4 in routed and one["summary"]["lce_route"]["success_rate"] == 1.0


def test_the_law_alone_is_the_same_whether_or_not_its_supervised_twin_ran_beside_it():
    from lce_ctrl.compare.random_suite import run_random

    both = run_random(5, seed=0, methods=("lce", "lce_route"), workers=1, progress=False)
    alone = run_random(5, seed=0, methods=("lce",), workers=1, progress=False)
    assert [s["methods"]["lce"] for s in both["scenes"]] == [s["methods"]["lce"] for s in alone["scenes"]]
    assert not both["scenes"][4]["methods"]["lce"]["success"] and both["scenes"][4]["methods"]["lce_route"]["success"]


def test_the_routed_steps_run_from_a_route_to_the_next_handback_or_the_last_step():
    log = SupervisorLog(events=[(0.2, "route"), (0.6, "route"), (1.0, "law"), (1.4, "route")])
    mask = routed_mask(log, 100, 0.02)
    assert np.flatnonzero(mask).tolist() == list(range(10, 50)) + list(range(70, 99))
    assert not routed_mask(SupervisorLog(), 100, 0.02).any()
