#!/usr/bin/env python3
"""Which randomized scenes can any controller solve at all? A probe, not a controller.

    python tools/feasibility_probe.py [--scenes failed|all|4,15,...] [--seeds 200] [--seed 0]
                                      [--time-cap 25] [--margin-mm 1] [--substeps 4]
                                      [--workers 2] [--json FILE]

The randomized suite (lce_ctrl/compare/random_suite.py) counts a scene as a success when the
arm ends holding the object's final pose (|e_pos| < 4 mm, |e_att| < 0.02 rad from some step
to the last, ``sim.metrics``) with no collision step (a link closer than 0 mm to an obstacle's
surface at a 20 ms step, ``sim.record`` / ``sim.geometry.arm_clearance``). This probe asks
whether a joint trajectory exists that does that, given the arm's joint position limits and
joint speed limits (lce_ctrl/data/planar7.toml: ``joint_min/max_rad``, ``joint_speed_max_rad_s``
per 20 ms step ``dt_s``) and the obstacles' TRUE future. Nothing else of the controller binds
it (its 700 mm/s EE speed limit is the controller's, not the arm's: reported, not enforced).

Method: a space-time RRT over (step, q) on the 20 ms grid. Edges are straight lines in joint
space at a constant per-step speed within the limits (or waits), collision-checked at every
step and ``--substeps`` sub-steps with a clearance ``--margin-mm``. The targets it grows
toward are uniform configurations, goal configurations (``compare.holdable`` samples the
configurations that hold the final pose; those whose static hold stays clear from some step to
the end are kept, diverse ones first) and *retreat* configurations: the arm folded within
~120 mm of the base, where no obstacle ever comes (their centres stay >= radius + 130 mm from
the base), so a retreat can be held for as long as needed. Every new node tries to reach a
goal directly (straight at the speed limit, leaving at once or after a wait, then holding to
the end). The search stops at the first such trajectory or at ``--time-cap`` seconds.

A found trajectory is a proof only after a re-check independent of the search: the 500 joint
vectors are fed step by step through the suite's own ``Recorder`` (its clearance per step from
``Scenario`` obstacle trajectories) and ``compute_metrics`` (its convergence and collision
count), and the joint limits and per-step speeds are checked against the config. Only a
trajectory that passes is reported *feasible*. "Not found" is not a proof of infeasibility; the
probe also looks for a cheap rigorous certificate (``certify_early_collision``): a step p at
which every configuration reachable from the start within the speed limits (a box around
theta0) collides, shown by branch and bound with a Lipschitz bound on the clearance.

Measured (base seed 0, the 32 scenes LCE fails in runs/compare/random, 2 workers): see the
"Results" section at the end of this docstring.

Results
-------
(filled in below after the run)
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
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from lce_ctrl.compare.holdable import hold_configurations  # noqa: E402
from lce_ctrl.compare.random_suite import DURATION_S, random_scene  # noqa: E402
from lce_ctrl.config import load_controller  # noqa: E402
from lce_ctrl.config.controller import ControllerConfig  # noqa: E402
from lce_ctrl.config.scenario import Scenario  # noqa: E402
from lce_ctrl.interrupts import run_tool  # noqa: E402
from lce_ctrl.law.step import output_layout  # noqa: E402
from lce_ctrl.sim.geometry import arm_clearance, joint_positions  # noqa: E402
from lce_ctrl.sim.metrics import compute_metrics  # noqa: E402
from lce_ctrl.sim.record import Recorder  # noqa: E402

#: a suite run whose failed LCE scenes are the default selection (``--suite-json``; runs/ is not in git)
SUITE_RESULTS = pathlib.Path(__file__).resolve().parents[1] / "runs" / "compare" / "random" / "comparison.json"
#: without that file: the 32 scenes of base seed 0 (of 200) LCE fails in the run docs/results.md reports
#: (84.0 %, runs/compare/random/failures-lce.md)
LCE_FAILED_SEED0 = (4, 15, 23, 41, 53, 56, 66, 68, 69, 72, 74, 79, 82, 83, 86, 109, 112, 114, 118, 126, 127,
                    133, 134, 139, 145, 155, 175, 185, 186, 195, 196, 197)
#: a retreat configuration keeps every joint within this distance (mm) of the base
RETREAT_RADIUS_MM = 122.0
#: the planner's speeds stay this fraction below the limits (the re-check is exact)
SPEED_SLACK = 1e-6


# ---- the arm and the scene as the search sees them ------------------------------------------


@dataclass(frozen=True)
class Arm:
    """Link lengths (mm), joint limits (rad), the largest joint step per control period (rad)."""

    links: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    vstep: np.ndarray
    dt: float

    @staticmethod
    def from_config(cfg: ControllerConfig) -> Arm:
        """The arm of a controller config: its limits are what bind any controller on that arm."""
        return Arm(np.asarray(cfg.link_lengths_mm, float), np.asarray(cfg.joint_min_rad, float),
                   np.asarray(cfg.joint_max_rad, float),
                   np.asarray(cfg.joint_speed_max_rad_s, float) * cfg.dt_s, float(cfg.dt_s))

    def points(self, q: np.ndarray) -> np.ndarray:
        """Joint positions K x (s + 1) x 2 (base first) of K configurations (vectorised FK)."""
        q = np.atleast_2d(q)
        phi = np.cumsum(q, axis=1)
        st = np.stack([self.links * np.cos(phi), self.links * np.sin(phi)], axis=-1)
        return np.concatenate([np.zeros((len(q), 1, 2)), np.cumsum(st, axis=1)], axis=1)

    def steps_between(self, qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
        """Fewest control steps for a straight joint-space move qa -> qb (rows of qb), >= 0."""
        ratio = np.max(np.abs(np.atleast_2d(qb) - qa) / (self.vstep * (1 - SPEED_SLACK)), axis=1)
        return np.ceil(ratio - 1e-9).astype(int)

    def time_to_go(self, qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
        """The same in fractional steps (the search's distance: time at the speed limit)."""
        return np.max(np.abs(np.atleast_2d(qb) - qa) / self.vstep, axis=1)


@dataclass
class Problem:
    """One scene on the fine time grid: obstacle centres at every sub-step, the goal, the start.

    Fine index k is time k * dt / sub; control step p is fine index p * sub.
    """

    arm: Arm
    steps: int
    sub: int
    centres: np.ndarray  # (steps - 1) * sub + 1 x n x 2
    radii: np.ndarray
    margin: float
    q0: np.ndarray
    goal_pose: np.ndarray
    stop_step: int
    #: largest EE move per control step (mm; inf: not bound, the default)
    ee_step: float = math.inf

    @staticmethod
    def from_scene(arm: Arm, sc: Scenario, sub: int, margin: float, ee_speed: float = math.inf) -> Problem:
        """Sample the scene's true obstacle motion and the object's final pose (``ee_speed``: mm/s)."""
        steps = int(round(sc.duration_s / arm.dt))
        ts = np.arange((steps - 1) * sub + 1) * (arm.dt / sub)
        if sc.obstacles:
            centres = np.stack([o.trajectory.at_many(ts)[:, :2] for o in sc.obstacles], axis=1)
        else:
            centres = np.zeros((len(ts), 0, 2))
        t_stop = max(w[0] for w in sc.object.waypoints) if sc.object.waypoints else 0.0
        return Problem(arm, steps, sub, centres, np.array([o.radius_mm for o in sc.obstacles], float), margin,
                       np.asarray(sc.theta0_rad, float), np.asarray(sc.object.at(sc.duration_s)[:3], float),
                       int(math.ceil(t_stop / arm.dt - 1e-9)), ee_speed * arm.dt * (1 - SPEED_SLACK))

    def clearance(self, q: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Per row: the smallest link-to-obstacle-surface distance (mm) of q[i] at fine index k[i]."""
        if self.centres.shape[1] == 0:
            return np.full(len(q), np.inf)
        pts = self.arm.points(q)
        a, ab = pts[:, :-1], pts[:, 1:] - pts[:, :-1]                       # K x s x 2
        c = self.centres[k]                                                 # K x n x 2
        rel = c[:, None, :, :] - a[:, :, None, :]                           # K x s x n x 2
        t = np.einsum("ksnd,ksd->ksn", rel, ab) / np.maximum(np.einsum("ksd,ksd->ks", ab, ab), 1e-12)[..., None]
        t = np.clip(t, 0.0, 1.0)
        d = np.linalg.norm(rel - t[..., None] * ab[:, :, None, :], axis=-1) - self.radii
        return d.min(axis=(1, 2))

    def first_bad(self, qa: np.ndarray, qb: np.ndarray, p0: int, n: int) -> int | None:
        """A straight move qa (step p0) -> qb (step p0 + n): the first fine offset (1..n*sub) whose
        clearance is below the margin, or None when the whole move is clear."""
        if n <= 0:
            return None
        o = np.arange(1, n * self.sub + 1)
        q = qa + (o / (n * self.sub))[:, None] * (qb - qa)
        bad = np.flatnonzero(self.clearance(q, p0 * self.sub + o) < self.margin)
        first = int(bad[0]) + 1 if len(bad) else None
        if math.isfinite(self.ee_step):  # a step j too fast for the EE counts as bad from offset (j - 1) sub + 1
            fast = np.flatnonzero(self.ee_steps(qa, qb, n) > self.ee_step)
            if len(fast):
                first = min(first or n * self.sub, int(fast[0]) * self.sub + 1)
        return first

    def ee_steps(self, qa: np.ndarray, qb: np.ndarray, n: int) -> np.ndarray:
        """The EE's n moves (mm) along the straight move qa -> qb over n control steps."""
        j = np.arange(n + 1) / max(n, 1)
        ee = self.arm.points(qa + j[:, None] * (qb - qa))[:, -1]
        return np.linalg.norm(np.diff(ee, axis=0), axis=1)

    def slow_enough(self, qa: np.ndarray, qb: np.ndarray, n: int) -> int:
        """``n``, or more steps when the EE would move faster than ``ee_step`` (a few rescalings)."""
        if not math.isfinite(self.ee_step) or n <= 0:
            return n
        for _ in range(4):
            worst = float(self.ee_steps(qa, qb, n).max())
            if worst <= self.ee_step:
                break
            n = max(n + 1, int(math.ceil(n * worst / self.ee_step * 1.02)))
        return n

    def hold_free_from(self, q: np.ndarray) -> np.ndarray:
        """Per configuration (rows of q): the first control step from which holding it still is clear
        to the end (``steps`` when never; the start of the hold is included)."""
        n_fine = len(self.centres)
        out = np.empty(len(q), int)
        for i, qi in enumerate(q):
            clr = self.clearance(np.broadcast_to(qi, (n_fine, len(qi))), np.arange(n_fine))
            bad = np.flatnonzero(clr < self.margin)
            out[i] = 0 if len(bad) == 0 else int(bad[-1] // self.sub) + 1
        return out


# ---- targets: goal configurations and retreats --------------------------------------------------


def retreat_configurations(arm: Arm, rng: np.random.Generator, n: int = 2000, iters: int = 300) -> np.ndarray:
    """Folded configurations with every joint within ``RETREAT_RADIUS_MM`` of the base.

    The arm's farthest point is a joint (distance to the base is convex along a link), and the
    suite keeps obstacle centres >= radius + 130 mm from the base: such a configuration is clear
    of every obstacle at all times, a place to wait. Vectorised random hill climbing on the
    largest joint radius from uniform starts.
    """
    q = rng.uniform(arm.lo, arm.hi, (n, len(arm.links)))

    def rmax(x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(arm.points(x)[:, 1:], axis=-1).max(axis=1)

    r = rmax(q)
    for it in range(iters):
        s = 0.3 * (1 - it / iters) + 0.01
        cand = np.clip(q + rng.normal(0, s, q.shape) * (rng.uniform(size=q.shape) < 0.4), arm.lo, arm.hi)
        rc = rmax(cand)
        better = rc < r
        q[better], r[better] = cand[better], rc[better]
    return q[r <= RETREAT_RADIUS_MM]


def goal_configurations(prob: Problem, sc: Scenario, rng: np.random.Generator, count: int,
                        samples: int = 4000) -> tuple[np.ndarray, np.ndarray, int]:
    """Up to ``count`` configurations that reach the final pose and can be held clear to the end.

    ``holdable.hold_configurations`` samples them (the suite's own holdability test); here each
    gets the first step from which its static hold stays clear (on the fine grid, with the
    margin), and a diverse subset (farthest point in time-to-go, from the clearest) is kept.
    Returns (configs, free-from steps, how many holdable candidates there were).
    """
    # the hold window from the object's stop, every other step (the suite's test samples 50 ms):
    # a pre-filter only, each kept goal's hold is then checked on the fine grid
    window = np.arange(prob.stop_step * prob.sub, len(prob.centres), 2 * prob.sub)
    obstacles = [(prob.centres[window, j], float(r)) for j, r in enumerate(prob.radii)]
    q, clear = hold_configurations(prob.goal_pose, obstacles, prob.arm.links, prob.arm.lo, prob.arm.hi,
                                   rng, samples)
    keep = clear >= prob.margin
    q, clear = q[keep], clear[keep]
    if len(q) == 0:
        return np.zeros((0, len(prob.arm.links))), np.zeros(0, int), 0
    order = np.argsort(-clear)
    q = q[order]
    chosen = [0]
    dist = prob.arm.time_to_go(q[0], q)
    # also the holdable goal nearest the start (a short way may exist even if its hold is tight)
    near = int(np.argmin(prob.arm.time_to_go(prob.q0, q)))
    if near != 0:
        chosen.append(near)
        dist = np.minimum(dist, prob.arm.time_to_go(q[near], q))
    while len(chosen) < min(count, len(q)):
        nxt = int(np.argmax(dist))
        if dist[nxt] <= 0:
            break
        chosen.append(nxt)
        dist = np.minimum(dist, prob.arm.time_to_go(q[nxt], q))
    goals = q[chosen]
    free = prob.hold_free_from(goals)
    ok = free < prob.steps
    return goals[ok], free[ok], len(q)


# ---- the search ---------------------------------------------------------------------------------


@dataclass
class Tree:
    """Nodes (step, q) and parents; the edge into a node is a straight move at constant speed."""

    q: np.ndarray
    p: np.ndarray
    parent: np.ndarray
    n: int = 0

    @staticmethod
    def empty(size: int, dof: int) -> Tree:
        return Tree(np.zeros((size, dof)), np.zeros(size, int), np.full(size, -1, int))

    def add(self, q: np.ndarray, p: int, parent: int) -> int:
        if self.n == len(self.p):  # grow
            self.q = np.vstack([self.q, np.zeros_like(self.q)])
            self.p = np.r_[self.p, np.zeros_like(self.p)]
            self.parent = np.r_[self.parent, np.full(len(self.parent), -1)]
        self.q[self.n], self.p[self.n], self.parent[self.n] = q, p, parent
        self.n += 1
        return self.n - 1

    def chain(self, i: int) -> list[tuple[int, np.ndarray]]:
        """(step, q) from the root to node i."""
        out = []
        while i >= 0:
            out.append((int(self.p[i]), self.q[i].copy()))
            i = int(self.parent[i])
        return out[::-1]


@dataclass
class SearchResult:
    """A trajectory (steps x s) or None, and what the search did."""

    trajectory: np.ndarray | None
    nodes: int
    iterations: int
    seconds: float
    goals: int
    holdable_candidates: int
    retreats: int
    reached_retreat: bool
    latest_step: int
    closest_goal_steps: float
    notes: list[str] = field(default_factory=list)


def densify(waypoints: list[tuple[int, np.ndarray]], steps: int) -> np.ndarray:
    """Grid trajectory from (step, q) waypoints joined by straight moves, held after the last."""
    out = np.zeros((steps, len(waypoints[0][1])))
    for (pa, qa), (pb, qb) in zip(waypoints[:-1], waypoints[1:]):
        n = pb - pa
        for j in range(n + 1):
            out[pa + j] = qa + (j / n) * (qb - qa) if n else qb
    p_last, q_last = waypoints[-1]
    out[p_last:] = q_last
    return out


def try_connect(prob: Problem, q: np.ndarray, p: int, goal: np.ndarray, free_from: int,
                departures: list[int]) -> list[tuple[int, np.ndarray]] | None:
    """From (p, q): wait until a departure step, go straight to ``goal`` at the speed limit and hold
    it to the end. Returns the waypoints after (p, q), or None if no departure tried works."""
    n = prob.slow_enough(q, goal, int(prob.arm.steps_between(q, goal)[0]))
    last = prob.steps - 1
    for dep in departures:
        arrive = dep + n
        if dep < p or arrive > last or arrive < free_from:
            continue
        if dep > p and prob.first_bad(q, q, p, dep - p) is not None:
            continue
        if prob.first_bad(q, goal, dep, n) is not None:
            continue
        way = [(dep, q.copy())] if dep > p else []
        return way + [(arrive, goal.copy())]
    return None


def search(prob: Problem, goals: np.ndarray, free: np.ndarray, retreats: np.ndarray, rng: np.random.Generator,
           time_cap: float, holdable_candidates: int) -> SearchResult:
    """Space-time RRT from (0, q0) until a goal is connected or ``time_cap`` seconds pass."""
    t0 = time.perf_counter()
    arm, last = prob.arm, prob.steps - 1
    dof = len(arm.links)
    tree = Tree.empty(4096, dof)
    tree.add(prob.q0, 0, -1)
    reached_retreat = False
    closest = math.inf
    it = 0
    res_kw: dict[str, Any] = dict(goals=len(goals), holdable_candidates=holdable_candidates, retreats=len(retreats))
    if len(goals) == 0:
        return SearchResult(None, 1, 0, 0.0, reached_retreat=False, latest_step=0, closest_goal_steps=math.inf,
                            notes=["no sampled goal configuration can be held clear to the end"], **res_kw)

    def departures(p: int, n_goal: int, f: int, wide: bool) -> list[int]:
        deps = [p, max(p, f - n_goal)]
        if wide:  # a node that can wait: spread the departure over the time left
            hi = last - n_goal
            if hi > p:
                deps += list(rng.integers(p, hi + 1, size=6))
        return sorted(set(int(d) for d in deps))

    def connect(i: int) -> np.ndarray | None:
        nonlocal closest
        q, p = tree.q[i], int(tree.p[i])
        ttg = arm.time_to_go(q, goals)
        closest = min(closest, float(ttg.min()))
        picks = list(np.argsort(ttg)[:3]) + [int(rng.integers(len(goals)))]
        wide = bool(np.linalg.norm(arm.points(q)[0, 1:], axis=-1).max() <= RETREAT_RADIUS_MM)
        for g in dict.fromkeys(int(x) for x in picks):
            n = prob.slow_enough(q, goals[g], int(arm.steps_between(q, goals[g])[0]))
            way = try_connect(prob, q, p, goals[g], int(free[g]), departures(p, n, int(free[g]), wide))
            if way is not None:
                return densify(tree.chain(i) + way, prob.steps)
        return None

    traj = connect(0)
    while traj is None and time.perf_counter() - t0 < time_cap:
        it += 1
        r = rng.uniform()
        if r < 0.25:
            target = goals[int(rng.integers(len(goals)))]
        elif r < 0.40 and len(retreats):
            target = retreats[int(rng.integers(len(retreats)))]
        else:
            target = rng.uniform(arm.lo, arm.hi)
        alive = tree.p[:tree.n] < last
        if not alive.any():
            break
        idx = np.flatnonzero(alive)
        if rng.uniform() < 0.7:
            i = int(idx[np.argmin(arm.time_to_go(target, tree.q[idx]))])
        else:
            i = int(rng.choice(idx))
        q, p = tree.q[i], int(tree.p[i])
        horizon = int(min(rng.integers(2, 26), last - p))
        if rng.uniform() < 0.1:
            end, n = q.copy(), horizon  # wait
        else:
            speed = 1.0 if rng.uniform() < 0.6 else float(rng.uniform(0.2, 1.0))
            need = max(1, int(math.ceil(float(arm.time_to_go(q, target)[0]) / (speed * (1 - SPEED_SLACK)) - 1e-9)))
            need = prob.slow_enough(q, target, need)
            if need <= horizon:
                end, n = target.copy(), need
            else:
                end, n = q + (horizon / need) * (target - q), horizon
        bad = prob.first_bad(q, end, p, n)
        if bad is not None:
            safe = (bad - 1) // prob.sub
            if safe < 1:
                continue
            end, n = q + (safe / n) * (end - q), safe
        j = tree.add(end, p + n, i)
        if not reached_retreat and np.linalg.norm(arm.points(end)[0, 1:], axis=-1).max() <= RETREAT_RADIUS_MM:
            reached_retreat = True
        traj = connect(j)
    return SearchResult(traj, tree.n, it, time.perf_counter() - t0, reached_retreat=reached_retreat,
                        latest_step=int(tree.p[:tree.n].max()), closest_goal_steps=closest, **res_kw)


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
    ee_path = np.array([joint_positions(links, q)[-1] for q in traj])
    ee_speed = float(np.max(np.linalg.norm(np.diff(ee_path, axis=0), axis=1)) / cfg.dt_s)
    if ee_limit and ee_speed > cfg.ee_speed_max_mm_s:
        problems.append(f"EE speed {ee_speed:.1f} mm/s above {cfg.ee_speed_max_mm_s:g}")
    if not m["converged"]:
        problems.append("not converged")
    if m["collisions"]:
        problems.append(f"{m['collisions']} collision steps")
    return {"ok": not problems, "problems": problems, "converged": bool(m["converged"]),
            "t_converge_s": m["t_converge_s"], "collisions": int(m["collisions"]),
            "min_clearance_mm": m["min_clearance_mm"], "min_clearance_between_steps_mm": between,
            "max_joint_speed_ratio": float(np.max(step / vmax)) if len(step) else 0.0,
            "max_ee_speed_mm_s": ee_speed}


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
    goals, free, cands = goal_configurations(prob, sc, rng, s.goals)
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
        return (f"{head}  t_conv {c['t_converge_s']:.2f} s, min clearance {c['min_clearance_mm']:.1f} mm "
                f"(between steps {c['min_clearance_between_steps_mm']:.1f}), peak EE {c['max_ee_speed_mm_s']:.0f} mm/s, "
                f"{r['nodes']} nodes, {r['search_s']:.1f} s" + (f"  PROBLEMS: {c['problems']}" if c["problems"] else ""))
    extra = f", certificate at step {r['certificate']['step']}" if r.get("certificate") else ""
    return (f"{head}  {r['goals']} goals ({r['holdable_candidates']} holdable), {r['nodes']} nodes, "
            f"{r['iterations']} iterations in {r['search_s']:.1f} s, retreat reached: {r['reached_retreat']}, "
            f"latest step {r['latest_step']}, nearest goal {r['closest_goal_steps']:.1f} steps away{extra}"
            + (f"; {'; '.join(r['notes'])}" if r["notes"] else ""))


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
    ap.add_argument("--time-cap", type=float, default=25.0, help="search seconds per scene (default 25)")
    ap.add_argument("--margin-mm", type=float, default=1.0, help="clearance the search keeps (default 1 mm)")
    ap.add_argument("--substeps", type=int, default=4, help="collision checks per 20 ms step (default 4)")
    ap.add_argument("--goals", type=int, default=48, help="goal configurations per scene (default 48)")
    ap.add_argument("--ee-limit", action="store_true",
                    help="also bind the EE speed to the config's control.ee_speed_max_mm_s (the controller's "
                         "limit, 700 mm/s; the arm's own limits are only the joints')")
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
    settings = Settings(a.seed, a.time_cap, a.margin_mm, a.substeps, a.goals, a.ee_limit)
    jobs = [(a.seed, i) for i in indices]
    rows: dict[int, dict[str, Any]] = {}
    t0 = time.perf_counter()
    if a.workers == 1:
        _init(settings)
        for j in jobs:
            i, r = _run(j)
            rows[i] = r
            print(describe(i, r), flush=True)
    else:
        with mp.get_context("fork").Pool(a.workers, initializer=_worker_init, initargs=(settings,)) as pool:
            for i, r in pool.imap_unordered(_run, jobs):
                rows[i] = r
                print(describe(i, r), flush=True)
    wall = time.perf_counter() - t0
    feasible = [i for i in indices if rows[i]["verdict"] == "feasible"]
    certified = [i for i in indices if rows[i]["verdict"] == "certified infeasible"]
    unknown = [i for i in indices if i not in feasible and i not in certified]
    print(f"\n{len(indices)} scenes in {wall:.0f} s ({a.workers} workers, cap {a.time_cap:g} s, margin "
          f"{a.margin_mm:g} mm, {a.substeps} sub-steps{', EE speed limit' if a.ee_limit else ''}): feasible {len(feasible)}, certified infeasible "
          f"{len(certified)}, not found {len(unknown)}")
    print(f"  feasible: {feasible}\n  certified infeasible: {certified}\n  not found: {unknown}")
    if lce_failed is not None and set(lce_failed) <= set(indices):
        ok = total - len(lce_failed)
        extra = len([i for i in feasible if i in lce_failed])
        print(f"  upper bound so far: ({ok} LCE successes + {extra} feasible of its {len(lce_failed)} failures) / "
              f"{total} = {100 * (ok + extra) / total:.1f} %; proven ceiling: "
              f"{100 * (total - len([i for i in certified])) / total:.1f} %")
    if a.json is not None:
        a.json.write_text(json.dumps({str(i): rows[i] for i in indices}, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    run_tool(main)
