"""Timed routes in joint space around moving obstacles: a space-time RRT on the control grid.

The law of the paper reacts one step at a time; where obstacles close in faster than it can
react, what saves the arm is a timed, global decision: which posture to hold the object in, and
when to go there. This module searches for such a route. Time is the control grid (20 ms steps,
each checked at ``sub`` sub-steps); a route is a chain of straight joint-space moves at constant
speed, or waits, within the joint position and speed limits, that ends holding a goal posture
clear to the end of the problem.

* :class:`Problem` is the search's world: obstacle centres at every sub-step (the true ones, or
  a prediction such as ``plan.motion``'s), their radii, the start, the goal pose.
* :func:`goal_configurations` samples postures that hold the goal pose
  (``compare.holdable.hold_configurations``) and keeps those whose hold stays clear;
  :func:`retreat_configurations` folds the arm near the base, where no obstacle of the
  randomized suite comes (a place to wait).
* :func:`search` grows the tree toward random postures, goals and retreats; every new node
  tries to reach a goal straight at the speed limit, at once or after a wait, and hold it. When
  the tree is stuck early, cross-entropy :func:`escape` motions seed it.

It stops at the first route, at ``time_cap`` seconds or at ``max_iters`` iterations; only the
iteration budget makes a search reproducible from its random generator (what the comparison
suite uses).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..compare.holdable import hold_configurations
from ..config.controller import ControllerConfig
from ..config.scenario import Scenario
from . import kernels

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
        """Joint positions K x (s + 1) x 2 (base first) of K configurations (vectorised FK; the sums in
        C where ``plan.kernels`` is built, the same bits)."""
        q = np.atleast_2d(q)
        phi = np.cumsum(q, axis=1)
        lib = kernels.library()
        if lib is not None:
            return kernels.points(lib, self.links, np.cos(phi), np.sin(phi))
        return points_numpy(self.links, phi)

    def steps_between(self, qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
        """Fewest control steps for a straight joint-space move qa -> qb (rows of qb), >= 0."""
        ratio = np.max(np.abs(np.atleast_2d(qb) - qa) / (self.vstep * (1 - SPEED_SLACK)), axis=1)
        return np.ceil(ratio - 1e-9).astype(int)

    def time_to_go(self, qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
        """The same in fractional steps (the search's distance: time at the speed limit)."""
        return np.max(np.abs(np.atleast_2d(qb) - qa) / self.vstep, axis=1)


def points_numpy(links: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """:meth:`Arm.points` from the absolute link angles phi (K x s), in numpy: the definition the C
    kernel (``plan.kernels``) reproduces bit for bit."""
    out = np.zeros((len(phi), phi.shape[1] + 1, 2))
    np.cumsum(links * np.cos(phi), axis=1, out=out[:, 1:, 0])
    np.cumsum(links * np.sin(phi), axis=1, out=out[:, 1:, 1])
    return out


def chain_clearance(pts: np.ndarray, centres: np.ndarray, radii: np.ndarray,
                    index: np.ndarray | None = None) -> np.ndarray:
    """Per row: the smallest distance (mm) from the links of chain pts[i] (K x (s + 1) x 2, base first)
    to the surfaces of the obstacles centres[i] (K x n x 2, radii n; or centres[index[i]] of a table);
    negative inside one. In C where ``plan.kernels`` is built (the same bits as
    :func:`chain_clearance_numpy`)."""
    lib = kernels.library()
    if lib is not None:
        return kernels.chain_clearance(lib, pts, centres, radii, index)
    return chain_clearance_numpy(pts, centres if index is None else centres[index], radii)


def chain_clearance_numpy(pts: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """:func:`chain_clearance` in numpy: the definition the C kernel reproduces bit for bit."""
    ax, ay = pts[:, :-1, 0, None], pts[:, :-1, 1, None]                     # K x s x 1
    bx, by = pts[:, 1:, 0, None] - ax, pts[:, 1:, 1, None] - ay
    rx, ry = centres[:, None, :, 0] - ax, centres[:, None, :, 1] - ay       # K x s x n
    t = np.clip((rx * bx + ry * by) / np.maximum(bx * bx + by * by, 1e-12), 0.0, 1.0)
    dx, dy = rx - t * bx, ry - t * by
    # the root and the radius after the nearest link: both are monotonic, so the same values as
    # (sqrt(d2) - radii).min(axis=(1, 2)), with one root per obstacle instead of one per link
    return (np.sqrt((dx * dx + dy * dy).min(axis=1)) - radii).min(axis=1)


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
    def from_scene(arm: Arm, sc: Scenario, sub: int, margin: float, ee_speed: float = math.inf,
                   start_step: int = 0, q0: np.ndarray | None = None,
                   centres_at: Callable[[np.ndarray], np.ndarray] | None = None) -> Problem:
        """Sample the scene's true obstacle motion and the object's final pose (``ee_speed``: mm/s).

        By default the problem is the whole scene from theta0. A receding-horizon planner gives
        ``start_step`` (the problem's step 0 is that control step of the scene, the rest of the scene
        its horizon), ``q0`` (the joint state there) and ``centres_at`` (absolute times (s), T ->
        T x n x 2 obstacle centres: a prediction instead of the scene's true trajectories).
        """
        steps = int(round(sc.duration_s / arm.dt)) - start_step
        ts = (start_step * sub + np.arange((steps - 1) * sub + 1)) * (arm.dt / sub)
        if centres_at is not None:
            centres = np.asarray(centres_at(ts), float).reshape(len(ts), len(sc.obstacles), 2)
        elif sc.obstacles:
            centres = np.stack([o.trajectory.at_many(ts)[:, :2] for o in sc.obstacles], axis=1)
        else:
            centres = np.zeros((len(ts), 0, 2))
        t_stop = max(w[0] for w in sc.object.waypoints) if sc.object.waypoints else 0.0
        return Problem(arm, steps, sub, centres, np.array([o.radius_mm for o in sc.obstacles], float), margin,
                       np.asarray(sc.theta0_rad if q0 is None else q0, float),
                       np.asarray(sc.object.at(sc.duration_s)[:3], float),
                       max(int(math.ceil(t_stop / arm.dt - 1e-9)) - start_step, 0),
                       ee_speed * arm.dt * (1 - SPEED_SLACK))

    def clearance(self, q: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Per row: the smallest link-to-obstacle-surface distance (mm) of q[i] at fine index k[i]."""
        if self.centres.shape[1] == 0:
            return np.full(len(q), np.inf)
        return chain_clearance(self.arm.points(q), self.centres, self.radii, np.asarray(k))

    def first_bad(self, qa: np.ndarray, qb: np.ndarray, p0: int, n: int) -> int | None:
        """A straight move qa (step p0) -> qb (step p0 + n): the first fine offset (1..n*sub) whose
        clearance is below the margin, or None when the whole move is clear.

        The grid steps are checked first: where one of them is bad, only the sub-steps before it
        need checking (most moves tried fail, most of them early)."""
        if n <= 0:
            return None
        o = np.arange(1, n * self.sub + 1)
        if self.sub > 1 and n > 1:
            grid = o[self.sub - 1::self.sub]
            qg = qa + (grid / (n * self.sub))[:, None] * (qb - qa)
            bad_grid = np.flatnonzero(self.clearance(qg, p0 * self.sub + grid) < self.margin)
            if len(bad_grid):
                o = o[:int(grid[bad_grid[0]])]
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


def stays_clear(prob: Problem, plan: np.ndarray) -> bool:
    """Whether a grid plan (rows = the problem's steps 0..) stays clear of the problem's obstacles
    at every step and sub-step (joint-linear between steps) with the margin."""
    if len(plan) < 2:
        return True
    sub = prob.sub
    k = np.arange(1, (len(plan) - 1) * sub + 1)
    a, w = (k - 1) // sub, ((k - 1) % sub + 1) / sub
    q = plan[a] + w[:, None] * (plan[a + 1] - plan[a])
    return bool(np.all(prob.clearance(q, k) >= prob.margin))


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


def goal_configurations(prob: Problem, rng: np.random.Generator, count: int,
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


def escape(prob: Problem, q0: np.ndarray, p0: int, rng: np.random.Generator, horizon: int = 50, pop: int = 160,
           elite: int = 16, iters: int = 40, knots: int = 6, deadline: float = math.inf) -> np.ndarray:
    """The longest-surviving joint motion from (p0, q0) a cross-entropy search finds: for traps.

    An RRT grows slowly where obstacles close in within a fraction of a second (its straight
    moves mostly fail). Here a motion is ``knots`` joint-velocity knots (fractions of the speed
    limits) interpolated linearly over ``horizon`` steps, the positions clipped into the joint
    limits (clipping never makes a step longer); it scores by the fine index of its first
    clearance below the margin (or EE step over the limit), then by its smallest clearance.
    Returns the surviving prefix of the best motion, (steps survived + 1) x s, row 0 = q0; stops
    early at ``deadline`` (``time.perf_counter()``).
    """
    arm, sub, dof = prob.arm, prob.sub, len(q0)
    horizon = int(min(horizon, prob.steps - 1 - p0))
    if horizon < 1:
        return q0[None].copy()
    mean, std = np.zeros((knots, dof)), np.full((knots, dof), 0.7)
    x = np.linspace(0, knots - 1, horizon)
    lo_k = np.floor(x).astype(int).clip(0, knots - 2) if knots > 1 else np.zeros(horizon, int)
    frac = (x - lo_k)[None, :, None]
    best_q, best_score = q0[None].copy(), -math.inf
    fine = np.arange(1, horizon * sub + 1)
    for _ in range(iters):
        if time.perf_counter() > deadline:
            break
        u = np.clip(mean + std * rng.standard_normal((pop, knots, dof)), -1.0, 1.0)
        u[0] = mean.clip(-1, 1)
        vel = (u[:, lo_k] * (1 - frac) + u[:, np.minimum(lo_k + 1, knots - 1)] * frac) * arm.vstep * (1 - SPEED_SLACK)
        q = np.clip(q0 + np.cumsum(vel, axis=1), arm.lo, arm.hi)
        q = np.concatenate([np.broadcast_to(q0, (pop, 1, dof)), q], axis=1)          # pop x (H + 1) x s
        w = ((fine - 1) % sub + 1) / sub
        qa, qb = q[:, (fine - 1) // sub], q[:, (fine - 1) // sub + 1]
        qf = qa + w[None, :, None] * (qb - qa)                                        # pop x H sub x s
        clr = prob.clearance(qf.reshape(-1, dof), np.tile(p0 * sub + fine, pop)).reshape(pop, -1)
        bad = clr < prob.margin
        if math.isfinite(prob.ee_step):
            ee = arm.points(q.reshape(-1, dof))[:, -1].reshape(pop, horizon + 1, 2)
            fast = np.linalg.norm(np.diff(ee, axis=1), axis=2) > prob.ee_step      # pop x H
            bad = bad | np.repeat(fast, sub, axis=1)
        first = np.where(bad.any(axis=1), bad.argmax(axis=1), horizon * sub)
        lived = np.array([clr[i, :max(f, 1)].min() for i, f in enumerate(first)])
        score = first + np.tanh(lived / 50.0)
        order = np.argsort(-score)
        if score[order[0]] > best_score:
            best_score = float(score[order[0]])
            best_q = q[order[0], :first[order[0]] // sub + 1].copy()
        if first[order[0]] == horizon * sub:
            break
        top = u[order[:elite]]
        mean, std = 0.3 * mean + 0.7 * top.mean(axis=0), 0.3 * std + 0.7 * top.std(axis=0) + 0.05
    return best_q


def search(prob: Problem, goals: np.ndarray, free: np.ndarray, retreats: np.ndarray, rng: np.random.Generator,
           time_cap: float = math.inf, holdable_candidates: int = 0, max_iters: int | None = None,
           escape_iters: int = 40) -> SearchResult:
    """Space-time RRT from (0, q0) until a goal is connected, ``time_cap`` seconds pass or ``max_iters``
    iterations are spent (give ``max_iters``, and no time cap, for a result that depends only on ``rng``).

    When the tree is stuck in the first 3 s after 15 % of the budget, up to four cross-entropy escapes
    (``escape_iters`` rounds each; with a time cap, together within half of it) seed it.
    """
    if max_iters is None and not math.isfinite(time_cap):
        raise ValueError("search needs a time cap or an iteration budget (max_iters)")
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

    def spent() -> float:
        """The fraction of the budget used (the larger of time and iterations)."""
        by_time = (time.perf_counter() - t0) / time_cap if math.isfinite(time_cap) else 0.0
        return max(by_time, it / max_iters if max_iters else 0.0)

    traj = connect(0)
    escaped = False
    while traj is None and spent() < 1.0:
        it += 1
        if not escaped and spent() > 0.15 and int(tree.p[:tree.n].max()) < 150:
            # the tree is stuck in the first seconds: seed it with cross-entropy escapes from the
            # root and from the deepest nodes (each step of an escape becomes a node)
            escaped = True
            deep = np.argsort(-tree.p[:tree.n])[:3]
            starts = list(dict.fromkeys([0] + [int(d) for d in deep]))
            for n_start, start in enumerate(starts):  # together until half the cap has passed
                budget = (t0 + 0.5 * time_cap - time.perf_counter()) / (len(starts) - n_start)
                path = escape(prob, tree.q[start].copy(), int(tree.p[start]), rng, iters=escape_iters,
                              deadline=time.perf_counter() + max(budget, 0.0))
                parent = start
                for k in range(1, len(path)):
                    parent = tree.add(path[k], int(tree.p[start]) + k, parent)
                    traj = traj if traj is not None else connect(parent)
                if traj is not None:
                    break
                res_kw.setdefault("escapes", []).append(len(path) - 1)
            continue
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
    notes = [f"cross-entropy escapes survived {res_kw.pop('escapes')} steps"] if "escapes" in res_kw else []
    return SearchResult(traj, tree.n, it, time.perf_counter() - t0, reached_retreat=reached_retreat,
                        latest_step=int(tree.p[:tree.n].max()), closest_goal_steps=closest, notes=notes, **res_kw)
