"""Scenarios that fit the controller but cannot succeed are warned about before the run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from lce_ctrl.config import load_controller, load_scenario
from lce_ctrl.config.fit import scenario_warnings

_HEAD = ('[scenario]\nname = "w"\nduration_s = 1.0\ntheta0_deg = [-10.0, 10.0, 10.0, 10.0, 0.0, 20.0, 20.0]\n'
         '[object]\nmotion = "static"\npose = [{x}, {y}, 1.5]\n')
_OBSTACLE = '[[obstacles]]\nmotion = "static"\nposition_mm = [{x}, {y}]\nradius_mm = {r}\n'


def _scene(tmp_path: Path, obj=(165.0, 441.0), obstacles=()) -> Path:
    text = _HEAD.format(x=obj[0], y=obj[1]) + "".join(_OBSTACLE.format(x=x, y=y, r=r) for x, y, r in obstacles)
    path = tmp_path / "w.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", ["fig8", "fig9", "fig9_onpath", "fig10", "fig11", "fig12"])
def test_the_shipped_scenarios_have_nothing_to_warn_about(name):
    assert scenario_warnings(load_scenario(name), load_controller()) == []


@pytest.mark.parametrize("obj, obstacles, needles", [
    ((165.0, 441.0), [(118.0, -20.0, 30.0)], ["obstacles[0] overlaps the arm at t = 0"]),  # on the first link
    ((700.0, 0.0), [], ["beyond the arm's reach of 615.85 mm"]),
    ((165.0, 441.0), [(300.0, 300.0, 10.0), (170.0, 440.0, 20.0)], ["obstacles[1] covers the object"]),
    ((165.0, 441.0), [(165.0, 464.0, 20.0)], ["inside the clearance margin of 5 mm"]),        # 3 mm from it
    ((165.0, 441.0), [(165.0, 467.0, 20.0)], []),                                           # 6 mm: outside
    ((165.0, 441.0), [(350.0, 100.0, 20.0)], []),                                           # clear everywhere
])
def test_each_warning_names_what_is_wrong(tmp_path, obj, obstacles, needles):
    found = scenario_warnings(load_scenario(str(_scene(tmp_path, obj, obstacles))), load_controller())
    assert len(found) == len(needles) and all(n in f for n, f in zip(needles, found)), found


@pytest.mark.parametrize("link", ["direct", "virtual"])   # the simulator's run and the bench's
def test_a_run_prints_the_warning_and_still_runs(tmp_path, link):
    scene = _scene(tmp_path, obj=(700.0, 0.0))
    res = subprocess.run([sys.executable, "-m", "lce_ctrl.cli.bench", "run", str(scene), "--link", link,
                          "--duration", "0.2", "--out", str(tmp_path / "run"), "--quiet"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("lce-bench: warning: ")]
    assert len(lines) == 1 and "beyond the arm's reach" in lines[0] and str(scene) in lines[0]
    assert (tmp_path / "run" / "metrics.json").exists()


@pytest.mark.parametrize("duration_s, file_s, needle", [
    (1.23, 1.0, "--duration 1.23 s is not a whole number of control steps of 0.02 s: the run is 62 steps (1.24 s)"),
    (None, 0.333, "w.toml: scenario.duration_s 0.333 s is not a whole number of control steps of 0.02 s: "
                  "the run is 17 steps (0.34 s)"),
    (1.24, 1.0, None), (None, 0.34, None), (300.0, 1.0, None),   # whole steps (in binary: 62 x 0.02 is not 1.24)
])
def test_a_duration_of_no_whole_number_of_steps_is_warned_about(tmp_path, duration_s, file_s, needle):
    """``--duration 1.23`` ran 1.24 s (62 steps of 20 ms) and said nothing: the run is whole steps."""
    path = _scene(tmp_path)
    path.write_text(path.read_text().replace("duration_s = 1.0", f"duration_s = {file_s}"))
    found = scenario_warnings(load_scenario(str(path)), load_controller(), duration_s)
    assert (found == []) if needle is None else (len(found) == 1 and needle in found[0]), found


@pytest.mark.parametrize("obj, obstacles, needles", [
    # 20.5 mm behind the base (the arm's nearest point there): a radius of 21 mm overlaps it by 0.5 mm
    ((165.0, 441.0), [(-20.5, 0.0, 21.0)], ["obstacles[0] overlaps the arm at t = 0 by 0.5 mm"]),
    ((165.0, 441.0), [(-20.5, 0.0, 20.0)], []),
    ((616.35, 0.0), [], ["the object is 616.4 mm from the base at t = 0 s, beyond the arm's reach of 615.85 mm"]),
    # 20.5 mm from the object, radius 21: the object is 0.5 mm inside it, not 0.5 mm from its surface
    ((165.0, 441.0), [(165.0, 461.5, 21.0)], ["obstacles[0] covers the object at the end of the run (t = 1 s, "
                                              "0.5 mm inside it)"]),
    ((165.0, 441.0), [(165.0, 466.5, 20.0)], []),  # 5.5 mm from its surface: outside the 5 mm margin
])
def test_each_warning_starts_at_its_threshold(tmp_path, obj, obstacles, needles):
    """Half a millimetre either side of each threshold: an overlap, the reach, inside an obstacle, the margin."""
    found = scenario_warnings(load_scenario(str(_scene(tmp_path, obj, obstacles))), load_controller())
    assert len(found) == len(needles) and all(n in f for n, f in zip(needles, found)), found


def _receding_object(tmp_path: Path, duration_s: float) -> Path:
    """A scenario whose object leaves 600 mm from the base at 10 mm/s: past the 615.85 mm reach at 1.6 s."""
    linear = 'motion = "linear"\npose = [600.0, 0.0, 1.5]\nvelocity = [10.0, 0.0, 0.0]'
    text = _HEAD.format(x=600.0, y=0.0).replace('motion = "static"\npose = [600.0, 0.0, 1.5]', linear)
    path = tmp_path / "w.toml"
    path.write_text(text.replace("duration_s = 1.0", f"duration_s = {duration_s}"))
    return path


def test_the_reach_warning_names_the_first_time_beyond_it(tmp_path):
    """An object leaving the reach (615.85 mm) at 10 mm/s from 600 mm: first beyond at 1.6 s (616 mm)."""
    found = scenario_warnings(load_scenario(str(_receding_object(tmp_path, 2.0))), load_controller())
    assert len(found) == 1 and "the object is 616.0 mm from the base at t = 1.6 s" in found[0], found


def test_the_reach_is_checked_up_to_the_last_step(tmp_path):
    """The same object in a 1.6 s run: beyond the reach only at its last step (615.8 mm at 1.58 s)."""
    found = scenario_warnings(load_scenario(str(_receding_object(tmp_path, 1.6))), load_controller())
    assert len(found) == 1 and "the object is 616.0 mm from the base at t = 1.6 s" in found[0], found


def test_the_warnings_follow_a_duration_given_on_the_command_line(tmp_path):
    """--duration 2 extends the same object's 1 s scenario past the reach; its own 1 s stays inside."""
    sc = load_scenario(str(_receding_object(tmp_path, 1.0)))
    assert scenario_warnings(sc, load_controller()) == []
    found = scenario_warnings(sc, load_controller(), 2.0)
    assert len(found) == 1 and "the object is 616.0 mm from the base at t = 1.6 s" in found[0], found


@pytest.mark.parametrize("drop, warned", [(("normalisation", "input_scale"), "normalisation and input_scale"),
                                          (("input_scale",), "input_scale"), (("normalisation",), "normalisation"),
                                          ((), None)])
def test_a_neuron_table_that_leaves_out_its_normalisation_is_warned_about(tmp_path, drop, warned):
    """planar7.toml's calibrated weights with `normalisation` / `input_scale` left out ran on the
    paper's literal defaults: the planner diverged in 4 steps and the arm stood still for the rest of
    the run (496 of 500 fault steps), with nothing printed before it."""
    from lce_ctrl.config.controller import default_controller_path
    from lce_ctrl.config.fit import controller_warnings

    text = Path(default_controller_path()).read_text()
    lines = [ln for ln in text.splitlines() if not any(ln.startswith(k + " ") for k in drop)]
    f = tmp_path / "mine.toml"
    f.write_text("\n".join(lines) + "\n")
    cfg = load_controller(f)
    got = controller_warnings(cfg)
    if drop:
        (line,) = got
        assert line.startswith(f"{f}: [neuron] {warned} not given: ") and "planar7.toml" in line
    else:
        assert got == []
    # Table II read literally on purpose (both keys spelt out): no warning
    table2 = Path(default_controller_path()).with_name("planar7_table2.toml")
    assert controller_warnings(load_controller(table2)) == []
    if len(drop) == 2:  # ... and the run says it before it starts, and counts the fault steps
        r = subprocess.run([sys.executable, "-m", "lce_ctrl.cli.bench", "run", "fig8", "--config", str(f),
                            "--link", "direct", "--core", "casadi64", "--duration", "0.3", "--no-plots",
                            "--quiet", "--out", str(tmp_path / "run")], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert "lce-bench: warning: " + str(f) + ": [neuron] normalisation and input_scale not given" in r.stderr
        faults = int(r.stdout.split("fault_steps=")[1].split()[0])
        assert faults > 0  # the diverged planner's steps, now on the summary line


def test_a_shipped_scenario_for_another_arm_says_to_copy_it(tmp_path):
    """fig12 with a 4-joint controller said "found '7 values'; expected 4 values" and no more."""
    import dataclasses
    import math

    from lce_ctrl.config import ConfigError
    from lce_ctrl.config.fit import check_scenario_fits

    four = dataclasses.replace(load_controller(), link_lengths_mm=(200.0, 150.0, 120.0, 80.0),
                               joint_min_rad=(-math.pi / 2,) * 4, joint_max_rad=(math.pi / 2,) * 4,
                               joint_speed_max_rad_s=(3.0,) * 4, source="arm4.toml")
    with pytest.raises(ConfigError) as e:
        check_scenario_fits(load_scenario("fig12"), four)
    assert str(e.value).endswith("the shipped scenarios are for the paper's 7-joint arm: copy "
                                 "lce_ctrl/data/scenarios/fig12.toml, give its theta0_deg 4 angles and run the copy")
    own = tmp_path / "fig12.toml"  # a file of the user's own: no such advice
    own.write_text(_shipped_text("fig12"))  # (the shipped file's text, as a file of the user's own)
    with pytest.raises(ConfigError) as e:
        check_scenario_fits(load_scenario(str(own)), four)
    assert "copy lce_ctrl" not in str(e.value) and "expected 4 values" in str(e.value)


def _shipped_text(name: str) -> str:
    from lce_ctrl.config.scenario import _scenario_dir

    return (_scenario_dir() / f"{name}.toml").read_text()
