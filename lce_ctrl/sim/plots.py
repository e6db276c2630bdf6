"""PNG plots of a run: errors vs time, EE path with obstacles and arm snapshots, joints."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .geometry import joint_positions  # noqa: E402
from .metrics import ATT_TOL_RAD, POS_TOL_MM  # noqa: E402
from .record import Recorder  # noqa: E402


def shade_object_motion(rec, axes) -> bool:  # type: ignore[no-untyped-def]
    """Shade the steps where the object moves on each of ``axes`` (the first one's shade is labelled
    "object moving"); whether it moves at all. Errors that grow while it moves are tracking, not convergence."""
    t = np.asarray(rec.t)
    obj = np.asarray(rec.object_pose)
    moving = np.r_[False, np.any(obj[1:] != obj[:-1], axis=1)] if len(obj) > 1 else np.zeros(len(t), bool)
    if not moving.any():
        return False
    for i, ax in enumerate(axes):
        ax.fill_between(t, 0, 1, where=moving[:len(t)], color="0.85", transform=ax.get_xaxis_transform(),
                        label="object moving" if i == 0 else None, zorder=0)
    return True


def style_log_error_axes(ax_pos, ax_att) -> None:
    """Log-scale position / attitude error axes with the convergence tolerances (SPEC 4) drawn.

    Errors far below the tolerance are rounding (down to 1e-15 rad in double), not convergence,
    so the axes stop four decades below it."""
    for ax, tol, what in ((ax_pos, POS_TOL_MM, "|position error| (mm), log"),
                          (ax_att, ATT_TOL_RAD, "|attitude error| (rad), log")):
        ax.set_yscale("log")
        ax.set_ylim(bottom=tol * 1e-4)
        ax.axhline(tol, color="k", ls=":", lw=1)
        ax.set_ylabel(what)


def positive_or_gap(v: np.ndarray) -> np.ndarray:
    """|v| with exact zeros as gaps (a log axis cannot draw 0)."""
    a = np.abs(np.asarray(v, dtype=float))
    return np.where(a > 0, a, np.nan)


def plot_errors(rec: Recorder, path: Path, title: str, routed: np.ndarray | None = None) -> None:
    """Errors vs time, linear (left) and on a log scale (right: the tracking error after the
    first approach, far below the start's hundreds of mm, shows there); shaded: the object moves,
    and (``routed``, one flag per step) the steps a route supervisor's command was sent."""
    t = np.asarray(rec.t)
    err = rec.output("pose_error")
    pos = np.hypot(err[:, 0], err[:, 1])
    fig, axes = plt.subplots(2, 2, figsize=(12, 5.2), sharex=True)
    (a1, l1), (a2, l2) = axes
    a1.plot(t, err[:, 0], label="x")
    a1.plot(t, err[:, 1], label="y")
    a1.plot(t, pos, "k", lw=1.5, label="|position|")
    a1.axhspan(-POS_TOL_MM, POS_TOL_MM, color="g", alpha=0.15)
    a1.set_ylabel("position error (mm)")
    a1.legend(loc="upper right")
    a1.set_title(title)
    a2.plot(t, err[:, 2], "C3")
    a2.axhspan(-ATT_TOL_RAD, ATT_TOL_RAD, color="g", alpha=0.15)
    a2.set_ylabel("attitude error (rad)")
    a2.set_xlabel("time (s)")
    l1.plot(t, positive_or_gap(pos), "k", lw=1.2)
    l2.plot(t, positive_or_gap(err[:, 2]), "C3", lw=1.2)
    style_log_error_axes(l1, l2)
    l1.set_title("the same on a log scale (dotted: the tolerance)")
    if shade_object_motion(rec, (l1, l2)):
        l1.legend(loc="upper right", fontsize=8)
    if routed is not None and np.any(routed):
        for ax in (a1, a2):
            ax.fill_between(t, 0, 1, where=np.asarray(routed, bool)[:len(t)], color="C1", alpha=0.15,
                            transform=ax.get_xaxis_transform(), label="route followed" if ax is a1 else None,
                            zorder=0)
        a1.legend(loc="upper right")
    l2.set_xlabel("time (s)")
    for a in axes.ravel():
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def time_label(t_s: float, spacing_s: float) -> str:
    """A snapshot's time label, with the decimals its spacing needs (a 0.1 s run's snapshots 0.02 s
    apart read 0.00, 0.02, ... s, not 0.0, 0.0, ... s)."""
    digits = 1 if spacing_s >= 0.1 or spacing_s <= 0.0 else min(6, int(np.ceil(-np.log10(spacing_s) + 1e-9)))
    return f"{t_s:.{digits}f} s"


def plot_path(rec: Recorder, path: Path, title: str, snapshots: int = 6) -> None:
    links = np.asarray(rec.law.cfg.link_lengths_mm)
    ee = rec.output("ee_pose")
    obj = np.asarray(rec.object_pose)
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    n = len(rec.t)
    idx = np.unique(np.linspace(0, n - 1, snapshots).astype(int))
    labelled: list[np.ndarray] = []
    spacing = float(np.min(np.diff(np.asarray(rec.t)[idx]))) if len(idx) > 1 else 0.0
    for k, i in enumerate(idx):
        j = joint_positions(links, rec.theta[i])
        shade = 0.25 + 0.75 * k / max(len(idx) - 1, 1)
        ax.plot(j[:, 0], j[:, 1], "-o", color=(0.2, 0.2, 0.8, shade), ms=3, lw=2,
                label="arm (light: start, dark: end)" if k == 0 else None)
        # each snapshot's time at its EE, unless an earlier label sits there (a held pose)
        if all(np.hypot(*(j[-1] - q)) > 0.04 * float(np.sum(links)) for q in labelled):
            ax.annotate(time_label(rec.t[i], spacing), j[-1], textcoords="offset points", xytext=(-4, -11), fontsize=7,
                        color=(0.2, 0.2, 0.8, max(shade, 0.6)), ha="right")
            labelled.append(j[-1])
    ax.plot(ee[:, 0], ee[:, 1], "C1", lw=2, label="EE path")
    ax.plot(obj[:, 0], obj[:, 1], "g--", lw=1, label="object path")
    ax.plot(obj[-1, 0], obj[-1, 1], "g*", ms=14, label="object (end)")
    n_obs = len(rec.obstacles[0]) if rec.obstacles else 0
    for j in range(n_obs):
        traj = np.array([o[j][0] for o in rec.obstacles])
        r = rec.obstacles[0][j][1]
        ax.plot(traj[:, 0], traj[:, 1], ":", color="C3", lw=1)
        for i in (0, n - 1):
            ax.add_patch(plt.Circle(traj[i], r, color="C3", alpha=0.35 if i == 0 else 0.6))
        ax.annotate(f"obs{j + 1}", traj[0], textcoords="offset points", xytext=(6, 6), color="C3")
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_joints(rec: Recorder, path: Path, title: str) -> None:
    t = np.asarray(rec.t)
    th = np.degrees(np.asarray(rec.theta))
    fig, ax = plt.subplots(figsize=(7, 4))
    for i in range(th.shape[1]):
        ax.plot(t, th[:, i], label=f"theta{i + 1}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("joint angle (deg)")
    ax.grid(alpha=0.3)
    ax.legend(ncol=4, fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_plots(rec: Recorder, out: Path, title: str, routed: np.ndarray | None = None) -> list[str]:
    """All three plots into ``out``; returns their file names (``routed``: see :func:`plot_errors`)."""
    names = ["errors.png", "path.png", "joints.png"]
    plot_errors(rec, out / names[0], title, routed)
    plot_path(rec, out / names[1], title)
    plot_joints(rec, out / names[2], title)
    return names
