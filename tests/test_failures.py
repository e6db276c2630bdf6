"""Failure classification of the randomized suite: hand cases, and a small run end to end."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lce_ctrl.compare import failures
from lce_ctrl.compare.random_suite import run_random
from lce_ctrl.sim.geometry import winding_number

STRAIGHT = np.array([[0.0, 0.0], [100.0, 0.0], [200.0, 0.0]])
# base -> up -> right -> down: with the chord back to the base it closes a square around (50, 50)
HOOK = np.array([[0.0, 0.0], [0.0, 100.0], [100.0, 100.0], [100.0, 0.0]])


def test_winding_number_counts_turns_with_sign():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert winding_number(square, np.array([0.5, 0.5])) == 1
    assert winding_number(square[::-1], np.array([0.5, 0.5])) == -1
    assert winding_number(square, np.array([2.0, 0.5])) == 0
    assert winding_number(HOOK, np.array([50.0, 50.0])) == -1  # clockwise loop
    assert winding_number(STRAIGHT, np.array([150.0, 10.0])) == 0  # a straight arm encloses nothing


def test_winding_number_rounds_a_sum_of_angles_just_short_of_a_turn():
    # a regular 11-gon around its centre: the 11 angles add up to one ULP less than 2 pi
    a = np.linspace(0.0, 2 * np.pi, 11, endpoint=False)
    poly = np.c_[np.cos(a), np.sin(a)]
    assert winding_number(poly, np.zeros(2)) == 1
    assert winding_number(poly[::-1], np.zeros(2)) == -1
    twice = np.vstack([poly, poly])  # the same loop walked twice
    assert winding_number(twice, np.zeros(2)) == 2



def test_contact_with_two_obstacles_near_is_a_squeeze():
    obstacles = [(np.array([150.0, 20.0]), 15.0), (np.array([150.0, -40.0]), 15.0)]  # clearances 5 and 25 mm
    assert failures.contact_kind(STRAIGHT, obstacles, 0, t_s=3.0) == ("squeeze", 2, False)
    far = [(np.array([150.0, 20.0]), 15.0), (np.array([150.0, -60.0]), 15.0)]  # 45 mm: not near
    assert failures.contact_kind(STRAIGHT, far, 0, t_s=3.0)[0] == "open"


def test_contact_inside_the_arm_loop_is_hooked_and_early_is_by_time():
    inside = [(np.array([50.0, 50.0]), 45.0)]  # 5 mm from three links, inside the loop
    assert failures.contact_kind(HOOK, inside, 0, t_s=3.0) == ("hooked", 1, True)
    one = [(np.array([150.0, 20.0]), 15.0)]
    assert failures.contact_kind(STRAIGHT, one, 0, t_s=0.5)[0] == "early"
    assert failures.contact_kind(STRAIGHT, one, 0, t_s=failures.EARLY_S)[0] == "open"


def test_joints_at_limit_uses_one_degree_band():
    lo, hi = [-math.pi / 2] * 3, [math.pi / 2] * 3
    theta = np.array([math.pi / 2 - math.radians(0.5), 0.0, -math.pi / 2 + math.radians(2.0)])
    assert failures.joints_at_limit(theta, lo, hi) == [1]


def test_the_four_pictures_cover_the_time_before_an_early_contact():
    # a contact at step 14 (0.28 s) drew three of its four pictures at t = 0
    assert failures.snapshot_steps(100, 45) == [55, 70, 85, 100]  # 0.9, 0.6, 0.3 s before and the contact
    assert failures.snapshot_steps(14, 45) == [0, 5, 9, 14]
    assert failures.snapshot_steps(300, 150) == [150, 200, 250, 300]  # a stall's last 3 s


def test_tally_counts_kinds_and_categories():
    cases = [{"kind": "collision", "category": "squeeze", "hooked": True, "t_s": 0.4},
             {"kind": "collision", "category": "open", "hooked": False, "t_s": 3.0},
             {"kind": "stall", "category": "joint limit", "t_s": 9.98}]
    t = failures.tally(cases)
    assert (t["failed"], t["collision"], t["stall"], t["hooked"], t["early"]) == (3, 2, 1, 1, 1)
    assert t["categories"] == {"collision: squeeze": 1, "collision: open": 1, "stall: joint limit": 1}
    assert failures.tally_text(t) == "2 collisions (squeeze 1, open 1) and 1 stall (joint limit 1)"
    assert failures.tally_text(failures.tally([])) == "none"


def test_random_run_explains_every_failed_scene(tmp_path):
    doc = run_random(5, seed=0, methods=("lce",), out=tmp_path, workers=1, progress=False, explain=("lce",))
    failed = [s for s in doc["scenes"] if not s["methods"]["lce"]["success"]]
    assert failed, "seed 0 scenes 0-4 include a failure (scene 4); choose other scenes if the law got better"
    cases = doc["failures"]["lce"]["cases"]
    assert [c["index"] for c in cases] == [s["index"] for s in failed]
    page = (tmp_path / "failures-lce.md").read_text()
    for s, c in zip(failed, cases):
        assert (c["kind"] == "collision") == (s["methods"]["lce"]["collisions"] > 0)
        assert c["category"] in (failures.COLLISION_KINDS if c["kind"] == "collision"
                                 else ("joint limit", "blocked", "slow"))
        assert (tmp_path / "failures-lce" / f"scene-{c['index']:03d}.png").stat().st_size > 10_000
        assert f"| {c['index']} | {c['kind']} |" in page
    ok = [s for s in doc["scenes"] if s["methods"]["lce"]["success"]]
    assert all("failure" not in s["methods"]["lce"] for s in ok)
    assert (tmp_path / "suite.png").stat().st_size > 20_000
    assert "![suite.png](suite.png)" in (tmp_path / "comparison.md").read_text()


def test_explain_needs_a_method_that_runs():
    with pytest.raises(KeyError, match="explain"):
        run_random(1, methods=("none",), explain=("lce",), progress=False)


def test_cli_rejects_an_unknown_explain_method_in_one_line():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "lce_ctrl.cli.bench", "compare", "random", "--seeds", "1",
                        "--explain", "lce,bogus"], capture_output=True, text=True)
    assert r.returncode == 2 and "bogus" in r.stderr and "Traceback" not in r.stderr


def test_replay_one_scene_matches_the_suite_and_draws_each_failure(tmp_path):
    from lce_ctrl.compare.replay import replay_scene

    suite = run_random(5, seed=0, methods=("lce", "none"), workers=1, progress=False)
    scene4 = suite["scenes"][4]["methods"]
    doc = replay_scene(4, seed=0, out=tmp_path, methods=("lce", "none"), progress=False)
    rows = {r["key"]: r for r in doc["rows"]}
    for key in ("lce", "none"):
        assert rows[key]["collisions"] == scene4[key]["collisions"]
        assert rows[key]["success"] == scene4[key]["success"]
        assert (key in doc["failures"]) == (not scene4[key]["success"])
        if key in doc["failures"]:
            assert (tmp_path / f"failure-{key}.png").stat().st_size > 10_000
    for name in ("errors.png", "paths.png", "joints.png", "comparison.md", "comparison.json"):
        assert (tmp_path / name).exists()
    assert "| LCE |" in (tmp_path / "comparison.md").read_text()


def test_cli_rejects_a_negative_scene_index_in_one_line():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "lce_ctrl.cli.bench", "compare", "random", "--scene", "-3"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--scene" in r.stderr and "Traceback" not in r.stderr


def test_results_page_paragraph_counts_from_the_run():
    from lce_ctrl.compare.results import failure_notes

    cases = [{"kind": "collision", "category": "squeeze", "hooked": True, "t_s": 0.5},
             {"kind": "stall", "category": "slow", "t_s": 9.98}]
    rnd = {"seeds": 4, "summary": {"lce": {}, "apf": {}},
           "failures": {"lce": {"tally": failures.tally(cases)}},
           "scenes": [{"methods": {"lce": {"success": False}, "apf": {"success": False}}},
                      {"methods": {"lce": {"success": False}, "apf": {"success": True}}},
                      {"methods": {"lce": {"success": True}, "apf": {"success": True}}},
                      {"methods": {"lce": {"success": True}, "apf": {"success": False}}}]}
    text = failure_notes(rnd)[0]
    assert "(2 of 4" in text and "1 collision (squeeze 1) and 1 stall (slow 1)" in text
    assert "1 scene fails for every method run (lce, apf)" in text and "would reach 75.0%" in text
    assert failure_notes({"seeds": 4, "failures": {}}) == []


def _stale_compare_files(folder):
    """What an earlier compare run (another scene, another --explain) left in a folder, and a user's file."""
    (folder / "failures-apf").mkdir(parents=True)
    for name in ("failure-apf.png", "failures-apf.md", "failures-apf/scene-007.png", "errors.png"):
        (folder / name).write_text("an earlier run")
    (folder / "notes.txt").write_text("mine")
    (folder / "comparison.json").write_text("{}")


@pytest.mark.parametrize("how", ["scene", "suite"])
def test_a_reused_out_folder_holds_only_the_new_runs_files(tmp_path, how):
    from lce_ctrl.compare.replay import replay_scene

    _stale_compare_files(tmp_path)
    if how == "scene":   # scene 0 of seed 0: every method succeeds, so no failure picture is new
        doc = replay_scene(0, seed=0, out=tmp_path, methods=("lce",), progress=False)
        assert "lce" not in doc["failures"]
    else:
        run_random(1, seed=0, methods=("lce",), out=tmp_path, workers=1, progress=False, explain=("lce",))
    for name in ("failure-apf.png", "failures-apf.md", "failures-apf/scene-007.png", "failures-apf"):
        assert not (tmp_path / name).exists(), name
    assert (tmp_path / "notes.txt").read_text() == "mine" and (tmp_path / "comparison.json").exists()
    assert (tmp_path / "errors.png").exists() == (how == "scene")   # the suite draws no overlays


def test_a_run_folders_plots_are_not_taken_for_a_compare_runs(tmp_path):
    # errors.png / joints.png of an `lce-bench run` folder: no comparison.json, so they are not ours
    for name in ("errors.png", "joints.png", "states.csv"):
        (tmp_path / name).write_text("lce-bench run")
    run_random(1, seed=0, methods=("none",), out=tmp_path, workers=1, progress=False)
    assert all((tmp_path / n).read_text() == "lce-bench run" for n in ("errors.png", "joints.png", "states.csv"))


def _hand_record(law, theta, obstacle_path, err=(10.0, 0.0, 0.1)):
    """One obstacle (radius 20) at the positions ``obstacle_path``, one step of 20 ms each."""
    from lce_ctrl.sim.record import Recorder

    rec = Recorder(law)
    for k, p in enumerate(obstacle_path):
        out = np.zeros(law.outputs.size)
        out[law.outputs.slice("pose_error")] = err
        rec.add(k * 0.02, np.asarray(theta, float), out, np.zeros(3), [(np.array(p, float), 20.0)])
    return rec


def test_classify_on_hand_records(law):
    """The arm stretched along +x (joints at x = 0, 118, 206, 294, ...), an obstacle of radius 20.
    Collision: 40 mm lower, touching (clearance exactly 0) is not a contact; the next step, 30 mm lower
    (1500 mm/s), it is, on link 3 (206-294 mm), early. Stalls: a joint 0.5 deg from its lower limit, else an
    obstacle within 30 mm of the arm (blocked) or none (slow)."""
    from types import SimpleNamespace

    scene = SimpleNamespace(obstacles=[SimpleNamespace(trajectory=SimpleNamespace(motion="waypoints"))])
    rec = _hand_record(law, np.zeros(7), [(250.0, 60.0), (250.0, 20.0), (250.0, -10.0), (250.0, -10.0)])
    assert rec.clearance[1][0] == 0.0
    c = failures.classify(rec, scene)
    assert (c["kind"], c["category"], c["step"], c["obstacle"], c["link"]) == ("collision", "early", 2, 1, 3)
    assert c["obstacle_speed_mm_s"] == pytest.approx(1500.0) and c["motion"] == "patrol"
    assert c["pos_error_mm"] == pytest.approx(10.0)
    lo = np.array(law.cfg.joint_min_rad)
    th = np.zeros(7)
    th[1] = lo[1] + math.radians(0.5)
    c = failures.classify(_hand_record(law, th, [(0.0, -500.0)] * 2), scene)
    assert (c["kind"], c["category"], c["joints_at_limit"]) == ("stall", "joint limit", [2])
    c = failures.classify(_hand_record(law, np.zeros(7), [(250.0, 40.0)] * 2), scene)
    assert c["category"] == "blocked" and c["nearest_clearance_mm"] == pytest.approx(40.0 - 20.0)
    c = failures.classify(_hand_record(law, np.zeros(7), [(250.0, 100.0)] * 2), scene)
    assert c["category"] == "slow" and not c["reached_once"] and c["joints_at_limit"] == []


def test_contact_near_is_strictly_within_30_mm_and_squeeze_comes_before_hooked():
    """"Within NEAR_MM" is strictly less: an obstacle exactly 30 mm from the arm is not near (50 mm
    from the straight arm, radius 20), so one obstacle in contact and one at 30 mm is not a squeeze.
    Categories are tested in the documented order: inside the arm's loop with a second obstacle 15 mm
    from the top link ((50, 130), radius 15), the contact is a squeeze, still reported as hooked."""
    at_30 = [(np.array([150.0, 20.0]), 15.0), (np.array([150.0, -50.0]), 20.0)]
    assert failures.contact_kind(STRAIGHT, at_30, 0, t_s=3.0) == ("open", 1, False)
    inside_and_near = [(np.array([50.0, 50.0]), 45.0), (np.array([50.0, 130.0]), 15.0)]
    assert failures.contact_kind(HOOK, inside_and_near, 0, t_s=3.0) == ("squeeze", 2, True)


def test_joints_at_limit_includes_exactly_one_degree_from_the_limit():
    """"Within 1 deg" includes the band's edge, on both sides (and only the joints there)."""
    lo, hi = [-1.0] * 3, [1.0] * 3
    theta = np.array([-1.0 + math.radians(1.0), 1.0 - math.radians(1.0), 1.0 - math.radians(1.5)])
    assert failures.joints_at_limit(theta, lo, hi) == [1, 2]


def _rows_record(law, rows):
    """rows: (theta, pose error, obstacles) per step of 20 ms."""
    from lce_ctrl.sim.record import Recorder

    rec = Recorder(law)
    for k, (theta, err, obstacles) in enumerate(rows):
        out = np.zeros(law.outputs.size)
        out[law.outputs.slice("pose_error")] = err
        rec.add(k * 0.02, np.asarray(theta, float), out, np.zeros(3),
                [(np.array(p, float), r) for p, r in obstacles])
    return rec


def test_classify_reports_the_obstacle_in_contact_among_several(law):
    """The arm stretched along +x; obstacle 1 stays at (250, 60), 40 mm clear; obstacle 2 moves from
    (250, -40) (20 mm clear) to (250, -10), 10 mm into link 3, at 30 mm / 20 ms = 1500 mm/s. The contact
    is obstacle 2's (the smallest clearance, not obstacle 1), the only one near, early (0.02 s); the EE's
    position error (6, -8) is 10 mm (hypot of x and y, not |e_x|)."""
    from types import SimpleNamespace

    scene = SimpleNamespace(obstacles=[SimpleNamespace(trajectory=SimpleNamespace(motion="circle")),
                                       SimpleNamespace(trajectory=SimpleNamespace(motion="waypoints"))])
    still = ((250.0, 60.0), 20.0)
    rec = _rows_record(law, [(np.zeros(7), (6.0, -8.0, 0.1), [still, ((250.0, -40.0), 20.0)]),
                             (np.zeros(7), (6.0, -8.0, 0.1), [still, ((250.0, -10.0), 20.0)])])
    c = failures.classify(rec, scene)
    assert (c["kind"], c["category"], c["step"], c["obstacle"], c["link"]) == ("collision", "early", 1, 2, 3)
    assert c["motion"] == "patrol" and c["near"] == 1 and c["hooked"] is False
    assert c["obstacle_speed_mm_s"] == pytest.approx(1500.0)
    assert c["pos_error_mm"] == pytest.approx(10.0)


def test_classify_a_stall_reports_the_last_step_and_whether_both_tolerances_were_met_once(law):
    """A stall's numbers are the last step's: error (6, -8, -0.05) is 10 mm and |-0.05| rad, at step 2.
    "Reached once" needs both tolerances on one step: (2, 2, 0.01) is; (3, 0, 0.03) is only within
    the position tolerance, so a run of only such steps never reached."""
    from types import SimpleNamespace

    scene = SimpleNamespace(obstacles=[])
    far = [((0.0, -500.0), 20.0)]
    rows = [(np.zeros(7), (3.0, 0.0, 0.03), far), (np.zeros(7), (2.0, 2.0, 0.01), far),
            (np.zeros(7), (6.0, -8.0, -0.05), far)]
    c = failures.classify(_rows_record(law, rows), scene)
    assert (c["kind"], c["category"], c["step"]) == ("stall", "slow", 2)
    assert c["t_s"] == pytest.approx(0.04)
    assert c["pos_error_mm"] == pytest.approx(10.0) and c["att_error_rad"] == pytest.approx(0.05)
    assert c["reached_once"] is True
    rows[1] = (np.zeros(7), (3.0, 0.0, 0.03), far)
    assert failures.classify(_rows_record(law, rows), scene)["reached_once"] is False


def test_classify_a_stall_at_a_joint_limit_beside_an_obstacle_is_a_joint_limit(law):
    """The stall categories go joint limit, blocked, slow: joint 2 0.5 deg from its lower limit with an
    obstacle 10 mm from link 1 ((60, 30), radius 20) is "joint limit". Blocked is strictly within 30 mm:
    the straight arm with an obstacle exactly 30 mm away ((250, 50), radius 20) is "slow"."""
    from types import SimpleNamespace

    scene = SimpleNamespace(obstacles=[])
    th = np.zeros(7)
    th[1] = law.cfg.joint_min_rad[1] + math.radians(0.5)
    near = [((60.0, 30.0), 20.0)]
    c = failures.classify(_rows_record(law, [(th, (10.0, 0.0, 0.1), near)] * 2), scene)
    assert c["category"] == "joint limit" and c["nearest_clearance_mm"] == pytest.approx(10.0)
    at_30 = [((250.0, 50.0), 20.0)]
    c = failures.classify(_rows_record(law, [(np.zeros(7), (10.0, 0.0, 0.1), at_30)] * 2), scene)
    assert c["category"] == "slow" and c["nearest_clearance_mm"] == pytest.approx(30.0)


def test_tally_orders_categories_by_count_and_counts_only_collisions_as_early():
    """tally_text lists the most frequent category first; "early" counts collisions before 1 s, not a
    stall of a run shorter than that (a stall is reported at the run's last step)."""
    cases = [{"kind": "collision", "category": "squeeze", "t_s": 3.0},
             {"kind": "collision", "category": "open", "t_s": 0.5},
             {"kind": "collision", "category": "open", "t_s": 3.0},
             {"kind": "stall", "category": "slow", "t_s": 0.5}]
    t = failures.tally(cases)
    assert t["early"] == 1 and t["hooked"] == 0
    assert failures.tally_text(t) == "3 collisions (open 2, squeeze 1) and 1 stall (slow 1)"


_COLLISION = {"index": 7, "kind": "collision", "category": "squeeze", "t_s": 0.5, "obstacle": 2, "link": 3,
              "obstacle_speed_mm_s": 1500.4, "near": 2, "hooked": True, "motion": "patrol", "pos_error_mm": 10.2}
_STALL = {"index": 12, "kind": "stall", "category": "joint limit", "t_s": 9.98, "pos_error_mm": 12.345,
          "att_error_rad": 0.0456, "reached_once": True, "joints_at_limit": [2, 5], "nearest_clearance_mm": None}


def test_describe_and_title_of_hand_cases():
    """The failures table's line and the picture's heading, field by field (each number differs from the
    others, so a swapped field shows): a hooked squeeze, a stall that reached once at two joint limits, and
    one that never reached with no joint at a limit and an obstacle 41 mm away."""
    assert failures.describe(_COLLISION) == ("obstacle 2 (patrol, 1500 mm/s) hits link 3; 2 obstacle(s) within "
                                             "30 mm; obstacle inside the arm's loop; EE 10 mm from the object")
    assert failures.describe(dict(_COLLISION, hooked=False)) == ("obstacle 2 (patrol, 1500 mm/s) hits link 3; "
                                                                 "2 obstacle(s) within 30 mm; EE 10 mm from the object")
    assert failures.describe(_STALL) == ("final error 12.3 mm / 0.046 rad; reached once; joints at a limit: 2, 5; "
                                         "nearest obstacle -")
    never = dict(_STALL, reached_once=False, joints_at_limit=[], nearest_clearance_mm=41.2)
    assert failures.describe(never) == ("final error 12.3 mm / 0.046 rad; never reached; joints at a limit: none; "
                                        "nearest obstacle 41 mm")
    assert failures.picture_title("LCE", 7, 3, _COLLISION) == "LCE, scene 7 (seed 3): collision, squeeze at t = 0.50 s"


def test_markdown_rows_link_the_pictures_and_count_hooked_and_early_apart():
    """failures-METHOD.md: a row per case linking ``scene-007.png`` (3 digits, the file the suite writes), and
    the hooked (2: both collisions) and early (1: the one at 0.5 s) counts, which differ here."""
    late = dict(_COLLISION, index=9, t_s=3.0, category="hooked")
    page = failures.markdown("LCE", 20, [_COLLISION, late, _STALL], "failures-lce")
    assert page.startswith("# Where LCE fails: 3 of 20 scenes\n")
    assert ("| 7 | collision | squeeze | 0.50 | " + failures.describe(_COLLISION)
            + " | [png](failures-lce/scene-007.png) |") in page
    assert "| 12 | stall | joint limit | 9.98 | " in page and "[png](failures-lce/scene-012.png)" in page
    assert "Collisions with the obstacle inside the arm's loop (any category): 2; collisions before 1 s: 1." in page
    assert "png" not in failures.markdown("LCE", 20, [_STALL], None)


def test_a_stalls_zoomed_pictures_follow_the_ee_and_a_collisions_stay_on_the_contact(law):
    """The arm stretched along +x (EE at the sum of the links), then turned 90 degrees at the base
    (EE on +y): a stall's zoom is centred on each step's own EE (the EE at the end left the earlier
    pictures empty); a collision's stays where the contact is, in all four."""
    total = float(np.sum(law.cfg.link_lengths_mm))
    turned = np.zeros(7)
    turned[0] = math.pi / 2
    far = [((0.0, -500.0), 20.0)]
    rec = _rows_record(law, [(np.zeros(7), (0.0, 0.0, 0.0), far), (turned, (0.0, 0.0, 0.0), far)])
    stall = {"kind": "stall", "step": 1}
    assert failures.zoom_centre(rec, stall, 0) == pytest.approx([total, 0.0])
    assert failures.zoom_centre(rec, stall, 1) == pytest.approx([0.0, total], abs=1e-9)
    hit = {"kind": "collision", "step": 1, "obstacle": 1}
    assert failures.zoom_centre(rec, hit, 0) == pytest.approx([0.0, -500.0])
