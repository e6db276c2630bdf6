"""Why a method failed a randomized scene: a category per failed scene, and a picture of it.

A failed scene is either a **collision** (some step has an obstacle overlapping a link) or a
**stall** (no collision, but the EE did not converge and hold). For a collision we look at the
first contact step:

- ``squeeze``: two or more obstacles within ``NEAR_MM`` (30 mm) of the arm at that step, so
  getting away from one means moving toward another;
- ``hooked``: the obstacle in contact is inside the loop that the arm and its base-EE chord
  close (winding number != 0), so the arm is wrapped around it and cannot back out without
  crossing it;
- ``early``: the contact comes within ``EARLY_S`` (1 s) of the start;
- otherwise ``open``: the obstacle met a link from the outside with nothing else near.

For a stall we report the final pose error, whether the EE reached the object at some step,
the joints left within 1 deg of a position limit, and the closest obstacle to the arm at the
end. The picture (``plot_case``) shows the arm and obstacles at four times before the contact
(or over the last 3 s of a stall), whole workspace and zoomed on the contact.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..config.scenario import Scenario
from ..sim.geometry import arm_clearance, joint_positions, point_segment_distance, winding_number
from ..sim.metrics import ATT_TOL_RAD, POS_TOL_MM
from ..sim.record import Recorder

#: obstacles this close to the arm (mm, surface to link) count as "near" at the contact
NEAR_MM = 30.0
#: a contact before this time (s) is "early"
EARLY_S = 1.0
#: a joint this close to a position limit (deg) counts as "at the limit"
AT_LIMIT_DEG = 1.0
#: how the suite's obstacle trajectories are named in the report
MOTION_WORDS = {"waypoints": "patrol", "circle": "circling"}
#: categories in the order they are tested (a contact gets the first that applies)
COLLISION_KINDS = ("squeeze", "hooked", "early", "open")


def contact_kind(joints: np.ndarray, obstacles: Sequence[tuple[np.ndarray, float]], hit: int, t_s: float,
                 near_mm: float = NEAR_MM, early_s: float = EARLY_S) -> tuple[str, int, bool]:
    """(category, obstacles near the arm, hooked) for the contact of obstacle ``hit`` with the arm
    ``joints`` ((s + 1) x 2, base first) at time ``t_s``."""
    near = sum(1 for p, r in obstacles if arm_clearance(joints, p, r) < near_mm)
    hooked = winding_number(joints, obstacles[hit][0]) != 0
    if near >= 2:
        return "squeeze", near, hooked
    if hooked:
        return "hooked", near, hooked
    if t_s < early_s:
        return "early", near, hooked
    return "open", near, hooked


def joints_at_limit(theta: np.ndarray, joint_min: Sequence[float], joint_max: Sequence[float],
                    tol_deg: float = AT_LIMIT_DEG) -> list[int]:
    """1-based indices of the joints within ``tol_deg`` of a position limit."""
    tol = np.radians(tol_deg)
    th = np.asarray(theta, float)
    return [i + 1 for i in range(len(th)) if th[i] <= joint_min[i] + tol or th[i] >= joint_max[i] - tol]


def classify(rec: Recorder, scene: Scenario) -> dict[str, Any]:
    """The failure record of one run (call it for runs that failed)."""
    cfg = rec.law.cfg
    links = np.asarray(cfg.link_lengths_mm)
    clear = np.array([np.min(c) if len(c) else np.inf for c in rec.clearance])
    err = rec.output("pose_error")
    bad = np.flatnonzero(clear < 0.0)
    if len(bad):
        k = int(bad[0])
        hit = int(np.argmin(rec.clearance[k]))
        joints = joint_positions(links, rec.theta[k])
        kind, near, hooked = contact_kind(joints, rec.obstacles[k], hit, rec.t[k])
        prev = rec.obstacles[max(k - 1, 0)][hit][0]
        speed = float(np.linalg.norm(rec.obstacles[k][hit][0] - prev) / cfg.dt_s) if k else 0.0
        p, r = rec.obstacles[k][hit]
        motion = scene.obstacles[hit].trajectory.motion
        link = int(np.argmin(point_segment_distance(p, joints[:-1], joints[1:]) - r)) + 1
        return {"kind": "collision", "category": kind, "step": k, "t_s": float(rec.t[k]), "obstacle": hit + 1,
                "link": link, "obstacle_speed_mm_s": speed, "near": near, "hooked": hooked,
                "motion": MOTION_WORDS.get(motion, motion),
                "pos_error_mm": float(np.hypot(*err[k, :2]))}
    k = len(rec.t) - 1
    joints = joint_positions(links, rec.theta[k])
    ok = (np.hypot(err[:, 0], err[:, 1]) < POS_TOL_MM) & (np.abs(err[:, 2]) < ATT_TOL_RAD)
    limits = joints_at_limit(rec.theta[k], cfg.joint_min_rad, cfg.joint_max_rad)
    nearest = float(np.min(rec.clearance[k])) if len(rec.clearance[k]) else None
    if limits:
        category = "joint limit"
    elif nearest is not None and nearest < NEAR_MM:
        category = "blocked"
    else:
        category = "slow"
    return {"kind": "stall", "category": category, "step": k, "t_s": float(rec.t[k]),
            "pos_error_mm": float(np.hypot(*err[k, :2])), "att_error_rad": float(abs(err[k, 2])),
            "reached_once": bool(ok.any()), "joints_at_limit": limits, "nearest_clearance_mm": nearest}


def snapshot_steps(k_end: int, span: int) -> list[int]:
    """Four steps evenly over the ``span`` steps up to ``k_end``, or from step 0 when the run is shorter.

    A contact 0.28 s into the run drew three of its four pictures at t = 0 (each clamped to the
    start); the pictures then cover the time there was.
    """
    first = max(0, k_end - span)
    return [int(round(first + (k_end - first) * i / 3)) for i in range(4)]


def zoom_centre(rec: Recorder, case: dict[str, Any], k: int) -> np.ndarray:
    """Where the zoomed picture of step ``k`` is centred: on the contact for a collision (the same
    place in all four, so the obstacle is seen coming), on the EE of that step for a stall (the EE
    at the end left the earlier pictures of an arm that had moved empty)."""
    if case["kind"] == "collision":
        return np.asarray(rec.obstacles[case["step"]][case["obstacle"] - 1][0], dtype=float)
    return joint_positions(np.asarray(rec.law.cfg.link_lengths_mm), rec.theta[k])[-1]


def plot_case(rec: Recorder, scene: Scenario, case: dict[str, Any], path: Path, title: str) -> None:
    """Four snapshots before the contact (0.9 s, 0.6 s, 0.3 s, 0) or over the last 3 s of a stall
    (:func:`snapshot_steps`); top row the whole workspace, bottom row zoomed on the contact (or on the EE)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    links = np.asarray(rec.law.cfg.link_lengths_mm)
    dt = rec.law.cfg.dt_s
    k_end = case["step"]
    ks = snapshot_steps(k_end, 45 if case["kind"] == "collision" else 150)
    reach = float(np.sum(links)) + 40.0
    goal = scene.object.at(scene.duration_s)
    fig, axes = plt.subplots(2, 4, figsize=(15, 7.6))
    for row in range(2):
        for ax, k in zip(axes[row], ks):
            centre, half = (np.zeros(2), reach) if row == 0 else (zoom_centre(rec, case, k), 160.0)
            j = joint_positions(links, rec.theta[k])
            ax.plot(j[:, 0], j[:, 1], "-o", color="k", ms=2.5, lw=1.6)
            trail = np.arange(max(0, k - int(round(0.5 / dt))), k + 1)
            for i, (p, r) in enumerate(rec.obstacles[k]):
                hit = case["kind"] == "collision" and i == case["obstacle"] - 1
                ax.add_patch(plt.Circle(p, r, color="C3" if hit else "C1", alpha=0.45))
                tr = np.array([rec.obstacles[q][i][0] for q in trail])
                ax.plot(tr[:, 0], tr[:, 1], "-", color="C3" if hit else "C1", lw=0.8)
                ax.annotate(str(i + 1), p, fontsize=7, ha="center", va="center")
            ob = rec.object_pose[k]
            ax.plot(ob[0], ob[1], "*", color="g", ms=11)
            ax.plot(goal[0], goal[1], "x", color="g", ms=8)
            ax.set_xlim(centre[0] - half, centre[0] + half)
            ax.set_ylim(centre[1] - half, centre[1] + half)
            ax.set_aspect("equal")
            ax.grid(alpha=0.25)
            ax.tick_params(labelsize=8)
            clr = float(np.min(rec.clearance[k])) if len(rec.clearance[k]) else float("nan")
            ax.set_title(f"t = {rec.t[k]:.2f} s, clearance {clr:.1f} mm", fontsize=9)
        axes[row][0].set_ylabel(("whole workspace" if row == 0 else "around the contact" if
                                 case["kind"] == "collision" else "around the EE") + ": y (mm)", fontsize=9)
    for ax in axes[1]:
        ax.set_xlabel("x (mm)", fontsize=9)
    # what the marks are: the picture is looked at alone, from failures-*.md
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    keys = [Line2D([], [], color="k", marker="o", ms=3, lw=1.6, label="arm (joints)"),
            Patch(color="C1", alpha=0.45, label="obstacle (line: its last 0.5 s)"),
            *([Patch(color="C3", alpha=0.45, label="the obstacle it hits")] if case["kind"] == "collision" else []),
            Line2D([], [], color="g", marker="*", ls="", ms=10, label="object now"),
            Line2D([], [], color="g", marker="x", ls="", ms=8, label="object at the end of the scene")]
    fig.legend(handles=keys, loc="upper center", bbox_to_anchor=(0.5, 0.955), ncol=len(keys), fontsize=9,
               frameon=False)
    fig.suptitle(title, fontsize=11)
    # fixed margins: tight_layout measured every label (1.4 s of a 2.3 s picture, about 10 % of the
    # randomized suite's time) to place 8 square panels whose layout never changes
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.06, top=0.88, wspace=0.22, hspace=0.22)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def picture_title(method_label: str, index: int, seed: int, case: dict[str, Any]) -> str:
    """The heading of a failure picture."""
    return (f"{method_label}, scene {index} (seed {seed}): {case['kind']}, {case['category']} "
            f"at t = {case['t_s']:.2f} s")


def describe(case: dict[str, Any]) -> str:
    """One line for the failures table."""
    if case["kind"] == "collision":
        return (f"obstacle {case['obstacle']} ({case['motion']}, {case['obstacle_speed_mm_s']:.0f} mm/s) hits link "
                f"{case['link']}; {case['near']} obstacle(s) within {NEAR_MM:.0f} mm"
                + ("; obstacle inside the arm's loop" if case["hooked"] else "")
                + f"; EE {case['pos_error_mm']:.0f} mm from the object")
    limits = ", ".join(map(str, case["joints_at_limit"])) or "none"
    near = case["nearest_clearance_mm"]
    return (f"final error {case['pos_error_mm']:.1f} mm / {case['att_error_rad']:.3f} rad; "
            f"{'reached once' if case['reached_once'] else 'never reached'}; joints at a limit: {limits}; "
            f"nearest obstacle {'-' if near is None else f'{near:.0f} mm'}")


def tally(cases: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Counts per kind and category (``cases`` are the ``classify`` records of the failed scenes)."""
    out: dict[str, Any] = {"failed": len(cases), "collision": 0, "stall": 0, "categories": {}}
    for c in cases:
        out[c["kind"]] += 1
        key = f"{c['kind']}: {c['category']}"
        out["categories"][key] = out["categories"].get(key, 0) + 1
    out["hooked"] = sum(1 for c in cases if c.get("hooked"))
    out["early"] = sum(1 for c in cases if c["kind"] == "collision" and c["t_s"] < EARLY_S)
    return out


def tally_text(t: dict[str, Any]) -> str:
    """``26 collisions (squeeze 12, hooked 10, ...) and 9 stalls (joint limit 4, ...)`` for a ``tally``."""
    groups = []
    for kind in ("collision", "stall"):
        parts = [f"{c.split(': ', 1)[1]} {v}" for c, v in sorted(t["categories"].items(), key=lambda kv: -kv[1])
                 if c.startswith(kind + ":")]
        if parts:
            groups.append(f"{t[kind]} {kind}{'' if t[kind] == 1 else 's'} ({', '.join(parts)})")
    return " and ".join(groups) or "none"


def markdown(method_label: str, scenes: int, cases: Sequence[dict[str, Any]], images: str | None) -> str:
    """``failures-METHOD.md``: the tally, then one row per failed scene."""
    t = tally(cases)
    lines = [f"# Where {method_label} fails: {t['failed']} of {scenes} scenes", "",
             f"{tally_text(t)}. Categories (lce_ctrl/compare/failures.py): "
             f"a collision is a *squeeze* when two or more obstacles are within {NEAR_MM:.0f} mm of the arm at "
             f"the first contact, *hooked* when the obstacle is inside the loop of arm and base-EE chord, "
             f"*early* before {EARLY_S:.0f} s, else *open*; a stall is at a *joint limit*, *blocked* (an "
             f"obstacle within {NEAR_MM:.0f} mm of the arm at the end) or *slow*.", "",
             "| category | scenes |", "|---|---|"]
    for k, v in sorted(t["categories"].items(), key=lambda kv: -kv[1]):
        lines.append(f"| {k} | {v} |")
    lines += ["", f"Collisions with the obstacle inside the arm's loop (any category): {t['hooked']}; "
              f"collisions before {EARLY_S:.0f} s: {t['early']}.", "",
              "| scene | kind | category | t (s) | what happened |" + (" picture |" if images else ""),
              "|---|---|---|---|---|" + ("---|" if images else "")]
    for c in cases:
        pic = f" [png]({images}/scene-{c['index']:03d}.png) |" if images else ""
        lines.append(f"| {c['index']} | {c['kind']} | {c['category']} | {c['t_s']:.2f} | {describe(c)} |{pic}")
    lines.append("")
    return "\n".join(lines)
