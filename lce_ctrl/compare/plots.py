"""Overlay plots in the style of the paper's figures: errors vs time, EE paths with obstacles, joints."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..sim.geometry import joint_positions  # noqa: E402
from ..sim.plots import positive_or_gap, shade_object_motion, style_log_error_axes  # noqa: E402
from ..sim.metrics import ATT_TOL_RAD, POS_TOL_MM  # noqa: E402
from .measure import MethodRun  # noqa: E402


#: (line style, width) per method: methods that behave alike draw over each other (fig9's APF and
#: LRCM stall at the same place), so each also gets its own dash pattern and the later ones are
#: thinner: a covered curve still shows through
STYLES = [("-", 2.6), ((0, (6, 2)), 2.0), ((0, (1, 1.5)), 2.2), ((0, (6, 2, 1, 2)), 1.5), ((0, (3, 3)), 1.2),
          ((0, (1, 3)), 1.8)]


def style(i: int) -> dict:
    """Colour, dash pattern and width of the i-th method's curves."""
    ls, lw = STYLES[i % len(STYLES)]
    return {"color": f"C{i}", "ls": ls, "lw": lw}


def plot_errors(runs: Sequence[MethodRun], path: Path, title: str) -> None:
    """Errors vs time: linear as in the paper (left), and on a log scale (right), where the order
    in which the methods cross the tolerances shows; a dot marks each method's convergence time
    (position, attitude: held to the end)."""
    fig, axes = plt.subplots(2, 2, figsize=(12.5, 5.8), sharex=True)
    (a1, l1), (a2, l2) = axes
    for i, r in enumerate(runs):
        t = np.asarray(r.result.recorder.t)
        err = r.result.recorder.output("pose_error")
        pos, att = np.hypot(err[:, 0], err[:, 1]), err[:, 2]
        a1.plot(t, pos, label=r.label, **style(i))
        a2.plot(t, att, label=r.label, **style(i))
        l1.plot(t, positive_or_gap(pos), label=r.label, **style(i))
        l2.plot(t, positive_or_gap(att), label=r.label, **style(i))
        for ax, key, tol in ((l1, "t_converge_position_s", POS_TOL_MM), (l2, "t_converge_attitude_s", ATT_TOL_RAD)):
            tc = r.result.metrics.get(key)
            if tc is not None and np.isfinite(tc):
                ax.plot([tc], [tol], "o", color=style(i)["color"], ms=6, mec="k", mew=0.6, zorder=5)
    a1.axhline(POS_TOL_MM, color="k", ls=":", lw=1, label=f"{POS_TOL_MM:g} mm tolerance")
    a2.axhspan(-ATT_TOL_RAD, ATT_TOL_RAD, color="g", alpha=0.15, label=f"+-{ATT_TOL_RAD:g} rad tolerance")
    # fig12's APF loses the moving object and catches it after the stop: shown against when it moves
    moves = shade_object_motion(runs[0].result.recorder, (a1, a2, l1, l2)) if runs else False
    if moves:
        a2.legend(fontsize=8, loc="upper right")
    a1.set_ylabel("(a) position error |e| (mm)")
    a2.set_ylabel("(b) attitude error (rad)")
    style_log_error_axes(l1, l2)
    a2.set_xlabel("time (s)")
    l2.set_xlabel("time (s); dots: converged (held to the end)")
    a1.set_title(f"{title}: errors against time")
    l1.set_title("the same on a log scale: who crosses the tolerance when")
    a1.legend(fontsize=8, loc="upper right")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_paths(runs: Sequence[MethodRun], path: Path, title: str) -> None:
    rec0 = runs[0].result.recorder
    links = np.asarray(rec0.law.cfg.link_lengths_mm)
    fig, ax = plt.subplots(figsize=(6.8, 6.8))
    j0 = joint_positions(links, rec0.theta[0])
    (start,) = ax.plot(j0[:, 0], j0[:, 1], "-o", color="0.6", ms=3, lw=2, label="arm at start")
    handles = []
    end = None
    for i, r in enumerate(runs):
        rec = r.result.recorder
        ee = rec.output("ee_pose")
        handles += ax.plot(ee[:, 0], ee[:, 1], label=r.label, **style(i))
        jf = joint_positions(links, rec.theta[-1])
        (line,) = ax.plot(jf[:, 0], jf[:, 1], "-", color=f"C{i}", lw=1, alpha=0.5,
                          label="arm at the end (thin, each method's colour)")
        end = end or line
    obj = np.asarray(rec0.object_pose)
    ax.plot(obj[:, 0], obj[:, 1], "g--", lw=1)
    (star,) = ax.plot(obj[-1, 0], obj[-1, 1], "g*", ms=14, label="object at the end (its path dashed)")
    handles += [start, end, star]
    if rec0.obstacles and rec0.obstacles[0]:
        for j in range(len(rec0.obstacles[0])):
            traj = np.array([o[j][0] for o in rec0.obstacles])
            rad = rec0.obstacles[0][j][1]
            ax.plot(traj[:, 0], traj[:, 1], ":", color="C3", lw=1)
            disc = ax.add_patch(plt.Circle(traj[0], rad, color="C3", alpha=0.4,
                                           label="obstacle at start (faint: at the end, path dotted)"))
            if np.ptp(traj, axis=0).max() > 1.0:
                ax.add_patch(plt.Circle(traj[-1], rad, color="C3", alpha=0.15))
            ax.annotate(f"obs{j + 1}", traj[0], textcoords="offset points", xytext=(6, 6), color="C3")
        handles.append(disc)
        closest = closest_approach(runs[-1].result.recorder)
        moving = any(np.ptp(np.array([o[j][0] for o in rec0.obstacles]), axis=0).max() > 1.0
                     for j in range(len(rec0.obstacles[0])))
        if closest is not None and moving:
            # moving obstacles drawn at start and end only did not show where they were when the arm came
            # nearest (fig12's obstacles 1 and 2 end where they began): the last method's closest approach
            k, gap = closest
            rec = runs[-1].result.recorder
            jk = joint_positions(links, rec.theta[k])
            i_last = len(runs) - 1
            (near,) = ax.plot(jk[:, 0], jk[:, 1], "--", color=f"C{i_last}", lw=1.4,
                              label=f"{runs[-1].label}'s arm and the obstacles (outlined) at its closest "
                                    f"approach, t = {rec.t[k]:.2f} s, {gap:.1f} mm")
            for p_ob, rad in rec.obstacles[k]:
                ax.add_patch(plt.Circle(p_ob, rad, fill=False, ls="--", color="C3", lw=1.2))
            handles.append(near)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.grid(alpha=0.3)
    # below the axes: inside, "best" still covered the start arm or an obstacle's trail
    ax.legend(handles=handles, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2)
    ax.set_title(title + ": EE paths")
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def closest_approach(rec) -> tuple[int, float] | None:  # type: ignore[no-untyped-def]
    """(step, clearance in mm) where the arm came nearest to any obstacle, or None without obstacles."""
    per_step = [float(np.min(c)) if len(c) else np.inf for c in rec.clearance]
    if not per_step or not np.isfinite(np.min(per_step)):
        return None
    k = int(np.argmin(per_step))
    return k, per_step[k]


def plot_joints(runs: Sequence[MethodRun], path: Path, title: str) -> None:
    n = len(runs)
    cols = 2 if n > 1 else 1
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(6.2 * cols, 3.0 * rows), sharex=True, squeeze=False)
    for k, r in enumerate(runs):
        ax = axes[k // cols][k % cols]
        t = np.asarray(r.result.recorder.t)
        th = np.degrees(np.asarray(r.result.recorder.theta))
        for i in range(th.shape[1]):
            ax.plot(t, th[:, i], lw=1.2, label=f"theta{i + 1}")
        ax.set_title(f"{r.label}", fontsize=10)
        ax.set_ylabel("joint angle (deg)")
        ax.grid(alpha=0.3)
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    # one legend for all panels, above them: inside the first panel it covered a joint's curve
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.suptitle(title + ": joint trajectories")
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.965 if rows > 1 else 0.93),
               ncol=len(labels), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.94 if rows > 1 else 0.88))
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_overlays(runs: Sequence[MethodRun], out: Path, title: str) -> list[str]:
    names = ["errors.png", "paths.png", "joints.png"]
    plot_errors(runs, out / names[0], title)
    plot_paths(runs, out / names[1], title)
    plot_joints(runs, out / names[2], title)
    return names
