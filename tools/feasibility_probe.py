#!/usr/bin/env python3
"""Which randomized scenes can any controller solve at all? A probe, not a controller.

    python tools/feasibility_probe.py [--scenes failed|all|4,15,...] [--seeds 200] [--seed 0]
                                      [--time-cap 20] [--margin-mm 1] [--substeps 4] [--goals 48]
                                      [--ee-limit] [--trap-cap 20] [--workers 2] [--json FILE]

The randomized suite (lce_ctrl/compare/random_suite.py) counts a scene as a success when the
arm ends holding the object's final pose (|e_pos| < 4 mm and |e_att| < 0.02 rad from some step
to the last, ``sim.metrics``) with no collision step (a link closer than 0 mm to an obstacle's
surface at a 20 ms step: ``sim.record.Recorder`` with ``sim.geometry.arm_clearance``). This
probe asks whether a joint trajectory exists that does that, given the arm's joint position
limits and joint speed limits (lce_ctrl/data/planar7.toml as ``load_controller`` reads it:
``joint_min_rad`` / ``joint_max_rad``, ``joint_speed_max_rad_s`` x ``dt_s`` per step) and the
obstacles' TRUE future. Nothing else binds it; ``--ee-limit`` also binds the EE speed to the
controller's ``ee_speed_max_mm_s`` (700 mm/s), the controller's own limit, not the arm's.

Method. A space-time RRT over (step, q) on the 20 ms grid: edges are straight joint-space
moves at a constant per-step speed within the limits (or waits), checked at every step and
``--substeps`` sub-steps against a clearance of ``--margin-mm``. It grows toward uniform
configurations, goal configurations (``compare.holdable.hold_configurations`` samples those
that hold the final pose; the ones whose static hold stays clear from some step to the end are
kept, ``--goals`` diverse ones) and retreats (the arm folded within 122 mm of the base, where no
obstacle ever comes: their centres stay >= radius + 130 mm from it). Every new node tries to
reach a goal straight at the speed limit, at once or after waiting, then hold it to the end.
When the tree is stuck in the first 3 s after 15 % of the cap, cross-entropy escapes (``escape``)
seed it. It stops at the first trajectory or at ``--time-cap`` seconds.
The search is ``lce_ctrl.plan.route`` (since the sixteenth session; the suite's ``lce_route``
method uses the same search with an iteration budget); this probe runs it with a wall-time cap.

Proof. A found trajectory counts (*feasible*) only after ``verify``, independent of the search:
the 500 joint vectors go step by step through the suite's own ``Recorder`` (clearance from the
``Scenario``'s obstacle trajectories) and ``compute_metrics`` (convergence, collision count),
and the start, joint limits and per-step speeds are checked against the config. Beyond the
suite's grid definition it also proves the motion clear in continuous time (``continuous_gaps``:
joints linear between steps, a Lipschitz bound on the clearance between samples), because a
distal link can move > 100 mm in one step and jump an obstacle the grid never sees.
"Not found" is no proof of infeasibility. Two rigorous certificates are tried then:
``certify_early_collision`` (every configuration in the box reachable by step p collides) and
``certify_trapped`` (forward reachability of joints 1-3 on a grid with collision pruning).

Results (base seed 0, 2 workers on a shared 2-core machine, Dec 2026):

    run                                             feasible   not found   certified   wall
    the 32 LCE failures, default (20 s cap)           30 / 32    41, 196        0       200 s
    all 200 scenes, default                          198 / 200   41, 196        0       532 s
    the 32 LCE failures, --ee-limit (20 s cap)        27 / 32    41 69 79 127 196  0   229 s
      69, 79, 127 again with --time-cap 60             3 / 3     -              0        85 s
    41, 196 with --time-cap 90 --trap-cap 60           0 / 2     41, 196        0       313 s
    4, 69, 41, 196, grid only (--margin-mm 0
      --substeps 1), 20 s cap                          3 / 4     196            0        33 s
    196, grid only, 90 s cap                           0 / 1     196            0        94 s

Every trajectory found in the default runs is proven clear in continuous time too (the 32
failures: min clearance 1.3-89.5 mm, converged 1.7-6.0 s; peak EE speeds 1.2-5.1 m/s, or
<= 700 mm/s with --ee-limit). Most need only 1-30 nodes: a straight joint-space move at the
speed limit to a well-chosen goal posture, sometimes after a wait. So at least (168 LCE
successes + 30) / 200 = 99.0 % of the suite is solvable (also under the 700 mm/s EE limit),
well above the 90 % bar: a global planner is the route. Scenes 41 and 196 are traps that close
within 0.4 / 0.65 s (the tree, 3,500 / 7,800 nodes in 90 s, and the escapes never pass steps
20 / 32). Under the suite's literal grid definition (--margin-mm 0 --substeps 1) 41 is
"solved" by a link that jumps through an obstacle between two steps (-14 mm half-way, not
proven continuous); 196 is still not found. No certificate closes for either: the 3-joint
reachable set of 196 keeps growing (3.8 M cells by step 38), so what traps the arm involves
its distal links, beyond what these cheap certificates see.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import pathlib
import signal
import sys
import time
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from lce_ctrl.compare.random_suite import random_scene  # noqa: E402
from lce_ctrl.config import load_controller  # noqa: E402
from lce_ctrl.config.controller import ControllerConfig  # noqa: E402
from lce_ctrl.config.scenario import Scenario  # noqa: E402
from lce_ctrl.interrupts import run_tool  # noqa: E402
from lce_ctrl.law.step import output_layout  # noqa: E402
from lce_ctrl.plan.route import Arm, Problem, goal_configurations, retreat_configurations, search  # noqa: E402
from lce_ctrl.sim.geometry import arm_clearance, joint_positions  # noqa: E402
from lce_ctrl.sim.metrics import compute_metrics  # noqa: E402
from lce_ctrl.sim.record import Recorder  # noqa: E402

#: a suite run whose failed LCE scenes are the default selection (``--suite-json``; runs/ is not in git)
SUITE_RESULTS = pathlib.Path(__file__).resolve().parents[1] / "runs" / "compare" / "random" / "comparison.json"
#: without that file: the 32 scenes of base seed 0 (of 200) LCE fails in the run docs/results.md reports
#: (84.0 %, runs/compare/random/failures-lce.md)
LCE_FAILED_SEED0 = (4, 15, 23, 41, 53, 56, 66, 68, 69, 72, 74, 79, 82, 83, 86, 109, 112, 114, 118, 126, 127,
                    133, 134, 139, 145, 155, 175, 185, 186, 195, 196, 197)
# ---- the independent re-check --------------------------------------------------------------------


def verify(cfg: ControllerConfig, sc: Scenario, traj: np.ndarray, sub: int = 4,
           ee_limit: bool = False) -> dict[str, Any]:
    """Re-check a grid trajectory against the suite's own definitions, independently of the search.

    Feeds the steps through ``sim.record.Recorder`` (clearance per step from the scene's obstacle
    trajectories, ``geometry.arm_clearance``) and ``sim.metrics.compute_metrics`` (convergence and
    collision count) with the outputs a law would report for these angles (pose and pose error as
    ``law/step.py`` defines them); checks the start, the joint limits and every per-step joint
    speed against the config (and with ``ee_limit`` the EE's per-step speed against
    ``control.ee_speed_max_mm_s``). Also measures the clearance between steps (``sub`` sub-steps,
    joint-space interpolation; not part of the suite's definition).
    """
    links = np.asarray(cfg.link_lengths_mm, float)
    lo, hi = np.asarray(cfg.joint_min_rad), np.asarray(cfg.joint_max_rad)
    vmax = np.asarray(cfg.joint_speed_max_rad_s) * cfg.dt_s
    steps = int(round(sc.duration_s / cfg.dt_s))
    law = SimpleNamespace(cfg=cfg, outputs=output_layout(cfg))
    lay = law.outputs
    rec = Recorder(law)  # type: ignore[arg-type]
    problems = []
    if traj.shape != (steps, cfg.n_joints):
        return {"ok": False, "problems": [f"shape {traj.shape}, expected {(steps, cfg.n_joints)}"]}
    if not np.array_equal(traj[0], np.asarray(sc.theta0_rad, float)):
        problems.append("does not start at theta0")
    if np.any(traj < lo) or np.any(traj > hi):
        problems.append("leaves the joint limits")
    step = np.abs(np.diff(traj, axis=0))
    if np.any(step > vmax):
        problems.append(f"joint speed above the limit (worst ratio {float(np.max(step / vmax)):.6f})")
    for p in range(steps):
        t = p * cfg.dt_s
        theta = traj[p]
        ee = joint_positions(links, theta)[-1]
        phi = float(np.sum(theta))
        obj = sc.object.at(t)
        out = np.zeros(lay.size)
        out[lay.slice("theta_cmd")] = traj[min(p + 1, steps - 1)]
        out[lay.slice("ee_pose")] = (ee[0], ee[1], phi)
        err_att = math.atan2(math.sin(obj[2] - phi), math.cos(obj[2] - phi))
        out[lay.slice("pose_error")] = (obj[0] - ee[0], obj[1] - ee[1], err_att)
        rec.add(t, theta, out, obj, [(o.trajectory.at(t)[:2], o.radius_mm) for o in sc.obstacles])
    m = compute_metrics(rec, sc.name, cfg.dt_s)
    between = math.inf
    for p in range(steps - 1):
        for s in range(1, sub):
            t = (p + s / sub) * cfg.dt_s
            j = joint_positions(links, traj[p] + (s / sub) * (traj[p + 1] - traj[p]))
            for o in sc.obstacles:
                between = min(between, arm_clearance(j, o.trajectory.at(t)[:2], o.radius_mm))
    unproven = continuous_gaps(cfg, sc, traj)
    ee_path = np.array([joint_positions(links, q)[-1] for q in traj])
    ee_speed = float(np.max(np.linalg.norm(np.diff(ee_path, axis=0), axis=1)) / cfg.dt_s)
    if ee_limit and ee_speed > cfg.ee_speed_max_mm_s:
        problems.append(f"EE speed {ee_speed:.1f} mm/s above {cfg.ee_speed_max_mm_s:g}")
    if not m["converged"]:
        problems.append("not converged")
    if m["collisions"]:
        problems.append(f"{m['collisions']} collision steps")
    return {"ok": not problems, "problems": problems, "converged": bool(m["converged"]),
            "continuous": not unproven, "continuous_unproven_steps": unproven[:20],
            "t_converge_s": m["t_converge_s"], "collisions": int(m["collisions"]),
            "min_clearance_mm": m["min_clearance_mm"], "min_clearance_between_steps_mm": between,
            "max_joint_speed_ratio": float(np.max(step / vmax)) if len(step) else 0.0,
            "max_ee_speed_mm_s": ee_speed}


def obstacle_speed_bound(traj: Any) -> float:
    """An exact bound (mm/s) on an obstacle's speed from its trajectory's own parameters."""
    if traj.motion == "static":
        return 0.0
    if traj.motion == "linear":
        return float(np.linalg.norm(np.asarray(traj.velocity, float)[:2]))
    if traj.motion == "circle":
        return 2 * math.pi * traj.orbit_radius / traj.period
    wp = np.asarray(traj.waypoints, float)
    return float(np.max(np.linalg.norm(np.diff(wp[:, 1:3], axis=0), axis=1) / np.diff(wp[:, 0])))


def continuous_gaps(cfg: ControllerConfig, sc: Scenario, traj: np.ndarray, max_refine: int = 256) -> list[int]:
    """The steps p whose interval p -> p + 1 is not proven clear in continuous time.

    Between steps the joints are taken to move linearly (the suite's plant reaches each command
    within the step; nothing says how). Over the interval the clearance f(s), s in [0, 1],
    changes at most at the rate L = sum_j w_j |dq_j| + v_obs dt (``lipschitz_weights``, the
    obstacle's exact speed bound): with m + 1 samples, every point is clear if
    (f_i + f_i+1) / 2 > L / (2 m) for every sample pair. m starts at 4 and is refined x4 up to
    ``max_refine`` where that fails. Suite-clear trajectories whose links jump an obstacle
    between two steps (a distal link can move > 100 mm in one step) show here.
    """
    links = np.asarray(cfg.link_lengths_mm, float)
    w = np.cumsum(links[::-1])[::-1]
    vobs = [obstacle_speed_bound(o.trajectory) for o in sc.obstacles]
    gaps = []
    for p in range(len(traj) - 1):
        dq = traj[p + 1] - traj[p]
        for o, v in zip(sc.obstacles, vobs):
            lip = float(np.dot(w, np.abs(dq))) + v * cfg.dt_s
            m = 4
            while True:
                f = np.array([arm_clearance(joint_positions(links, traj[p] + (i / m) * dq),
                                            o.trajectory.at((p + i / m) * cfg.dt_s)[:2], o.radius_mm)
                              for i in range(m + 1)])
                if np.all((f[:-1] + f[1:]) / 2 > lip / (2 * m)):
                    break
                if m >= max_refine or np.any(f < 0):
                    gaps.append(p)
                    break
                m *= 4
            if gaps and gaps[-1] == p:
                break
    return gaps


# ---- the infeasibility certificate ----------------------------------------------------------------


def lipschitz_weights(arm: Arm) -> np.ndarray:
    """Per joint: the longest reach beyond it (mm), so a change dq moves no arm point farther than
    sum_j w_j |dq_j| (a rotation about joint j moves points by at most their distance to it)."""
    return np.cumsum(arm.links[::-1])[::-1]


def certify_early_collision(prob: Problem, max_step: int = 25, budget_boxes: int = 20000) -> dict[str, Any] | None:
    """Look for a step p at which every configuration the arm can reach by then collides.

    At step p the joints lie in the box B_p = [q0 - p v, q0 + p v] (clipped to the limits). The
    clearance c(q) to one obstacle is Lipschitz: |c(q) - c(q')| <= sum_j w_j |q_j - q'_j|
    (``lipschitz_weights``; distance to a set moves by at most the largest point displacement).
    A sub-box whose centre clearance (the smallest over obstacles) plus w . half-width is below 0
    collides everywhere; B_p is certified when branch and bound (split the widest weighted side)
    covers it with such boxes within ``budget_boxes``. Since every trajectory is in B_p at step p,
    a certified B_p proves every trajectory collides (no controller can solve the scene). Only
    grid steps are used, as in the suite. Returns the certificate or None.
    """
    arm = prob.arm
    w = lipschitz_weights(arm)
    for p in range(1, min(max_step, prob.steps - 1) + 1):
        lo = np.maximum(prob.q0 - p * arm.vstep, arm.lo)
        hi = np.minimum(prob.q0 + p * arm.vstep, arm.hi)
        stack = [(lo, hi)]
        boxes = 0
        ok = True
        while stack:
            blo, bhi = stack.pop()
            boxes += 1
            if boxes > budget_boxes:
                ok = False
                break
            c, h = (blo + bhi) / 2, (bhi - blo) / 2
            clr = prob.clearance(c[None], np.array([p * prob.sub]))[0]
            slack = float(np.dot(w, h))
            if clr + slack < 0:
                continue
            if clr >= 0:  # a reachable-box point that is clear: no certificate at this step
                ok = False
                break
            k = int(np.argmax(w * h))
            mid = c[k]
            a_hi = bhi.copy()
            a_hi[k] = mid
            b_lo = blo.copy()
            b_lo[k] = mid
            stack += [(blo, a_hi), (b_lo, bhi)]
        if ok:
            return {"step": p, "t_s": p * arm.dt, "boxes": boxes}
    return None


def _chain_clearance(prob: Problem, q: np.ndarray, k: int, p: int) -> np.ndarray:
    """Per row of q (N x k, the first k joints): clearance (mm) of links 1..k at control step p."""
    if prob.centres.shape[1] == 0:
        return np.full(len(q), np.inf)
    phi = np.cumsum(q, axis=1)
    links = prob.arm.links[:k]
    st = np.stack([links * np.cos(phi), links * np.sin(phi)], axis=-1)
    pts = np.concatenate([np.zeros((len(q), 1, 2)), np.cumsum(st, axis=1)], axis=1)
    out = np.full(len(q), np.inf)
    for c, r in zip(prob.centres[p * prob.sub], prob.radii):
        for i in range(k):
            a, ab = pts[:, i], pts[:, i + 1] - pts[:, i]
            t = np.clip(np.einsum("nd,nd->n", c - a, ab) / np.maximum(np.einsum("nd,nd->n", ab, ab), 1e-12), 0, 1)
            out = np.minimum(out, np.linalg.norm(c - a - t[:, None] * ab, axis=1) - r)
    return out


def certify_trapped(prob: Problem, k: int = 3, cell: float = 0.03, max_step: int = 50,
                    refine: int = 1, time_cap: float = 20.0) -> dict[str, Any] | None:
    """Forward reachability of the first ``k`` joints: a step by which every motion has collided.

    R_p, a set of cells of a grid (``cell`` rad) over joints 1..k, holds the projection of every
    configuration the arm can be in at step p without a collision at steps 0..p: R_0 is q0's cell;
    R_p+1 is R_p dilated by the joint speed limits (a cell reaches the cells within floor(v / cell)
    + 1 either way), less the cells in which links 1..k collide everywhere at step p + 1 (centre
    clearance + sum_j w_j h_j < 0, ``w`` the sub-chain's reach beyond joint j, ``h`` the half
    widths; a cell that does not pass is split in 2^k up to ``refine`` times and passes when all
    its parts do). Links 1..k colliding means the arm collides, and R_p only over-approximates,
    so an empty R_p proves that no trajectory within the limits avoids a collision step by p:
    under the suite's own (grid) definition no controller can solve the scene.
    Returns the certificate, or None (R_p never empty by ``max_step``, or out of time).
    """
    t0 = time.perf_counter()
    arm = prob.arm
    w = np.cumsum(arm.links[:k][::-1])[::-1]
    v = arm.vstep[:k]
    q0 = prob.q0[:k]
    lo = np.maximum(q0 - max_step * v, arm.lo[:k])
    hi = np.minimum(q0 + max_step * v, arm.hi[:k])
    shape = tuple(int(x) for x in np.maximum(np.ceil((hi - lo) / cell), 1))
    reach_cells = (np.floor(v / cell) + 1).astype(int)
    grid = np.zeros(shape, bool)
    grid[tuple(int(min(max((q0[j] - lo[j]) // cell, 0), shape[j] - 1)) for j in range(k))] = True
    offsets = np.array(np.meshgrid(*[[-0.25, 0.25]] * k, indexing="ij")).reshape(k, -1).T  # of a cell, per level
    for p in range(1, min(max_step, prob.steps - 1) + 1):
        for j in range(k):  # dilate along each axis
            g = grid.copy()
            for s in range(1, reach_cells[j] + 1):
                sl_a = [slice(None)] * k
                sl_b = [slice(None)] * k
                sl_a[j], sl_b[j] = slice(s, None), slice(None, -s)
                g[tuple(sl_a)] |= grid[tuple(sl_b)]
                g[tuple(sl_b)] |= grid[tuple(sl_a)]
            grid = g
        idx = np.argwhere(grid)
        centres = lo + (idx + 0.5) * cell
        half = np.full(k, cell / 2)
        level_c = centres[:, None, :]                                   # cells x parts x k
        owner_ok = np.ones(len(idx), bool)                              # still certifiable
        doomed = np.zeros(len(idx), bool)
        for level in range(refine + 1):
            n_cells, n_parts = level_c.shape[:2]
            clr = _chain_clearance(prob, level_c.reshape(-1, k), k, p).reshape(n_cells, n_parts)
            slack = float(np.dot(w, half)) + 1e-6
            part_ok = clr + slack < 0
            done = part_ok.all(axis=1)
            hopeless = (clr >= 0).any(axis=1)  # a clear point: the cell stays
            cand = np.flatnonzero(owner_ok)
            doomed[cand[done]] = True
            keep = ~done & ~hopeless
            if level == refine or not keep.any():
                break
            owner_ok[:] = False
            owner_ok[cand[keep]] = True
            level_c = level_c[keep]
            level_c = (level_c[:, :, None, :] + offsets[None, None] * (2 * half)).reshape(len(level_c), -1, k)
            half = half / 2
        grid[tuple(idx[doomed].T)] = False
        if not grid.any():
            return {"step": p, "t_s": round(p * arm.dt, 3), "joints": k, "cell_rad": cell,
                    "seconds": round(time.perf_counter() - t0, 1)}
        if time.perf_counter() - t0 > time_cap:
            return None
    return None


# ---- per scene and main ------------------------------------------------------------------------


@dataclass(frozen=True)
class Settings:
    """The probe's options, handed to every worker."""

    seed: int
    time_cap: float
    margin: float
    substeps: int
    goals: int
    ee_limit: bool = False
    trap_cap: float = 20.0


_W: dict[str, Any] = {}


def _init(settings: Settings) -> None:
    """This process's config, arm, settings and retreat library (a worker, or a test)."""
    cfg = load_controller(None)
    arm = Arm.from_config(cfg)
    _W.update(cfg=cfg, arm=arm, s=settings, retreats=retreat_configurations(arm, np.random.default_rng(7)))


def _worker_init(settings: Settings) -> None:
    """A pool worker: Ctrl-C is the parent's; the pool's SIGTERM ends the worker."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _init(settings)


def probe_scene(sc: Scenario, rng: np.random.Generator) -> dict[str, Any]:
    """Search one scene, re-check what it finds, look for a certificate if it finds nothing."""
    cfg, arm, s = _W["cfg"], _W["arm"], _W["s"]
    t0 = time.perf_counter()
    prob = Problem.from_scene(arm, sc, s.substeps, s.margin, cfg.ee_speed_max_mm_s if s.ee_limit else math.inf)
    goals, free, cands = goal_configurations(prob, rng, s.goals)
    res = search(prob, goals, free, _W["retreats"], rng, s.time_cap, cands)
    row: dict[str, Any] = {"scene": sc.name, "nodes": res.nodes, "iterations": res.iterations,
                           "search_s": round(res.seconds, 2), "goals": res.goals,
                           "holdable_candidates": res.holdable_candidates, "reached_retreat": res.reached_retreat,
                           "latest_step": res.latest_step, "closest_goal_steps": res.closest_goal_steps,
                           "notes": res.notes, "obstacles": len(sc.obstacles)}
    if res.trajectory is not None:
        check = verify(cfg, sc, res.trajectory, ee_limit=s.ee_limit)
        row.update(verdict="feasible" if check["ok"] else "found, re-check failed", check=check)
    else:
        cert = certify_early_collision(prob)
        if cert is None and s.trap_cap > 0:
            cert = certify_trapped(prob, time_cap=s.trap_cap)
        row.update(verdict="certified infeasible" if cert else "not found", certificate=cert)
    row["wall_s"] = round(time.perf_counter() - t0, 2)
    return row


def _run(job: tuple[int, int]) -> tuple[int, dict[str, Any]]:
    """One scene (seed, index) of the suite, drawn by the suite's own function."""
    seed, index = job
    cfg = _W["cfg"]
    sc = random_scene(seed, index, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad)
    return index, probe_scene(sc, np.random.default_rng([_W["s"].seed, seed, index]))


def failed_scenes(path: pathlib.Path = SUITE_RESULTS, method: str = "lce") -> tuple[list[int], int, int]:
    """The scenes ``method`` fails in a suite run's comparison.json, its seed and scene count."""
    doc = json.loads(path.read_text())
    failed = [s["index"] for s in doc["scenes"] if not s["methods"][method]["success"]]
    return failed, int(doc["seed"]), int(doc["seeds"])


def describe(index: int, r: dict[str, Any]) -> str:
    """One line per scene for the report."""
    head = f"scene {index:3d}: {r['verdict']:>20s}"
    if "check" in r and r["check"].get("t_converge_s") is not None:
        c = r["check"]
        cont = "proven" if c["continuous"] else f"NOT proven at steps {c['continuous_unproven_steps']}"
        return (f"{head}  t_conv {c['t_converge_s']:.2f} s, min clearance {c['min_clearance_mm']:.1f} mm "
                f"(between steps {c['min_clearance_between_steps_mm']:.1f}, continuous {cont}), "
                f"peak EE {c['max_ee_speed_mm_s']:.0f} mm/s, {r['nodes']} nodes, {r['search_s']:.1f} s"
                + (f"  PROBLEMS: {c['problems']}" if c["problems"] else ""))
    extra = f", certificate at step {r['certificate']['step']}" if r.get("certificate") else ""
    return (f"{head}  {r['goals']} goals ({r['holdable_candidates']} holdable), {r['nodes']} nodes, "
            f"{r['iterations']} iterations in {r['search_s']:.1f} s, retreat reached: {r['reached_retreat']}, "
            f"latest step {r['latest_step']}, nearest goal {r['closest_goal_steps']:.1f} steps away{extra}"
            + (f"; {'; '.join(r['notes'])}" if r["notes"] else ""))


def run_scenes(seed: int, indices: list[int], workers: int, settings: Any, init: Any, worker_init: Any,
               run: Any, describe: Any) -> tuple[dict[int, dict[str, Any]], float]:
    """Each scene ``run((seed, i))`` here (one worker) or in a pool of ``workers`` set up by ``worker_init``,
    a line per scene as it ends: the rows by index and the wall time (shared with tools/planner_probe.py)."""
    rows: dict[int, dict[str, Any]] = {}
    jobs = [(seed, i) for i in indices]
    t0 = time.perf_counter()
    if workers == 1:
        init(settings)
        for j in jobs:
            i, r = run(j)
            rows[i] = r
            print(describe(i, r), flush=True)
    else:
        with mp.get_context("fork").Pool(workers, initializer=worker_init, initargs=(settings,)) as pool:
            for i, r in pool.imap_unordered(run, jobs):
                rows[i] = r
                print(describe(i, r), flush=True)
    return rows, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default="failed",
                    help="'failed' (the scenes LCE fails: --suite-json, else the 32 of docs/results.md's run), "
                         "'all', or indices '4,15,23'")
    ap.add_argument("--suite-json", type=pathlib.Path, default=SUITE_RESULTS,
                    help="a compare random comparison.json to take the failed scenes from "
                         "(default runs/compare/random/comparison.json, if there)")
    ap.add_argument("--seeds", type=int, default=200, help="scene count with --scenes all (default 200)")
    ap.add_argument("--seed", type=int, default=0, help="the suite's base seed (default 0)")
    ap.add_argument("--time-cap", type=float, default=20.0, help="search seconds per scene (default 20)")
    ap.add_argument("--margin-mm", type=float, default=1.0, help="clearance the search keeps (default 1 mm)")
    ap.add_argument("--substeps", type=int, default=4, help="collision checks per 20 ms step (default 4)")
    ap.add_argument("--goals", type=int, default=48, help="goal configurations per scene (default 48)")
    ap.add_argument("--ee-limit", action="store_true",
                    help="also bind the EE speed to the config's control.ee_speed_max_mm_s (the controller's "
                         "limit, 700 mm/s; the arm's own limits are only the joints')")
    ap.add_argument("--trap-cap", type=float, default=20.0,
                    help="seconds for the 3-joint reachability certificate of a scene with no trajectory found "
                         "(default 20; 0: off)")
    ap.add_argument("--workers", type=int, default=min(2, mp.cpu_count()), help="processes (default 2)")
    ap.add_argument("--json", type=pathlib.Path, default=None, help="write the per-scene rows here")
    a = ap.parse_args(argv)
    for option, value in (("--seeds", a.seeds), ("--substeps", a.substeps), ("--goals", a.goals),
                          ("--workers", a.workers)):
        if value < 1:
            ap.error(f"{option} must be at least 1 (got {value})")
    if not (a.time_cap > 0 and math.isfinite(a.time_cap)):
        ap.error(f"--time-cap must be a positive number of seconds (got {a.time_cap})")
    if not (a.margin_mm >= 0 and math.isfinite(a.margin_mm)):
        ap.error(f"--margin-mm must be 0 mm or more (got {a.margin_mm})")
    lce_failed: list[int] | None = None
    total = a.seeds
    if a.suite_json.exists():
        lce_failed, suite_seed, total = failed_scenes(a.suite_json)
        source = str(a.suite_json)
        if suite_seed != a.seed:
            lce_failed = None
    elif a.seed == 0:
        lce_failed, total, source = list(LCE_FAILED_SEED0), 200, "the run docs/results.md reports"
    if a.scenes == "failed":
        if lce_failed is None:
            ap.error(f"--scenes failed: no suite run of base seed {a.seed} to take them from (--suite-json); "
                     "give --scenes all or indices")
        print(f"the {len(lce_failed)} scenes LCE fails (of {total}), from {source}")
        indices = lce_failed
    elif a.scenes == "all":
        indices, total = list(range(a.seeds)), a.seeds
    else:
        try:
            indices = [int(v) for v in a.scenes.split(",") if v.strip()]
        except ValueError:
            ap.error(f"--scenes: 'failed', 'all' or comma-separated indices (got {a.scenes!r})")
    if not (a.trap_cap >= 0 and math.isfinite(a.trap_cap)):
        ap.error(f"--trap-cap must be 0 s or more (got {a.trap_cap})")
    settings = Settings(a.seed, a.time_cap, a.margin_mm, a.substeps, a.goals, a.ee_limit, a.trap_cap)
    rows, wall = run_scenes(a.seed, indices, a.workers, settings, _init, _worker_init, _run, describe)
    feasible = [i for i in indices if rows[i]["verdict"] == "feasible"]
    continuous = [i for i in feasible if rows[i]["check"]["continuous"]]
    certified = [i for i in indices if rows[i]["verdict"] == "certified infeasible"]
    unknown = [i for i in indices if i not in feasible and i not in certified]
    limit = ", EE speed limit" if a.ee_limit else ""
    print(f"\n{len(indices)} scenes in {wall:.0f} s ({a.workers} workers, cap {a.time_cap:g} s, margin "
          f"{a.margin_mm:g} mm, {a.substeps} sub-steps{limit}): feasible {len(feasible)}, "
          f"certified infeasible {len(certified)}, not found {len(unknown)}")
    print(f"  feasible: {feasible}\n    of which proven clear in continuous time too: {len(continuous)}; not: "
          f"{[i for i in feasible if i not in continuous]}\n  certified infeasible: {certified}\n  not found: {unknown}")
    if lce_failed is not None and set(lce_failed) <= set(indices):
        ok = total - len(lce_failed)
        extra = len([i for i in feasible if i in lce_failed])
        extra_c = len([i for i in continuous if i in lce_failed])
        print(f"  solvable so far (the ceiling is at least): ({ok} LCE successes + {extra} feasible of its "
              f"{len(lce_failed)} failures) / {total} = {100 * (ok + extra) / total:.1f} % "
              f"({100 * (ok + extra_c) / total:.1f} % counting only continuous-time proofs); "
              f"ceiling at most {100 * (total - len(certified)) / total:.1f} % "
              f"(certified infeasible: {len(certified)})")
    if a.json is not None:
        a.json.write_text(json.dumps({str(i): rows[i] for i in indices}, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    run_tool(main)
