"""Config validation: every user mistake is one message naming file, key, found and expected."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from lce_ctrl.config import ConfigError, list_scenarios, load_controller, load_scenario
from lce_ctrl.config.controller import default_controller_path


def _write(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _base() -> str:
    return Path(default_controller_path()).read_text()


def test_default_reproduces_paper_parameters(cfg):
    assert cfg.link_lengths_mm == (118.0, 88.0, 88.0, 88.0, 88.0, 88.0, 57.85)
    assert cfg.dt_s == 0.02 and cfg.theta1 == 0.6 and cfg.d0_mm == 40.0
    assert cfg.theta2 == 0.2 and cfg.d_beta_mm == 90.0 and cfg.max_obstacles == 4
    assert cfg.n_critical_points == 35
    lit = load_controller(Path(default_controller_path()).with_name("planar7_table2.toml"))
    assert lit.neuron.eta_p == (0.008, 0.05, 1.3) and lit.neuron.k_i == (1e-5, 1e-4, 0.06)
    assert lit.neuron.input_scale == (1.0, 1.0, 1.0) and lit.neuron.normalisation == "scale"


@pytest.mark.parametrize(
    "old,new,key,expected",
    [
        ("dt_s = 0.02", "dt_s = 0.0", "control.dt_s", "> 0.0"),
        ("dt_s = 0.02", "dt_s = -1", "control.dt_s", "> 0.0"),
        ("link_lengths_mm = [118.0,", "link_lengths_mm = [-118.0,", "robot.link_lengths_mm[0]", ">= 0.001"),
        # the law divides by a squared link length: 1e300 overflowed, 1e-300 divided by 0 (tracebacks)
        ("link_lengths_mm = [118.0,", "link_lengths_mm = [1e300,", "robot.link_lengths_mm[0]", "<= 1000000.0"),
        ("link_lengths_mm = [118.0,", "link_lengths_mm = [1e-300,", "robot.link_lengths_mm[0]", ">= 0.001"),
        ("joint_min_deg = [-170.0,", "joint_min_deg = [175.0,", "robot.joint_min_deg[0]", "joint_min_deg < joint_max_deg"),
        # a joint whose two limits are equal cannot move: refused too
        ("joint_min_deg = [-170.0,", "joint_min_deg = [170.0,", "robot.joint_min_deg[0]", "joint_min_deg < joint_max_deg"),
        # the rho generator r <- 171 r mod 30269 needs 0 < r < 30269 (0 and 30269 stay at 0 for ever)
        ("seed = 12345", "seed = 30269", "ee_avoid.seed", "<= 30268"),
        ("seed = 12345", "seed = 0", "ee_avoid.seed", ">= 1"),
        ("degenerate_tolerance = 0.1", "degenerate_tolerance = 1.5", "ee_avoid.degenerate_tolerance", "<= 1.0"),
        ("critical_points_per_link = 5", "critical_points_per_link = 21", "robot.critical_points_per_link", "<= 20"),
        ("max_obstacles = 4 ", "max_obstacles = 0 ", "control.max_obstacles", ">= 1"),
        ("max_obstacles = 4 ", "max_obstacles = 17 ", "control.max_obstacles", "<= 16"),
        ("alpha = [400, 280, 2]", "alpha = [400, 280]", "neuron.alpha", "3 values"),
        ("theta1 = 0.6", "theta1 = 0.6\ntheta9 = 1.0", "ee_avoid.theta9", "one of"),
        ("gains = [38.0, 74.0, 38.0, 38.0]", "gains = [38.0, 74.0]", "arm_avoid.gains", "4 values"),
        ('normalisation = "norm"', 'normalisation = "magic"', "neuron.normalisation", "one of scale, norm"),
        # messages name the arm by it ("one per joint of robot 'planar7'"): a blank one names nothing
        ('name = "planar7"', 'name = "  "', "robot.name", "a non-empty string"),
        ("dt_s = 0.02", 'dt_s = "fast"', "control.dt_s", "a number"),
        ("link_lengths_mm = [118.0, 88.0, 88.0, 88.0, 88.0, 88.0, 57.85]", "link_lengths_mm = [118.0, 88.0, 88.0, 88.0, 88.0]",
         "robot.joint_min_deg", "5 values, one per entry of robot.link_lengths_mm"),
    ],
)
def test_bad_values_name_file_key_found_expected(tmp_path, old, new, key, expected):
    text = _base()
    assert old in text, old
    p = _write(tmp_path, text.replace(old, new, 1))
    with pytest.raises(ConfigError) as ei:
        load_controller(p)
    msg = str(ei.value)
    assert str(p) in msg and f"key '{key}'" in msg and expected in msg
    assert "found" in msg and "expected" in msg


def test_syntax_error_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="valid TOML"):
        load_controller(_write(tmp_path, "[robot\nx=1"))
    with pytest.raises(ConfigError, match="no such file"):
        load_controller(tmp_path / "nope.toml")


def test_unknown_table(tmp_path):
    with pytest.raises(ConfigError, match="key 'robots'"):
        load_controller(_write(tmp_path, _base().replace("[robot]", "[robots]")))


def test_scenarios_load_and_validate(tmp_path):
    names = list_scenarios()
    for n in ("fig8", "fig9", "fig9_onpath", "fig10", "fig11", "fig12"):
        assert n in names
        sc = load_scenario(n)
        assert len(sc.theta0_rad) == 7 and sc.duration_s > 0
    with pytest.raises(ConfigError) as ei:
        load_scenario("fig99")
    assert "fig8" in str(ei.value) and "fig12" in str(ei.value)
    bad = _write(tmp_path, '[scenario]\nname="x"\nduration_s=1\ntheta0_deg=[0,0,0,0,0,0,0]\n'
                 '[object]\nmotion="waypoints"\nwaypoints=[[0,0,0,0],[0.1,500,0,0]]\n', "s.toml")
    with pytest.raises(ConfigError, match="at most 400 mm/s"):
        load_scenario(str(bad))
    bad2 = _write(tmp_path, '[scenario]\nname="x"\nduration_s=1\ntheta0_deg=[0,0,0,0,0,0,0]\n'
                  '[object]\nmotion="static"\npose=[1,2]\n', "s2.toml")
    with pytest.raises(ConfigError, match=r"object.pose.*3 values"):
        load_scenario(str(bad2))


def test_cli_reports_user_errors_without_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "lce_ctrl.cli.bench", "run", "fig99", "--out", str(tmp_path / "r")],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and "fig8" in r.stderr


@pytest.mark.parametrize("loader", [load_controller, load_scenario])
@pytest.mark.parametrize("content,needles", [
    (b"\xff\xfe[robot]\n", ("not UTF-8", "at byte 0", "UTF-8 text file")),            # e.g. saved as UTF-16
    (b"# Th\xe9ta\n[robot]\n", ("not UTF-8", "at byte 4")),                          # a Latin-1 comment
    (b"[control]\ndt_s = 1" + b"0" * 5000 + b"\n", ("(syntax)", "more than 4300 digits", "float32")),  # beyond int
    # nested 600 deep: the TOML reader's recursion ran out (a RecursionError traceback from every file reader)
    (b"[robot]\nlink_lengths_mm = " + b"[" * 600 + b"]" * 600 + b"\n", ("(syntax)", "nested too deep")),
])
def test_unreadable_bytes_are_one_config_error(tmp_path, loader, content, needles):
    p = tmp_path / "bad.toml"
    p.write_bytes(content)
    with pytest.raises(ConfigError) as ei:
        loader(str(p))
    msg = str(ei.value)
    assert str(p) in msg and all(n in msg for n in needles), msg


@pytest.mark.parametrize("old,new,shown", [
    ("dt_s = 0.02", "dt_s = 2024-01-01", "found 2024-01-01 (a TOML date or time)"),   # was datetime.date(2024, 1, 1)
    ("dt_s = 0.02", "dt_s = 12:30:00", "found 12:30:00 (a TOML date or time)"),
    ("dt_s = 0.02", "dt_s = {value = 0.02}", "found a table (value)"),                  # was {'value': 0.02}
])
def test_a_wrong_value_is_shown_as_toml_not_as_python(tmp_path, old, new, shown):
    with pytest.raises(ConfigError) as ei:
        load_controller(_write(tmp_path, _base().replace(old, new, 1)))
    assert "key 'control.dt_s'" in str(ei.value) and shown in str(ei.value), str(ei.value)


def test_an_integer_beyond_the_float_range_is_a_config_error(tmp_path):
    p = _write(tmp_path, _base().replace("dt_s = 0.02", "dt_s = 1" + "0" * 400, 1))
    with pytest.raises(ConfigError) as ei:
        load_controller(p)
    msg = str(ei.value)
    assert "key 'control.dt_s'" in msg and "an integer of about 400 digits" in msg and "finite number" in msg
    assert len(msg) < 200  # the digits are not dumped


def test_a_non_utf8_file_is_one_line_on_the_command_line(tmp_path, capsys):
    from lce_ctrl.cli.bench import main

    p = tmp_path / "scene.toml"
    p.write_bytes(b"\xff\xfe[scenario]\n")
    assert main(["run", str(p), "--link", "direct", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not UTF-8" in err and not (tmp_path / "r").exists()


def _shipped_optional_keys():
    from lce_ctrl.config.controller import (ARM_AVOID_KEYS, CLEARANCE_KEYS, CONTROL_KEYS, EE_AVOID_KEYS,
                                            ROBOT_KEYS)
    from lce_ctrl.config.schema import read_toml
    from lce_ctrl.config.supervisor import SUPERVISOR_KEYS

    data = read_toml(default_controller_path())
    tables = {"robot": ROBOT_KEYS, "control": CONTROL_KEYS, "ee_avoid": EE_AVOID_KEYS, "arm_avoid": ARM_AVOID_KEYS,
              "clearance": CLEARANCE_KEYS, "supervisor": SUPERVISOR_KEYS}
    return [(t, k) for t, specs in tables.items() for k in data[t]
            if not specs[k].required and (t, k) != ("robot", "name")]  # the name is a label, not a parameter


@pytest.mark.parametrize("table,key", _shipped_optional_keys())
def test_a_key_left_out_takes_the_shipped_default(table, key):
    # a user's own file that omits a key must run the shipped (paper) controller, not a stale schema default
    from lce_ctrl.config.controller import parse_controller
    from lce_ctrl.config.schema import read_toml

    data = read_toml(default_controller_path())
    full = parse_controller(data, "planar7.toml")
    del data[table][key]
    left_out = parse_controller(data, "planar7.toml")
    assert left_out.digest() == full.digest(), f"[{table}] {key}"
    assert left_out.supervisor == full.supervisor, f"[{table}] {key}"  # not in the digest (not firmware)


def test_a_file_with_only_robot_and_neuron_is_the_shipped_controller():
    from lce_ctrl.config.controller import parse_controller
    from lce_ctrl.config.schema import read_toml

    data = read_toml(default_controller_path())
    minimal = parse_controller({"robot": data["robot"], "neuron": data["neuron"]}, "mine.toml")
    assert minimal.dls_lambda_mm2 == 400.0 and minimal.arm_gain_scale == 0.06
    assert minimal.arm_gains == (38.0, 74.0, 38.0, 38.0)
    assert minimal.digest() == parse_controller(data, "planar7.toml").digest()


_SCENE = '[scenario]\nname = "x"\nduration_s = 2.0\ntheta0_deg = [-10.0, 10.0, 10.0, 10.0, 0.0, 20.0, 20.0]\n'
_OBJECT = '[object]\npose = [203.0, 296.0, 1.535]\n'


def _refused_scenario(tmp_path: Path, text: str, name: str = "s.toml") -> ConfigError:
    """The ConfigError that loading the scenario file ``text`` raises (the test fails if it loads)."""
    with pytest.raises(ConfigError) as e:
        load_scenario(str(_write(tmp_path, text, name)))
    return e.value


@pytest.mark.parametrize("block,key,needles", [
    # the motion key forgotten: the obstacle would stand still although the file gives it a velocity
    ('[[obstacles]]\nposition_mm = [300.0, 100.0]\nvelocity = [50.0, 0.0]\n',
     "obstacles[0].velocity", ("motion 'static' (the default)", "'linear'")),
    ('[[obstacles]]\nmotion = "linear"\nposition_mm = [300.0, 100.0]\nvelocity = [5.0, 0.0]\nperiod_s = 4.0\n',
     "obstacles[0].period_s", ("motion 'linear'", "'circle'")),
    ('[[obstacles]]\nmotion = "circle"\nposition_mm = [300.0, 100.0]\ncenter_mm = [300.0, 100.0]\n'
     'orbit_radius_mm = 10.0\nperiod_s = 4.0\n', "obstacles[0].position_mm", ("motion 'circle'", "'static'")),
    ('[[obstacles]]\nmotion = "waypoints"\nposition_mm = [1.0, 2.0]\nwaypoints = [[0, 300, 100], [1, 310, 100]]\n',
     "obstacles[0].position_mm", ("motion 'waypoints'",)),
    ('[[obstacles]]\nposition_mm = [300.0, 100.0]\nwaypoints = [[0, 300, 100], [1, 310, 100]]\n',
     "obstacles[0].waypoints", ("motion 'static'", "'waypoints'")),
])
def test_a_key_the_motion_does_not_use_is_refused(tmp_path, block, key, needles):
    p = _write(tmp_path, _SCENE + _OBJECT + block, "s.toml")
    with pytest.raises(ConfigError) as ei:
        load_scenario(str(p))
    msg = str(ei.value)
    assert f"key '{key}'" in msg and all(n in msg for n in needles), msg


def test_the_object_has_no_radius(tmp_path):
    p = _write(tmp_path, _SCENE + _OBJECT + "radius_mm = 5.0\n", "s.toml")
    with pytest.raises(ConfigError, match=r"key 'object.radius_mm'.*unknown key.*waypoints"):
        load_scenario(str(p))


def test_every_motion_takes_its_own_keys(tmp_path):
    obstacles = ('[[obstacles]]\nposition_mm = [300.0, 100.0]\nradius_mm = 15.0\nnote = "still"\n'
                 '[[obstacles]]\nmotion = "linear"\nposition_mm = [300.0, 100.0]\nvelocity = [5.0, 0.0]\n'
                 '[[obstacles]]\nmotion = "circle"\ncenter_mm = [250.0, 40.0]\norbit_radius_mm = 25.0\n'
                 'period_s = 10.0\nphase_deg = 90.0\n'
                 '[[obstacles]]\nmotion = "waypoints"\nwaypoints = [[0, 300, 100], [1, 310, 100]]\n')
    obj = '[object]\nmotion = "circle"\npose = [0.0, 0.0, 1.5]\ncenter_mm = [200.0, 300.0]\norbit_radius_mm = 20.0\nperiod_s = 5.0\n'
    sc = load_scenario(str(_write(tmp_path, _SCENE + obj + obstacles, "s.toml")))
    assert [o.trajectory.motion for o in sc.obstacles] == ["static", "linear", "circle", "waypoints"]
    assert sc.obstacles[0].radius_mm == 15.0 and sc.object.at(0.0)[2] == 1.5


def test_a_folder_named_like_a_shipped_scenario_does_not_hide_it(tmp_path, monkeypatch, capsys):
    # `lce-bench run fig8 --out fig8` leaves a folder fig8 in the working directory
    from lce_ctrl.cli.bench import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "fig8").mkdir()
    assert load_scenario("fig8").source == "fig8.toml"
    assert main(["list"]) == 0
    assert "fig8 " in capsys.readouterr().out
    with pytest.raises(ConfigError, match="a folder"):  # asked for as a path, it is the folder
        load_scenario("fig8/")


def test_list_shows_the_shipped_scenarios_not_files_of_the_same_name(tmp_path, monkeypatch, capsys):
    from lce_ctrl.cli.bench import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "fig9").write_text("not a scenario\n")
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert [line.split()[0] for line in out.splitlines()] == list_scenarios() and "Fig 9 " in out


@pytest.mark.parametrize("table,key,expected", [
    ("robot", "joint_min_deg", "a list of 7 numbers, one per entry of robot.link_lengths_mm (each >= -360.0"),
    ("neuron", "alpha", "a list of 3 numbers (each > 0.0)"),
    ("neuron", "k_p", "a list of 3 numbers"),
])
def test_a_missing_key_says_what_it_holds(tmp_path, table, key, expected):
    from lce_ctrl.config.controller import parse_controller
    from lce_ctrl.config.schema import read_toml

    data = read_toml(default_controller_path())
    del data[table][key]
    with pytest.raises(ConfigError) as ei:
        parse_controller(data, "mine.toml")
    msg = str(ei.value)
    assert f"key '{table}.{key}'" in msg and "missing" in msg and expected in msg and "vector" not in msg, msg


@pytest.mark.parametrize("table,key,expected", [
    ("robot", "link_lengths_mm", "expected a list of numbers (each >= 0.001 and <= 1000000.0)"),
    ("arm_avoid", "gains", "expected a list of numbers (each >= 0.0)"),
    ("robot", "joint_min_deg", "expected a list of 7 numbers, one per entry of robot.link_lengths_mm (each >= -360.0"),
])
def test_a_number_where_a_list_belongs_says_what_list(table, key, expected):
    """A vector whose length is free or set by another table said 'a list of N numbers': N is nothing
    the file defines."""
    from lce_ctrl.config.controller import parse_controller
    from lce_ctrl.config.schema import read_toml

    data = read_toml(default_controller_path())
    data[table][key] = 38
    with pytest.raises(ConfigError) as ei:
        parse_controller(data, "mine.toml")
    msg = str(ei.value)
    assert f"key '{table}.{key}': found 38; {expected}" in msg and " N " not in msg, msg


@pytest.mark.parametrize("key,expected", [("name", "a string"), ("duration_s", "a number (> 0.0 and <= 86400.0)"),
                                          ("theta0_deg", "start angles in degrees, one per joint")])
def test_a_missing_scenario_key_says_what_it_holds(tmp_path, key, expected):
    lines = [line for line in _SCENE.splitlines() if not line.startswith(key + " ")]
    p = _write(tmp_path, "\n".join(lines) + "\n" + _OBJECT, "s.toml")
    with pytest.raises(ConfigError) as ei:
        load_scenario(str(p))
    assert f"key 'scenario.{key}'" in str(ei.value) and expected in str(ei.value), str(ei.value)


@pytest.mark.parametrize("first,bad_row,needles", [
    (0.0, 700, ("waypoints[700][0]", "found 6.99", "after the previous row's 6.99 s")),
    (0.5, None, ("waypoints[0][0]", "found 0.5", "the times start at 0 s")),
])
def test_a_bad_waypoint_time_names_its_row(tmp_path, first, bad_row, needles):
    # a logged trajectory of 2000 rows: the message names the row, it does not list every time
    rows = [[first + 0.01 * i, 200.0, 300.0, 1.5] for i in range(2000)]
    if bad_row is not None:
        rows[bad_row][0] = rows[bad_row - 1][0]
    obj = "[object]\nmotion = \"waypoints\"\nwaypoints = [\n" + ",\n".join(
        "[" + ", ".join(repr(v) for v in r) + "]" for r in rows) + "]\n"
    p = _write(tmp_path, _SCENE + obj, "s.toml")
    with pytest.raises(ConfigError) as ei:
        load_scenario(str(p))
    msg = str(ei.value)
    assert all(n in msg for n in needles) and len(msg) < 300, msg[:400]
    # a row of a multi-line list: the row's own line (the key's is line 7: 4 lines of [scenario], [object],
    # motion, then waypoints = [; row k is on line 8 + k)
    assert ei.value.line == 8 + (bad_row or 0), msg[:400]


@pytest.mark.parametrize("edit,key,needles", [
    (lambda t: "max_obstacles = 2\n" + t, "max_obstacles", ("outside any table", "[control] max_obstacles")),
    (lambda t: "wobble = 2\n" + t, "wobble", ("outside any table", "one of arm_avoid, clearance, control")),
    (lambda t: t.replace("max_obstacles = 4 ", "theta1 = 0.6\nmax_obstacles = 4 ", 1), "control.theta1",
     ("a key of another table", "[ee_avoid]")),
    (lambda t: t.replace("[robot]", "[robots]", 1), "robots", ("an unknown table", "one of arm_avoid")),
    # an array of tables is a table too, not "a key outside any table"
    (lambda t: t.replace("[robot]", "[[robots]]", 1), "robots", ("an unknown table", "one of arm_avoid")),
])
def test_a_key_in_the_wrong_place_names_its_table(tmp_path, edit, key, needles):
    p = _write(tmp_path, edit(_base()))
    with pytest.raises(ConfigError) as ei:
        load_controller(p)
    msg = str(ei.value)
    assert f"key '{key}'" in msg and all(n in msg for n in needles), msg


def test_a_scenario_key_above_its_table_names_it(tmp_path):
    p = _write(tmp_path, "duration_s = 3.0\n" + _SCENE.replace("duration_s = 2.0\n", "") + _OBJECT, "s.toml")
    with pytest.raises(ConfigError, match=r"key 'duration_s'.*outside any table.*\[scenario\] duration_s"):
        load_scenario(str(p))


def test_a_utf8_byte_order_mark_is_skipped(tmp_path):
    # Windows editors may start a UTF-8 file with a BOM; tomllib reported "Invalid statement (line 1, column 1)"
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + _base().encode())
    assert load_controller(p).digest() == load_controller().digest()


@pytest.mark.parametrize("block,key,needles", [
    # a circle without its centre asked for position_mm, which a circle does not use
    ('[[obstacles]]\nmotion = "circle"\norbit_radius_mm = 25.0\nperiod_s = 10.0\n', "obstacles[0].center_mm",
     ("missing", "motion 'circle'")),
    ('[[obstacles]]\nmotion = "circle"\ncenter_mm = [250.0, 40.0]\nperiod_s = 10.0\n', "obstacles[0].orbit_radius_mm",
     ("missing",)),
])
def test_a_circle_asks_for_its_own_keys(tmp_path, block, key, needles):
    p = _write(tmp_path, _SCENE + _OBJECT + block, "s.toml")
    with pytest.raises(ConfigError) as ei:
        load_scenario(str(p))
    assert f"key '{key}'" in str(ei.value) and all(n in str(ei.value) for n in needles), str(ei.value)


def test_a_circling_object_needs_its_pose_for_the_attitude(tmp_path):
    # without pose its attitude target silently became 0 rad
    obj = '[object]\nmotion = "circle"\ncenter_mm = [200.0, 300.0]\norbit_radius_mm = 20.0\nperiod_s = 5.0\n'
    with pytest.raises(ConfigError, match=r"key 'object.pose'.*missing.*attitude phi"):
        load_scenario(str(_write(tmp_path, _SCENE + obj, "s.toml")))


def test_at_many_is_at_for_every_motion(tmp_path):
    import numpy as np

    obstacles = ('[[obstacles]]\nposition_mm = [300.0, 100.0]\n'
                 '[[obstacles]]\nmotion = "linear"\nposition_mm = [300.0, 100.0]\nvelocity = [5.0, -3.0]\n'
                 '[[obstacles]]\nmotion = "circle"\ncenter_mm = [250.0, 40.0]\norbit_radius_mm = 25.0\n'
                 'period_s = 10.0\nphase_deg = 30.0\n'
                 '[[obstacles]]\nmotion = "waypoints"\nwaypoints = [[0, 300, 100], [1, 310, 90], [2.5, 290, 120]]\n')
    sc = load_scenario(str(_write(tmp_path, _SCENE + _OBJECT + obstacles, "s.toml")))
    ts = np.arange(0.0, 4.0, 0.013)
    for tr in [sc.object] + [o.trajectory for o in sc.obstacles]:
        # numpy's vectorised cos / sin may differ from math's by an ULP on some CPUs
        assert np.allclose(tr.at_many(ts), np.array([tr.at(t) for t in ts]), rtol=1e-12, atol=1e-9), tr.motion


def test_an_hour_long_scenario_loads_and_fits_quickly(tmp_path):
    # the object's speed check called at() 360,000 times (7 s); the vision range check would add as many.
    # Timed in this process's CPU seconds (about 0.1 s here): the wall clock also counts the time a
    # loaded machine gives to other processes
    import time

    from lce_ctrl.config.fit import check_scenario_fits, check_vision_range

    fig12 = Path(default_controller_path()).parent / "scenarios" / "fig12.toml"
    p = _write(tmp_path, fig12.read_text().replace("duration_s = 20.0", "duration_s = 3600.0", 1), "hour.toml")
    t0 = time.process_time()
    sc = load_scenario(str(p))
    cfg = load_controller()
    check_scenario_fits(sc, cfg)  # the simulator sends no vision packets: any range runs there
    with pytest.raises(ConfigError, match=r"obstacles\[2\]'.*x = 2000.04 mm at t = 970.02 s"):  # 2 mm/s drift
        check_vision_range(sc, sc.duration_s, cfg.dt_s)  # the bench's check
    assert time.process_time() - t0 < 3.0


def test_table2_file_is_the_papers_table_ii_and_section_iv_b():
    # every Table II entry (the test above checked two of the nine rows), dT, and the 0.7 m/s EE limit
    lit = load_controller(Path(default_controller_path()).with_name("planar7_table2.toml"))
    n = lit.neuron
    assert n.alpha == (400.0, 280.0, 2.0)
    assert n.beta == (0.0025, 0.015, 1.0) and n.delta == (0.0005, 0.001, 0.5)
    assert n.eta_p == (0.008, 0.05, 1.3) and n.eta_i == (3.2e-4, 0.006, 1.6) and n.eta_d == (0.009, 0.05, 1.3)
    assert n.k_p == (1e-4, 1e-4, 0.05) and n.k_i == (1e-5, 1e-4, 0.06) and n.k_d == (1e-5, 2e-4, 0.05)
    assert lit.dt_s == 0.02 and lit.ee_speed_max_mm_s == 700.0
    # and only [neuron] differs from the default file, as its header says
    from lce_ctrl.config.schema import read_toml

    a, b = read_toml(default_controller_path()), read_toml(lit.source)
    assert {k: v for k, v in a.items() if k != "neuron"} == {k: v for k, v in b.items() if k != "neuron"}


def test_a_scenario_of_exactly_a_day_is_accepted(tmp_path):
    # strict bounds made the high end exclusive: duration_s = 86400 was refused while --duration 86400 ran
    from lce_ctrl.config.fit import check_scenario_fits

    p = _write(tmp_path, _SCENE.replace("duration_s = ", "duration_s = 86400.0 # ", 1) + _OBJECT, "s.toml")
    sc = load_scenario(str(p))
    assert sc.duration_s == 86400.0
    check_scenario_fits(sc, load_controller(), None)


def test_an_endless_file_is_refused_not_read_until_memory_runs_out():
    # --config /dev/zero read for ever (a typo away from /dev/null)
    with pytest.raises(ConfigError) as e:
        load_controller("/dev/zero")
    # the message itself, not one wrapped in a '(syntax)' error (which re.search also matched)
    assert str(e.value).startswith("/dev/zero: key '(file)': found 'more than 64 MiB'"), str(e.value)


@pytest.mark.parametrize("old,new,key,needles", [
    ("gains = [38.0, 74.0, 38.0, 38.0]", "gains = [1e300, 74.0, 38.0, 38.0]", "arm_avoid.gains[0]", ("3.40282e+38",)),
    ("k_p = [0.0001, 0.0001, 0.05]", "k_p = [-1e39, 0.0001, 0.05]", "neuron.k_p[0]", ("3.40282e+38",)),
    ("dls_lambda_mm2 = 400.0", "dls_lambda_mm2 = 1e300", "control.dls_lambda_mm2", ("float32",)),
    ("dt_s = 0.02", "dt_s = 1e-300", "control.dt_s", ("> 0 that float32 holds",)),
    ("input_scale = [1, 1, 0.01]", "input_scale = [1e-50, 1, 0.01]", "neuron.input_scale[0]", ("1.4013e-45",)),
])
def test_a_controller_value_beyond_float32_is_refused(tmp_path, old, new, key, needles):
    """The law is float32: such a value was inf or 0 there (a gain of 1e300 ended run / compare in a traceback)."""
    text = _base()
    assert old in text
    p = _write(tmp_path, text.replace(old, new))
    with pytest.raises(ConfigError) as e:
        load_controller(p)
    assert e.value.key == key
    for n in needles:
        assert n in str(e.value), str(e.value)


def test_a_gain_beyond_float32_is_one_line_not_a_traceback(tmp_path, capsys):
    from lce_ctrl.cli.bench import main

    cfg = _write(tmp_path, _base().replace("gains = [38.0, 74.0, 38.0, 38.0]", "gains = [1e300, 74.0, 38.0, 38.0]"))
    for argv in (["run", "fig8", "--link", "direct", "--duration", "0.1"], ["compare", "fig9"]):
        out = tmp_path / "out"
        assert main(argv + ["--config", str(cfg), "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "arm_avoid.gains[0]" in err, err
        assert not out.exists()


@pytest.mark.parametrize("links", ["[]", "[100.0, 100.0]", "[100.0, 100.0, 100.0]"])
def test_too_few_links_is_named_before_the_joint_limits_that_follow_them(tmp_path, links):
    """With 2 links the error named joint_min_deg ("found 7 values; expected 2"), not the short list."""
    text = _base().replace("link_lengths_mm = [118.0, 88.0, 88.0, 88.0, 88.0, 88.0, 57.85]",
                           f"link_lengths_mm = {links}")
    with pytest.raises(ConfigError) as e:
        load_controller(_write(tmp_path, text))
    assert e.value.key == "robot.link_lengths_mm" and "at least 4 links" in str(e.value), str(e.value)


def test_a_config_error_gives_the_line_of_the_key(tmp_path):
    """Semantic mistakes named the key but not its line (only TOML syntax errors had one): FILE:LINE: now."""
    from lce_ctrl.config.errors import key_line

    text = _base().replace("d0_mm = 40.0", "d0_mm = -4.0")
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        load_controller(p)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith("d0_mm"))
    assert e.value.line == line and str(e.value).startswith(f"{p}:{line}: key 'ee_avoid.d0_mm'"), str(e.value)
    scene = _write(tmp_path, "[scenario]\nname = 'x'\nduration_s = 1.0\ntheta0_deg = [0, 0, 0, 0, 0, 0, 0]\n"
                             "[object]\npose = [1, 2, 3]\n[[obstacles]]\nposition_mm = [0, 0]\n"
                             "[[obstacles]]\n# the second\nposition_mm = [5, 5]\nradius_mm = -1\n", "s.toml")
    with pytest.raises(ConfigError) as e:
        load_scenario(str(scene))
    assert e.value.key == "obstacles[1].radius_mm" and e.value.line == 12, str(e.value)
    assert key_line(str(scene), "obstacles[1]") == 9           # a table: its header
    assert key_line(str(scene), "scenario.tracking_bound_mm") == 1  # missing: the header, where to add it
    assert key_line(str(scene), "object.pose[2]") == 6
    assert key_line(str(scene), "(syntax)") is None and key_line("(command line)", "--out") is None
    assert key_line("planar7.toml", "robot") is None  # a shipped file's bare name: not a file here to read


def test_an_element_of_a_multi_line_array_gives_its_own_line(tmp_path):
    """``object.waypoints[2]`` was reported at the ``waypoints = [`` line: in a long table the user had to count rows."""
    from lce_ctrl.config.errors import key_line

    p = _write(tmp_path, "[object]\nwaypoints = [  # t, x, y, phi\n  [0.0, 1, 2, 0],\n\n  # a comment, [not, a, row]\n"
                         "  [1.0, 'a,]', 2, 0], [2.0, 3, 4, 0],\n  [3.0,\n   5, 6, 0],\n]\npose = [1, 2, 3]\n", "s.toml")
    assert [key_line(str(p), f"object.waypoints[{k}]") for k in range(4)] == [3, 6, 6, 7]
    assert key_line(str(p), "object.waypoints[3][1]") == 7      # the row's start (a later index is within it)
    assert key_line(str(p), "object.waypoints[9]") == 2         # no such row: the key's own line
    assert key_line(str(p), "object.pose[2]") == 10             # one line: the key's line


@pytest.mark.parametrize("content,line,needle", [
    (b"[robot]\nname = 'x'\n[control\ndt_s = 0.02\n", 3, "(syntax)"),         # an unclosed header
    (b"[scenario]\nname = 'x'\n[object]\n[object]\n", 4, "(syntax)"),         # a table declared twice
    (b"# ok\n[robot]\n# Th\xe9ta\n", 3, "not UTF-8"),                           # a Latin-1 comment
])
def test_a_syntax_or_encoding_error_starts_file_colon_line(tmp_path, content, line, needle):
    """A TOML syntax error gave its line only inside tomllib's text (``bad.toml: key '(syntax)': ...
    (at line 3, column 9)``): every other mistake starts FILE:LINE:, the form an editor jumps to."""
    p = tmp_path / "bad.toml"
    p.write_bytes(content)
    for loader in (load_controller, load_scenario):
        with pytest.raises(ConfigError) as e:
            loader(str(p))
        assert e.value.line == line and str(e.value).startswith(f"{p}:{line}: key '"), str(e.value)
        assert needle in str(e.value)


def test_a_copy_of_a_shipped_file_under_its_bare_name_gets_line_numbers(tmp_path, monkeypatch):
    """``cp lce_ctrl/data/planar7.toml . && --config planar7.toml``: the bare name is the user's file
    here, not the shipped one, so its mistakes get their line like any other file's."""
    from lce_ctrl.config.errors import key_line

    monkeypatch.chdir(tmp_path)
    text = _base().replace("d0_mm = 40.0", "d0_mm = -4.0")
    (tmp_path / "planar7.toml").write_text(text)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith("d0_mm"))
    assert key_line("planar7.toml", "ee_avoid.d0_mm") == line
    with pytest.raises(ConfigError) as e:
        load_controller("planar7.toml")
    assert str(e.value).startswith(f"planar7.toml:{line}: key 'ee_avoid.d0_mm'"), str(e.value)


def test_a_controller_file_given_as_the_scenario_and_the_reverse_say_so(tmp_path, capsys):
    """``run my_robot.toml`` said "arm_avoid: an unknown table; expected one of object, obstacles, scenario"."""
    from lce_ctrl.cli.bench import main

    ctrl = _write(tmp_path, _base(), "my_robot.toml")
    scene = _write(tmp_path, (Path(default_controller_path()).parent / "scenarios" / "fig9.toml").read_text(),
                   "my_scene.toml")
    out = tmp_path / "o"
    for argv, needles in ((["run", str(ctrl)], ("key 'robot'", "this is a controller file, not a scenario",
                                                 f"--config {ctrl}")),
                          (["run", "fig8", "--config", str(scene)], ("key 'scenario'", "this is a scenario file",
                                                                      f"lce-bench run {scene}"))):
        assert main(argv + ["--link", "direct", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and all(n in err for n in needles), err
        assert not out.exists()


@pytest.mark.parametrize("command,port", [("plant", "--rs485"), ("vision", "--sci")])
def test_an_emulator_given_a_controller_file_is_not_sent_to_a_config_option_it_lacks(tmp_path, capsys, command, port):
    """``plant --scenario my_robot.toml`` said "give a controller file as --config my_robot.toml": the
    emulators have no --config (argparse then refused it)."""
    from lce_ctrl.cli.bench import main

    ctrl = _write(tmp_path, _base(), "my_robot.toml")
    assert main([command, "--scenario", str(ctrl), "--link", "virtual", port, "loop://"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "this is a controller file, not a scenario" in err, err
    assert "--config" not in err and "give --scenario a scenario name" in err, err


def test_a_one_element_list_is_counted_in_the_singular(tmp_path):
    """The messages said "1 values"."""
    text = _base().replace("gains = [38.0, 74.0, 38.0, 38.0]", "gains = [38.0]")
    with pytest.raises(ConfigError) as e:
        load_controller(_write(tmp_path, text))
    assert "1 value" in str(e.value) and "1 values" not in str(e.value), str(e.value)


@pytest.mark.parametrize("clearance,key,needle", [
    ({"guard_mm": 5.0}, "clearance.guard_mm", "guard_mm > margin_mm"),     # no ramp between the two
    ({"margin_mm": 30.0}, "clearance.guard_mm", "guard_mm > margin_mm"),
    ({"evade_passes": 0}, "clearance.evade_passes", ">= 1"),
    ({"evade_passes": 9}, "clearance.evade_passes", "<= 8"),
    ({"margin_mm": -1.0}, "clearance.margin_mm", ">= 0"),
    ({"margin": 5.0}, "clearance.margin", "margin_mm"),                    # a misspelt key: did you mean
])
def test_bad_clearance_values_name_the_key(clearance, key, needle):
    from lce_ctrl.config import ConfigError
    from lce_ctrl.config.controller import parse_controller
    from lce_ctrl.config.schema import read_toml

    data = read_toml(default_controller_path())
    data["clearance"].update(clearance)
    with pytest.raises(ConfigError) as err:
        parse_controller(data, "mine.toml")
    assert key in str(err.value) and needle in str(err.value), str(err.value)


def test_the_clearance_table_reaches_the_law():
    """fig11's arm slides along its obstacle at the margin: 5 mm shipped, 12 mm when the file says so."""
    from lce_ctrl.config import load_scenario
    from lce_ctrl.config.controller import parse_controller
    from lce_ctrl.config.schema import read_toml
    from lce_ctrl.core import make_core
    from lce_ctrl.law.default import build_paper_law
    from lce_ctrl.sim.runner import simulate

    data = read_toml(default_controller_path())
    data["clearance"]["margin_mm"] = 12.0
    law = build_paper_law(parse_controller(data, "mine.toml"))
    m = simulate(law, make_core("casadi64", law), load_scenario("fig11"), progress=False).metrics
    assert m["collisions"] == 0 and 11.5 <= m["min_clearance_mm"] < 13.0, m["min_clearance_mm"]


@pytest.mark.parametrize("dist_mm,ok", [(40.0, True), (40.1, False), (41.0, False)])
def test_the_object_speed_limit_is_400_mm_s(tmp_path, dist_mm, ok):
    """A leg of dist_mm in 0.1 s: 400 mm/s is allowed (section IV-B's limit), 401 and 410 mm/s refused."""
    p = _write(tmp_path, '[scenario]\nname="x"\nduration_s=1\ntheta0_deg=[0,0,0,0,0,0,0]\n'
               f'[object]\nmotion="waypoints"\nwaypoints=[[0,300,0,0],[0.1,{300 + dist_mm},0,0]]\n', "s.toml")
    if ok:
        assert load_scenario(str(p)).object.max_speed(1.0) == pytest.approx(400.0, rel=1e-9)
    else:
        with pytest.raises(ConfigError, match=f"a peak speed of {dist_mm * 10:.0f} mm/s.*at most 400 mm/s"):
            load_scenario(str(p))


def test_max_speed_samples_up_to_the_end_of_the_run():
    """The last 10 ms of the run count: a 5 mm jump in its last 10 ms is 500 mm/s."""
    from lce_ctrl.config.scenario import Trajectory

    traj = Trajectory("waypoints", (0.0, 0.0), waypoints=((0.0, 0.0, 0.0), (0.99, 0.0, 0.0), (1.0, 5.0, 0.0)))
    assert traj.max_speed(1.0) == pytest.approx(500.0, rel=1e-6)
    assert traj.max_speed(0.98) == 0.0


@pytest.mark.parametrize("old,new,key,found,expected", [
    # TOML's true is no number: Python's bool is an int, and True would have run as dt_s = 1 s
    ("dt_s = 0.02", "dt_s = true", "control.dt_s", "True", "a number (> 0.0)"),
    # nor an integer: seed = true would have been seed 1
    ("seed = 12345", "seed = true", "ee_avoid.seed", "True", "an integer (>= 1 and <= 30268)"),
    # a key without bounds still takes finite numbers only (NaN passes every comparison)
    ("wrap_slack_mm = 0.0", "wrap_slack_mm = nan", "ee_avoid.wrap_slack_mm", "nan", "a finite number"),
    # the count found is the file's, the count expected the table's
    ("alpha = [400, 280, 2]", "alpha = [400, 280]", "neuron.alpha", "'2 values'", "3 values"),
])
def test_a_mistyped_value_gives_what_was_found_and_what_belongs(tmp_path, old, new, key, found, expected):
    """The whole "found X; expected Y" of a value of the wrong type, a NaN and a short list."""
    text = _base()
    assert old in text, old
    with pytest.raises(ConfigError) as ei:
        load_controller(_write(tmp_path, text.replace(old, new, 1)))
    assert ei.value.key == key, str(ei.value)
    assert f"found {found}; expected {expected}" in str(ei.value), str(ei.value)


def test_a_value_on_an_inclusive_lower_bound_is_accepted(tmp_path):
    """``low`` without ``strict`` includes the bound: d0_mm = 0 and a joint limit of -360 deg load."""
    text = _base().replace("d0_mm = 40.0", "d0_mm = 0.0", 1).replace(
        "joint_min_deg = [-170.0,", "joint_min_deg = [-360.0,", 1)
    cfg = load_controller(_write(tmp_path, text))
    assert cfg.d0_mm == 0.0
    assert cfg.joint_min_rad[0] == pytest.approx(-2 * math.pi, rel=1e-15)


def test_of_two_unknown_keys_the_first_in_alphabetical_order_is_named(tmp_path):
    """One message, and the same one every time: the first misspelt key by name, not the last."""
    text = _base().replace("theta1 = 0.6", "theta1 = 0.6\ntheta9 = 1.0\ntheta8 = 1.0", 1)
    with pytest.raises(ConfigError) as ei:
        load_controller(_write(tmp_path, text))
    assert ei.value.key == "ee_avoid.theta8", str(ei.value)


def test_a_file_of_exactly_the_size_limit_is_read(tmp_path, monkeypatch):
    """The limit is the most read, not the least refused: a file of exactly MAX_TOML_BYTES loads,
    one byte more does not (the limit lowered to 1 MiB here, so that the test writes 2 MiB, not 128)."""
    from lce_ctrl.config import schema

    monkeypatch.setattr(schema, "MAX_TOML_BYTES", 2**20)
    head = b"[robot]\nname = 'x'\n# "
    p = tmp_path / "big.toml"
    p.write_bytes(head + b"x" * (2**20 - len(head) - 1) + b"\n")
    assert p.stat().st_size == 2**20
    assert schema.read_toml(str(p)) == {"robot": {"name": "x"}}
    p.write_bytes(head + b"x" * (2**20 - len(head)) + b"\n")
    with pytest.raises(ConfigError) as e:
        schema.read_toml(str(p))
    assert e.value.key == "(file)" and e.value.found == "more than 1 MiB", str(e.value)


def test_a_blank_path_is_an_empty_path_not_a_missing_file():
    """``--config "$CFG"`` with CFG set to spaces names no file: said so, not 'no such file'."""
    from lce_ctrl.config.schema import read_toml

    with pytest.raises(ConfigError) as e:
        read_toml("   ")
    assert e.value.found == "an empty path" and e.value.key == "(file)", str(e.value)


@pytest.mark.parametrize("spec,expected", [
    ({"kind": "int", "low": 1, "high": 8}, "an integer (>= 1 and <= 8)"),
    ({"kind": "float", "low": 0.0, "strict": True}, "a number (> 0.0)"),
    ({"kind": "str", "choices": ("scale", "norm")}, "a string (one of scale, norm)"),
    ({"kind": "bool"}, "true or false"),
    ({"kind": "vector", "length": 3, "low": 0.0}, "a list of 3 numbers (each >= 0.0)"),
])
def test_a_missing_required_key_says_what_its_kind_holds(spec, expected):
    """``check_table``'s message for a required key without a ``doc``, for each kind of key."""
    from lce_ctrl.config.schema import Key, check_table

    with pytest.raises(ConfigError) as e:
        check_table("t.toml", "tab", {}, {"k": Key(required=True, **spec)})
    assert e.value.key == "tab.k" and e.value.found == "nothing (missing)"
    assert e.value.expected == expected, str(e.value)


def test_no_gains_at_all_is_counted_as_zero_values(tmp_path):
    """``gains = []`` is a list of the wrong length like any other: '0 values' (plural), not '0 value'."""
    text = _base().replace("gains = [38.0, 74.0, 38.0, 38.0]", "gains = []")
    with pytest.raises(ConfigError) as e:
        load_controller(_write(tmp_path, text))
    assert e.value.key == "arm_avoid.gains", str(e.value)
    assert e.value.found == "0 values" and e.value.expected == "4 values (control.max_obstacles)", str(e.value)


def test_a_top_level_key_is_looked_for_above_the_first_table_only(tmp_path):
    """``seed = 1`` above every table is the top-level key ``seed`` (its line); the same name set inside
    ``[robot]`` is robot.seed, not it (no line: the key is not in the file)."""
    from lce_ctrl.config.errors import key_line

    p = _write(tmp_path, "# a comment\nseed = 1\n[robot]\nname = 'x'\n")
    assert key_line(str(p), "seed") == 2
    assert key_line(str(p), "name") is None
    assert key_line(str(p), "robot.name") == 4


@pytest.mark.parametrize("word,choices,expected", [
    ("fig8", list_scenarios(), ""),                          # a right name: nothing to suggest
    ("fgi8", list_scenarios(), " (did you mean 'fig8'?)"),   # two letters swapped: the closest spelling
    # a name with its .toml: the name without it (difflib alone finds no 'all' in 'all.toml')
    ("all.toml", ["all", "random"], " (did you mean 'all'?)"),
    ("   all   ", ["all", "random"], " (did you mean 'all'?)"),  # pasted with blanks around it
    # a prefix of two names says neither, and neither is close enough to be guessed
    ("fig9", ["fig9_onpath", "fig9_offpath_long"], ""),
])
def test_did_you_mean_suggests_only_the_name_meant(word, choices, expected):
    """The one name a mistyped word was meant as, or nothing when the word is right or ambiguous."""
    from lce_ctrl.config.errors import did_you_mean

    assert did_you_mean(word, choices) == expected


def test_the_pseudo_files_of_messages_are_never_searched_for_a_line(tmp_path, monkeypatch):
    """'(scenario)', '(command line)': what a message names instead of a file, even when the folder
    happens to hold a file of that name (with a key of that name in it)."""
    from lce_ctrl.config.errors import key_line

    monkeypatch.chdir(tmp_path)
    (tmp_path / "(scenario)").write_text("name = 'x'\n")
    assert key_line("(scenario)", "name") is None
    assert key_line(str(tmp_path / "(scenario)"), "name") == 1  # the same file by its path: a file


def test_an_obstacle_radius_defaults_to_20_mm_and_must_be_positive(tmp_path):
    """radius_mm left out is 20 mm; 0 mm (a point nothing can collide with) is refused."""
    obstacle = '[[obstacles]]\nposition_mm = [300.0, 100.0]\n'
    sc = load_scenario(str(_write(tmp_path, _SCENE + _OBJECT + obstacle, "s.toml")))
    assert sc.obstacles[0].radius_mm == 20.0
    err = _refused_scenario(tmp_path, _SCENE + _OBJECT + obstacle + "radius_mm = 0.0\n", "s0.toml")
    assert err.key == "obstacles[0].radius_mm" and err.expected == "a number > 0.0", str(err)


def test_a_single_waypoint_is_refused(tmp_path):
    """One row is no path (and interpolation of one row would be a static pose under another motion's name)."""
    obj = '[object]\nmotion = "waypoints"\nwaypoints = [[0.0, 203.0, 296.0, 1.535]]\n'
    err = _refused_scenario(tmp_path, _SCENE + obj)
    assert err.key == "object.waypoints" and "at least 2 rows" in err.expected, str(err)


def test_a_circle_starts_at_its_phase_in_degrees(tmp_path):
    """phase_deg = 90: the obstacle starts a quarter turn round, straight above the centre; a quarter
    period later (2.5 s of 10 s) it is at 180 deg, left of the centre."""
    block = ('[[obstacles]]\nmotion = "circle"\ncenter_mm = [300.0, 0.0]\norbit_radius_mm = 50.0\n'
             'period_s = 10.0\nphase_deg = 90.0\n')
    traj = load_scenario(str(_write(tmp_path, _SCENE + _OBJECT + block, "s.toml"))).obstacles[0].trajectory
    assert traj.at(0.0) == pytest.approx([300.0, 50.0], abs=1e-9)
    assert traj.at(2.5) == pytest.approx([250.0, 0.0], abs=1e-9)


def test_max_speed_sees_a_jump_across_its_chunks_of_samples():
    """max_speed samples in chunks of 100,000 (1000 s at 10 ms): a 5 mm jump between the last sample
    of one chunk (999.99 s) and the first of the next (1000 s) is 500 mm/s like any other."""
    from lce_ctrl.config.scenario import Trajectory

    traj = Trajectory("waypoints", (0.0, 0.0),
                      waypoints=((0.0, 0.0, 0.0), (999.99, 0.0, 0.0), (1000.0, 5.0, 0.0)))
    assert traj.max_speed(1000.5) == pytest.approx(500.0, rel=1e-6)


def test_a_neuron_table_without_a_robot_is_a_controller_file_not_a_scenario(tmp_path):
    """A controller file cut down to its [neuron] table (a calibration to paste) is still no scenario."""
    p = _write(tmp_path, "[neuron]\nalpha = [400, 280, 2]\n", "n.toml")
    with pytest.raises(ConfigError) as e:
        load_scenario(str(p))
    assert e.value.key == "neuron" and "this is a controller file" in str(e.value.found), str(e.value)


@pytest.mark.parametrize("motion_block,stop,needle", [
    ('motion = "waypoints"\nwaypoints = [[0.0, 203.0, 296.0, 1.5], [1.0, 223.0, 296.0, 1.5]]\n', 0.5,
     "at or after the object's last waypoint (1 s)"),
    ('motion = "circle"\ncenter_mm = [203.0, 296.0]\norbit_radius_mm = 10.0\nperiod_s = 10.0\n'
     'pose = [0.0, 0.0, 1.5]\n', 1.0, "motion 'circle' never stops"),
])
def test_a_declared_stop_must_be_where_the_object_stops(tmp_path, motion_block, stop, needle):
    """object_stops_at_s half a second before the last waypoint, or for a circling object: refused."""
    scene = _SCENE + f"object_stops_at_s = {stop}\n"
    err = _refused_scenario(tmp_path, scene + "[object]\n" + motion_block)
    assert err.key == "scenario.object_stops_at_s" and needle in err.expected, str(err)


def test_a_stop_at_the_last_waypoint_is_accepted(tmp_path):
    """The boundary of the check above: stopping exactly at the last waypoint's time is right."""
    scene = _SCENE + "object_stops_at_s = 1.0\n"
    obj = '[object]\nmotion = "waypoints"\nwaypoints = [[0.0, 203.0, 296.0, 1.5], [1.0, 223.0, 296.0, 1.5]]\n'
    assert load_scenario(str(_write(tmp_path, scene + obj, "s.toml"))).object_stops_at_s == 1.0


def test_obstacles_as_one_table_instead_of_an_array_of_tables(tmp_path):
    """``[obstacles]`` for ``[[obstacles]]``: the brackets are named, not the table's first key."""
    block = "[obstacles]\nposition_mm = [300.0, 100.0]\n"
    err = _refused_scenario(tmp_path, _SCENE + _OBJECT + block)
    assert err.key == "obstacles" and err.expected == "an array of tables [[obstacles]]", str(err)


def test_a_missing_shipped_name_with_a_folder_and_toml_is_a_missing_file(tmp_path, monkeypatch):
    """``scenes/fig8.toml`` (no such file) is a path: the hint is that the shipped one has no folder,
    not to drop the .toml (``fig8.toml`` alone gets that one)."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError) as e:
        load_scenario("scenes/fig8.toml")
    assert e.value.expected == ("an existing scenario file (the shipped scenario is named 'fig8', "
                                "without a folder)"), str(e.value)
    with pytest.raises(ConfigError) as e:
        load_scenario("fig8.toml")
    assert "name it without .toml" in e.value.expected, str(e.value)


def test_a_start_angle_beyond_a_full_turn_is_refused_by_the_scenario_itself(tmp_path):
    """theta0_deg is checked against +-360 deg when the scenario loads (the joint limits only when it is
    paired with a controller): 400 deg is no start angle of any arm."""
    scene = _SCENE.replace("theta0_deg = [-10.0,", "theta0_deg = [400.0,", 1)
    err = _refused_scenario(tmp_path, scene + _OBJECT)
    assert err.key == "scenario.theta0_deg[0]" and err.expected == "a number >= -360.0 and <= 360.0", \
        str(err)


def test_a_negative_arm_gain_is_refused(tmp_path):
    """scenario.arm_gains are K (>= 0): a negative one would pull the arm onto the obstacle."""
    scene = _SCENE + "arm_gains = [38.0, -1.0]\n"
    err = _refused_scenario(tmp_path, scene + _OBJECT)
    assert err.key == "scenario.arm_gains[1]" and err.expected == "a number >= 0.0", str(err)


def test_a_linear_motion_without_its_velocity_is_named(tmp_path):
    """motion = "linear" with only a start: the velocity is asked for, not a numpy broadcasting traceback."""
    obj = '[object]\nmotion = "linear"\npose = [203.0, 296.0, 1.535]\n'
    err = _refused_scenario(tmp_path, _SCENE + obj)
    assert err.key == "object.velocity" and err.expected == "a list of 3 numbers for motion 'linear'", \
        str(err)


def test_a_tracking_bound_of_zero_is_refused(tmp_path):
    """tracking_bound_mm is a distance the EE must stay within: 0 mm no run can meet (> 0)."""
    scene = _SCENE + "tracking_bound_mm = 0.0\n"
    err = _refused_scenario(tmp_path, scene + _OBJECT)
    assert err.key == "scenario.tracking_bound_mm" and err.expected == "a number > 0.0", str(err)



def test_a_tiny_value_of_a_key_that_may_be_zero_is_accepted(tmp_path):
    """Only a key that must be > 0 refuses a value float32 flushes to 0: d0_mm (>= 0) takes 1e-50."""
    cfg = load_controller(_write(tmp_path, _base().replace("d0_mm = 40.0", "d0_mm = 1e-50", 1)))
    assert cfg.d0_mm == 1e-50


def test_each_controller_key_reaches_its_own_field(tmp_path):
    """Keys of one kind next to each other (two bools, two dampings) go to their own fields, and joint
    speeds are converted to rad/s like the joint limits: 150 deg/s is 5 pi / 6 rad/s."""
    text = _base().replace("arm_aware = true", "arm_aware = false", 1).replace(
        "point_dls_lambda_mm2 = 400.0", "point_dls_lambda_mm2 = 900.0", 1).replace(
        "margin_time_s = 0.1", "margin_time_s = 0.3", 1)
    cfg = load_controller(_write(tmp_path, text))
    assert cfg.clearance_margin_time_s == 0.3 and cfg.clearance_margin_mm == 5.0
    assert cfg.ee_arm_aware is False and cfg.ee_unwind is True
    assert cfg.point_dls_lambda_mm2 == 900.0 and cfg.dls_lambda_mm2 == 400.0
    assert cfg.joint_speed_max_rad_s[0] == pytest.approx(5 * math.pi / 6, rel=1e-15)
    assert cfg.joint_speed_max_rad_s[1] == pytest.approx(math.pi, rel=1e-15)  # 180 deg/s


def test_a_scenario_file_with_only_an_object_given_as_config_says_so(tmp_path):
    """A scenario without its [scenario] table (an [object] only) is still not a controller file."""
    p = _write(tmp_path, "[object]\npose = [203.0, 296.0, 1.535]\n", "s.toml")
    with pytest.raises(ConfigError) as e:
        load_controller(p)
    assert e.value.key == "object" and "this is a scenario file" in str(e.value.found), str(e.value)


def test_the_shipped_controller_is_named_by_its_file_name():
    """Without --config the messages and the manifest name 'planar7.toml', not the install path."""
    assert load_controller().source == "planar7.toml"
    assert load_controller(default_controller_path()).source == default_controller_path()


def test_a_negative_wrap_slack_is_accepted(tmp_path):
    """wrap_slack_mm has no bounds: > 0 makes the shadow act less often, < 0 more often."""
    cfg = load_controller(_write(tmp_path, _base().replace("wrap_slack_mm = 0.0", "wrap_slack_mm = -10.0", 1)))
    assert cfg.ee_wrap_slack_mm == -10.0


def test_a_run_of_exactly_the_most_steps_fits_and_one_step_more_does_not(tmp_path):
    """MAX_STEPS is the most a run may take: 10,000,000 steps of 2^-7 s (78,125 s, under a day) fit,
    10,000,001 do not (dt a power of two so that the step counts are exact)."""
    from lce_ctrl.config.fit import check_scenario_fits
    from lce_ctrl.config.scenario import MAX_STEPS

    sc = load_scenario(str(_write(tmp_path, _SCENE + _OBJECT, "s.toml")))
    cfg = load_controller().with_overrides(dt_s=2.0**-7)
    assert MAX_STEPS == 10_000_000
    check_scenario_fits(sc, cfg, 78_125.0)
    with pytest.raises(ConfigError) as e:
        check_scenario_fits(sc, cfg, 78_125.0 + 2.0**-7)
    assert e.value.key == "--duration" and "10,000,000 steps" in e.value.expected, str(e.value)


def _fits(tmp_path: Path, scene: str, obstacles: int = 0, duration_s: float | None = None) -> None:
    """check_scenario_fits of ``scene`` + _OBJECT + ``obstacles`` static obstacles, with the shipped controller."""
    from lce_ctrl.config.fit import check_scenario_fits

    block = "".join(f"[[obstacles]]\nposition_mm = [{300 + 50 * i}.0, -200.0]\n" for i in range(obstacles))
    check_scenario_fits(load_scenario(str(_write(tmp_path, scene + _OBJECT + block, "s.toml"))), load_controller(),
                        duration_s)


def test_the_limits_of_what_fits_the_shipped_controller_are_inclusive(tmp_path):
    """Start angles on the joint limits (-170 and 150 deg), as many obstacles and gains as the 4 slots,
    and a run of 0.55 steps (rounded to 1; half a step rounds to even, 0) all fit."""
    scene = _SCENE.replace("theta0_deg = [-10.0, 10.0,", "theta0_deg = [-170.0, 150.0,", 1)
    _fits(tmp_path, scene + "arm_gains = [1.0, 2.0, 3.0, 4.0]\n", obstacles=4, duration_s=0.011)


@pytest.mark.parametrize("edit,obstacles,duration_s,key", [
    (lambda s: s.replace("theta0_deg = [-10.0,", "theta0_deg = [-170.5,", 1), 0, None, "scenario.theta0_deg[0]"),
    (lambda s: s.replace("theta0_deg = [-10.0, 10.0,", "theta0_deg = [-10.0, 150.5,", 1), 0, None,
     "scenario.theta0_deg[1]"),
    (lambda s: s, 5, None, "obstacles"),
    (lambda s: s + "arm_gains = [1.0, 2.0, 3.0, 4.0, 5.0]\n", 0, None, "scenario.arm_gains"),
    (lambda s: s, 0, 0.009, "--duration"),  # under half of the 20 ms step: no step at all
])
def test_one_past_each_limit_does_not_fit(tmp_path, edit, obstacles, duration_s, key):
    """Half a degree past a joint limit, a fifth obstacle or gain for 4 slots, a run of no step: refused."""
    with pytest.raises(ConfigError) as e:
        _fits(tmp_path, edit(_SCENE), obstacles, duration_s)
    assert e.value.key == key, str(e.value)


@pytest.mark.parametrize("stop,duration_s,ok", [
    (1.5, None, True),    # stops half a second before the end of its 2 s
    (1.5, 1.0, True),     # a run cut short: the stop may come after its end
    (2.0, None, False),   # at the very end: it never stops within the run
    (2.0, 3.0, True),     # a run made longer: there is time after the stop
    (3.0, 3.0, False),    # at the end of the longer run
])
def test_the_object_must_stop_before_the_end_of_the_longer_of_the_two_durations(tmp_path, stop, duration_s, ok):
    """object_stops_at_s against max(the run, the scenario's duration_s): the stop must come before it."""
    from lce_ctrl.config.fit import check_scenario_fits

    scene = _SCENE + f"object_stops_at_s = {stop}\n"
    obj = f'[object]\nmotion = "waypoints"\nwaypoints = [[0.0, 203.0, 296.0, 1.5], [{stop}, 223.0, 296.0, 1.5]]\n'
    sc = load_scenario(str(_write(tmp_path, scene + obj, "s.toml")))
    if ok:
        check_scenario_fits(sc, load_controller(), duration_s)
    else:
        with pytest.raises(ConfigError) as e:
            check_scenario_fits(sc, load_controller(), duration_s)
        assert e.value.key == "scenario.object_stops_at_s" and f"({max(2.0, duration_s or 0):g} s)" in e.value.expected


def test_a_velocity_beyond_float32_between_two_chunks_of_steps_is_found(tmp_path):
    """The float32 check samples in chunks of 100,000 steps (2000 s at 20 ms): an obstacle that jumps
    1e38 mm between the last step of one chunk (1999.98 s) and the first of the next (2000 s) moves at
    5e39 mm/s there, beyond float32, although every position fits."""
    from lce_ctrl.config.fit import check_float32_inputs

    block = '[[obstacles]]\nmotion = "waypoints"\nwaypoints = [[0.0, 0.0, -300.0], [1999.98, 0.0, -300.0], ' \
            '[2000.0, 1e38, -300.0]]\n'
    sc = load_scenario(str(_write(tmp_path, _SCENE + _OBJECT + block, "s.toml")))
    with pytest.raises(ConfigError) as e:
        check_float32_inputs(sc, 2000.1, 0.02)
    assert e.value.key == "obstacles[0]" and e.value.found == "velocity x = 5e+39 mm/s at t = 2000 s", str(e.value)


@pytest.mark.parametrize("block,key,found", [
    ("position_mm = [300.0, -300.0]\nradius_mm = 500.0\n", None, None),     # the largest radius it carries
    ("position_mm = [300.0, -300.0]\nradius_mm = 500.5\n", "obstacles[0].radius_mm", 500.5),
    ("position_mm = [-2000.0, 2000.0]\n", None, None),                     # on the edge of its coordinates
    ("position_mm = [-2000.5, 0.0]\n", "obstacles[0]", "x = -2000.5 mm at t = 0 s"),
    ("position_mm = [0.0, -2000.5]\n", "obstacles[0]", "y = -2000.5 mm at t = 0 s"),
    # beyond only at the last step of the 2 s run (1999.94 mm at 1.98 s)
    ('motion = "linear"\nposition_mm = [1990.0, 0.0]\nvelocity = [5.02, 0.0]\n', "obstacles[0]",
     "x = 2000.04 mm at t = 2 s"),
])
def test_the_vision_range_is_inclusive_and_both_signs_count(tmp_path, block, key, found):
    """What the vision packet carries: a radius up to 500 mm, coordinates within +-2000 mm (both ends)."""
    from lce_ctrl.config.fit import check_vision_range

    sc = load_scenario(str(_write(tmp_path, _SCENE + _OBJECT + "[[obstacles]]\n" + block, "s.toml")))
    if key is None:
        check_vision_range(sc, 2.0, 0.02)
    else:
        with pytest.raises(ConfigError) as e:
            check_vision_range(sc, 2.0, 0.02)
        assert e.value.key == key and e.value.found == found, str(e.value)


def test_the_shipped_supervisor_table_is_the_measured_default(cfg):
    from lce_ctrl.config.supervisor import SupervisorSettings

    assert cfg.supervisor == SupervisorSettings()
    assert (cfg.supervisor.every_steps, cfg.supervisor.horizon_steps, cfg.supervisor.max_iters) == (10, 50, 200)


def test_supervisor_settings_come_from_the_file_and_leave_the_firmware_digest_alone(tmp_path, cfg):
    text = _base().replace("max_iters = 200 ", "max_iters = 50 ").replace("backoff = true ", "backoff = false ")
    mine = load_controller(_write(tmp_path, text))
    assert mine.supervisor.max_iters == 50 and mine.supervisor.backoff is False
    assert mine.supervisor.goals == cfg.supervisor.goals
    assert mine.digest() == cfg.digest()  # the generated firmware does not change with them


@pytest.mark.parametrize("old,new,key,needle", [
    ("every_steps = 10 ", "every_steps = 0 ", "supervisor.every_steps", ">= 1"),
    ("substeps = 4 ", "substeps = 65 ", "supervisor.substeps", "<= 64"),
    ("escape_iters = 10 ", "escape_iters = -1 ", "supervisor.escape_iters", ">= 0"),
    ("backoff = true ", "backoff = 1 ", "supervisor.backoff", "true or false"),
    ("max_iters = 200 ", "max_iter = 200 ", "supervisor.max_iter", "max_iters"),       # did you mean
    ("stall_after_s = 1.0 ", "stall_after_s = inf ", "supervisor.stall_after_s", "finite"),
])
def test_bad_supervisor_values_name_the_key(tmp_path, old, new, key, needle):
    text = _base()
    assert old in text
    with pytest.raises(ConfigError) as err:
        load_controller(_write(tmp_path, text.replace(old, new)))
    msg = str(err.value)
    assert key in msg and needle in msg and "c.toml" in msg, msg


def test_a_supervisor_key_in_another_table_names_its_own(tmp_path):
    text = _base().replace("max_obstacles = 4 ", "max_obstacles = 4\nhorizon_steps = 50\n")
    with pytest.raises(ConfigError) as err:
        load_controller(_write(tmp_path, text))
    assert "control.horizon_steps" in str(err.value) and "[supervisor]" in str(err.value), str(err.value)


def test_the_suite_method_runs_the_files_supervisor_settings(tmp_path, cfg):
    """``lce_route`` decides at the file's rate: 50 decisions in a 10 s scene at every_steps = 10, one at 10,000."""
    import dataclasses

    from lce_ctrl.compare.methods import LCE_ROUTE, rollout_core_for
    from lce_ctrl.compare.random_suite import random_scene
    from lce_ctrl.config.supervisor import SupervisorSettings
    from lce_ctrl.core import make_core

    rare = cfg.with_overrides(supervisor=SupervisorSettings(every_steps=10_000))
    law = LCE_ROUTE.build(rare)
    scene = random_scene(0, 0, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad)
    run = LCE_ROUTE.simulate(law, make_core("casadi64", law), scene, (0, 0), rollout_core_for(law))
    assert run.metrics["supervisor"]["decisions"] == 1
    assert dataclasses.replace(rare, supervisor=cfg.supervisor) == cfg


def test_an_error_shows_a_long_value_shortened_and_an_array_of_tables_by_name(tmp_path):
    """A 20,000-row waypoint table printed 570 KB in its one line; [[robot]] printed the whole table."""
    from lce_ctrl.config.errors import ConfigError as Err

    rows = [[0.01 * i, 165.0, 441.0, 1.5] for i in range(20_000)]
    msg = str(Err("f.toml", "object", {"motion": "waypoints", "waypoints": rows}, "a table"))
    assert len(msg) < 400 and "waypoints" in msg, msg
    assert "an array of 1 table ([[...]])" in str(Err("f.toml", "robot", [{"name": "x"}], "a table [robot]"))
    path = "/a/" + "p" * 200 + "/s.json"
    assert path in str(Err("(command line)", "--stats", path, "a file"))  # a path is shown whole


def test_an_error_in_a_file_with_a_utf8_bom_names_its_line(tmp_path):
    text = Path(default_controller_path()).read_text().replace("critical_points_per_link = 5", "critical_points_per_link = 500")
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + text.encode())
    with pytest.raises(ConfigError) as e:
        load_controller(str(p))
    line = next(i for i, s in enumerate(text.splitlines(), 1) if s.startswith("critical_points_per_link"))
    assert str(e.value).startswith(f"{p}:{line}: key 'robot.critical_points_per_link'"), str(e.value)


def test_an_integer_key_out_of_range_says_an_integer(tmp_path):
    text = Path(default_controller_path()).read_text()
    assert "max_obstacles = 4" in text
    p = tmp_path / "c.toml"
    p.write_text(text.replace("max_obstacles = 4", "max_obstacles = 0"))
    with pytest.raises(ConfigError, match="expected an integer >= 1"):
        load_controller(str(p))


def test_a_list_of_lists_of_links_is_named_as_the_wrong_type(tmp_path):
    """[[200, 150], [100, 60]] was answered "found '2 links'; expected at least 4 links"."""
    text = _base().replace("link_lengths_mm = [118.0, 88.0, 88.0, 88.0, 88.0, 88.0, 57.85]",
                           "link_lengths_mm = [[200.0, 150.0], [100.0, 60.0]]")
    with pytest.raises(ConfigError) as e:
        load_controller(_write(tmp_path, text))
    assert e.value.key == "robot.link_lengths_mm[0]" and "expected a number" in str(e.value), str(e.value)


def test_text_nested_too_deep_is_not_toml():
    """``sweep --set key=[[[...]]]`` 600 deep raised a RecursionError out of the TOML reader."""
    from lce_ctrl.config.schema import parse_toml_text

    assert parse_toml_text("x = " + "[" * 600 + "]" * 600) is None
    assert parse_toml_text("x = " + "[" * 20 + "]" * 20) == {"x": [[[[[[[[[[[[[[[[[[[[]]]]]]]]]]]]]]]]]]]]}
