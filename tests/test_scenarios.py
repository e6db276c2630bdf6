"""Closed-loop runs of the paper's scenarios on the ideal plant (casadi64 core)."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from lce_ctrl.config import load_controller, load_scenario
from lce_ctrl.config.controller import default_controller_path
from lce_ctrl.core import make_core
from lce_ctrl.law.context import FAULT_BITS
from lce_ctrl.law.default import build_paper_law
from lce_ctrl.sim.runner import simulate, tracking_metrics


@pytest.fixture(scope="module")
def runs(law):
    core = make_core("casadi64", law)
    return {name: simulate(law, core, load_scenario(name), progress=False)
            for name in ("fig8", "fig9", "fig9_onpath", "fig10", "fig11", "fig12")}


def test_fig8_calibrated_planner_converges_gently_within_limits(runs, cfg):
    m = runs["fig8"].metrics
    assert m["converged"] and m["t_converge_s"] <= 6.0
    assert math.hypot(*m["first_step_dx"][:2]) < 0.01           # the paper's gentle first step
    assert m["max_joint_speed_rad_s"] <= max(cfg.joint_speed_max_rad_s) + 1e-9
    theta = np.array(runs["fig8"].recorder.theta)
    per_joint = np.max(np.abs(np.diff(theta, axis=0)), axis=0) / cfg.dt_s
    assert np.all(per_joint <= np.array(cfg.joint_speed_max_rad_s) + 1e-9)
    assert m["nonfinite"] == 0


@pytest.mark.parametrize("name", ["fig9", "fig9_onpath", "fig10", "fig11"])
def test_obstacle_scenarios_never_collide(runs, name):
    m = runs[name].metrics
    assert m["collisions"] == 0, f"{name}: min clearance {m['min_clearance_mm']:.1f} mm"
    assert m["min_clearance_mm"] >= 4.0  # the clearance limit keeps a 5 mm margin to first order
    assert m["nonfinite"] == 0


def test_safety_limits_count_as_limited_not_as_faults(runs):
    # the clearance limit acts in fig11 (the arm slides along obstacle 4): a limit at work
    # (limited_steps), not a fault
    m, rec = runs["fig11"].metrics, runs["fig11"].recorder
    flags = rec.output("fault_flags")[:, 0].astype(int)
    clearance_bit = 1 << FAULT_BITS["clearance_limited"]
    assert np.any(flags & clearance_bit)
    assert m["fault_steps"] == 0
    assert m["limited_steps"] >= int(np.sum((flags & clearance_bit) != 0)) > 0


@pytest.mark.parametrize("name", ["fig9", "fig9_onpath", "fig10", "fig11"])
def test_obstacle_scenarios_reach_the_object(runs, name):
    assert runs[name].metrics["converged"], name


def test_fig12_tracks_the_moving_object_without_collision(runs):
    m = runs["fig12"].metrics
    assert m["collisions"] == 0
    assert m["tracked"] and m["max_position_error_after_stop_mm"] < 4.0
    # while the object moves (9-15 s) the EE follows it; the approach from t = 0 (488 mm) is not tracking
    assert m["max_tracking_error_while_moving_mm"] < 4.0
    assert m["tracking_bound_mm"] == 4.0


def test_tracking_bound_of_the_scenario_decides_tracked(runs):
    sc = load_scenario("fig12")
    rec = runs["fig12"].recorder
    worst = tracking_metrics(rec, sc)["max_position_error_after_stop_mm"]
    assert tracking_metrics(rec, dataclasses.replace(sc, tracking_bound_mm=worst * 2))["tracked"]
    tight = tracking_metrics(rec, dataclasses.replace(sc, tracking_bound_mm=worst / 2))
    assert not tight["tracked"] and tight["tracking_bound_mm"] == worst / 2


def test_table2_literal_diverges_within_about_8_steps():
    """Eq (9) with Table II read literally (errors in mm): the weights blow up, the guard holds."""
    cfg = load_controller(default_controller_path().replace("planar7.toml", "planar7_table2.toml"))
    law = build_paper_law(cfg)
    core = make_core("casadi64", law)
    res = simulate(law, core, load_scenario("fig8"), progress=False)
    flags = res.recorder.output("fault_flags")[:, 0].astype(int)
    first_fault = int(np.flatnonzero(flags & 0b11)[0])
    assert 4 <= first_fault <= 12
    assert not res.metrics["converged"] and res.metrics["nonfinite"] == 0
    # the first step itself matches the paper's (-0.000041 mm, 0.00024 mm, 0.028 rad) in magnitude
    dx0 = res.metrics["first_step_dx"]
    assert abs(dx0[0]) < 1e-4 and abs(dx0[1]) < 1e-3 and 0.02 < dx0[2] < 0.035


def test_run_command_writes_a_complete_run_folder(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "lce_ctrl.cli.bench", "run", "fig8", "--link", "direct",
                        "--core", "casadi64", "--out", str(out), "--quiet"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    for key in ("scenario", "steps", "converged", "t_converge_s", "t_converge_position_s", "final_position_error_mm",
                "final_attitude_error_rad", "min_clearance_mm", "collisions", "path_length_mm",
                "max_joint_speed_rad_s", "max_joint_accel_rad_s2", "nonfinite"):
        assert key in m
    assert m["scenario"] == "fig8" and m["steps"] == 700
    # fig8 has no obstacle and the object is static: reached once = reached for good
    assert m["t_first_reach_s"] is not None and m["t_first_reach_s"] <= m["t_converge_s"]
    lines = (out / "states.csv").read_text().splitlines()
    assert len(lines) == 701 and lines[0].startswith("t_s,theta1_rad")
    for png in ("errors.png", "path.png", "joints.png"):
        assert (out / png).stat().st_size > 5000
    assert "errors.png" in (out / "report.md").read_text()


def test_a_run_held_at_every_step_by_a_non_finite_input_is_not_converged(law):
    # fig12 with arm gains beyond float32: the guard flags every input non-finite and reports a zero pose
    # error as a placeholder; the metrics read it as an error of 0 ("converged" in 0 s, 0.000 mm, tracked)
    sc = dataclasses.replace(load_scenario("fig12"), arm_gains=(1e300, 74.0, 38.0), duration_s=19.0)
    m = simulate(law, make_core("casadi64", law), sc, progress=False).metrics
    assert m["fault_steps"] == m["steps"]  # (the premise: every step was held)
    assert m["converged"] is False and m["t_converge_s"] is None and m["t_first_reach_s"] is None
    assert m["final_position_error_mm"] is None and m["final_attitude_error_rad"] is None
    assert m["tracked"] is False and m["max_position_error_after_stop_mm"] is None
    json.dumps(m, allow_nan=False)  # no NaN leaks into metrics.json
