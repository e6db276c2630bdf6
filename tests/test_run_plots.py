"""The run folder's errors.png: linear panels as in the paper, and log panels where the tracking
error after the first approach (far below the start's hundreds of mm) can be read."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from lce_ctrl.sim import plots


def _recorder(n: int = 100, moving_from: int = 60) -> SimpleNamespace:
    t = list(np.arange(n) * 0.02)
    err = np.c_[np.geomspace(300, 0.2, n), np.zeros(n), np.geomspace(0.8, 1e-3, n)]
    err[10, :] = 0.0  # an exact zero: a gap on the log axes, not a warning or -inf
    obj = np.zeros((n, 3))
    obj[moving_from:, 0] = np.arange(n - moving_from)  # the object moves from step moving_from on
    return SimpleNamespace(t=t, output=lambda name: err, object_pose=list(obj))


def test_errors_plot_has_log_panels_with_tolerances_and_the_moving_object_shaded(tmp_path, monkeypatch):
    figs = []
    monkeypatch.setattr(plots.plt, "close", figs.append)
    plots.plot_errors(_recorder(), tmp_path / "errors.png", "demo")
    assert (tmp_path / "errors.png").stat().st_size > 0
    log_axes = [ax for ax in figs[0].axes if ax.get_yscale() == "log"]
    assert len(log_axes) == 2
    for ax, tol in zip(log_axes, (plots.POS_TOL_MM, plots.ATT_TOL_RAD)):
        assert ax.get_ylim()[0] == tol * 1e-4
        assert any(list(ln.get_ydata()) == [tol, tol] for ln in ax.get_lines())  # the tolerance line
        curve = ax.get_lines()[0].get_ydata()
        assert np.isnan(curve[10]) and np.all(curve[np.arange(len(curve)) != 10] > 0)
        (band,) = ax.collections  # one band: the pose first changes at step 61 (1.22 s), then to the end
        xs = np.concatenate([p.vertices[:, 0] for p in band.get_paths()])
        assert np.isclose(xs.min(), 1.22) and np.isclose(xs.max(), 99 * 0.02)


def test_no_band_for_a_static_object(tmp_path, monkeypatch):
    figs = []
    monkeypatch.setattr(plots.plt, "close", figs.append)
    rec = _recorder(moving_from=100)
    plots.plot_errors(rec, tmp_path / "errors.png", "static")
    assert all(not ax.collections for ax in figs[0].axes if ax.get_yscale() == "log")
