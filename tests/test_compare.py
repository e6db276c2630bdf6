"""lce-bench compare: a small experiment end to end, the fig8 tuning, the random scene generator."""

from __future__ import annotations

import argparse
import json
import os
import math
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lce_ctrl.compare import cli
from lce_ctrl.compare.experiments import EXPERIMENTS
from lce_ctrl.compare.firststep import planner_first_step
from lce_ctrl.compare.random_suite import random_scene, run_random, summarize
from lce_ctrl.law.tuning import PAPER_FIRST_STEP
from lce_ctrl.sim.geometry import arm_clearance, joint_positions


def test_cli_choices_match_the_experiments():
    assert set(cli.CHOICES) == set(EXPERIMENTS) | {"random", "all"}


def test_fig8_baselines_first_planner_step_is_the_papers(cfg):
    for name in ("fixed_proportion", "virtual_controller", "classical_pid", "sliding_mode"):
        assert np.allclose(planner_first_step(cfg, name), PAPER_FIRST_STEP, rtol=1e-9), name
    clamp = planner_first_step(cfg, "fixed_clamping")
    assert abs(np.hypot(*clamp[:2]) - np.hypot(*PAPER_FIRST_STEP[:2])) < 0.1 and abs(clamp[2] - 0.03) < 1e-12
    assert np.hypot(*planner_first_step(cfg, "neuron_pid")[:2]) < 0.01


def test_compare_fig10_writes_table_json_and_plots(tmp_path):
    out = tmp_path / "fig10"
    r = subprocess.run([sys.executable, "-m", "lce_ctrl.cli.bench", "compare", "fig10", "--out", str(out), "--quiet"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "comparison.json").read_text())
    assert [row["key"] for row in doc["rows"]] == ["cosine", "lce"]
    for row in doc["rows"]:
        for k in ("converged", "t_converge_s", "t_converge_attitude_s", "path_length_mm", "min_clearance_mm",
                  "collisions", "max_joint_speed_rad_s", "peak_joint_accel_rad_s2", "peak_joint_jerk_rad_s3"):
            assert k in row
    verdicts = {c["claim"]: c["verdict"] for c in doc["claims"]}
    assert len(verdicts) == 2 and verdicts["LCE has no collision (issue 6's bar)"] == "confirms"
    similar = next(c for c in doc["claims"] if c["claim"].startswith("the cosine-curve model and LCE"))
    # the verdict follows the RMS it reports, against the stated bar (5 deg)
    rms = float(re.search(r"difference RMS ([0-9.]+) deg", similar["evidence"]).group(1))
    assert "bar: RMS < 5.0 deg" in similar["evidence"]
    assert similar["verdict"] == ("confirms" if rms < 5.0 else "contradicts"), similar
    md = (out / "comparison.md").read_text()
    assert "| method | converged |" in md and "cosine curve" in md and "## The paper's claims" in md
    for p in ("errors.png", "paths.png", "joints.png"):
        assert (out / p).stat().st_size > 5000


def test_compare_unknown_experiment_is_a_one_line_error():
    r = subprocess.run([sys.executable, "-m", "lce_ctrl.cli.bench", "compare", "fig99"], capture_output=True, text=True)
    assert r.returncode == 2 and "fig99" in r.stderr and "Traceback" not in r.stderr


def test_random_scenes_are_reproducible_and_valid(cfg):
    a = random_scene(7, 3, cfg.link_lengths_mm)
    b = random_scene(7, 3, cfg.link_lengths_mm)
    c = random_scene(7, 4, cfg.link_lengths_mm)
    assert a.theta0_rad == b.theta0_rad and a.object == b.object and a.obstacles == b.obstacles
    assert a.theta0_rad != c.theta0_rad
    links = np.array(cfg.link_lengths_mm)
    samples = np.arange(0.0, 10.0 + 1e-9, 0.05)                                       # the generator's 50 ms
    for i in range(12):
        sc = random_scene(0, i, cfg.link_lengths_mm)
        assert 1 <= len(sc.obstacles) <= 4
        # the module docstring's ranges: start configuration, object ring, obstacle radius and ring,
        # and the obstacle's distance from the arm at t = 0
        th = np.degrees(sc.theta0_rad)
        assert abs(th[0]) <= 60 and np.all(np.abs(th[1:]) <= 35), th
        joints0 = joint_positions(links, np.array(sc.theta0_rad))
        assert np.linalg.norm(joints0[-1]) >= 150.0
        for w in sc.object.waypoints:
            r, ang = np.hypot(w[1], w[2]), np.degrees(np.arctan2(w[2], w[1]))
            assert 200.0 - 1e-6 <= r <= 480.0 + 1e-6 and -30.0 - 1e-6 <= ang <= 150.0 + 1e-6, w
        for ob in sc.obstacles:
            assert 15.0 <= ob.radius_mm <= 25.0
            rbase = np.linalg.norm([ob.trajectory.at(t)[:2] for t in samples], axis=1)
            assert rbase.min() >= ob.radius_mm + 130.0 and rbase.max() <= 560.0 + 1e-6
            assert arm_clearance(joints0, np.asarray(ob.trajectory.at(0.0)[:2]), ob.radius_mm) >= 40.0
        assert sc.raw["obstacle_in_the_way"] == ("no obstacle across the way" not in sc.description)
        for ob in sc.obstacles:
            assert ob.trajectory.max_speed(sc.duration_s) <= 400.0 + 1e-3
            # kept r + 60 mm from the object: exact at the generator's 50 ms samples, about 1 mm less between
            ts = np.arange(0, sc.duration_s, 0.005)
            assert min(np.linalg.norm(ob.trajectory.at(t)[:2] - sc.object.at(t)[:2]) for t in ts) >= ob.radius_mm + 60 - 1.5
        assert np.allclose(sc.object.at(sc.duration_s), sc.object.at(6.0))   # the object stops by 6 s
    # scene 32 of seed 0: the first obstacle found no place across the way, and the scene says so
    sc = random_scene(0, 32, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad)
    assert not sc.raw["obstacle_in_the_way"] and "no obstacle across the way" in sc.description


def test_random_scenes_of_a_short_arm_redraw_starts_with_the_ee_near_the_base():
    """The start's EE >= 150 mm rule: the shipped arm's first draw always passes it (its links
    are long), so a 168 mm arm (scene 2) shows that draws nearer the base are thrown away."""
    links = np.array((24.0,) * 7)
    rng = np.random.default_rng([0, 2])              # the generator's first draw of scene 2
    th = np.radians(np.r_[rng.uniform(-60, 60), rng.uniform(-35, 35, 6)])
    assert np.linalg.norm(joint_positions(links, th)[-1]) < 150.0
    sc = random_scene(0, 2, tuple(links))
    assert np.linalg.norm(joint_positions(links, np.array(sc.theta0_rad))[-1]) >= 150.0


def test_random_suite_small_run_is_independent_of_workers():
    one = run_random(2, seed=5, methods=("lce", "none"), workers=1, progress=False)
    two = run_random(2, seed=5, methods=("lce", "none"), workers=2, progress=False)
    assert one["scenes"] == two["scenes"]
    three = run_random(3, seed=5, methods=("lce", "none"), workers=2, progress=False)   # and of N
    assert three["scenes"][:2] == one["scenes"]
    assert "of the 3 scenes have an obstacle patrolling across" in three["markdown"]
    # the results name the controller they are for (a suite run with --config said nothing of it)
    from lce_ctrl.config import load_controller

    assert one["config"] == "planar7.toml" and one["config_digest"] == load_controller().digest()
    assert f"Controller `planar7.toml` (config digest `{one['config_digest'][:16]}`)" in one["markdown"]
    s = summarize(one["scenes"], ("lce", "none"))
    assert set(s) == {"lce", "none"} and 0.0 <= s["lce"]["success_rate"] <= 1.0
    for k in ("lce", "none"):   # held to the end implies reached once
        assert s[k]["success_rate"] <= s[k]["reached_no_collision_rate"] <= 1.0



def test_summarize_on_hand_rows():
    """Four scenes of one method: success 1/4, a collision in 2 (one of them converged), converged 2,
    reached once without a collision 2 (the success and a reach lost again); medians over the
    converged scenes' times and over the scenes that have a clearance."""
    def row(converged, t, collisions, reached, clearance):
        return {"converged": converged, "t_converge_s": t, "collisions": collisions, "reached": reached,
                "min_clearance_mm": clearance, "success": converged and collisions == 0}

    rows = [row(True, 2.0, 0, True, 12.0), row(True, 5.0, 3, True, -4.0), row(False, None, 0, True, 30.0),
            row(False, None, 1, False, None)]
    s = summarize([{"methods": {"lce": r}} for r in rows], ("lce",))["lce"]
    assert s["scenes"] == 4 and s["success_rate"] == 0.25 and s["collision_rate"] == 0.5
    assert s["converged_rate"] == 0.5 and s["reached_no_collision_rate"] == 0.5
    assert s["median_t_converge_s"] == 3.5 and s["median_min_clearance_mm"] == 12.0
    assert s["stall_rate"] == 0.25  # success + stall + collision = 1
    assert s["success_rate"] + s["stall_rate"] + s["collision_rate"] == 1.0
    empty = summarize([], ("lce",))["lce"]
    assert empty["success_rate"] is None and empty["median_t_converge_s"] is None
    assert empty["success_ci95"] is None and empty["stall_rate"] is None


def test_success_interval_and_sign_test_on_hand_cases():
    """Wilson's interval for 168 of 200 (84 %) and the exact sign test: by hand from their formulas."""
    from lce_ctrl.compare.random_suite import sign_test_p, wilson_interval

    lo, hi = wilson_interval(168, 200)
    p, z, n = 0.84, 1.96, 200
    c, h = (p + z * z / (2 * n)) / (1 + z * z / n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert (lo, hi) == pytest.approx((c - h, c + h)) and (round(100 * lo, 1), round(100 * hi, 1)) == (78.3, 88.4)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0 and wilson_interval(0, 0) is None
    assert sign_test_p(0, 0) == 1.0 and sign_test_p(3, 3) == 1.0
    assert sign_test_p(5, 0) == pytest.approx(2 / 32)                           # 2 * (1/2)^5
    assert sign_test_p(19, 5) == pytest.approx(2 * sum(math.comb(24, k) for k in range(6)) / 2**24)
    assert sign_test_p(1, 9) == sign_test_p(9, 1)


def test_the_paired_line_counts_the_scenes_only_one_method_wins():
    from lce_ctrl.compare.random_suite import paired_text

    def sc(a, b):
        return {"methods": {"lce": {"success": a}, "apf": {"success": b}}}

    scenes = [sc(True, False)] * 6 + [sc(False, True)] + [sc(True, True)] * 5 + [sc(False, False)] * 2
    text = paired_text(scenes, {"lce": {"method": "LCE"}, "apf": {"method": "APF"}})
    assert "APF 6 / 1 (p = 0.12)" in text and text.startswith("Paired on the same scenes, LCE alone succeeds")
    assert paired_text(scenes, {"apf": {"method": "APF"}}) == ""

def test_best_hold_clearance_on_hand_cases(cfg):
    from lce_ctrl.compare.holdable import best_hold_clearance

    links = np.array(cfg.link_lengths_mm)
    lo, hi = np.array(cfg.joint_min_rad), np.array(cfg.joint_max_rad)
    th = np.radians([40.0, 30.0, -20.0, 40.0, 30.0, -30.0, 20.0])   # EE ~540 mm out
    tip = joint_positions(links, th)[-1]
    goal = np.r_[tip, th.sum()]
    rng = lambda: np.random.default_rng(0)  # noqa: E731
    assert best_hold_clearance(goal, [], links, lo, hi, rng()) == np.inf               # reachable, nothing in the way
    assert best_hold_clearance(np.array([900.0, 0.0, 0.0]), [], links, lo, hi, rng()) == -np.inf   # out of reach
    # an obstacle sitting on the goal: every configuration's last link runs through it
    on_goal = [(tip[None, :], 20.0)]
    assert best_hold_clearance(goal, on_goal, links, lo, hi, rng()) == pytest.approx(-20.0)
    # an obstacle sweeping the whole segment base -> goal at 1/2: the arm must bend around it,
    # and some configuration does (far less clearance than with a far obstacle)
    sweep = np.linspace(0.3, 0.6, 20)[:, None] * tip[None, :]
    around = best_hold_clearance(goal, [(sweep, 15.0)], links, lo, hi, rng())
    far = best_hold_clearance(goal, [(np.array([[-400.0, -300.0]]), 15.0)], links, lo, hi, rng())
    assert 0.0 < around < far


#: a 3-link chain whose last two joints' triangle is 3-4-5: links 80 and 60 reach the wrist (100, 0) of the
#: goal (150, 0, 0) with the elbow at (64, 48) (elbow +1: joint angles 36.87, -90, 53.13 deg) or (64, -48);
#: no joint is sampled (s - 3 = 0), so each case has exactly these two configurations
_LINKS3 = np.array([80.0, 60.0, 50.0])
_GOAL3 = np.array([150.0, 0.0, 0.0])
_OPEN = np.full(3, -np.pi), np.full(3, np.pi)


@pytest.mark.parametrize("positions, expected", [
    # on the upper elbow: the lower configuration keeps 60 mm (to the link (64, -48)-(100, 0) and the last link)
    ([[64.0, 48.0]], 55.0),
    # on the upper elbow, then on the lower one during the hold: no configuration clears both moments
    ([[64.0, 48.0], [64.0, -48.0]], -5.0),
    # on the lower configuration's first link: the upper one is 38.4 mm away (from its first link)
    ([[32.0, -24.0]], 33.4),
    # 10 mm beside the last link, which both configurations share (wrist (100, 0) to goal (150, 0))
    ([[125.0, 10.0]], 5.0),
])
def test_best_hold_clearance_of_a_three_link_arm_by_hand(positions, expected):
    """Both elbow solutions, every link, and the worst moment of the hold count (hand-computed distances)."""
    from lce_ctrl.compare.holdable import best_hold_clearance

    best = best_hold_clearance(_GOAL3, [(np.array(positions), 5.0)], _LINKS3, *_OPEN, np.random.default_rng(0), 10)
    assert best == pytest.approx(expected, abs=1e-9)


def test_best_hold_clearance_keeps_only_configurations_within_the_joint_limits():
    """Joint 1 at most 0 leaves only the lower elbow (-36.87 deg), which the obstacle sits on; without the
    limit the upper one would keep 55 mm."""
    from lce_ctrl.compare.holdable import best_hold_clearance

    lo, hi = np.full(3, -np.pi), np.array([0.0, np.pi, np.pi])
    obstacle = (np.array([[64.0, -48.0]]), 5.0)
    best = best_hold_clearance(_GOAL3, [obstacle], _LINKS3, lo, hi, np.random.default_rng(0), 10)
    assert best == pytest.approx(-5.0, abs=1e-9)


@pytest.mark.parametrize("pinned_first_link", [False, True])
@pytest.mark.parametrize("last_joint, expected", [
    # only the upper elbow's last joint (143.13 deg) is over 90 deg: the obstacle is on that elbow
    ((np.pi / 2, np.pi), -5.0),
    # only the lower one's (36.87 deg) is under: it keeps 36 mm from the obstacle, to its last link
    ((0.0, np.pi / 2), 31.0),
])
def test_best_hold_clearance_the_last_joint_turns_the_wrist_link_to_the_goals_attitude(pinned_first_link,
                                                                                        last_joint, expected):
    """The goal faces +y (pi / 2) from the wrist (100, 0): the last joint is pi / 2 minus the heading of the
    link elbow -> wrist (-53.13 deg upper, 53.13 deg lower), and its limits pick the configuration.  Also with a
    first link of 40 mm pinned at 0 before the chain (the sampled joints' branch), all moved 40 mm along x."""
    from lce_ctrl.compare.holdable import best_hold_clearance

    shift = 40.0 if pinned_first_link else 0.0
    links = np.r_[[shift] if pinned_first_link else [], _LINKS3]
    lo, hi = np.full(len(links), -np.pi), np.full(len(links), np.pi)
    lo[-1], hi[-1] = last_joint
    if pinned_first_link:
        lo[0] = hi[0] = 0.0
    goal = np.array([100.0 + shift, 50.0, np.pi / 2])
    obstacle = (np.array([[64.0 + shift, 48.0]]), 5.0)
    best = best_hold_clearance(goal, [obstacle], links, lo, hi, np.random.default_rng(0), 10)
    assert best == pytest.approx(expected, abs=1e-9)


def test_best_hold_clearance_wraps_joint_angles_into_the_limits():
    """The goal mirrored to (-150, 0) facing pi: the elbow +1 solution's joints are 216.87, -90, 53.13 deg
    and the other's 143.13, -270, 306.87 deg, i.e. -143.13 and 90, -53.13: all within +-pi once wrapped."""
    from lce_ctrl.compare.holdable import best_hold_clearance

    goal = np.array([-150.0, 0.0, np.pi])
    assert best_hold_clearance(goal, [], _LINKS3, *_OPEN, np.random.default_rng(0), 10) == np.inf
    # on the elbow at (-64, -48) (the +1 solution): the other, elbow at (-64, 48), keeps 55 mm as above
    obstacle = (np.array([[-64.0, -48.0]]), 5.0)
    best = best_hold_clearance(goal, [obstacle], _LINKS3, *_OPEN, np.random.default_rng(0), 10)
    assert best == pytest.approx(55.0, abs=1e-9)


def test_best_hold_clearance_a_wrist_nearer_than_the_two_links_difference_is_out_of_reach():
    """Links 80 and 60 cannot fold to reach a wrist 10 mm from their base (closer than 80 - 60)."""
    from lce_ctrl.compare.holdable import best_hold_clearance

    goal = np.array([60.0, 0.0, 0.0])  # wrist (10, 0)
    assert best_hold_clearance(goal, [], _LINKS3, *_OPEN, np.random.default_rng(0), 10) == -np.inf


@pytest.mark.parametrize("first_links, first_joints, base", [
    ([40.0], [0.0], (40.0, 0.0)),
    # joint angles are relative: pi / 2 then -pi / 2 is up 40 mm, then along x 40 mm
    ([40.0, 40.0], [np.pi / 2, -np.pi / 2], (40.0, 40.0)),
])
def test_best_hold_clearance_places_the_sampled_joints_along_their_links(first_links, first_joints, base):
    """Chains whose sampled joints are pinned by their limits: their links put the 3-4-5 triangle's base at
    ``base``, so the obstacle on its upper elbow (base + (64, 48)) leaves the lower configuration 55 mm."""
    from lce_ctrl.compare.holdable import best_hold_clearance

    links = np.r_[first_links, _LINKS3]
    lo, hi = np.r_[first_joints, _OPEN[0]], np.r_[first_joints, _OPEN[1]]
    bx, by = base
    goal = np.array([bx + 150.0, by, 0.0])
    best = best_hold_clearance(goal, [(np.array([[bx + 64.0, by + 48.0]]), 5.0)], links, lo, hi,
                               np.random.default_rng(0), 10)
    assert best == pytest.approx(55.0, abs=1e-9)


def test_best_hold_clearance_refuses_a_chain_of_two_links():
    from lce_ctrl.compare.holdable import best_hold_clearance

    with pytest.raises(ValueError, match="at least 3 links"):
        best_hold_clearance(np.array([100.0, 0.0, 0.0]), [], np.array([60.0, 50.0]), np.full(2, -np.pi),
                            np.full(2, np.pi), np.random.default_rng(0), 10)


@pytest.mark.parametrize("goal", [(190.0, 0.0, 0.0), (70.0, 0.0, 0.0)])
def test_best_hold_clearance_a_wrist_at_the_edge_of_the_two_links_reach_is_reachable(goal):
    """Wrist (140, 0) = l1 + l2 (stretched) and (20, 0) = l1 - l2 (folded back): both reachable, the
    law of cosines gives cos = 1 exactly (a strict bound made the stretched arm "unreachable", -inf)."""
    from lce_ctrl.compare.holdable import best_hold_clearance

    assert best_hold_clearance(np.array(goal), [], _LINKS3, *_OPEN, np.random.default_rng(0), 10) == np.inf


@pytest.mark.parametrize("first", [[], [40.0]])
def test_hold_configurations_returns_relative_joint_angles_that_reach_the_goal(first):
    """tools/posture_probe.py uses the angles themselves: relative joint angles (36.87, -90, 53.13 deg)
    and (-36.87, 90, -53.13 deg) for the 3-4-5 triangle (not the link headings 36.87, -53.13, 0), after a
    pinned first joint at 0 when there is one; forward kinematics puts each EE on the goal at phi = 0."""
    from lce_ctrl.compare.holdable import hold_configurations

    links = np.r_[first, _LINKS3]
    lo, hi = np.full(len(links), -np.pi), np.full(len(links), np.pi)
    if first:
        lo[0] = hi[0] = 0.0
    goal = np.array([150.0 + sum(first), 0.0, 0.0])
    q, clear = hold_configurations(goal, [], links, lo, hi, np.random.default_rng(0), 1)  # one per elbow
    a = np.degrees(np.arctan2(48.0, 64.0))  # 36.87 deg
    expected = [list(first and [0.0]) + [a, -90.0, 90.0 - a], list(first and [0.0]) + [-a, 90.0, a - 90.0]]
    assert sorted(map(tuple, np.round(np.degrees(q), 9))) == sorted(map(tuple, np.round(expected, 9)))
    assert np.all(clear == np.inf)
    for row in q:
        assert joint_positions(links, row)[-1] == pytest.approx(goal[:2], abs=1e-9)
        assert row.sum() == pytest.approx(0.0, abs=1e-12)


def test_random_scenes_with_joint_limits_have_a_holdable_goal(cfg):
    from lce_ctrl.compare.holdable import best_hold_clearance
    from lce_ctrl.compare.random_suite import DURATION_S, HOLD_CLEARANCE_MM, SAMPLE_DT

    for i in range(6):
        sc = random_scene(0, i, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad)
        ts = np.arange(0.0, DURATION_S + 1e-9, SAMPLE_DT)
        ts = ts[ts >= max(w[0] for w in sc.object.waypoints)]
        obs = [(np.array([o.trajectory.at(t)[:2] for t in ts]), o.radius_mm) for o in sc.obstacles]
        best = best_hold_clearance(np.asarray(sc.object.at(DURATION_S)[:3]), obs, np.array(cfg.link_lengths_mm),
                                   np.array(cfg.joint_min_rad), np.array(cfg.joint_max_rad),
                                   np.random.default_rng(1), samples=20000)
        assert best >= 0.5 * HOLD_CLEARANCE_MM, (i, best)
        assert "goal hold clearance" in sc.description


def test_claim_evidence_says_never_not_never_s():
    from lce_ctrl.sim.metrics import format_seconds

    assert format_seconds(None) == "never" and format_seconds(float("inf")) == "never"
    assert format_seconds(1.5) == "1.50 s" and format_seconds(0.02 * 70) == "1.40 s"


def _bench(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lce_ctrl.cli.bench", *argv], capture_output=True, text=True,
                          timeout=120)


def _two_slot_config(tmp_path):
    """The default controller with 2 obstacle slots (fig11 has 4 obstacles, the random scenes up to 4)."""
    import re

    from lce_ctrl.config.controller import default_controller_path

    text = open(default_controller_path()).read()
    text = re.sub(r"(?m)^max_obstacles\s*=\s*4", "max_obstacles = 2", text)
    text = re.sub(r"(?m)^gains\s*=\s*\[[^\]]*\]", "gains = [38.0, 74.0]", text)
    path = tmp_path / "two_slots.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("experiment, needle", [("fig11", "obstacles"), ("random", "control.max_obstacles"),
                                                ("all", "obstacles")])
def test_compare_config_that_does_not_fit_is_one_line_before_anything_runs(tmp_path, experiment, needle):
    cfg = _two_slot_config(tmp_path)
    out = tmp_path / "out"
    r = _bench("compare", experiment, "--config", str(cfg), "--out", str(out), "--quiet")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert needle in r.stderr and ("at least 4" in r.stderr or "at most 2" in r.stderr)
    assert not out.exists()          # nothing ran, no run folder


def test_compare_random_refuses_an_arm_that_cannot_reach_its_objects(tmp_path):
    import re

    from lce_ctrl.config.controller import default_controller_path

    text = re.sub(r"(?m)^link_lengths_mm\s*=\s*\[[^\]]*\]", "link_lengths_mm = [28.0, 28.0, 28.0, 28.0, 28.0, 28.0, 28.0]",
                  open(default_controller_path()).read())
    cfg = tmp_path / "short_arm.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    r = _bench("compare", "random", "--seeds", "2", "--config", str(cfg), "--out", str(out), "--quiet")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "robot.link_lengths_mm" in r.stderr and "196 mm" in r.stderr and "200 to 480 mm" in r.stderr, r.stderr
    assert not out.exists()


def test_compare_random_takes_an_arm_that_reaches_part_of_its_object_ring(cfg):
    """A 420 mm arm reaches most of the 200..480 mm ring (6 of the first 8 scenes of seed 0 have a
    holdable goal): it was refused with 'every scene would fail'."""
    from lce_ctrl.compare.random_suite import OBJECT_RING_MM, check_config_fits

    short = cfg.with_overrides(link_lengths_mm=(60.0,) * cfg.n_joints, source="short.toml")
    assert OBJECT_RING_MM[0] < sum(short.link_lengths_mm) < OBJECT_RING_MM[1]
    check_config_fits(short)


def test_compare_bad_config_file_leaves_no_run_folder(tmp_path):
    out = tmp_path / "out"
    r = _bench("compare", "fig10", "--config", str(tmp_path / "missing.toml"), "--out", str(out), "--quiet")
    assert r.returncode == 2 and "missing.toml" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


def test_compare_all_checks_the_results_page_before_running(tmp_path):
    out = tmp_path / "out"
    r = _bench("compare", "all", "--results", str(tmp_path), "--out", str(out), "--quiet")
    assert r.returncode == 2 and "--results" in r.stderr and "folder" in r.stderr and "Traceback" not in r.stderr
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = _bench("compare", "all", "--results", str(blocker / "results.md"), "--out", str(out), "--quiet")
    assert r.returncode == 2 and "--results" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


def _ctrl_c_at_scene(monkeypatch, index: int) -> None:
    """Make scene ``index`` of the suite raise KeyboardInterrupt (Ctrl-C while it runs); the others run."""
    from lce_ctrl.compare import random_suite

    real = random_suite._run_scene

    def ctrl_c(job):
        if job[1] == index:
            raise KeyboardInterrupt
        return real(job)

    monkeypatch.setattr(random_suite, "_run_scene", ctrl_c)


def test_an_interrupted_suite_writes_the_scenes_that_finished(tmp_path, monkeypatch):
    _ctrl_c_at_scene(monkeypatch, 2)
    try:
        doc = run_random(5, seed=0, methods=("lce",), out=tmp_path, workers=1, progress=False, explain=("lce",))
    except KeyboardInterrupt:
        pytest.fail("the interrupt threw away the scenes that had finished")
    assert doc["aborted"] == "interrupted after 2 of 5 scenes" and doc["scenes_done"] == 2
    saved = json.loads((tmp_path / "comparison.json").read_text())
    assert [s["index"] for s in saved["scenes"]] == [0, 1] and saved["summary"]["lce"]["scenes"] == 2
    md = (tmp_path / "comparison.md").read_text()
    assert "Incomplete: interrupted after 2 of 5 scenes" in md and "of the 2 scenes have an obstacle" in md
    assert "of 2 scenes" in (tmp_path / "failures-lce.md").read_text()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_an_interrupt_swallowed_inside_a_scene_still_stops_the_suite(tmp_path, monkeypatch, sig):
    """CasADi drops a KeyboardInterrupt now and then (lce_ctrl/interrupts.py); with --workers 1 the
    scenes run in this process, so the dropped SIGTERM or Ctrl-C ran the suite to its end with exit 0."""

    from lce_ctrl.compare import random_suite

    real = random_suite._run_scene

    def swallowed_at_scene_1(job):
        if job[1] == 1:
            try:
                os.kill(os.getpid(), sig)
            except KeyboardInterrupt:
                pass  # what CasADi's call does now and then
        return real(job)

    monkeypatch.setattr(random_suite, "_run_scene", swallowed_at_scene_1)
    doc = run_random(4, seed=0, methods=("none",), out=tmp_path, workers=1, progress=False)
    assert doc["aborted"] == "interrupted after 1 of 4 scenes" and doc["scenes_done"] == 1


def _process_group(pgid: int) -> list[int]:
    """PIDs in process group ``pgid``, from /proc (what ``pgrep -g`` prints, without needing procps)."""
    pids = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[2]) == pgid:
                pids.append(int(d))
    return pids


def test_ctrl_c_during_the_suite_keeps_the_finished_scenes_and_leaves_no_worker(tmp_path):
    import os
    import re
    import threading
    import time

    out = tmp_path / "rnd"
    p = subprocess.Popen([sys.executable, "-m", "lce_ctrl.cli.bench", "compare", "random", "--seeds", "40",
                          "--workers", "2", "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    err: list[str] = [""]
    seen: list[int] = []

    def watch():   # the progress bar says how many scenes are done
        buf = ""
        while True:
            c = p.stderr.read(1)
            if not c:
                return
            buf += c
            seen[:] = [int(n) for n in re.findall(r"\| (\d+)/40", buf)] or [0]
            err[:] = [buf]

    reader = threading.Thread(target=watch, daemon=True)
    reader.start()
    t0 = time.monotonic()
    while (not seen or max(seen) < 2) and time.monotonic() - t0 < 90 and p.poll() is None:
        time.sleep(0.1)
    group = _process_group(p.pid)
    assert len(group) == 3, (group, err)   # the CLI and its two workers
    os.killpg(p.pid, signal.SIGINT)        # Ctrl-C in a terminal: the whole foreground group
    p.wait(timeout=60)
    reader.join(10)
    stdout = p.stdout.read()
    assert p.returncode == 130, err
    time.sleep(1.0)
    left = _process_group(p.pid)
    assert left == [], left
    doc = json.loads((out / "comparison.json").read_text())
    assert doc["aborted"].startswith("interrupted after") and 2 <= doc["scenes_done"] < 40
    assert len(doc["scenes"]) == doc["scenes_done"] and "Traceback" not in err[0]
    assert "the finished scenes are in" in err[0] and "LCE: success" in stdout


def test_fig8_claims_say_never_for_an_attitude_that_never_converges():
    from types import SimpleNamespace

    from lce_ctrl.compare.experiments import PAPER_FIG8_T, fig8_claims

    row = dict(t_converge_position_s=2.0, t_converge_attitude_s=None, peak_joint_accel_rad_s2=1.0,
               max_joint_accel_rad_s2=1.0, path_length_mm=100.0, first_step_dx=[0.0, 0.0, 0.0])
    runs = {k: SimpleNamespace(row=dict(row), label=k) for k in PAPER_FIG8_T}
    claims = {c["claim"]: c for c in fig8_claims(runs)}
    own = claims["the proposed attitude converges within 7.4 s"]
    assert own["verdict"] == "contradicts" and own["evidence"] == "never"
    others = claims["the other five attitudes do not converge within 14 s"]
    assert "inf" not in others["evidence"] and others["evidence"].count("never") == 5


def _fig9_runs(lrcm_converged: bool):
    from types import SimpleNamespace

    def row(converged, path, err):
        return dict(converged=converged, path_length_mm=path, final_position_error_mm=err, path_deviation_mm=50.0,
                    max_joint_accel_rad_s2=10.0, t_converge_attitude_s=1.0 if converged else None, collisions=0,
                    min_clearance_mm=10.0)

    return {"lce": SimpleNamespace(label="LCE", row=row(True, 590.0, 0.5)),
            "lrcm": SimpleNamespace(label="LRCM", row=row(lrcm_converged, 340.0, 0.5 if lrcm_converged else 120.0)),
            "apf": SimpleNamespace(label="APF", row=row(True, 500.0, 0.5))}


def test_a_path_that_stops_short_of_the_object_does_not_decide_the_path_length_claim():
    from lce_ctrl.compare.experiments import fig9_claims

    claim = "the LCE path is shorter than LRCM's"
    stuck = {c["claim"]: c for c in fig9_claims(_fig9_runs(lrcm_converged=False))}[claim]
    assert stuck["verdict"] == "not testable" and "LRCM never reaches the object (stops 120 mm from it)" in stuck["evidence"]
    both = {c["claim"]: c for c in fig9_claims(_fig9_runs(lrcm_converged=True))}[claim]
    assert both["verdict"] == "contradicts" and both["evidence"] == "LCE 590 mm, LRCM 340 mm"


def test_results_summary_counts_untestable_claims_apart():
    from lce_ctrl.compare.experiments import fig9_claims
    from lce_ctrl.compare.results import page

    doc = {"paper": "Fig 9", "paper_reports": "-", "rows": [], "notes": [],
           "claims": fig9_claims(_fig9_runs(lrcm_converged=False))}
    rnd = {"seeds": 1, "seed": 0, "summary": {}, "failures": {}, "scenes": [], "markdown": "# x\n\n"}
    text = page({"fig9": doc}, rnd, Path("runs/compare"), 1.0)
    # issue 6's own zero-collision bar is not the paper's claim: counted apart (it made 5 of 11 "confirmed")
    paper = [c["verdict"] for c in doc["claims"] if "(issue 6's bar)" not in c["claim"]]
    bar = [c["verdict"] for c in doc["claims"] if "(issue 6's bar)" in c["claim"]]
    assert bar == ["confirms"] and len(paper) == len(doc["claims"]) - 1
    assert (f"{paper.count('confirms')} of the paper's claims confirmed, {paper.count('contradicts')} "
            f"contradicted, 1 not testable") in text
    assert "issue 6's zero-collision bar for LCE is met in 1 of the 1 experiments that have obstacles" in text


def test_overlay_curves_of_methods_that_coincide_stay_distinguishable(tmp_path, monkeypatch):
    """fig9's APF and LRCM stall at the same place: with one line style the later curve hid the first."""
    from types import SimpleNamespace

    from lce_ctrl.compare import plots

    figs = []
    monkeypatch.setattr(plots.plt, "close", figs.append)
    err = np.c_[np.linspace(100, 50, 20), np.zeros(20), np.linspace(0.5, 0.1, 20)]
    rec = SimpleNamespace(t=list(np.arange(20) * 0.02), output=lambda name: err, object_pose=[[0.0, 0.0, 0.0]] * 20)
    runs = [SimpleNamespace(label=f"m{i}", result=SimpleNamespace(recorder=rec, metrics={})) for i in range(6)]
    plots.plot_errors(runs, tmp_path / "e.png", "same curves")
    assert len(figs[0].axes) == 4  # position and attitude, linear and log
    for ax in figs[0].axes:
        looks = [(ln.get_linestyle(), ln.get_linewidth(), ln.get_color()) for ln in ax.get_lines()
                 if ln.get_label().startswith("m")]
        assert len(looks) == 6 and len({(s, w) for s, w, _ in looks}) == 6, looks


def test_error_overlay_marks_each_convergence_time_on_the_log_axes(tmp_path, monkeypatch):
    """The right-hand panels put a dot at (t_converge, tolerance) for each method that converged,
    in its colour, and none for a method that never did."""
    from types import SimpleNamespace

    from lce_ctrl.compare import plots

    figs = []
    monkeypatch.setattr(plots.plt, "close", figs.append)
    err = np.c_[np.geomspace(100, 0.1, 50), np.zeros(50), np.geomspace(0.5, 1e-4, 50)]
    # the object moves from step 30 on: shaded on all four axes, the first shade labelled
    rec = SimpleNamespace(t=list(np.arange(50) * 0.02), output=lambda name: err,
                          object_pose=[[0.0, 0.0, 0.0]] * 30 + [[float(k), 0.0, 0.0] for k in range(1, 21)])
    done = {"t_converge_position_s": 0.62, "t_converge_attitude_s": 0.84}
    never = {"t_converge_position_s": None, "t_converge_attitude_s": None}
    runs = [SimpleNamespace(label="fast", result=SimpleNamespace(recorder=rec, metrics=done)),
            SimpleNamespace(label="stuck", result=SimpleNamespace(recorder=rec, metrics=never))]
    plots.plot_errors(runs, tmp_path / "e.png", "dots")
    assert (tmp_path / "e.png").stat().st_size > 0
    log_axes = [ax for ax in figs[0].axes if ax.get_yscale() == "log"]
    assert len(log_axes) == 2
    for ax, (tc, tol) in zip(log_axes, [(0.62, 4.0), (0.84, 0.02)]):
        dots = [ln for ln in ax.get_lines() if ln.get_marker() == "o"]
        assert [(list(d.get_xdata()), list(d.get_ydata()), d.get_color()) for d in dots] == [([tc], [tol], "C0")]
    assert all(ax.collections for ax in figs[0].axes) and len(figs[0].axes) == 4  # each axis has its shade
    assert [c.get_label() for ax in figs[0].axes for c in ax.collections].count("object moving") == 1


def test_ctrl_c_before_the_first_scene_finishes_is_exit_130_not_a_traceback(tmp_path, monkeypatch, capsys):
    from lce_ctrl.cli.bench import main
    from lce_ctrl.compare import random_suite

    def ctrl_c(job):
        raise KeyboardInterrupt

    monkeypatch.setattr(random_suite, "_run_scene", ctrl_c)
    assert main(["compare", "random", "--seeds", "3", "--workers", "1", "--out", str(tmp_path), "--quiet"]) == 130
    out, err = capsys.readouterr()
    assert "interrupted after 0 of 3 scenes" in err and "LCE: success -" in out
    assert json.loads((tmp_path / "comparison.json").read_text())["scenes"] == []


@pytest.mark.parametrize("where", ["before the suite", "before a scene finished"])
def test_ctrl_c_with_no_scene_finished_leaves_no_folder_it_made(tmp_path, monkeypatch, capsys, where):
    """A Ctrl-C before the suite's handler (its law being built, its pool starting) left the folder it
    had made, empty; one before the first scene finished left a table of no scenes in a new folder."""
    from lce_ctrl.cli.bench import main
    from lce_ctrl.compare import random_suite

    def ctrl_c(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(random_suite, "run_random" if where == "before the suite" else "_run_scene", ctrl_c)
    out = tmp_path / "new" / "r"
    assert main(["compare", "random", "--seeds", "3", "--workers", "1", "--out", str(out), "--quiet"]) == 130
    err = capsys.readouterr().err
    assert not (tmp_path / "new").exists(), list(tmp_path.rglob("*"))
    assert ("lce-bench: interrupted" in err if where == "before the suite" else
            "interrupted after 0 of 3 scenes" in err and "nothing written" in err), err


def test_a_scene_that_raises_leaves_the_callers_signal_handlers(monkeypatch):

    from lce_ctrl.compare import random_suite

    def broken(job):
        raise RuntimeError("a broken scene")

    monkeypatch.setattr(random_suite, "_run_scene", broken)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    with pytest.raises(RuntimeError, match="broken scene"):
        run_random(2, methods=("none",), workers=1, progress=False)
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_fig12_tracking_claim_looks_at_the_object_while_it_moves():
    from types import SimpleNamespace

    from lce_ctrl.compare.experiments import fig12_claims

    def runs(moving_mm):
        row = dict(tracked=True, max_position_error_after_stop_mm=0.1, max_tracking_error_while_moving_mm=moving_mm,
                   tracking_bound_mm=4.0, collisions=0, min_clearance_mm=8.0)
        return {"lce": SimpleNamespace(label="LCE", row=row), "apf": SimpleNamespace(label="APF", row=dict(row))}

    claim = "LCE tracks the moving object without collision"
    lags = {c["claim"]: c for c in fig12_claims(runs(30.0))}[claim]   # settles after the stop, lags 30 mm before
    assert lags["verdict"] == "contradicts" and "error while the object moves 30.00 mm" in lags["evidence"]
    follows = {c["claim"]: c for c in fig12_claims(runs(0.8))}[claim]
    assert follows["verdict"] == "confirms"


def test_results_page_names_the_command_that_made_it_and_its_notes_only_for_their_suite():
    """A 10-scene page said it came from the default 200-scene command and carried that suite's notes."""
    import argparse

    from lce_ctrl.compare.cli import _command_line
    from lce_ctrl.compare.results import DEFAULT_COMMAND, page

    args = argparse.Namespace(config=None, seeds=10, seed=0, results="res.md")
    cmd = _command_line(args, Path("runs/compare"))
    assert cmd == "lce-bench compare all --out runs/compare --seeds 10 --results res.md"
    rnd = {"seeds": 10, "seed": 0, "summary": {}, "failures": {}, "scenes": [], "markdown": "# x\n\n"}
    text = page({}, rnd, Path("runs/compare"), 1.0, cmd)
    assert f"Generated by `{cmd}`" in text and "What moved the success rate" not in text
    text = page({}, dict(rnd, seeds=200), Path("runs/compare"), 1.0)
    assert f"Generated by `{DEFAULT_COMMAND}`" in text and "What moved the success rate" in text
    assert "What moved the success rate" not in page({}, dict(rnd, seeds=200), Path("x"), 1.0, cmd, "mine.toml")
    full = argparse.Namespace(config=None, seeds=200, seed=0, results="docs/results.md")
    assert _command_line(full, Path("runs/compare")) == DEFAULT_COMMAND


def test_a_robot_the_fig8_tuning_refuses_is_one_line_before_any_folder(tmp_path, capsys):
    """The tuning's ConfigError came after the output folder was made, which was left empty."""
    import re

    from lce_ctrl.cli.bench import main
    from lce_ctrl.config import default_controller_path

    text = re.sub(r"^link_lengths_mm = .*$", "link_lengths_mm = [40.0, 30.0, 30.0, 30.0, 30.0, 30.0, 20.0]",
                  Path(default_controller_path()).read_text(), flags=re.M)
    cfg = tmp_path / "short.toml"
    cfg.write_text(text)
    out = tmp_path / "cmp8"
    assert main(["compare", "fig8", "--config", str(cfg), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "not the same sign on x" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_a_second_ctrl_c_while_the_suite_stops_does_not_lose_the_finished_scenes(tmp_path, monkeypatch):
    """The handlers were set to ignore only after the progress bar closed: a second Ctrl-C in that close
    (tqdm takes a lock and writes) raised out of run_random, and the finished scenes were never written."""
    import threading

    from lce_ctrl.compare import random_suite

    real = random_suite._run_scene

    def ctrl_c_at_scene_1(job):
        if job[1] == 1:
            raise KeyboardInterrupt
        return real(job)

    class Bar:
        def __init__(self, *args, **kwargs):
            pass

        def update(self, n):
            pass

        def close(self):
            signal.pthread_kill(threading.get_ident(), signal.SIGINT)  # the second Ctrl-C

    monkeypatch.setattr(random_suite, "_run_scene", ctrl_c_at_scene_1)
    monkeypatch.setattr(random_suite, "tqdm", Bar)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    try:
        doc = run_random(3, seed=0, methods=("none",), out=tmp_path, workers=1, progress=False)
    except KeyboardInterrupt:
        pytest.fail("the second Ctrl-C threw away the scene that had finished")
    assert doc["aborted"] == "interrupted after 1 of 3 scenes"
    assert [s["index"] for s in json.loads((tmp_path / "comparison.json").read_text())["scenes"]] == [0]
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def _earlier_suite(out: Path) -> dict[str, bytes]:
    """A folder holding an earlier (complete) random suite's files, and a file of the user's."""
    files = {"comparison.json": b'{"scenes_done": 200}\n', "comparison.md": b"# 200 scenes\n",
             "failures-lce.md": b"# lce\n", "suite.png": b"png", "failures-lce/scene-007.png": b"png7",
             "notes.txt": b"mine"}
    for name, data in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    return files


def _folder_bytes(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in out.rglob("*") if p.is_file()}


@pytest.mark.parametrize("fault", ["ctrl-c", "a scene raises"])
def test_a_suite_that_finishes_no_scene_leaves_an_earlier_suites_results(tmp_path, monkeypatch, capsys, fault):
    """compare random --out DIR removed an earlier run's tables and pictures before its first scene:
    Ctrl-C at once (or a scene that raised) left DIR without them, and an empty table in their place."""
    from lce_ctrl.cli.bench import main
    from lce_ctrl.compare import random_suite

    def scene(job):
        raise KeyboardInterrupt if fault == "ctrl-c" else RuntimeError("a broken scene")

    monkeypatch.setattr(random_suite, "_run_scene", scene)
    before = _earlier_suite(tmp_path)
    argv = ["compare", "random", "--seeds", "3", "--workers", "1", "--out", str(tmp_path), "--quiet"]
    if fault == "ctrl-c":
        assert main(argv) == 130
        assert "no scene finished: the earlier results in" in capsys.readouterr().err
    else:
        with pytest.raises(RuntimeError, match="broken scene"):
            main(argv)
    assert _folder_bytes(tmp_path) == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_an_interrupted_suite_replaces_an_earlier_suites_files_with_the_finished_scenes(tmp_path, monkeypatch, capsys):
    from lce_ctrl.cli.bench import main

    _ctrl_c_at_scene(monkeypatch, 1)
    _earlier_suite(tmp_path)
    assert main(["compare", "random", "--seeds", "3", "--workers", "1", "--out", str(tmp_path), "--quiet"]) == 130
    assert "the finished scenes are in" in capsys.readouterr().err
    saved = json.loads((tmp_path / "comparison.json").read_text())
    assert saved["aborted"] == "interrupted after 1 of 3 scenes" and [s["index"] for s in saved["scenes"]] == [0]
    assert (tmp_path / "notes.txt").read_bytes() == b"mine" and not (tmp_path / "failures-lce" / "scene-007.png").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_an_earlier_suite_file_that_cannot_be_replaced_is_found_before_the_suite(tmp_path, monkeypatch, capsys):
    from lce_ctrl.cli.bench import main
    from lce_ctrl.compare import random_suite

    monkeypatch.setattr(random_suite, "_run_scene", lambda job: pytest.fail("the suite ran"))
    (tmp_path / "comparison.md").mkdir()  # not a file: cannot be replaced by one
    assert main(["compare", "random", "--seeds", "3", "--workers", "1", "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("lce-bench: error:") and len(err.splitlines()) == 1, err
    assert "earlier compare files can be replaced (comparison.md: a folder, not a file)" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["comparison.md"]


def test_compare_all_interrupted_before_a_scene_leaves_an_earlier_suite_in_its_random_folder(tmp_path, monkeypatch,
                                                                                               capsys):
    """compare all ran its suite straight into OUT/random (compare random writes aside): Ctrl-C before the
    first scene finished deleted the earlier suite's tables and pictures there and left an empty table."""
    from lce_ctrl.cli.bench import main
    from lce_ctrl.compare import random_suite, results

    def experiment(name, out, **k):
        (out / "comparison.json").write_text("{}")
        return {}

    def scene(job):
        raise KeyboardInterrupt

    monkeypatch.setattr(results, "run_experiment", experiment)
    monkeypatch.setattr(random_suite, "_run_scene", scene)
    (tmp_path / "random").mkdir()
    before = _earlier_suite(tmp_path / "random")
    assert main(["compare", "all", "--seeds", "3", "--workers", "1", "--out", str(tmp_path), "--quiet"]) == 130
    assert "the earlier suite in" in capsys.readouterr().err
    assert _folder_bytes(tmp_path / "random") == before
    assert not [p for p in (tmp_path / "random").iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize("argv, needle", [
    (["--methods", "lce,apff"], "apff"),
    (["--methods", " , "], "at least one of"),
    (["--methods", "none", "--explain", "lce"], "one of the methods run"),
    (["--methods", "lce", "--scene", "3"], "not with --scene"),
])
def test_compare_random_methods_option_refuses_bad_lists_in_one_line(argv, needle, tmp_path):
    out = tmp_path / "never"
    r = _bench("compare", "random", "--seeds", "2", "--out", str(out), "--quiet", *argv)
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not out.exists()


def test_compare_methods_option_is_only_for_random(tmp_path):
    r = _bench("compare", "fig8", "--methods", "lce", "--out", str(tmp_path / "x"), "--quiet")
    assert r.returncode == 2 and "--methods" in r.stderr and "only with random" in r.stderr, r.stderr


def test_compare_random_runs_only_the_methods_asked_in_the_suites_order(tmp_path):
    """--methods none,lce: two rows (the table's order, not the list's), each scene has just those two, and
    LCE's failures are still explained by default; without lce in the list nothing is explained."""
    out = tmp_path / "two"
    r = _bench("compare", "random", "--seeds", "2", "--workers", "1", "--methods", "none,lce", "--out", str(out),
               "--quiet")
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "comparison.json").read_text())
    assert list(doc["methods"]) == ["lce", "none"] and list(doc["summary"]) == ["lce", "none"]
    assert all(set(s["methods"]) == {"lce", "none"} for s in doc["scenes"])
    assert "| LCE |" in (out / "comparison.md").read_text() and "| APF |" not in (out / "comparison.md").read_text()
    assert set(doc["failures"]) <= {"lce"}
    args = argparse.Namespace(experiment="random", seeds=None, seed=None, workers=None, scene=None,
                                  explain=None, methods="apf", results=None)
    cli._check_options(args)
    assert args.methods == ("apf",) and args.explain == ""


@pytest.mark.parametrize("explain, methods, needle", [
    ("lcee", None, "did you mean 'lce'"),
    ("apf", "lce", "one of the methods run (--methods lce)"),
    ("lce, apf", "lce", "'apf'"),
])
def test_explain_is_checked_with_the_other_options(explain, methods, needle):
    """A bad --explain is refused by the option check, with the others, before any law is built."""
    from lce_ctrl.config import ConfigError

    args = argparse.Namespace(experiment="random", seeds=None, seed=None, workers=None, scene=None,
                              explain=explain, methods=methods, results=None)
    with pytest.raises(ConfigError) as err:
        cli._check_options(args)
    assert needle in str(err.value) and "--explain" in str(err.value)


def test_closest_approach_is_the_step_of_the_smallest_clearance():
    from types import SimpleNamespace

    from lce_ctrl.compare.plots import closest_approach

    assert closest_approach(SimpleNamespace(clearance=[[5.0, 9.0], [3.0, 40.0], [4.0, 2.5], [7.0]])) == (2, 2.5)
    assert closest_approach(SimpleNamespace(clearance=[[], []])) is None  # no obstacle: nothing to draw
    assert closest_approach(SimpleNamespace(clearance=[])) is None
