"""tools/lookahead_probe.py: the plain path is the shipped law, and the supervisor saves a squeezed scene."""

from __future__ import annotations

import pytest
from toolkit import assert_pool_worker_signals, load_tool


@pytest.fixture(scope="module")
def probe():
    mod = load_tool("lookahead_probe")
    mod._init(mod.Settings(horizon=25, every=5, safe_mm=15.0, oracle=False, stuck_mm=0.0))
    return mod


def test_scene_118_collides_plain_and_is_saved_by_the_lookahead(probe):
    # scene 118: two obstacles close on link 5 and a patrol hits it (failures-lce.md: squeeze,
    # t = 5.32 s). (Scene 109, the hooked case used before the three-pass evade, now only stalls
    # under the supervisor.)
    _, _, plain = probe._run((118, False))
    assert plain["collision"] and not plain["success"] and plain["switches"] == 0
    _, _, supervised = probe._run((118, True))
    assert supervised["success"] and not supervised["collision"] and supervised["switches"] > 0


def test_a_safe_scene_is_left_to_the_law(probe):
    # scene 0 never comes within the safe distance: the supervisor never overrides, same outcome
    _, _, plain = probe._run((0, False))
    _, _, supervised = probe._run((0, True))
    assert plain["success"] and supervised == plain


@pytest.mark.parametrize("argv,needle", [(["--seeds", "0"], "--seeds must be at least 1"),
                                         (["--workers", "0"], "--workers must be at least 1"),
                                         (["--safe-mm", "-10"], "--safe-mm must be a distance")])
def test_bad_arguments_are_rejected(probe, capsys, argv, needle):
    with pytest.raises(SystemExit):
        probe.main(argv)
    assert needle in capsys.readouterr().err


def test_joint_escapes_move_each_joint_alone_both_ways_within_the_speed_limits(probe):
    import numpy as np

    vmax = np.array([1.0, 2.0, 3.0])
    escapes = probe.joint_escapes(vmax, fraction=0.5, n_random=2)
    rates = np.array([c.joint_velocity for c in escapes])
    assert rates.shape == (3 * 2 + 2, 3)
    assert np.array_equal(rates[:6], [[0.5, 0, 0], [-0.5, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1.5], [0, 0, -1.5]])
    assert np.all(np.abs(rates) <= 0.5 * vmax + 1e-12)  # the random ones too: unit directions scaled per joint


def test_an_escape_step_moves_the_joints_by_rate_times_dt_and_stops_at_the_limits(probe):
    import numpy as np

    cfg = probe._W["cfg"]
    n = cfg.n_joints
    cand = probe.Candidate("up", joint_velocity=tuple([1.0] * n))
    theta = np.zeros(n, dtype=np.float32)
    assert np.allclose(probe._escape_step(theta, cand), cfg.dt_s, atol=1e-7)
    near = np.asarray(cfg.joint_max_rad, dtype=np.float32) - np.float32(1e-3)
    assert np.allclose(probe._escape_step(near, cand), np.asarray(cfg.joint_max_rad), atol=1e-6)


def test_a_pool_worker_takes_the_pools_sigterm_as_the_end_not_a_traceback(probe, monkeypatch):
    """run_tool's block gives SIGTERM a handler that raises KeyboardInterrupt, and fork hands it to the pool's
    workers: the pool's terminate() at the end of every run (SIGTERM to each worker) printed a
    KeyboardInterrupt traceback per worker, also after a run that went well."""
    monkeypatch.setattr(probe, "_init", lambda *args: None)  # the handlers only (no law is built)
    assert_pool_worker_signals(lambda: probe._worker_init(probe._W["s"]))
