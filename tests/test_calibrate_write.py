"""``lce-bench calibrate --write``: the [neuron] table is replaced in place, nothing else moves."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import pytest

from lce_ctrl.calibrate import write_neuron_table
from lce_ctrl.cli.bench import main as bench_main
from lce_ctrl.config import ConfigError, default_controller_path, load_controller
from lce_ctrl.config.schema import read_toml

DATA = Path(__file__).resolve().parents[1] / "lce_ctrl" / "data"


def _calibrated(params):
    return dataclasses.replace(params, alpha=tuple(2.0 * a for a in params.alpha))


def test_the_table_is_replaced_not_the_comment_that_names_it(tmp_path):
    # planar7_table2.toml mentions "[neuron]" in a comment above the real table
    path = tmp_path / "my_robot.toml"
    shutil.copy(DATA / "planar7_table2.toml", path)
    before_text, before = path.read_text(), read_toml(str(path))
    assert before_text.index("[neuron]") < before_text.index("\n[neuron]")
    params = _calibrated(load_controller(path).neuron)
    write_neuron_table(path, params, "test")
    after = read_toml(str(path))
    assert {k: v for k, v in after.items() if k != "neuron"} == {k: v for k, v in before.items() if k != "neuron"}
    assert tuple(after["neuron"]["alpha"]) == pytest.approx(params.alpha)
    assert after["neuron"]["calibrated_by"] == "test"
    assert path.read_text().splitlines()[3] == before_text.splitlines()[3]  # the comment line is untouched
    assert load_controller(path).neuron.alpha == pytest.approx(params.alpha)  # and the file still loads


def test_a_file_without_the_table_gets_one_appended(tmp_path):
    path = tmp_path / "c.toml"
    text = (DATA / "planar7.toml").read_text()
    head = text.index("\n[neuron]")
    nxt = text.find("\n[", head + 1)
    path.write_text(text[:head + 1] + (text[nxt + 1:] if nxt >= 0 else ""))
    assert "neuron" not in read_toml(str(path))
    params = load_controller(DATA / "planar7.toml").neuron
    write_neuron_table(path, params, "appended")
    assert read_toml(str(path))["neuron"]["calibrated_by"] == "appended"


def test_write_to_a_missing_file_fails_before_calibrating(tmp_path, capsys, monkeypatch):
    import lce_ctrl.calibrate as cal

    monkeypatch.setattr(cal, "calibrate", lambda *a, **k: pytest.fail("calibrated although the result had nowhere to go"))
    rc = bench_main(["calibrate", "--episodes", "1", "--rounds", "1", "--write", str(tmp_path / "none.toml")])
    err = capsys.readouterr().err
    assert rc == 2 and "no such file" in err and "cp " in err and len(err.strip().splitlines()) == 1


def test_an_unsafe_layout_leaves_the_file_unchanged(tmp_path):
    path = tmp_path / "odd.toml"
    shutil.copy(DATA / "planar7.toml", path)
    # an array in the [neuron] table that continues on a line starting with "[": valid TOML,
    # but it looks like the next table's header, so a splice would break the file
    text = path.read_text().replace("[neuron]", "[neuron]\nspare = [\n[1, 2],\n]", 1)
    path.write_text(text)
    read_toml(str(path))  # valid as written
    with pytest.raises(ConfigError, match="left as it is"):
        write_neuron_table(path, load_controller(DATA / "planar7.toml").neuron, "x")
    assert path.read_text() == text


def test_comments_heading_the_next_table_stay(tmp_path):
    path = tmp_path / "c.toml"
    text = (DATA / "planar7.toml").read_text()
    head = text.index("\n[neuron]")
    nxt = text.index("\n[", head + 1)
    text = text[:nxt + 1] + "# ---- the EE avoider, eq (17)-(24) ----\n" + text[nxt + 1:]
    path.write_text(text)
    write_neuron_table(path, load_controller(DATA / "planar7.toml").neuron, "kept")
    out = path.read_text()
    assert "# ---- the EE avoider, eq (17)-(24) ----\n[" in out and read_toml(str(path))["neuron"]["calibrated_by"] == "kept"


def test_an_unsafe_layout_fails_before_calibrating(tmp_path, capsys, monkeypatch):
    import lce_ctrl.calibrate as cal

    path = tmp_path / "odd.toml"
    path.write_text((DATA / "planar7.toml").read_text().replace("[neuron]", "[neuron]\nspare = [\n[1, 2],\n]", 1))
    monkeypatch.setattr(cal, "calibrate", lambda *a, **k: pytest.fail("calibrated although the file cannot take it"))
    assert bench_main(["calibrate", "--episodes", "1", "--rounds", "1", "--write", str(path)]) == 2
    assert "cannot edit safely" in capsys.readouterr().err


@pytest.mark.parametrize("args", [["--episodes", "0"], ["--episodes", "-3"], ["--rounds", "-1"], ["--seed", "-1"],
                                  ["--episodes", "99999999999999"],   # drew them all first: it looked hung
                                  ["--rounds", "101"]])                 # --rounds 100000 showed an ETA of 190 h
def test_bad_search_options_are_one_line_before_any_work(args, capsys, monkeypatch):
    import lce_ctrl.calibrate as cal

    monkeypatch.setattr(cal, "calibrate", lambda *a, **k: pytest.fail("calibrated with a bad option"))
    assert bench_main(["calibrate", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and args[0] in err and "Traceback" not in err


def test_a_table_with_a_non_finite_cost_is_never_written(tmp_path, capsys, monkeypatch):
    import lce_ctrl.calibrate as cal

    path = tmp_path / "mine.toml"
    shutil.copy(default_controller_path(), path)
    before = path.read_text()
    monkeypatch.setattr(cal, "calibrate", lambda cfg, **k: (cfg.neuron, {}, float("nan")))
    assert bench_main(["calibrate", "--episodes", "1", "--rounds", "0", "--write", str(path)]) == 2
    assert "finite training cost" in capsys.readouterr().err
    assert path.read_text() == before


@pytest.mark.parametrize("source,key", [
    (DATA / "scenarios" / "fig8.toml", "scenario"),           # a scenario given to --write by mistake
    (DATA / "planar7.toml", "control.dt_s"),                  # a controller file that is not valid itself
])
def test_write_refuses_a_file_that_is_not_a_valid_controller(tmp_path, capsys, monkeypatch, source, key):
    import lce_ctrl.calibrate as cal

    path = tmp_path / "target.toml"
    text = source.read_text().replace("dt_s = 0.02", "dt_s = -1.0", 1)
    path.write_text(text)
    monkeypatch.setattr(cal, "calibrate", lambda *a, **k: pytest.fail("calibrated although the file cannot take it"))
    assert bench_main(["calibrate", "--episodes", "1", "--rounds", "0", "--write", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err and f"key '{key}'" in err and "left as it is" in err, err
    assert path.read_text() == text


def _quick_calibrate(monkeypatch):
    import lce_ctrl.calibrate as cal

    monkeypatch.setattr(cal, "calibrate", lambda cfg, **k: (_calibrated(cfg.neuron), {}, 1.0))


def test_a_failed_write_prints_the_table_and_leaves_the_file_whole(tmp_path, capsys, monkeypatch):
    import errno
    import os

    path = tmp_path / "mine.toml"
    shutil.copy(default_controller_path(), path)
    before = path.read_text()
    _quick_calibrate(monkeypatch)

    def full_disk(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full_disk)
    assert bench_main(["calibrate", "--episodes", "1", "--rounds", "0", "--write", str(path)]) == 2
    out, err = capsys.readouterr()
    assert len(err.strip().splitlines()) == 1 and "No space left on device" in err and "Traceback" not in err
    assert "[neuron]" in out and "alpha = [800, 560, 4]" in out  # the result is not lost
    assert path.read_text() == before and sorted(p.name for p in tmp_path.iterdir()) == ["mine.toml"]


def test_an_unwritable_file_is_refused_before_calibrating(tmp_path, capsys, monkeypatch):
    import os

    import lce_ctrl.calibrate as cal

    path = tmp_path / "mine.toml"
    shutil.copy(default_controller_path(), path)
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **k: False if mode & os.W_OK else real_access(p, mode, **k))
    monkeypatch.setattr(cal, "calibrate", lambda *a, **k: pytest.fail("calibrated although the file cannot be written"))
    assert bench_main(["calibrate", "--episodes", "1", "--rounds", "0", "--write", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "cannot write" in err and str(path) in err


def test_the_write_keeps_mode_symlink_and_line_endings(tmp_path):
    import os
    import stat

    real = tmp_path / "robots" / "mine.toml"
    real.parent.mkdir()
    text = (DATA / "planar7.toml").read_text().replace("\n", "\r\n")  # edited on Windows
    real.write_bytes(text.encode())
    os.chmod(real, 0o640)
    link = tmp_path / "current.toml"
    link.symlink_to(real)
    params = _calibrated(load_controller(real).neuron)
    write_neuron_table(link, params, "crlf")
    assert link.is_symlink() and stat.S_IMODE(os.stat(real).st_mode) == 0o640
    data = real.read_bytes()
    assert data.count(b"\n") == data.count(b"\r\n") and b"# The paper's planar 7-DoF arm" in data
    assert load_controller(real).neuron.alpha == pytest.approx(params.alpha)
    assert sorted(p.name for p in real.parent.iterdir()) == ["mine.toml"]  # no temporary file left


def test_the_written_table_holds_the_calibrated_values_exactly(tmp_path):
    # 6 significant digits dropped the tail of a user's k_p and of grid products such as 0.28 * 0.7**6
    from lce_ctrl.calibrate import neuron_table
    from lce_ctrl.config.schema import parse_toml_text

    base = load_controller(DATA / "planar7.toml").neuron
    params = dataclasses.replace(base, k_p=(1.23456789e-4, 1.23456789e-4, 0.05), eta_p=(0.28 * 0.7 ** 6,) * 3,
                                 beta=(1 / 3, 0.08, 0.00375))
    text = neuron_table(params, "exact")
    table = parse_toml_text(text)["neuron"]
    for name in ("k_p", "eta_p", "beta", "alpha", "input_scale"):
        assert tuple(float(x) for x in table[name]) == getattr(params, name), name
    assert "alpha = [400, 280, 2]" in text and "k_p = [0.000123456789, 0.000123456789, 0.05]" in text  # still short


def _small_arm(tmp_path, links):
    text = (DATA / "planar7.toml").read_text()
    n = len(links)
    for key, old, new in (("link_lengths_mm", "[118.0, 88.0, 88.0, 88.0, 88.0, 88.0, 57.85]", links),
                          ("joint_min_deg", "[-170.0, -150.0, -150.0, -150.0, -150.0, -150.0, -150.0]", [-150.0] * n),
                          ("joint_max_deg", "[170.0, 150.0, 150.0, 150.0, 150.0, 150.0, 150.0]", [150.0] * n),
                          ("joint_speed_max_deg_s", "[150.0, 180.0, 180.0, 180.0, 180.0, 180.0, 180.0]", [180.0] * n)):
        text = text.replace(f"{key} = {old}", f"{key} = {new}", 1)
    path = tmp_path / "small.toml"
    path.write_text(text)
    return load_controller(path)


def test_a_short_arm_gets_training_episodes_instead_of_an_endless_draw(tmp_path):
    # 4 links of 20 mm (+-35 deg per joint) are never 150 mm from where they started: the draw loop ran for ever
    import signal

    import numpy as np

    from lce_ctrl.calibrate import training_episodes
    from lce_ctrl.sim.geometry import joint_positions

    cfg = _small_arm(tmp_path, [20.0] * 4)
    assert cfg.n_joints == 4

    def endless(*_):
        pytest.fail("the episode draw does not end for a short arm")

    old = signal.signal(signal.SIGALRM, endless)
    signal.alarm(30)
    try:
        eps = training_episodes(cfg, 3, 2026)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    for e in eps:
        d = np.linalg.norm(e.target[:2] - joint_positions(np.asarray(cfg.link_lengths_mm), e.theta0)[-1])
        assert 150.0 * 80 / 615.85 <= d <= 450.0 * 80 / 615.85


def test_the_papers_arm_keeps_its_training_episodes():
    import hashlib

    import numpy as np

    from lce_ctrl.calibrate import training_episodes

    eps = training_episodes(load_controller(DATA / "planar7.toml"), 6, 2026)
    digest = hashlib.sha256(b"".join(np.concatenate([e.theta0, e.target]).tobytes() for e in eps)).hexdigest()
    assert digest.startswith("ba1f33a2b59ed766")  # the episodes planar7.toml's [neuron] was calibrated on


def test_episodes_that_cannot_be_drawn_are_one_error(tmp_path, monkeypatch):
    import lce_ctrl.calibrate as cal

    monkeypatch.setattr(cal, "MAX_DRAWS_PER_EPISODE", 0)
    with pytest.raises(ConfigError, match=r"key 'robot.link_lengths_mm'.*0 of 2 training episodes"):
        cal.training_episodes(load_controller(DATA / "planar7.toml"), 2, 2026)


def test_the_write_keeps_a_byte_order_mark(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + (DATA / "planar7.toml").read_bytes())
    params = _calibrated(load_controller(path).neuron)
    write_neuron_table(path, params, "bom")
    assert path.read_bytes().startswith(b"\xef\xbb\xbf# The paper's")
    assert load_controller(path).neuron.calibrated_by == "bom"


def test_the_search_starts_from_the_config_files_alpha_and_weights(tmp_path, monkeypatch):
    # --help and docs/neuron.md say where the start comes from: the file's alpha and k (x takes y's k)
    import lce_ctrl.calibrate as cal

    cfg = load_controller(DATA / "planar7.toml")
    cfg = dataclasses.replace(cfg, neuron=dataclasses.replace(cfg.neuron, alpha=(300.0, 200.0, 1.5),
                                                              k_p=(7e-5, 3e-4, 0.04), eta_p=(0.9, 0.9, 0.9)))
    seen = {}

    class FakeSim:
        def __init__(self, cfg):
            pass

        def cost(self, params, ep):
            seen["params"] = params
            return 1.0

    monkeypatch.setattr(cal, "EpisodeSimulator", FakeSim)
    params, _, _ = cal.calibrate(cfg, episodes=1, rounds=0, log=lambda s: None)
    assert params.alpha == (300.0, 200.0, 1.5) and params.k_p == (3e-4, 3e-4, 0.04)
    assert params.eta_p == (0.3, 0.3, 0.28) and params.normalisation == "norm"


def test_the_note_names_the_config_and_survives_quotes_in_its_path(tmp_path, capsys):
    """calibrated_by is the command that redoes the search, --config included, as a valid TOML string."""
    odd = tmp_path / 'my "robot" \\ v2'
    odd.mkdir()
    path = odd / "r.toml"
    shutil.copy(DATA / "planar7.toml", path)
    assert bench_main(["calibrate", "--config", str(path), "--episodes", "1", "--rounds", "0",
                       "--write", str(path)]) == 0
    note = load_controller(path).neuron.calibrated_by
    import shlex

    command = note.split(" (mean cost ")[0]
    assert shlex.split(command) == ["lce-bench", "calibrate", "--config", str(path), "--episodes", "1", "--seed",
                                    "2026", "--rounds", "0"]  # pasted into a shell, it redoes the search
    assert note.startswith("lce-bench calibrate --config '") and "(mean cost " in note


@pytest.mark.parametrize("config", [None, "planar7_table2.toml"])
@pytest.mark.parametrize("old,new,key", [
    ("link_lengths_mm = [118.0, 88.0, 88.0, 88.0, 88.0, 88.0, 57.85]",
     "link_lengths_mm = [118.0, 88.0, 88.0, 88.0, 88.0, 88.0, 80.0]", "robot.link_lengths_mm"),
    ("joint_max_deg = [170.0,", "joint_max_deg = [120.0,", "robot.joint_max_deg"),
    ("ee_speed_max_mm_s = 700.0", "ee_speed_max_mm_s = 500.0", "control.ee_speed_max_mm_s"),
])
def test_write_into_the_file_of_another_arm_is_refused_before_calibrating(tmp_path, capsys, monkeypatch,
                                                                         config, old, new, key):
    """``calibrate --write my_robot.toml`` (no --config) tuned the shipped arm and wrote it into my_robot's file."""
    import lce_ctrl.calibrate as cal

    monkeypatch.setattr(cal, "calibrate", lambda *a, **k: pytest.fail("calibrated for an arm it cannot write to"))
    text = (DATA / "planar7.toml").read_text()
    assert old in text
    path = tmp_path / "my_robot.toml"
    path.write_text(text.replace(old, new))
    before = path.read_bytes()
    argv = ["calibrate", "--episodes", "1", "--rounds", "0", "--write", str(path)]
    argv += ["--config", str(DATA / config)] if config else []
    assert bench_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and key in err and f"--config {path}" in err, err
    assert ("--config " + str(DATA / config) if config else "the shipped planar7.toml") in err, err
    assert path.read_bytes() == before


def test_write_into_a_copy_of_the_config_with_another_name_is_allowed(tmp_path, monkeypatch, capsys):
    """The README's flow: calibrate --config planar7_table2.toml --write my_robot.toml (a copy of it)."""
    import lce_ctrl.calibrate as cal

    path = tmp_path / "my_robot.toml"
    path.write_text((DATA / "planar7_table2.toml").read_text().replace('name = "planar7"', 'name = "mine"'))
    cfg = load_controller(DATA / "planar7_table2.toml")
    monkeypatch.setattr(cal, "calibrate", lambda *a, **k: (_calibrated(cfg.neuron), {}, 1.0))
    assert bench_main(["calibrate", "--config", str(DATA / "planar7_table2.toml"), "--write", str(path)]) == 0
    assert load_controller(path).neuron.alpha == pytest.approx(_calibrated(cfg.neuron).alpha)


def test_the_log_shows_the_learning_rates_the_table_gets(cfg):
    """The search scales eta past Oja's cap (0.5) and the table gets the cap: the log said 0.6."""
    from lce_ctrl.calibrate import calibrate

    lines: list[str] = []
    start = {"eta_pos": 0.6, "eta_att": 0.28, "beta_pos": 0.01, "delta_pos": 0.04, "beta_att": 0.06, "delta_att": 0.5}
    params, knobs, _ = calibrate(cfg, episodes=1, rounds=0, start=start, log=lines.append)
    assert knobs["eta_pos"] == 0.6 and params.eta_p[:2] == (0.5, 0.5)
    (line,) = lines
    assert "'eta_pos': 0.5," in line and "(eta_pos capped at 0.5: Oja's rule)" in line and "0.6" not in line


def test_the_search_stops_after_a_round_that_moves_no_knob(monkeypatch):
    """Every later round would repeat such a round exactly (the same trials, the same costs): it stops there."""
    import lce_ctrl.calibrate as cal
    from lce_ctrl.config import load_controller

    calls = []

    class FlatCost:  # no trial is better than the start: round 1 moves nothing
        def __init__(self, cfg):
            pass

        def cost(self, params, episode):
            calls.append(params)
            return 1.0

    monkeypatch.setattr(cal, "EpisodeSimulator", FlatCost)
    monkeypatch.setattr(cal, "training_episodes", lambda cfg, n, seed: [None])
    lines: list[str] = []
    _, knobs, best = cal.calibrate(load_controller(), episodes=1, rounds=50, log=lines.append)
    assert len(calls) == 1 + len(cal.KNOBS) * len(cal.GRID)  # the start and one round, not fifty
    assert best == 1.0 and lines[-1].startswith("round 1 moved no knob") and "rounds 2 .. 50" in lines[-1]
    assert not [line for line in lines if line.startswith("round 2")]
