"""The law with a route planner behind it: a vision-host supervisor for the randomized suite's traps.

The paper's law (eq (1)-(35)) is a one-step reactive law: it cannot see that an obstacle patrol
will close the way in half a second, nor choose the posture to wait in. The supervisor runs
beside it at the vision host's rate and looks ahead with the law itself:

1. Every ``every_steps`` steps it learns each obstacle's motion from the positions seen so far
   (``plan.motion``: constant velocity, circle or patrol) and rolls the law forward
   ``horizon_steps`` steps on that prediction (the same core, a copy of its state; the object
   continued at its current velocity).
2. If the rollout comes closer than ``safe_mm`` to an obstacle, or the object has stood still for
   ``stall_after_s`` and the law neither holds it nor gets there in the rollout, it searches for a
   timed joint-space route to a posture that holds the object's current pose (``plan.route``;
   ``max_iters`` iterations from a generator seeded per scene, so a run is reproducible).
3. While a route is followed its joint positions are sent instead of the law's command (the law is
   still stepped on the measured joints, so its state stays current). At each decision the route
   is kept while it stays clear under the new prediction and its goal is still the object's pose;
   otherwise the law takes over again if its own rollout is safe, or a new route is searched (the
   old one is followed when none is found).

The settings named above are the ``[supervisor]`` table of the controller file
(``lce_ctrl/config/supervisor.py``; ``cfg.supervisor``), with the measured defaults.

What it knows is what a vision host knows at that step: the obstacles' past positions and radii,
the object's pose and velocity, the joints, the scene's length. It is not part of the generated
firmware; it sends the firmware joint targets (the bench's harness has no such input yet).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..config.controller import ControllerConfig
from ..config.scenario import Scenario
from ..config.supervisor import SupervisorSettings
from ..core import Core
from ..law.step import Law
from ..sim.geometry import joint_positions
from ..sim.inputs import ObstacleSample, pack_inputs
from ..sim.metrics import ATT_TOL_RAD, POS_TOL_MM
from ..sim.runner import RunResult, simulate
from . import motion, route


@dataclass
class SupervisorLog:
    """What the supervisor did in one run (for the suite's table and for tests)."""

    decisions: int = 0
    searches: int = 0
    routes: int = 0
    handbacks: int = 0
    first_route_s: float | None = None
    routed_steps: int = 0
    search_s: float = 0.0
    events: list[tuple[float, str]] = field(default_factory=list)


class Supervisor:
    """The decisions of one run; ``command`` is called every step with what the vision host sees."""

    def __init__(self, law: Law, core: Core, cfg: ControllerConfig, scenario: Scenario, settings: SupervisorSettings,
                 rng: np.random.Generator, retreats: np.ndarray) -> None:
        """``core`` rolls the law forward: the run's own, or the C core (the firmware's bits, ~100x cheaper
        than a CasADi call per step)."""
        self.law, self.core, self.cfg, self.s, self.rng, self.retreats = law, core, cfg, settings, rng, retreats
        self.arm = route.Arm.from_config(cfg)
        self.links = np.asarray(cfg.link_lengths_mm, float)
        self.steps = int(round(scenario.duration_s / cfg.dt_s))
        self.radii = np.array([o.radius_mm for o in scenario.obstacles], float)
        self.seen: list[np.ndarray] = []
        self.route: np.ndarray | None = None  # absolute-step joint positions
        self.route_goal: np.ndarray | None = None
        self.still_since: float | None = None
        self.failed_in_a_row = 0
        self.quiet_until = -1  # no search at decisions before this step (the backoff)
        self.log = SupervisorLog()

    # -- what the law would do ------------------------------------------------------------------

    def rollout(self, theta: np.ndarray, state: np.ndarray, t: float, obj: np.ndarray, obj_vel: np.ndarray,
                gains: np.ndarray, centres: np.ndarray) -> tuple[float, float]:
        """(smallest predicted clearance, final EE distance to the continued object) of the law alone."""
        dt, h_max, lay = self.cfg.dt_s, self.s.horizon_steps, self.law.inputs
        vels = (centres[1:] - centres[:-1]) / dt
        th, st = theta.astype(self.core.dtype), state.astype(self.core.dtype)
        first = [ObstacleSample(centres[0, j], vels[0, j], float(r)) for j, r in enumerate(self.radii)]
        u = pack_inputs(lay, th, obj, obj_vel, first, gains, dtype=self.core.dtype)
        # each step changes the joints, the continued object and the obstacles' x, y, vx, vy only
        slots = lay["obstacles"].offset + 6 * np.arange(len(self.radii))[:, None] + np.arange(4)[None]
        seen = np.concatenate([centres[:h_max], vels[:h_max]], axis=2)           # H x n x 4
        objects = obj[None] + obj_vel[None] * (np.arange(h_max) * dt)[:, None]
        at_theta, at_object, at_cmd = lay.slice("theta_meas"), lay.slice("object_pose"), self.law.outputs.slice("theta_cmd")
        path = np.empty((h_max, len(theta)))
        for h in range(h_max):
            u[at_theta], u[at_object], u[slots] = th, objects[h], seen[h]
            out, st = self.core.step(u, st)
            th = out[at_cmd].astype(self.core.dtype)
            path[h] = th
        worst = (float(route.chain_clearance(self.arm.points(path), centres[1:h_max + 1], self.radii).min())
                 if len(self.radii) else math.inf)
        ee = joint_positions(self.links, path[-1].astype(float))[-1]
        return worst, float(np.linalg.norm(ee - (obj[:2] + obj_vel[:2] * (h_max * dt))))

    # -- the route ------------------------------------------------------------------------------

    def _problem(self, p: int, q: np.ndarray, goal: np.ndarray, predicted: Any) -> route.Problem:
        sub = self.s.substeps
        left = self.steps - p
        tau = np.arange((left - 1) * sub + 1) * (self.cfg.dt_s / sub)
        centres = np.asarray(predicted(tau), float).reshape(len(tau), len(self.radii), 2)
        return route.Problem(self.arm, left, sub, centres, self.radii, self.s.margin_mm, q.astype(float),
                             goal.astype(float), 0)

    def _search(self, p: int, q: np.ndarray, goal: np.ndarray, predicted: Any) -> np.ndarray | None:
        t0 = time.perf_counter()
        prob = self._problem(p, q, goal, predicted)
        goals, free, cands = route.goal_configurations(prob, self.rng, self.s.goals)
        res = route.search(prob, goals, free, self.retreats, self.rng, holdable_candidates=cands,
                           max_iters=self.s.max_iters, escape_iters=self.s.escape_iters)
        self.log.searches += 1
        self.log.search_s += time.perf_counter() - t0
        return res.trajectory

    # -- one step -------------------------------------------------------------------------------

    def command(self, p: int, theta: np.ndarray, state: np.ndarray, obj: np.ndarray, obj_vel: np.ndarray,
                obstacles: list[ObstacleSample], gains: np.ndarray, law_cmd: np.ndarray) -> np.ndarray:
        """The joint command of step ``p``: the law's (``law_cmd``) or the route's. ``state`` is the law's
        state before this step (the rollout starts from it)."""
        dt = self.cfg.dt_s
        t = p * dt
        self.seen.append(np.array([o.pos for o in obstacles], float).reshape(len(obstacles), 2))
        moving = bool(np.any(np.abs(obj_vel) > 1e-9))
        self.still_since = None if moving else (t if self.still_since is None else self.still_since)
        if p % self.s.every_steps == 0 and p < self.steps - 1:
            self._decide(p, theta, state, obj, obj_vel, gains)
        if self.route is not None and p + 1 < self.steps:
            self.log.routed_steps += 1
            return self.route[p + 1].astype(law_cmd.dtype)
        return law_cmd

    def _decide(self, p: int, theta: np.ndarray, state: np.ndarray, obj: np.ndarray, obj_vel: np.ndarray,
                gains: np.ndarray) -> None:
        dt, s, log = self.cfg.dt_s, self.s, self.log
        t = p * dt
        log.decisions += 1
        predicted = motion.predict(np.stack(self.seen), dt)
        centres = np.asarray(predicted(np.arange(s.horizon_steps + 2) * dt), float)
        worst, dist = self.rollout(theta, state, t, obj, obj_vel, gains, centres)
        ee = joint_positions(self.links, theta.astype(float))[-1]
        here = float(np.linalg.norm(ee - obj[:2]))
        att_err = abs(math.remainder(float(obj[2]) - float(np.sum(theta.astype(float))), 2 * math.pi))
        holding = here < POS_TOL_MM and att_err < ATT_TOL_RAD
        stalled = (self.still_since is not None and t - self.still_since >= s.stall_after_s
                   and not holding and dist > POS_TOL_MM)
        law_safe = worst >= s.safe_mm and not stalled
        goal = np.asarray(obj[:3], float)
        if self.route is not None:
            stale = self.route_goal is None or not np.allclose(self.route_goal, goal, atol=1e-6)
            prob = self._problem(p, theta, goal, predicted)
            if not stale and route.stays_clear(prob, self.route[p:]):
                return
            if law_safe:
                self.route, self.route_goal = None, None
                log.handbacks += 1
                log.events.append((t, "law"))
                return
        elif law_safe:
            return
        if p < self.quiet_until:
            return
        found = self._search(p, theta.astype(float), goal, predicted)
        if found is None:
            self.failed_in_a_row += 1
            if s.backoff:
                self.quiet_until = p + self.failed_in_a_row * s.every_steps + 1
        else:
            self.failed_in_a_row = 0
            if self.route is None and log.first_route_s is None:
                log.first_route_s = t
            self.route = np.concatenate([np.zeros((p, len(theta))), found])
            self.route_goal = goal
            log.routes += 1
            log.events.append((t, "route"))


def simulate_supervised(law: Law, core: Core, scenario: Scenario, settings: SupervisorSettings,
                        rng: np.random.Generator, retreats: np.ndarray,
                        rollout_core: Core | None = None, progress: bool = False) -> tuple[RunResult, SupervisorLog]:
    """``sim.runner.simulate`` with the supervisor choosing each step's joint command; its rollouts run
    on ``rollout_core`` (default: ``core``)."""
    sup = Supervisor(law, rollout_core or core, law.cfg, scenario, settings, rng, retreats)
    return simulate(law, core, scenario, progress=progress, steer=sup.command), sup.log


def routed_mask(log: SupervisorLog, steps: int, dt: float) -> np.ndarray:
    """Per step of the run: was its command the route's? A route is followed from the decision that
    found it until the law is given the arm back (a ``law`` event) or the run's last step."""
    mask = np.zeros(steps, bool)
    start: int | None = None
    for t, kind in [*log.events, (steps * dt, "end")]:
        p = int(round(t / dt))
        if kind == "route" and start is None:
            start = p
        elif kind in ("law", "end") and start is not None:
            mask[start:min(p, steps - 1)] = True
            start = None
    return mask


def log_metrics(log: SupervisorLog) -> dict[str, Any]:
    """A run's supervisor log as flat metrics (metrics.json, report.md): counts, times and the events
    in one line (``0.20 s route; 1.40 s law``)."""
    return {"supervisor_decisions": log.decisions, "supervisor_searches": log.searches,
            "supervisor_routes": log.routes, "supervisor_handbacks": log.handbacks,
            "supervisor_routed_steps": log.routed_steps, "supervisor_first_route_s": log.first_route_s,
            "supervisor_search_s": round(log.search_s, 3),
            "supervisor_events": "; ".join(f"{t:.2f} s {kind}" for t, kind in log.events) or "none"}
